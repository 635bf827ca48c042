"""Estimation models (docs/stability.md): where the controller's depths come from, in the API, the command line and
task files, and what the stability analysis makes of them."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drakevs.config import Estimation, RunConfig
from drakevs.core.camera import points_in_camera
from drakevs.errors import BadInput
from drakevs.scenarios import seed_task

SEED1 = seed_task("seed1")


def _point_rows(xy, Z):
    return np.vstack([[[-1 / z, 0, x / z, x * y, -(1 + x * x), y], [0, -1 / z, y / z, 1 + y * y, -x * y, -x]]
                      for (x, y), z in zip(xy, Z)])


def test_desired_depth_model_feeds_each_points_goal_depth():
    from drakevs.runner import run
    config = RunConfig(method="ibvs", duration=1.0, estimation=Estimation(depth="desired", depth_scale=1.2))
    r = run(SEED1, config)
    _, Z_des = SEED1.view(SEED1.X_WC_desired)
    np.testing.assert_allclose(r.log.depth_estimates, np.broadcast_to(1.2 * Z_des, r.log.depth_estimates.shape))
    assert r.metrics["stability_applicable"] is True


def test_fixed_depth_first_step_eigenvalue_by_hand():
    # seed1 at its start: four coplanar points at 1.7 m and two at 1.5 and 1.8 m. One depth of 1.7 m for all makes
    # Ĵ⁺J indefinite (an eigenvalue of about −0.89, of its symmetric part about −1.063): recomputed here from the
    # projections, independently of the stack code.
    from drakevs.runner import run, stability_of
    config = RunConfig(method="ibvs", duration=0.5, estimation=Estimation(depth="fixed", fixed_depth_m=1.7))
    r = run(SEED1, config)
    a = stability_of(SEED1, config, r.log)
    p = points_in_camera(SEED1.X_WC_initial, SEED1.points_W)
    xy, Z = p[:, :2] / p[:, 2:], p[:, 2]
    P = np.linalg.pinv(_point_rows(xy, np.full(6, 1.7))) @ _point_rows(xy, Z)
    expected = np.linalg.eigvalsh(0.5 * (P + P.T))[0]
    assert expected == pytest.approx(-1.0631, abs=1e-4)
    assert a.min_eig[0] == pytest.approx(expected, abs=1e-9)
    np.testing.assert_allclose(r.log.depth_estimates, 1.7)


def test_pnp_depths_beside_the_true_pose():
    from drakevs.runner import run
    config = RunConfig(method="ibvs", duration=1.0, estimation=Estimation(depth="pnp"))
    assert config.depth_model == "pnp"
    r = run(SEED1, config)
    true = np.stack([points_in_camera(np.block([[R, p[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]),
                                      SEED1.points_W)[:, 2] for p, R in zip(r.log.p_WC, r.log.R_WC)])
    np.testing.assert_allclose(r.log.depth_estimates, true, atol=1e-6)  # ideal pixels: PnP is exact to rounding


def test_the_batch_engine_takes_the_constant_depth_models():
    from drakevs.batch import evaluate_batch
    from drakevs.runner import run
    for est in (Estimation(depth="desired"), Estimation(depth="fixed", fixed_depth_m=1.6)):
        config = RunConfig(method="hybrid", duration=2.0, estimation=est)
        d, b = run(SEED1, config), evaluate_batch([SEED1], config)[0]
        assert b.metrics["min_stability_eig"] == pytest.approx(d.metrics["min_stability_eig"], abs=1e-9)
        assert b.metrics["final_pixel_error_px"] == pytest.approx(d.metrics["final_pixel_error_px"], abs=1e-9)




@settings(max_examples=80, deadline=None, database=None)
@given(depth_scale=st.floats(1e-3, 1e3), focal_scale=st.floats(0.2, 5.0), du=st.floats(-100, 100),
       dv=st.floats(-100, 100), depth=st.sampled_from(["true", "desired", "fixed"]), fixed_m=st.floats(1e-3, 1e3))
def test_the_controller_goal_is_one_formula_for_one_task_and_for_a_batch(depth_scale, focal_scale, du, dv, depth,
                                                                           fixed_m):
    """builders.controller_goal, which both engines take the goal from: x̂ = (u − ĉx)/f̂x, ŷ = (v − ĉy)/f̂y through
    the estimated intrinsics and Ẑ = depth_scale · Z (Z the fixed depth with that model) for the diagram's task
    (desired_features), and over a batch axis each row what its view alone gives, to the bit."""
    from drakevs.builders import controller_goal, desired_features
    from drakevs.core.camera import view
    est = Estimation(depth_scale=depth_scale, focal_scale=focal_scale, principal_offset_px=(du, dv), depth=depth,
                     fixed_depth_m=fixed_m if depth == "fixed" else None)
    config = RunConfig(estimation=est)
    c = SEED1.intrinsics
    xy, Z = desired_features(SEED1, config)
    pixels, depths = SEED1.view(SEED1.X_WC_desired)
    np.testing.assert_allclose(xy[:, 0], (pixels[:, 0] - (c.cx + du)) / (c.fx * focal_scale), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(xy[:, 1], (pixels[:, 1] - (c.cy + dv)) / (c.fy * focal_scale), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(Z, depth_scale * (fixed_m if depth == "fixed" else depths), rtol=1e-15)
    X = np.stack([SEED1.X_WC_desired, SEED1.X_WC_initial, SEED1.X_WC_desired])
    batch_pixels, batch_depths = view(X, np.broadcast_to(SEED1.points_W, (3,) + SEED1.points_W.shape), c)
    batch_xy, batch_Z = controller_goal(batch_pixels, batch_depths, c, config)
    assert batch_xy.shape == (3, SEED1.n_points, 2) and batch_Z.shape == (3, SEED1.n_points)
    for b in range(3):
        one_xy, one_Z = controller_goal(batch_pixels[b], batch_depths[b], c, config)
        np.testing.assert_array_equal(batch_xy[b], one_xy)
        np.testing.assert_array_equal(batch_Z[b], one_Z)
    np.testing.assert_array_equal(batch_xy[0], xy)
    np.testing.assert_array_equal(batch_Z[0], Z)


def test_bad_depth_models_are_bad_input():
    with pytest.raises(BadInput, match="estimation.depth"):
        Estimation(depth="guess")
    with pytest.raises(BadInput, match="fixed_depth_m"):
        Estimation(depth="fixed")
    with pytest.raises(BadInput, match="only used with"):
        Estimation(fixed_depth_m=1.0)
    with pytest.raises(BadInput, match="fixed_depth_m"):
        Estimation(depth="fixed", fixed_depth_m=-1.0)
    with pytest.raises(BadInput, match="2.5d"):
        RunConfig(method="2.5d", estimation=Estimation(depth="desired"))


def test_depth_model_from_the_command_line_and_a_task_file(tmp_path):
    from drakevs.cli import build_parser, config_from_args
    args = build_parser().parse_args(["run", "--depth", "fixed", "--fixed-depth", "2.0", "--focal-scale", "1.1"])
    config = config_from_args(args)
    assert config.estimation == Estimation(depth="fixed", fixed_depth_m=2.0, focal_scale=1.1)
    f = tmp_path / "task.yaml"
    f.write_text("initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]\ndesired_camera: [0.0, -1.7, 0.0, 0.0, 0.78, "
                 "-1.57]\nrun:\n  estimation: {depth: desired}\n")
    args = build_parser().parse_args(["run", "--task", str(f)])
    assert config_from_args(args).depth_model == "desired"


def test_stability_map_files_and_outcomes(tmp_path):
    # A 2 x 2 map of PBVS on seed1 over depth scale x hand-eye angle: PBVS with the true pose does not read depths
    # (without a mount error nothing reaches Ĵ: not applicable), and a mount rotation of 1.7 rad about the optical
    # axis makes Ĵ⁺JM = Ad, min eig cos 1.7 < 0 (tests/test_stability.py).
    import csv
    from drakevs.stability_map import OUTCOMES, stability_map
    out = stability_map(SEED1, RunConfig(method="pbvs", duration=3.0), "depth_scale", "hand_eye_angle",
                        (0.5, 2.0), (0.0, 1.7), tmp_path)
    rows = list(csv.DictReader(open(tmp_path / "map.csv")))
    assert [float(r["hand_eye_angle"]) for r in rows] == [0.0, 0.0, 1.7, 1.7]
    assert {r["outcome"] for r in rows[2:]} <= {OUTCOMES[1], OUTCOMES[3]}  # the condition fails
    assert all(float(r["min_stability_eig"]) == pytest.approx(np.cos(1.7), abs=1e-9) for r in rows[2:])
    assert [r["outcome"] for r in rows[:2]] == ["not applicable"] * 2 and rows[0]["min_stability_eig"] == ""
    assert out["summary"]["cells"] == 4 and (tmp_path / "map.png").stat().st_size > 0
    assert "Stability map" in (tmp_path / "map.md").read_text()


def test_a_failing_cell_is_an_error_cell_and_the_map_goes_on(tmp_path, monkeypatch):
    # One cell's run raises (as PnP may on a degenerate view): that cell is `error` with its message, the others
    # are evaluated, and the three files are written.
    import csv
    import drakevs.runner
    from drakevs.stability_map import stability_map
    real_run = drakevs.runner.run

    def run(task, config, **kwargs):
        if config.estimation.depth_scale == 2.0 and any(config.faults.hand_eye):
            raise np.linalg.LinAlgError("SVD did not converge")
        return real_run(task, config, **kwargs)

    monkeypatch.setattr(drakevs.runner, "run", run)
    out = stability_map(SEED1, RunConfig(method="pbvs", duration=1.0), "depth_scale", "hand_eye_angle",
                        (0.5, 2.0), (0.0, 1.7), tmp_path)
    rows = list(csv.DictReader(open(tmp_path / "map.csv")))
    assert [r["status"] for r in rows].count("error") == 1
    failed = next(r for r in rows if r["status"] == "error")
    assert (float(failed["depth_scale"]), float(failed["hand_eye_angle"])) == (2.0, 1.7)
    assert failed["outcome"] == "run failed" and failed["message"] == "LinAlgError: SVD did not converge"
    assert all(r["status"] != "error" and r["message"] == "" for r in rows if r is not failed)
    assert out["summary"]["errors"] == 1 and "run failed" in (tmp_path / "map.md").read_text()
    assert (tmp_path / "map.png").stat().st_size > 0
