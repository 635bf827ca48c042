"""The batch evaluator reproduces the Drake diagram step for step (docs/conventions.md, "Time")."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drakevs.batch import evaluate_batch
from drakevs.config import Estimation, Faults, RunConfig
from drakevs.core.faults import border_fade
from drakevs.core.law import METHODS
from drakevs.core.weights import WeightParams
from drakevs.errors import BadInput
from drakevs.runner import run
from drakevs.scenarios.benchmarks import get_task_set
from drakevs.scenarios.tasks import seed_task

LOGGED = ("p_WC", "R_WC", "pixels", "V_C", "lambdas", "error_norm", "row_weights", "X_CdesC_estimate")


def _runs_in_both_engines(tasks, config):
    """(diagram, batch with logs, streamed batch) of each task, checked equal in trajectory, visibility, status,
    message and metrics; the caller checks the rest."""
    logged = evaluate_batch(tasks, config, keep_logs=True)
    streamed = evaluate_batch(tasks, config)
    for task, b, s in zip(tasks, logged, streamed):
        d = run(task, config)
        _assert_same_run(d, b)
        np.testing.assert_array_equal(b.log.visible, d.log.visible)
        assert s.status == d.status and s.message == d.message
        for field in ("task", "method", "robot", "scale", "notes", "sim_time_s"):
            assert getattr(s, field) == getattr(d, field), field
        assert s.log is None and s.loop is None and s.wall_time_s > 0
        _assert_same_metrics_nan_ok(d.metrics, b.metrics)
        _assert_same_metrics_nan_ok(d.metrics, s.metrics)
        yield d, b, s


def _assert_same_run(diagram, batch, atol=1e-9, rtol=0.0):
    assert batch.status == diagram.status
    assert batch.log.n_steps == diagram.log.n_steps
    assert batch.sim_time_s == pytest.approx(diagram.sim_time_s, abs=1e-12)
    for name in LOGGED:
        np.testing.assert_allclose(getattr(batch.log, name), getattr(diagram.log, name), atol=atol, rtol=rtol,
                                   err_msg=name)


def _assert_same_metrics(a: dict, b: dict, atol=1e-9, rtol=0.0):
    assert a.keys() == b.keys()
    for k in a:
        if a[k] is None or isinstance(a[k], bool):
            assert b[k] == a[k], k
        else:
            assert b[k] == pytest.approx(a[k], abs=atol, rel=rtol), k


@pytest.mark.parametrize("method", list(METHODS))
def test_batch_trajectories_equal_the_diagram_on_the_seed_tasks(method):
    tasks = [seed_task("seed1"), seed_task("seed2")]
    config = RunConfig(method=method, duration=8.0)  # most of each transient, half the time of a full run
    logged = evaluate_batch(tasks, config, keep_logs=True)
    streamed = evaluate_batch(tasks, config)
    for task, b, s in zip(tasks, logged, streamed):
        d = run(task, config)
        _assert_same_run(d, b)
        _assert_same_metrics(d.metrics, b.metrics)
        _assert_same_metrics(d.metrics, s.metrics)  # the streaming accumulators equal compute_metrics
        assert s.status == d.status and s.message == d.message


def test_batch_stops_like_the_diagram_when_features_are_lost():
    # IBVS at 180 deg about the optical axis retreats without bound and loses points (Chaumette 1998).
    task = get_task_set("rotz-180")[0]
    config = RunConfig(method="ibvs")
    d = run(task, config)
    assert d.status == "features_lost"
    b = evaluate_batch([task], config, keep_logs=True)[0]
    # The retreat blows up (|v_z| ~ 1e3 m/s at the end), so compare relative to the size of the values.
    _assert_same_run(d, b, atol=1e-9, rtol=1e-6)
    assert b.message == d.message
    _assert_same_metrics(d.metrics, evaluate_batch([task], config)[0].metrics, atol=1e-9, rtol=1e-6)


def test_batch_follows_the_estimation_and_interaction_settings():
    task = seed_task("seed2")
    config = RunConfig(method="hybrid", interaction="mean", duration=4.0,
                       estimation=Estimation(depth_scale=1.3, focal_scale=0.95, principal_offset_px=(4.0, -3.0)))
    d = run(task, config)
    b = evaluate_batch([task], config, keep_logs=True)[0]
    _assert_same_run(d, b)
    _assert_same_metrics(d.metrics, b.metrics)


def test_batch_results_do_not_depend_on_batch_composition():
    tasks = get_task_set("random:6:3")
    config = RunConfig(method="kc2011", duration=3.0)
    together = evaluate_batch(tasks, config)
    chunked = evaluate_batch(tasks, config, max_batch=4)
    alone = [evaluate_batch([t], config)[0] for t in tasks[:2]]
    for a, b in zip(together, chunked):
        assert a.status == b.status
        _assert_same_metrics(a.metrics, b.metrics, atol=1e-12)
    for a, b in zip(together[:2], alone):
        _assert_same_metrics(a.metrics, b.metrics, atol=1e-12)


def test_batch_refuses_what_it_does_not_model():
    with pytest.raises(ValueError, match="diagram engine"):
        evaluate_batch([seed_task("seed1")], RunConfig(robot="iiwa"))
    with pytest.raises(ValueError, match=r"point 8 \(0-based\) does not exist"):
        evaluate_batch([seed_task("seed1")], RunConfig(faults=Faults(occlusions=((8, 1.0, 2.0),))))
    with pytest.raises(ValueError, match="noise_seeds"):
        evaluate_batch([seed_task("seed1")], RunConfig(), noise_seeds=[1, 2])



@pytest.mark.parametrize("keyword, value, named", [
    ("max_batch", 0, "max_batch"), ("max_batch", -1, "max_batch"), ("max_batch", 1.5, "max_batch"),
    ("max_batch", "10", "max_batch"), ("threads", 0, "threads"), ("threads", -3, "threads"),
    ("threads", 2.5, "threads"), ("threads", "2", "threads"), ("keep_logs", "no", "keep_logs"),
    ("stability", None, "stability"), ("noise_seeds", [1.7, 2.2], r"noise_seeds\[0\]"),
    ("noise_seeds", [-1, 2], r"noise_seeds\[0\]"), ("noise_seeds", ["a", "b"], r"noise_seeds\[0\]"),
    ("noise_seeds", [2**64, 1], r"noise_seeds\[0\]"), ("noise_seeds", [[1, 2]], "noise_seeds"),
    ("config", None, "config"), ("config", {"method": "ibvs"}, "config"), ("tasks", "seed1", "tasks"),
    ("tasks", [None, None], "tasks"), ("tasks", (t for t in ()), "tasks"),
    ("config", RunConfig(method="2.5d", reference_point=6), "reference_point"),
    ("config", RunConfig(weights=WeightParams(margin_u=400.0)), "margin_u"),
])
def test_batch_refuses_each_bad_argument_naming_it_as_the_diagram_does(keyword, value, named):
    """BadInput naming the argument before any work (the None results of max_batch=-1 were silent), and the
    diagram's own checks of a run (core.config.check_run) for each batch of tasks."""
    arguments = {"tasks": [seed_task("seed1"), seed_task("seed2")], "config": RunConfig(duration=0.1),
                 keyword: value}
    with pytest.raises(BadInput, match=named):
        evaluate_batch(**arguments)


# Issue 8: every fault and estimation error, at levels that change the run (statuses: see the comments).
FAULT_CASES = {
    "noise": dict(faults=Faults(pixel_noise_px=1.0, seed=3)),
    "latency": dict(faults=Faults(latency_steps=3)),
    "latency-1": dict(faults=Faults(latency_steps=1)),  # zero buffered steps in the diagram's delay
    # Three points hidden: IBVS ends features_lost at 1.5 s; 2.5d loses its reference point at 1.0 s.
    "occlusion": dict(faults=Faults(occlusions=((0, 1.0, 2.0), (1, 1.0, 2.0), (2, 1.5, 2.5)))),
    "hand-eye": dict(faults=Faults(hand_eye=(0.02, -0.02, 0.02, 0.05, -0.05, 0.05))),
    "nan": dict(faults=Faults(nan_from_s=1.0)),  # diverged (except pbvs, which never reads the image)
    "depth": dict(estimation=Estimation(depth_scale=1.5)),
    "focal": dict(estimation=Estimation(focal_scale=0.9)),
    "principal-point": dict(estimation=Estimation(principal_offset_px=(10.0, -10.0))),
    "all-at-once": dict(faults=Faults(pixel_noise_px=0.5, latency_steps=2, occlusions=((3, 0.5, 1.5),),
                                      hand_eye=(0.01, 0.0, -0.01, 0.0, 0.02, 0.0), seed=7),
                        estimation=Estimation(depth_scale=0.8, focal_scale=1.05, principal_offset_px=(3.0, 2.0))),
}


def _assert_same_metrics_nan_ok(a: dict, b: dict):
    assert a.keys() == b.keys()
    for k in a:
        if a[k] is None or isinstance(a[k], bool):
            assert b[k] == a[k], k
        else:
            assert b[k] == pytest.approx(a[k], abs=1e-9, rel=0.0, nan_ok=True), k


@pytest.mark.parametrize("case", list(FAULT_CASES))
@pytest.mark.parametrize("method", ["hybrid", "ibvs", "2.5d", "kc2011", "pbvs"])
def test_batch_applies_faults_and_estimation_errors_like_the_diagram(case, method):
    tasks = [seed_task("seed1"), seed_task("seed2")]
    config = RunConfig(method=method, duration=2.6, **FAULT_CASES[case])
    for d, b, s in _runs_in_both_engines(tasks, config):
        np.testing.assert_allclose(b.log.features, d.log.features, atol=1e-9, rtol=0.0)
        assert b.log.extra.keys() == d.log.extra.keys()
        for name in d.log.extra:
            np.testing.assert_allclose(b.log.extra[name], d.log.extra[name], atol=1e-9, rtol=0.0, err_msg=name)


def test_fault_cases_reach_the_statuses_they_are_meant_to():
    # Guards the table above: the cases must exercise the stops, not only the nominal path.
    tasks = [seed_task("seed1"), seed_task("seed2")]
    status = {(case, m): [r.status for r in evaluate_batch(tasks, RunConfig(method=m, duration=2.6,
                                                                             **FAULT_CASES[case]))]
              for case in ("occlusion", "nan") for m in ("ibvs", "2.5d", "pbvs")}
    assert status["occlusion", "ibvs"] == ["features_lost"] * 2
    assert status["occlusion", "2.5d"] == ["features_lost"] * 2
    assert status["nan", "ibvs"] == ["diverged"] * 2
    assert status["nan", "2.5d"] == ["diverged"] * 2
    assert status["nan", "pbvs"] == ["timeout"] * 2


def test_batch_takes_one_noise_seed_per_task():
    tasks = [seed_task("seed1"), seed_task("seed2"), seed_task("seed1")]
    config = RunConfig(method="ibvs", duration=1.0, faults=Faults(pixel_noise_px=2.0, seed=0))
    batch = evaluate_batch(tasks, config, keep_logs=True, noise_seeds=[5, 6, 7])
    for task, seed, b in zip(tasks, (5, 6, 7), batch):
        _assert_same_run(run(task, config.replace(faults=Faults(pixel_noise_px=2.0, seed=seed))), b)
    assert not np.allclose(batch[0].log.V_C, batch[2].log.V_C)  # same task, other seed: other noise


def test_batch_fades_points_near_the_border_like_the_diagram():
    # A random task on which PBVS takes points out of the image: the 2 px fade and the exits must match.
    # Task 29: hybrid and kc2011 dip into the 2 px band; task 23: hybrid's points fade out and leave.
    tasks = get_task_set("random:40:0")
    for index, method in ((29, "kc2011"), (29, "hybrid"), (23, "hybrid")):
        task, config = tasks[index], RunConfig(method=method, duration=12.0)
        d = run(task, config)
        b = evaluate_batch([task], config, keep_logs=True)[0]
        fade = border_fade(d.log.pixels, task.intrinsics)
        assert np.any((fade > 0) & (fade < 1))  # the run does reach the band
        _assert_same_run(d, b)
        np.testing.assert_array_equal(b.log.visible, d.log.visible)


SCALES = (0.2, 0.5, 3.0)


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("method", list(METHODS))
def test_batch_equals_the_diagram_on_scaled_tasks_with_faults_and_estimation_errors(method, scale):
    """The scaled seed tasks, nominal and with every fault and estimation error at once: the same trajectories
    (≤ 1e-9 px), statuses and metrics, the stability metrics included (the translation rows are t/s in both)."""
    tasks = [seed_task("seed1").scaled(scale), seed_task("seed2").scaled(scale)]
    for config in (RunConfig(method=method, duration=4.0),
                   RunConfig(method=method, duration=2.6, **FAULT_CASES["all-at-once"])):
        for d, b, s in _runs_in_both_engines(tasks, config):
            # Stability: not applicable when nothing is estimated (docs/stability.md), evaluated with the errors.
            assert (d.metrics["min_stability_eig"] is None) == (config.estimation == Estimation())


def test_a_nan_state_ends_the_run_diverged_in_both_engines():
    """A twist so large that exp(hV) overflows: the pose is NaN at the next instant, where both engines stop
    (`diverged`, the log kept up to the step before), never `timeout` with a NaN state."""
    task, config = seed_task("seed2"), RunConfig(method="pbvs", gain=1e300, duration=1.0)
    d = run(task, config)
    b = evaluate_batch([task], config, keep_logs=True)[0]
    s = evaluate_batch([task], config)[0]
    for result in (d, b, s):
        assert result.status == "diverged" and "non-finite camera state" in result.message
        assert result.sim_time_s == pytest.approx(config.period)
    assert d.log.n_steps == b.log.n_steps == 1 and np.all(np.isfinite(d.log.p_WC))
    _assert_same_metrics_nan_ok(d.metrics, s.metrics)


@pytest.mark.parametrize("method,faults,stability,keep_logs", [
    ("hybrid", Faults(), True, False), ("kc2011", Faults(pixel_noise_px=0.3, latency_steps=2), False, False),
    ("hybrid", Faults(pixel_noise_px=0.2), True, True)])
def test_two_threads_give_the_one_thread_results_to_the_bit(method, faults, stability, keep_logs):
    """Threads take chunks of at least 256 tasks (batch.CHUNK_TASKS): 600 tasks are 3 chunks, some tasks stop
    early; every metric, status and log must be the one-thread run's, exactly (the chunks share no state)."""
    from drakevs.scenarios.benchmarks import random_tasks
    tasks = random_tasks(600, seed=3)
    config = RunConfig(method=method, duration=0.3 if keep_logs else 0.6, faults=faults)
    seeds = np.arange(600) if faults.pixel_noise_px else None
    one = evaluate_batch(tasks, config, stability=stability, noise_seeds=seeds, keep_logs=keep_logs)
    two = evaluate_batch(tasks, config, stability=stability, noise_seeds=seeds, threads=2, keep_logs=keep_logs)
    if keep_logs:
        assert all(np.array_equal(a.log.pixels, b.log.pixels) and np.array_equal(a.log.V_C, b.log.V_C)
                   for a, b in zip(one, two))
    assert [r.status for r in one] == [r.status for r in two]
    assert [r.message for r in one] == [r.message for r in two]
    for a, b in zip(one, two):
        assert a.metrics.keys() == b.metrics.keys()
        for key, value in a.metrics.items():
            assert (value == b.metrics[key]) or (value != value and b.metrics[key] != b.metrics[key]), key


@pytest.mark.parametrize("stability", [False, True])
def test_a_rank_deficient_stack_takes_the_same_pseudo_inverse_in_both_engines(stability):
    """Four collinear points: IBVS's ΛJ has rank < 6, so the law takes the pseudo-inverse at every step, in the
    batch engine's loop (compiled without reference counting when stability is off, with it when on) as in the
    diagram's step."""
    import dataclasses
    from drakevs.core.camera import normalize
    from drakevs.core.se3 import inverse
    from drakevs.core.step import PSEUDO_INVERSE, ControlStep
    points = np.array([[-0.1, 0.0, 0.0], [0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0]])
    task = dataclasses.replace(seed_task("seed2"), name="collinear", points_O=points)
    pixels_des, Z_des = task.view(task.X_WC_desired)
    step = ControlStep("ibvs", normalize(pixels_des, task.intrinsics)[None], Z_des[None], intrinsics=task.intrinsics)
    pixels, Z = task.view(task.X_WC_initial)
    w, _ = step.weights(pixels[None], np.ones((1, 4)), np.zeros((1, 3)))
    X_CdesC = inverse(task.X_WC_desired) @ task.X_WC_initial
    assert step.law(normalize(pixels, task.intrinsics)[None], Z[None], X_CdesC[None], w)[2][0] == PSEUDO_INVERSE
    config = RunConfig(method="ibvs", duration=2.0)
    d = run(task, config)
    b = evaluate_batch([task], config, stability=stability)[0]
    assert b.status == d.status and b.sim_time_s == d.sim_time_s
    for key, value in d.metrics.items():
        if stability or key not in ("lyapunov_decrease_fraction", "min_stability_eig", "stability_applicable"):
            assert b.metrics[key] == (value if value is None or isinstance(value, bool) else
                                      pytest.approx(value, abs=1e-9)), key


@pytest.mark.parametrize("method,faults", [
    ("hybrid", Faults()),
    ("kc2011", Faults(pixel_noise_px=0.3, latency_steps=2)),
    ("2.5d", Faults(hand_eye=(0.01, -0.02, 0.005, 0.01, 0.02, -0.01), occlusions=((1, 0.2, 0.5),))),
    ("hybrid-pbvs", Faults(nan_from_s=0.4)),
    ("qp", Faults(pixel_noise_px=0.2)),
    ("hybrid-qp", Faults(latency_steps=1, occlusions=((2, 0.1, 0.4),))),
])
def test_the_loop_with_and_without_the_stability_step_gives_the_same_bits(method, faults):
    """Stability off and on run two compilations of the same loop (with the stability step compiled out, and in):
    every status, message and metric but the stability ones must be equal to the bit."""
    from drakevs.scenarios.benchmarks import random_tasks
    tasks = random_tasks(300, seed=5)
    config = RunConfig(method=method, duration=0.8, faults=faults)
    seeds = np.arange(300) if faults.pixel_noise_px else None
    off = evaluate_batch(tasks, config, stability=False, noise_seeds=seeds)
    on = evaluate_batch(tasks, config, stability=True, noise_seeds=seeds)
    stability = {"lyapunov_decrease_fraction", "min_stability_eig", "stability_applicable"}
    assert [r.status for r in off] == [r.status for r in on]
    assert [r.message for r in off] == [r.message for r in on]
    for a, b in zip(off, on):
        assert a.metrics.keys() == b.metrics.keys()
        for key in a.metrics.keys() - stability:
            value = a.metrics[key]
            assert (value == b.metrics[key]) or (value != value and b.metrics[key] != b.metrics[key]), key


@pytest.mark.parametrize("stability", [False, True])
def test_a_batch_in_chunks_gives_the_one_thread_results_to_the_bit(stability):
    """With two threads 2100 tasks run as seven chunks of 256 to 461 tasks and one of 9 (batch.task_chunks), whose
    loops overlap the Python of the others; every status, message and metric must be the one-thread run's,
    exactly, in the tasks' order."""
    from drakevs.batch import task_chunks
    from drakevs.scenarios.benchmarks import random_tasks
    tasks = random_tasks(2100, seed=7)
    assert [len(c) for c in task_chunks([list(range(2100))], 2100, 10_000, 2)] == [256, 461, 346, 260, 256, 256,
                                                                                    256, 9]
    config = RunConfig(method="hybrid", duration=0.3, faults=Faults(pixel_noise_px=0.2, latency_steps=1))
    seeds = np.arange(len(tasks))
    one = evaluate_batch(tasks, config, stability=stability, noise_seeds=seeds)
    two = evaluate_batch(tasks, config, stability=stability, noise_seeds=seeds, threads=2)
    assert [r.task for r in one] == [r.task for r in two] == [t.name for t in tasks]
    assert [r.status for r in one] == [r.status for r in two]
    assert [r.message for r in one] == [r.message for r in two]
    for a, b in zip(one, two):
        for key, value in a.metrics.items():
            assert (value == b.metrics[key]) or (value != value and b.metrics[key] != b.metrics[key]), key


@settings(max_examples=300, deadline=None, database=None)
@given(sizes=st.lists(st.integers(1, 3000), min_size=1, max_size=4), max_batch=st.integers(1, 5000),
       threads=st.integers(1, 4))
def test_the_chunks_hold_every_task_once_in_its_group_order(sizes, max_batch, threads):
    """batch.task_chunks: every index of every group once, a group's order kept, no chunk across groups, none
    empty or above max_batch. With threads (guided chunks): the first at most CHUNK_TASKS; each at most its share
    1/(GUIDED_SHARE · threads) of the tasks left or CHUNK_TASKS; the others, apart from a group's last, at least
    CHUNK_TASKS (or max_batch) and shrinking towards the end."""
    from drakevs.batch import CHUNK_TASKS, GUIDED_SHARE, task_chunks
    groups, start = [], 0
    for n in sizes:
        groups.append(list(range(start, start + n)))
        start += n
    chunks = task_chunks(groups, start, max_batch, threads)
    assert [i for chunk in chunks for i in chunk] == list(range(start))
    assert all(0 < len(chunk) <= max_batch for chunk in chunks)
    assert all(sum(chunk[0] in g and chunk[-1] in g for g in map(set, groups)) == 1 for chunk in chunks)
    if threads == 1:
        assert len(chunks) == sum(-(-n // max_batch) for n in sizes)
        return
    assert len(chunks[0]) <= CHUNK_TASKS
    left = start - np.cumsum([0] + [len(c) for c in chunks[:-1]])  # the tasks not yet cut before each chunk
    assert all(len(c) <= max(CHUNK_TASKS, -(-int(k) // (GUIDED_SHARE * threads))) for c, k in zip(chunks, left))
    ends = {g[-1] for g in groups}
    inner = [len(c) for c in chunks[1:] if c[-1] not in ends]  # chunks not cut short by their group's end
    assert all(size >= min(CHUNK_TASKS, max_batch) for size in inner)
    assert all(a >= b for a, b in zip(inner, inner[1:]))
