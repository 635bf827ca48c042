"""core.constraints: the rows of the constrained laws, against finite differences and one period of motion."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drakevs.core.camera import normalize
from drakevs.core.constraints import (QP_SHARED_SIZE, ConstraintParams, _on_the_last_row, constrained_twist,
                                      constraint_rows, meets_every_row, n_constraint_rows,
                                      unconstrained_optimum_holds, visibility_bounds)
from drakevs.core.linalg import cholesky_factor
from drakevs.core.features import RowLayout
from drakevs.core.step import stack
from drakevs.core.qp import QP_OPTIMAL, QP_RELAXED, qp_scratch_size, solve_factored_qp
from drakevs.core.se3 import exp_twist, inverse
from drakevs.scenarios import seed_task

PERIOD = 0.02


def _state(task, X_WC):
    pixels, Z = task.view(X_WC)
    xy = normalize(pixels, task.intrinsics)
    return pixels, Z, xy


def _rows(task, X_WC, params, twist_max=None, P=None, q=None, q_lo=None, q_hi=None, qd_max=None):
    pixels, Z, xy = _state(task, X_WC)
    pixels_des, _ = task.view(task.X_WC_desired)
    bounds = visibility_bounds(pixels_des, task.intrinsics, params.margin_px)
    nq = 0 if q is None else len(q)
    k = n_constraint_rows(task.n_points, nq)
    G, h, soft = np.empty((k, 6)), np.empty(k), np.empty(k)
    none = np.zeros(0)
    constraint_rows(pixels, np.ones(task.n_points), xy, Z, np.array([task.intrinsics.fx, task.intrinsics.fy]),
                    bounds, PERIOD, params.visibility_rate,
                    params.twist_limits() if twist_max is None else twist_max,
                    np.zeros((0, 6)) if P is None else P, none if q is None else q, none if q_lo is None else q_lo,
                    none if q_hi is None else q_hi, none if qd_max is None else qd_max, params.joint_rate, G, h, soft)
    return G, h, soft, bounds, pixels


def _pbvs_objective(task, X_WC):
    """e, J, w of the pose rows (the qp objective)."""
    pixels, Z, xy = _state(task, X_WC)
    pixels_des, Z_des = task.view(task.X_WC_desired)
    e, J = stack(xy, Z, normalize(pixels_des, task.intrinsics), Z_des, inverse(task.X_WC_desired) @ X_WC)
    pose = RowLayout(task.n_points).pose
    return np.ascontiguousarray(e[pose]), np.ascontiguousarray(J[pose]), np.ones(6)


def _solve(e, J, w, G, h, soft, gain=0.5, penalty=1e6):
    k = G.shape[0]
    warm = np.zeros(k, dtype=np.int64)
    V, lam = np.empty(6), np.empty(k)
    A, b = np.empty((e.size, 6)), np.empty(e.size)
    scratch = np.empty(qp_scratch_size(e.size, 6, k))
    status, relaxation, active = constrained_twist(e, J, w, gain, G, h, soft, penalty, warm, V, lam, A, b, scratch)
    return V, status, relaxation, active, warm


def test_visibility_rows_are_the_pixel_rates_times_the_period():
    task = seed_task("seed2")
    G, h, _, bounds, pixels = _rows(task, task.X_WC_initial, ConstraintParams(visibility_rate=1.0))
    rng = np.random.default_rng(0)
    for _ in range(5):
        V = rng.normal(size=6) * 0.1
        eps = 1e-6
        plus, _ = task.view(task.X_WC_initial @ exp_twist(eps * V))
        minus, _ = task.view(task.X_WC_initial @ exp_twist(-eps * V))
        rate = (plus - minus) / (2 * eps)  # (N, 2) px/s
        predicted = G @ V  # row 4i: −h du/dt, 4i+1: h du/dt, 4i+2: −h dv/dt, 4i+3: h dv/dt
        n = task.n_points
        assert np.allclose(predicted[:4 * n].reshape(n, 4)[:, 1], PERIOD * rate[:, 0], rtol=1e-6, atol=1e-8)
        assert np.allclose(predicted[:4 * n].reshape(n, 4)[:, 3], PERIOD * rate[:, 1], rtol=1e-6, atol=1e-8)
    # With γ = 1 the bounds are the distances to the margin (the goal's border distance where it is smaller).
    n = task.n_points
    d = np.column_stack([pixels[:, 0] - bounds[:, 0], bounds[:, 1] - pixels[:, 0],
                         pixels[:, 1] - bounds[:, 2], bounds[:, 3] - pixels[:, 1]])
    assert np.allclose(h[:4 * n], d.ravel())
    assert np.all(np.isinf(h[4 * n:]))  # no twist bounds by default


def test_every_goal_satisfies_its_bounds():
    task = seed_task("seed1")  # its goal has P5 3.4 px from the border, inside the 40 px margin
    pixels_des, _ = task.view(task.X_WC_desired)
    bounds = visibility_bounds(pixels_des, task.intrinsics, 40.0)
    assert np.all(pixels_des[:, 0] >= bounds[:, 0]) and np.all(pixels_des[:, 0] <= bounds[:, 1])
    assert np.all(pixels_des[:, 1] >= bounds[:, 2]) and np.all(pixels_des[:, 1] <= bounds[:, 3])
    tight = np.min(np.column_stack([pixels_des[:, 0], 640 - pixels_des[:, 0], pixels_des[:, 1],
                                    480 - pixels_des[:, 1]]), axis=1) < 40
    assert tight.any()  # the seed has such a point: bounded by its own border distance (0 slack at the goal)
    G, h, _, _, _ = _rows(task, task.X_WC_desired, ConstraintParams())
    assert np.all(h[np.isfinite(h)] >= -1e-9)  # V = 0 is feasible at the goal


def test_no_active_constraint_gives_the_unconstrained_law():
    task = seed_task("seed2")
    e, J, w = _pbvs_objective(task, task.X_WC_initial)
    G, h, soft, _, _ = _rows(task, task.X_WC_initial, ConstraintParams())
    V, status, _, active, _ = _solve(e, J, w, G, h, soft)
    assert status == 0 and active == 0
    V_pbvs = -0.5 * np.linalg.solve(J, e)
    assert np.abs(V - V_pbvs).max() <= 1e-12 * np.abs(V_pbvs).max()


@pytest.mark.parametrize("rate", [1.0, 0.2])
def test_an_active_visibility_constraint_holds_at_the_next_step(rate):
    """Push a point toward the border with a twist PBVS would take; the constrained twist stops it at its bound."""
    task = seed_task("seed2")
    params = ConstraintParams(visibility_rate=rate)
    # Along seed 2's PBVS path, P5 leaves the image: walk PBVS until the constraint binds.
    X = task.X_WC_initial.copy()
    for _ in range(2000):
        e, J, w = _pbvs_objective(task, X)
        G, h, soft, bounds, pixels = _rows(task, X, params)
        V, status, _, active, warm = _solve(e, J, w, G, h, soft)
        if active:
            break
        X = X @ exp_twist(V, PERIOD)
    assert active and status == 0
    V_pbvs = -0.5 * np.linalg.solve(J, e)
    assert np.any(G @ V_pbvs > h + 1e-9)  # PBVS itself would violate it
    rows = np.flatnonzero(warm)
    assert np.allclose(G[rows] @ V, h[rows], atol=1e-9)  # the QP's twist meets the active rows with equality
    nxt, _ = task.view(X @ exp_twist(V, PERIOD))
    # The distances to the bounds after one period of the constrained twist: the linear prediction, exact to
    # second order in h (measured over the whole seed-2 run: ≥ −2.4e-4 px), keeps them ≥ (1 − γ) times the
    # current distance.
    d_now = np.column_stack([pixels[:, 0] - bounds[:, 0], bounds[:, 1] - pixels[:, 0],
                             pixels[:, 1] - bounds[:, 2], bounds[:, 3] - pixels[:, 1]])
    d_next = np.column_stack([nxt[:, 0] - bounds[:, 0], bounds[:, 1] - nxt[:, 0],
                              nxt[:, 1] - bounds[:, 2], bounds[:, 3] - nxt[:, 1]])
    assert np.all(d_next >= (1 - rate) * d_now - 1e-3)
    assert np.all(d_next >= -1e-3)


def test_infeasible_constraints_are_relaxed_and_reported():
    """A point 10 px past its bound must come back within one period (γ = 1) under a twist bound that forbids
    it: infeasible, so the visibility rows are relaxed; the twist bound (hard) is not."""
    task = seed_task("seed2")
    params = ConstraintParams(visibility_rate=1.0, max_linear_speed=0.01, max_angular_speed=0.01)
    X = task.X_WC_initial.copy()
    for _ in range(2000):  # unconstrained PBVS until a point is 10 px past its bound
        e, J, w = _pbvs_objective(task, X)
        G, h, soft, _, _ = _rows(task, X, params)
        if np.min(h[:4 * task.n_points]) < -10.0:
            break
        X = X @ exp_twist(-0.5 * np.linalg.solve(J, e), PERIOD)
    assert np.min(h[:4 * task.n_points]) < -10.0
    V, status, relaxation, _, _ = _solve(e, J, w, G, h, soft)
    assert status & QP_RELAXED and relaxation > 0
    assert np.all(np.abs(V) <= 0.01 + 1e-12)  # the hard rows hold
    finite = np.isfinite(h)
    assert np.all(G[finite] @ V <= h[finite] + soft[finite] * relaxation + 1e-9)
    # Without the twist bounds the same instant is feasible (a large twist brings the point back at once).
    G, h, soft, _, _ = _rows(task, X, ConstraintParams(visibility_rate=1.0))
    V, status, relaxation, _, _ = _solve(e, J, w, G, h, soft)
    assert status == 0 and relaxation == 0


def test_joint_rows_bound_position_and_velocity():
    rng = np.random.default_rng(1)
    task = seed_task("seed2")
    P = rng.normal(size=(7, 6))
    q = np.zeros(7)
    q_lo, q_hi = -np.full(7, 0.01), np.full(7, 0.01)  # 0.01 rad from both limits
    qd_max = np.full(7, 0.3)
    params = ConstraintParams(joint_rate=1.0)
    G, h, soft, _, _ = _rows(task, task.X_WC_initial, params, P=P, q=q, q_lo=q_lo, q_hi=q_hi, qd_max=qd_max)
    e, J, w = _pbvs_objective(task, task.X_WC_initial)
    V, status, _, active, _ = _solve(e, J, w, G, h, soft)
    assert status == 0 and active > 0
    qd = P @ V
    assert np.all(np.abs(qd) <= 0.3 + 1e-9)
    assert np.all(q + PERIOD * qd <= q_hi + 1e-9) and np.all(q + PERIOD * qd >= q_lo - 1e-9)


# ---------------------------------------------------------------- the methods qp and hybrid-qp in whole runs

def _batch(task, method, **config):
    from drakevs.batch import evaluate_batch
    from drakevs.config import RunConfig
    return evaluate_batch([task], RunConfig(method=method, **config), keep_logs=True, stability=False)[0]


@pytest.mark.parametrize("constrained, plain, task_name", [("qp", "pbvs", "seed1"), ("hybrid-qp", "hybrid", "seed2"),
                                                          ("hybrid-qp", "hybrid", "seed1")])
def test_without_an_active_constraint_the_constrained_law_is_the_plain_one(constrained, plain, task_name):
    """On these runs no constraint ever binds (the hybrid keeps its points 47 px inside on seed 2; seed 1 is a
    rotation about the optical axis): the whole trajectory is the unconstrained method's."""
    task = seed_task(task_name)
    a, b = _batch(task, constrained), _batch(task, plain)
    assert a.metrics["constraint_active_steps"] == 0 and a.metrics["constraint_relaxed_steps"] == 0
    assert b.metrics["constraint_active_steps"] is None  # not a constrained method
    assert a.log.V_C.shape == b.log.V_C.shape
    assert np.abs(a.log.V_C - b.log.V_C).max() <= 1e-9 * np.abs(b.log.V_C).max()


def test_qp_keeps_every_point_inside_the_margin_on_seed2():
    task = seed_task("seed2")
    result = _batch(task, "qp")
    assert result.status == "converged"
    assert result.metrics["constraint_active_steps"] > 0 and result.metrics["constraint_relaxed_steps"] == 0
    pixels_des, _ = task.view(task.X_WC_desired)
    bounds = visibility_bounds(pixels_des, task.intrinsics, ConstraintParams().margin_px)
    px = result.log.pixels
    slack = np.minimum(np.minimum(px[..., 0] - bounds[:, 0], bounds[:, 1] - px[..., 0]),
                       np.minimum(px[..., 1] - bounds[:, 2], bounds[:, 3] - px[..., 1]))
    assert slack.min() >= 0.0  # measured: +0.02 px (PBVS: 79 px past the margin)
    assert result.metrics["path_length_m"] <= 1.01 * result.metrics["straight_line_distance_m"]


def test_infeasible_instants_are_relaxed_and_counted():
    """Seed 2's goal seen after a 0.1 rad pan: P5 starts 21.6 px from the border, inside the 40 px margin. With
    γ = 1 it must be back within one period, which the twist bounds (0.05) forbid: relaxed, counted, logged."""
    from dataclasses import replace
    from drakevs.core.se3 import make_pose, rot_y
    task = seed_task("seed2")
    task = replace(task, name="pan", X_WC_initial=task.X_WC_desired @ make_pose(rot_y(0.1), np.zeros(3)))
    tight = ConstraintParams(visibility_rate=1.0, max_linear_speed=0.05, max_angular_speed=0.05)
    result = _batch(task, "qp", constraints=tight)
    relaxed = result.metrics["constraint_relaxed_steps"]
    assert result.status == "converged"
    assert relaxed > 0 and result.metrics["constraint_active_steps"] >= relaxed  # measured: 7 and 8
    assert np.count_nonzero(result.log.extra["constraint_relaxed"]) == relaxed
    assert np.all(result.log.extra["constraint_relaxation"][result.log.extra["constraint_relaxed"] > 0] > 0)
    assert np.all(np.abs(result.log.V_C) <= 0.05 + 1e-9)  # the hard twist bounds hold throughout
    # The default barrier rate brings the point back gradually: nothing to relax.
    assert _batch(task, "qp").metrics["constraint_relaxed_steps"] == 0


def test_stability_report_lists_the_active_constraint_instants(tmp_path):
    import json
    from drakevs.config import RunConfig
    from drakevs.report import make_report
    result, _ = make_report(seed_task("seed2"), RunConfig(method="qp"), tmp_path)
    summary = json.loads((tmp_path / "stability.json").read_text())["summary"]
    assert summary["constraint_active_steps"] == result.metrics["constraint_active_steps"] > 0
    assert summary["constraint_relaxed_steps"] == 0
    intervals = summary["constraint_active_intervals_s"]
    steps = sum(round((b - a) / 0.02) + 1 for a, b in intervals)
    assert steps == summary["constraint_active_steps"]
    assert "Active constraints (qp, hybrid-qp)" in (tmp_path / "report.md").read_text()


class _SwitchTo:
    """A runner observer that selects another method through the controller's and weight computer's `method`
    parameters before the first step (as the live view's buttons do)."""

    def __init__(self, name):
        self.name = name

    def started(self, loop, context):
        for block in ("hybrid_controller", "weight_computer"):
            system = loop.diagram.GetSubsystemByName(block)
            system.set_method(system.GetMyMutableContextFromRoot(context), self.name)

    def step(self, context):
        return False


def test_live_method_switching_reaches_the_constrained_laws_only_on_a_constrained_controller():
    """A qp controller switched to pbvs runs pbvs (its constraint report then zero); a hybrid-qp one switched to
    qp runs qp. An unconstrained controller lacks the visible port, so it offers no constrained method."""
    from drakevs.config import RunConfig
    from drakevs.core.law import METHODS
    from drakevs.runner import run
    from drakevs.systems.hybrid_controller import HybridController
    task = seed_task("seed2")
    xy, Z = np.zeros((4, 2)), np.ones(4)
    assert HybridController("qp", xy, Z, 0.5, 0.02).method_names() == ["qp"] + [m for m in METHODS if m != "qp"]
    assert not {"qp", "hybrid-qp"} & set(HybridController("pbvs", xy, Z, 0.5, 0.02).method_names())
    config = RunConfig(method="qp", duration=1.0)
    qp, plain = run(task, config), run(task, config.replace(method="pbvs"))
    assert qp.metrics["constraint_active_steps"] > 0  # measured: 22 in the first second, |ΔV| 0.09
    switched = run(task, config, observer=_SwitchTo("pbvs"))
    assert np.abs(switched.log.V_C - plain.log.V_C).max() <= 1e-12 * np.abs(plain.log.V_C).max()
    assert np.all(switched.log.extra["constraint_active_rows"] == 0)
    to_qp = run(task, config.replace(method="hybrid-qp"), observer=_SwitchTo("qp"))
    assert np.abs(to_qp.log.V_C - qp.log.V_C).max() <= 1e-12 * np.abs(qp.log.V_C).max()


def test_the_iiwa_batch_engine_runs_qp_as_the_diagram_does():
    """qp on the iiwa: the batch engine's joint rows (P = J⁺ from the compiled camera Jacobian) and the diagram's
    (systems.JointVelocityMap from Drake's) give the same image trajectory and the same active instants."""
    from drakevs.arm_batch import evaluate_arm_batch
    from drakevs.config import RunConfig
    from drakevs.runner import run
    task, config = seed_task("seed2"), RunConfig(method="qp", robot="iiwa", duration=4.0)
    traces = []
    batch = evaluate_arm_batch([task], config, stability=False, traces=traces)[0]
    diagram = run(task, config)
    pb, pd = traces[0]["pixels"], diagram.log.pixels
    steps = min(len(pb), len(pd))
    assert batch.metrics["constraint_active_steps"] == diagram.metrics["constraint_active_steps"] > 0
    assert np.abs(pb[:steps] - pd[:steps]).max() <= 1e-3  # px


def test_on_the_iiwa_qp_keeps_the_joint_margin_where_the_hybrid_hits_a_limit():
    """iiwa batch engine (= the diagram, see above). random-0-00093: the hybrid ends at a joint limit (measured
    −0.0046 rad), qp converges 0.92 rad from any limit; rotz-180: qp holds joint 7 on the 0.2 rad margin (it then
    times out, examples/measurements/qp.md). Both seed tasks converge with the margin kept."""
    from drakevs.arm_batch import evaluate_arm_batch
    from drakevs.config import RunConfig
    from drakevs.scenarios.benchmarks import get_task_set, random_tasks
    margin = ConstraintParams().joint_margin_rad
    hard = random_tasks(94)[93]
    rotz = next(t for t in get_task_set("canonical") if t.name == "rotz-180")
    tasks = [hard, rotz, seed_task("seed1"), seed_task("seed2")]
    hybrid = evaluate_arm_batch(tasks[:2], RunConfig(method="hybrid", robot="iiwa"), stability=False)
    assert [r.status for r in hybrid] == ["joint_limit", "joint_limit"]
    assert all(r.metrics["min_joint_margin_rad"] < 0 for r in hybrid)
    qp = evaluate_arm_batch(tasks, RunConfig(method="qp", robot="iiwa"), stability=False)
    assert [qp[i].status for i in (0, 2, 3)] == ["converged"] * 3
    assert all(r.metrics["min_joint_margin_rad"] >= margin - 1e-8 for r in qp)  # rotz-180: 0.2 + 7e-12
    assert qp[0].metrics["min_joint_margin_rad"] > 0.9 and qp[1].metrics["constraint_relaxed_steps"] == 0


@pytest.mark.parametrize("method,unconstrained", [("qp", "pbvs"), ("hybrid-qp", "hybrid")])
def test_until_a_constraint_binds_the_constrained_law_runs_its_unconstrained_law_to_the_bit(method, unconstrained):
    """Where the weighted law's twist meets every row it is the QP's optimum, and the step returns it as computed
    for the unconstrained law: up to the first step with an active row (or a relaxation), the logs of the two
    methods are equal to the bit; from it on, the constrained twist keeps the predicted pixels on their bounds."""
    from drakevs.batch import evaluate_batch
    from drakevs.config import RunConfig
    from drakevs.scenarios.benchmarks import random_tasks
    tasks = random_tasks(60, seed=11)
    constrained = evaluate_batch(tasks, RunConfig(method=method, duration=2.0), keep_logs=True, stability=False)
    free = evaluate_batch(tasks, RunConfig(method=unconstrained, duration=2.0), keep_logs=True, stability=False)
    binding = 0
    for a, b in zip(constrained, free):
        active = (a.log.extra["constraint_active_rows"] > 0) | (a.log.extra["constraint_relaxed"] > 0)
        first = int(np.argmax(active)) if active.any() else min(a.log.n_steps, b.log.n_steps)
        binding += bool(active.any())
        assert np.array_equal(a.log.V_C[:first], b.log.V_C[:first])
        assert np.array_equal(a.log.pixels[:first + 1], b.log.pixels[:first + 1])
        if active.any():
            assert not np.array_equal(a.log.V_C[first], b.log.V_C[first])
    assert binding >= 5  # the class of tasks where the constraint matters is in the sample


def _random_rows_case(rng, nq):
    """Random inputs of the constrained solve (points unseen, behind, NaN; infinite bounds; joints) and the rows
    constraint_rows writes from them (G, h, soft)."""
    n = int(rng.integers(1, 8))
    xy = rng.normal(scale=0.4, size=(n, 2))
    Z = rng.uniform(0.2, 3.0, size=n) * np.where(rng.random(n) < 0.1, -1.0, 1.0)
    xy[rng.random((n, 2)) < 0.05] = np.nan
    visibility = (rng.random(n) < 0.85).astype(float)
    shared = np.zeros(QP_SHARED_SIZE)
    shared[:4] = rng.uniform(300, 900), rng.uniform(300, 900), rng.uniform(200, 400), rng.uniform(200, 300)
    shared[4:8] = rng.uniform(0.005, 0.05), rng.uniform(0.05, 1.0), rng.uniform(0.05, 1.0), 1e6
    shared[8:] = np.where(rng.random(6) < 0.5, np.inf, rng.uniform(0.01, 0.5, size=6))
    u = shared[0] * xy[:, 0] + shared[2]
    v = shared[1] * xy[:, 1] + shared[3]
    spread = rng.uniform(0, 80, size=(n, 4))
    bounds = np.column_stack([u - spread[:, 0], u + spread[:, 1], v - spread[:, 2], v + spread[:, 3]])
    P = rng.normal(size=(nq, 6))
    q = rng.uniform(-2, 2, size=nq)
    q_limits = np.vstack([q - rng.uniform(0, 0.3, nq), q + rng.uniform(0, 0.3, nq),
                          np.where(rng.random(nq) < 0.3, np.inf, rng.uniform(0.1, 2.0, nq))])
    k = n_constraint_rows(n, nq)
    G, h, soft = np.empty((k, 6)), np.empty(k), np.empty(k)
    constraint_rows(np.column_stack([u, v]), visibility, xy, Z, shared[0:2], bounds, shared[4], shared[5],
                    shared[8:], P, q, q_limits[0], q_limits[1], q_limits[2], shared[6], G, h, soft)
    return (xy, Z, visibility, bounds, shared, q, P, q_limits), (G, h, soft)


def _meets(G, h, V):
    """The solver's feasibility test on written rows: every row's excess G_j V − h_j at most 1e-10 of
    1 + |h_j| + Σ|G_jc V_c| (h = inf: no row; NaN anywhere in a row in use: failed; a V that is not finite fails
    every row)."""
    rows = ~np.isinf(h)
    if not np.all(np.isfinite(V)):
        return not rows.any()
    with np.errstate(invalid="ignore"):
        products = G[rows] * V
        excess = products.sum(axis=1) - h[rows]
        return bool(np.all(excess <= 1e-10 * (1 + np.abs(h[rows]) + np.abs(products).sum(axis=1))))


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), nq=st.sampled_from([0, 7]), scale=st.floats(1e-3, 1e3))
def test_the_check_without_rows_decides_as_the_written_rows_do(seed, nq, scale):
    """meets_every_row (and the step's first test, unconstrained_optimum_holds) against the feasibility test on the
    rows constraint_rows writes, for twists on both sides of the rows, on the boundary of one of them and 1e-6
    either side of it, and for twists with a NaN or an inf."""
    rng = np.random.default_rng(seed)
    (xy, Z, visibility, bounds, shared, q, P, q_limits), (G, h, soft) = _random_rows_case(rng, nq)
    n, k = xy.shape[0], h.shape[0]
    direction = rng.normal(size=6)
    twists = [scale * direction]
    rows = [j for j in range(k) if np.isfinite(h[j]) and np.all(np.isfinite(G[j])) and G[j] @ direction != 0]
    if rows:  # scaled onto row j's boundary, and 1e-6 either side
        j = rows[int(rng.integers(len(rows)))]
        t = h[j] / (G[j] @ direction)
        twists += [f * t * direction for f in (1 - 1e-6, 1.0, 1 + 1e-6)]
    for bad in (np.nan, np.inf):
        V = scale * direction
        V[int(rng.integers(6))] = bad
        twists.append(V)
    for V in twists:
        meets = _meets(G, h, V)
        assert meets_every_row(V, xy, Z, visibility, bounds, shared, q, P, q_limits) == meets
        # The step's first test: where V meets every row, the warm start is cleared and the report says no row
        # is active; elsewhere neither is touched (constrained_solve answers).
        warm, report = np.ones(k, dtype=np.int64), np.full(3, np.nan)
        assert unconstrained_optimum_holds(V, xy, Z, visibility, bounds, shared, q, P, q_limits, warm, report) == meets
        if meets:
            assert not warm.any() and report.tolist() == [0.0, 0.0, QP_OPTIMAL]
        else:
            assert warm.all() and np.isnan(report).all()


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), nq=st.sampled_from([0, 7]), scale=st.floats(1e-2, 1e2))
def test_the_single_row_shortcut_gives_the_qps_optimum(seed, nq, scale):
    """_on_the_last_row, from a warm start of one row, against the full QP (core.qp.solve_factored_qp over the
    written rows): where it answers, its twist is the QP's optimum and that row the QP's only active one. The warm
    row is the one the QP chose for the twist (the usual next step) or any row."""
    rng = np.random.default_rng(seed)
    (xy, Z, visibility, bounds, shared, q, P, q_limits), (G, h, soft) = _random_rows_case(rng, nq)
    n, k = xy.shape[0], h.shape[0]
    A = rng.normal(size=(int(rng.integers(6, 12)), 6)) * np.exp(rng.uniform(-2, 2, size=6))
    F = np.empty((6, 6))
    assert cholesky_factor(A.T @ A, F)
    V = scale * rng.normal(size=6)  # the unconstrained optimum

    def full_qp(warm):
        V_qp, lam = V.copy(), np.empty(k)
        status, _, _ = solve_factored_qp(F, G, h, soft, 1e6, warm, V_qp, lam, np.empty(qp_scratch_size(0, 6, k)))
        return status, V_qp, warm

    status, V_opt, active = full_qp(np.zeros(k, dtype=np.int64))
    candidates = [int(np.flatnonzero(active)[0])] if status == 0 and active.sum() == 1 else []
    candidates.append(int(rng.integers(k)))
    for row in candidates:
        warm = np.zeros(k, dtype=np.int64)
        warm[row] = 1
        g, x, V_row = np.empty(6), np.empty(6), np.empty(6)
        if _on_the_last_row(V, F, xy, Z, visibility, bounds, shared, q, P, q_limits, warm, g, x, V_row):
            assert status == 0 and np.array_equal(active, warm)
            assert np.allclose(V_row, V_opt, rtol=1e-9, atol=1e-12 * (1 + np.abs(V).max()))
        elif row == candidates[0] and len(candidates) == 2:
            # the QP's own single active row: the shortcut declines only a visibility row it cannot see
            assert not (row < 4 * n and _meets(G, h, V_opt) and G[row] @ V > h[row])
