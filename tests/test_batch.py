"""The batch evaluator reproduces the Drake diagram step for step (SPEC §7 semantics)."""
import numpy as np
import pytest

from drakevs.batch import evaluate_batch
from drakevs.config import Estimation, Faults, RunConfig
from drakevs.core.law import METHODS
from drakevs.runner import run
from drakevs.scenarios.benchmarks import get_task_set
from drakevs.scenarios.tasks import seed_task

LOGGED = ("p_WC", "R_WC", "pixels", "V_C", "lambdas", "error_norm", "row_weights", "X_CdesC_estimate")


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
    with pytest.raises(ValueError, match="faults"):
        evaluate_batch([seed_task("seed1")], RunConfig(faults=Faults(pixel_noise_px=0.5)))
