"""Benchmark task sets: the canonical motions are what their names say, random tasks are seeded and visible."""
import numpy as np
import pytest

from drakevs.core.camera import in_image
from drakevs.core.se3 import theta_u
from drakevs.scenarios.benchmarks import (CANONICAL_DESIRED_ROW, OPTICAL_AXIS_ANGLES_DEG, canonical_tasks,
                                          get_task_set, random_task, random_tasks)
from drakevs.core.se3 import pose_from_row


def _motion(task):
    X = task.X_CdesC_initial
    return X[:3, 3], theta_u(X[:3, :3])


def test_optical_axis_rotations_turn_about_z_only_up_to_pi():
    tasks = {t.name: t for t in canonical_tasks()}
    for a in OPTICAL_AXIS_ANGLES_DEG:
        p, tu = _motion(tasks[f"rotz-{a}"])
        np.testing.assert_allclose(p, 0.0, atol=1e-12)
        np.testing.assert_allclose(np.abs(tu), [0.0, 0.0, np.deg2rad(a)], atol=1e-9)
    assert max(OPTICAL_AXIS_ANGLES_DEG) == 180


def test_optical_axis_translations_move_along_z_only():
    tasks = {t.name: t for t in canonical_tasks()}
    for name, z in (("transz-toward-0.5", -0.5), ("transz-away-0.5", 0.5)):
        p, tu = _motion(tasks[name])
        np.testing.assert_allclose(p, [0.0, 0.0, z], atol=1e-12)
        np.testing.assert_allclose(tu, 0.0, atol=1e-12)


def test_orbits_keep_the_object_origin_on_the_optical_axis():
    for t in canonical_tasks():
        if t.name.startswith("orbit"):
            pixels, _ = t.view(t.X_WC_initial)
            desired, _ = t.view(t.X_WC_desired)
            np.testing.assert_allclose(pixels[0], desired[0], atol=1e-6)  # P1 is the object origin
            assert np.linalg.norm(_motion(t)[1]) > np.deg2rad(29)


def test_canonical_tasks_share_the_frontal_desired_pose_and_start_fully_visible():
    tasks = canonical_tasks()
    assert len({t.name for t in tasks}) == len(tasks) >= 12
    X_des = pose_from_row(CANONICAL_DESIRED_ROW)
    for t in tasks:
        np.testing.assert_array_equal(t.X_WC_desired, X_des)
        pixels, depths = t.view(t.X_WC_initial)
        assert np.all(in_image(pixels, depths, t.intrinsics)), t.name


def test_random_tasks_are_reproducible_prefixes_and_visible():
    a = random_tasks(20, seed=7)
    b = random_tasks(5, seed=7)
    for x, y in zip(a, b):
        assert x.name == y.name
        np.testing.assert_array_equal(x.X_WC_initial, y.X_WC_initial)
    np.testing.assert_array_equal(random_task(13, 7).X_WC_initial, a[13].X_WC_initial)
    for t in a:
        pixels, depths = t.view(t.X_WC_initial)
        assert np.all(in_image(pixels, depths, t.intrinsics))
    other = random_tasks(5, seed=8)
    assert not any(np.allclose(x.X_WC_initial, y.X_WC_initial) for x, y in zip(b, other))
    # The family spreads: rotations about the optical axis over most of (-pi, pi], offsets in every direction.
    rolls = [abs(_motion(t)[1][2]) for t in random_tasks(200, seed=1)]
    assert max(rolls) > 2.5 and min(rolls) < 0.3


def test_task_set_specs():
    assert [t.name for t in get_task_set("seed")] == ["seed1", "seed2"]
    assert len(get_task_set("random:12")) == 12
    assert get_task_set("random:3:5")[2].name == "random-5-00002"
    both = get_task_set("canonical, seed1")
    assert both[-1].name == "seed1" and len(both) == len(canonical_tasks()) + 1
    assert [t.name for t in get_task_set("rotz-90,general")] == ["rotz-90", "general"]
    for bad in ("random:x", "random:1:2:3", "nonsense", "seed1,seed1"):
        with pytest.raises(ValueError):
            get_task_set(bad)


def test_yaml_list_of_task_sets(tmp_path):
    (tmp_path / "mine.yaml").write_text("initial_camera: [0, -1.7, 0, 0, 0, -1.57]\n"
                                        "desired_camera: [0, -1.7, 0, 0, 0.5, -1.57]\n")
    (tmp_path / "list.yaml").write_text("tasks: [seed2, 'random:2:4', rotz-30, mine.yaml]\n")
    tasks = get_task_set(str(tmp_path / "list.yaml"))
    assert [t.name for t in tasks] == ["seed2", "random-4-00000", "random-4-00001", "rotz-30", "mine"]
    # A single task file: 0.5 rad about the optical axis (-1.57 is not quite -pi/2, hence the tolerance).
    np.testing.assert_allclose(_motion(tasks[-1])[1], [0.0, 0.0, -0.5], atol=1e-3)
    with pytest.raises(ValueError, match="no such file"):
        get_task_set(str(tmp_path / "missing.yaml"))
