"""The stability report of one run (docs/stability.md): report.md, a self-contained report.html and stability.json."""
from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drakevs.core.stability import StabilityAnalysis  # noqa: E402
from drakevs.run_files import RUN_FILES  # noqa: E402

REPORT_OUTPUTS = ("stability.json", "report.md", "report.html", "figures/", *RUN_FILES)  # what make_report writes


def make_report(task, config, out_dir) -> tuple:
    """Run `task` with `config`, analyse it and write the report (plus the run's log.csv and result.json)."""
    from drakevs.outputs import check_output_directory
    from drakevs.runner import finite_prefix, run, stability_of

    check_output_directory(out_dir, "out_dir")  # before the run, not after
    result = run(task, config)
    analysis = stability_of(result.scene, config, finite_prefix(result.log))  # the scene the run used (placed)
    out_dir = Path(out_dir)
    result.write(out_dir)
    write_stability_report(result, analysis, out_dir, config=config)
    return result, analysis


# ---------------------------------------------------------------- writer

def write_stability_report(result, analysis: StabilityAnalysis, out_dir, config=None) -> dict:
    """Write report.md, report.html (figures embedded as base64 PNG) and stability.json into out_dir.

    Returns the paths written.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    s = analysis.summary
    constrained = _constraint_instants(result, analysis)
    if constrained is not None:
        s = analysis.summary = {**s, **constrained}
    figures = {name: _png(fig) for name, fig in _figures(result, analysis).items()}

    payload = {"task": result.task, "method": result.method, "robot": result.robot, "status": result.status,
               "config": _config_dict(config), "summary": _clean(s),
               "per_step": {k: _clean(np.asarray(v).tolist()) for k, v in analysis.per_step().items()},
               "eig_6x6": _clean(analysis.eig_6x6.tolist())}
    paths = {"json": out_dir / "stability.json", "md": out_dir / "report.md", "html": out_dir / "report.html"}
    paths["json"].write_text(json.dumps(payload, indent=1) + "\n")

    sections = _sections(result, analysis, config)
    md = [f"# Stability report: {result.task}, {result.method} ({result.robot})", "", f"**Verdict.** {s['verdict']}",
          ""]
    for title, lines in sections:
        md += [f"## {title}", ""] + lines + [""]
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(exist_ok=True)
    md += ["## Figures", ""]
    for name, data in figures.items():
        (fig_dir / f"{name}.png").write_bytes(data)
        md += [f"![{name}](figures/{name}.png)", ""]
    paths["md"].write_text("\n".join(md))

    body = [f"<h1>Stability report: {html.escape(result.task)}, {html.escape(result.method)} "
            f"({html.escape(result.robot)})</h1>", f"<p><b>Verdict.</b> {html.escape(s['verdict'])}</p>"]
    for title, lines in sections:
        body.append(f"<h2>{html.escape(title)}</h2>")
        body.append(_md_lines_to_html(lines))
    body.append("<h2>Figures</h2>")
    for name, data in figures.items():
        body.append(f'<figure><img alt="{name}" src="data:image/png;base64,{base64.b64encode(data).decode()}">'
                    f"<figcaption>{name}</figcaption></figure>")
    paths["html"].write_text("<!DOCTYPE html><html><head><meta charset='utf-8'><title>drakevs stability report"
                             "</title><style>body{font-family:sans-serif;max-width:1000px;margin:auto}"
                             "table{border-collapse:collapse}td,th{border:1px solid #999;padding:2px 8px}"
                             "img{max-width:100%}</style></head><body>" + "\n".join(body) + "</body></html>\n")
    return paths


def _constraint_instants(result, a: StabilityAnalysis):
    """core.stability.constraint_instants of a constrained law's run (None for the other methods)."""
    from drakevs.core.constraints import REPORT_COLUMNS
    from drakevs.core.stability import constraint_instants
    log = result.log
    if log is None or REPORT_COLUMNS[0] not in log.extra:
        return None
    T = a.t.shape[0]  # the analysed (finite) prefix of the log
    return constraint_instants(a.t, log.extra[REPORT_COLUMNS[0]][:T], log.extra[REPORT_COLUMNS[2]][:T])


def _constraint_lines(s: dict) -> list:
    def spans(intervals):
        shown = ", ".join(f"{a:.2f}–{b:.2f} s" for a, b in intervals[:8])
        return shown + (f", … ({len(intervals)} intervals)" if len(intervals) > 8 else "")
    lines = [f"- A constraint was active at {s['constraint_active_steps']} of {s['n_steps']} control steps"
             + (f": {spans(s['constraint_active_intervals_s'])}." if s["constraint_active_intervals_s"] else ".")]
    lines.append("- There the twist is the QP's optimum, not −μ (ΛJ)⁺ Λe: the condition above is that of the "
                 "weighted law and does not describe those instants (docs/qp.md).")
    lines.append(f"- Relaxed (the constraints could not all hold): {s['constraint_relaxed_steps']} steps"
                 + (f", {spans(s['constraint_relaxed_intervals_s'])}." if s["constraint_relaxed_intervals_s"]
                    else "."))
    return lines


def _sections(result, a: StabilityAnalysis, config):
    s = a.summary
    T = s["n_steps"]
    out = []
    run_lines = [f"- status: `{result.status}`; {T} control steps logged"]
    if config is not None:
        from drakevs.runner import run_settings
        run_lines.append(f"- gain μ = {config.gain}, period {config.period} s, duration {config.duration} s, "
                         f"robot `{config.robot}`, vision `{config.vision}`, pose `{config.pose}`, interaction "
                         f"`{config.interaction}`")
        settings = run_settings(config)
        run_lines.append("- faults and estimation: " + ("; ".join(settings) if settings else
                                                         "none (true depths and pose, exact intrinsics, current "
                                                         "interaction, the commanded twist executed exactly)"))
    if result.message:
        run_lines.append(f"- {result.message}")
    out.append(("Run", run_lines))
    if T == 0:
        return out

    if not s.get("applicable", True):
        cond = [f"- Not applicable: {s['not_applicable_reason']}. Nothing is estimated and the camera executes the "
                "commanded twist, so Ĵ_h and J_h are built from the same inputs and sym(Ĵ_h⁺J_h) = I at every step "
                f"(smallest eigenvalue computed: {_f(s['min_stability_eig'])}). It is not a finding about the law."]
    else:
        cond = [f"- sym(Ĵ_h⁺ J_h M) (6x6, M the executed map) positive definite at "
                f"{100 * s['condition_holds_fraction']:.1f} % of steps.",
                f"- smallest eigenvalue {_f(s['min_stability_eig'])} at t = {_f(s['min_stability_eig_time_s'])} s; "
                f"largest {_f(s['max_stability_eig'])}."]
        if s["condition_holds_everywhere"]:
            cond.append(f"- It holds at every one of the {T} steps.")
        else:
            cond.append(f"- It fails at {s['failing_steps']} steps, first at t = {_f(s['first_failure_time_s'])} s, "
                        f"by up to {_f(s['worst_violation'])} below zero.")
            cond.append("- Failure intervals (s): " + ", ".join(f"[{_f(x)}, {_f(y)}]" for x, y in
                                                                 s["failure_intervals_s"][:20]))
            deficient = int(np.count_nonzero(~a.holds & (a.rank < 6)))
            if deficient:
                cond.append(f"- {deficient} of the failing steps have rank(Ĵ_h) < 6 (too few rows: lost points).")
    d = s.get("delay_steps", 0)
    rad = s.get("max_loop_spectral_radius")
    if d:
        cond.append(f"- Latency of {d} periods: the static condition above is only a heuristic (the twist applied "
                    "now was computed from an older error). Delay-aware check, the frozen discrete loop "
                    f"x_k+1 = x_k − μhλ x_k−{d} for every eigenvalue λ of Ĵ_h⁺J_hM: spectral radius up to {_f(rad)}"
                    f", ≥ 1 at {s['loop_unstable_steps']} steps.")
    else:
        cond.append(f"- Frozen discrete loop (period h, no delay): spectral radius of I − μhĴ_h⁺J_hM up to "
                    f"{_f(rad)}, ≥ 1 at {s['loop_unstable_steps']} steps.")
    if s.get("executed_descent_fraction") is not None:
        cond.append(f"- Along the executed twist, êᵀΛ²J V_exec < 0 (L decreasing to first order) at "
                    f"{100 * s['executed_descent_fraction']:.1f} % of the steps before the run settles.")
    out.append(("Sufficient condition (docs/stability.md)", cond))
    if "constraint_active_steps" in s:  # the constrained laws (qp, hybrid-qp)
        out.append(("Active constraints (qp, hybrid-qp)", _constraint_lines(s)))

    rows = [f"- active rows: {s['min_active_rows']}–{s['max_active_rows']}; rank(Ĵ_h) ≥ {s['min_rank']} "
            f"({s['rank_deficient_steps']} rank-deficient steps); largest condition number "
            f"{_f(s['max_condition_number'])} at t = {_f(s['max_condition_number_time_s'])} s.",
            f"- sym(J_h M Ĵ_h⁺) over the active rows: eigenvalues in [{_f(s['min_rows_eig'])}, "
            f"{_f(s['max_rows_eig'])}]; positive definite at {100 * s['rows_positive_definite_fraction']:.1f} % "
            "of steps (the paper's Eq. 35 literally; impossible with more than 6 rows, rank ≤ 6)."]
    out.append(("Rank and conditioning", rows))

    lyap = [f"- L = ½‖Λê‖² from {_f(s['L_initial'])} to {_f(s['L_final'])} (with the true error: "
            f"{_f(s['L_true_initial'])} to {_f(s['L_true_final'])})."]
    if s.get("lyapunov_decrease_fraction") is not None:
        lyap.append(f"- L_(k+1) < L_k at {100 * s['lyapunov_decrease_fraction']:.2f} % of the "
                    f"{s['lyapunov_pairs_counted']} steps before the run settles (mean pixel error below 1 px from "
                    f"then on; over every step, noise floor included: "
                    f"{100 * (s['lyapunov_decrease_fraction_all_steps'] or 0):.2f} %) "
                    f"({s['lyapunov_increase_steps']} increases, first at t = "
                    f"{_f(s['first_lyapunov_increase_time_s'])} s, largest relative increase "
                    f"{_f(s['max_relative_lyapunov_increase'])}).")
    out.append(("Lyapunov function", lyap))

    wr = []
    if not s["weights_time_varying"]:
        wr.append("- The weights are constant along this run: the term êᵀΛ̇Λê is zero.")
    else:
        wr.append(f"- |êᵀΛ̇Λê| / |êᵀΛ²JV| per step: median {_f(s.get('weight_rate_ratio_median'))}, "
                  f"95th percentile {_f(s.get('weight_rate_ratio_p95'))}, max {_f(s.get('weight_rate_ratio_max'))} "
                  f"at t = {_f(s.get('weight_rate_ratio_max_time_s'))} s.")
        wr.append(f"- Integrated over the run: ∫|êᵀΛ̇Λê| / ∫|êᵀΛ²JV| = {_f(s.get('weight_rate_integral_ratio'))}; "
                  f"the neglected term dominates and raises L at "
                  f"{100 * (s.get('weight_rate_dominant_fraction') or 0):.1f} % of steps.")
    out.append(("Neglected weight-rate term (time-varying weights)", wr))
    return out


def _figures(result, a: StabilityAnalysis) -> dict:
    figs = {}
    t = a.t
    if t.size == 0:
        return figs
    fails = ~a.holds

    fig, ax = plt.subplots(figsize=(8, 3.6))
    for j in range(6):
        ax.plot(t, a.eig_6x6[:, j], lw=1, label=f"eig {j + 1}")
    ax.axhline(0, color="k", lw=0.8)
    _shade(ax, t, fails)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("eig sym(Ĵ_h⁺ J_h M)")
    ax.set_title("6x6 sufficient condition (red: fails)" if a.summary.get("applicable", True) else
                 "6x6 condition: not applicable (Ĵ = J by construction)")
    ax.legend(fontsize=7, ncol=6)
    figs["eigenvalues_6x6"] = fig

    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(t, a.rows_eig_min, label="min")
    ax.plot(t, a.rows_eig_max, label="max")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("eig sym(J_h M Ĵ_h⁺)")
    ax.set_title("Eigenvalue range of the rows x rows matrix (active rows)")
    ax.legend(fontsize=8)
    figs["eigenvalues_rows"] = fig

    fig, ax = plt.subplots(figsize=(8, 3.6))
    L = np.where(a.L > 0, a.L, np.nan)
    ax.semilogy(t, L, label="L = ½‖Λê‖²")
    ax.semilogy(t, np.where(a.L_true > 0, a.L_true, np.nan), "--", lw=0.8, label="with the true error")
    up = np.flatnonzero(~a.L_decreased) + 1
    if up.size:
        ax.semilogy(t[up], L[up], "r.", ms=3, label="L increased")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("L")
    ax.set_title("Lyapunov function")
    ax.legend(fontsize=8)
    figs["lyapunov"] = fig

    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.semilogy(t, a.condition, label="cond(Ĵ_h)")
    ax.set_xlabel("t (s)")
    ax.set_title("Condition number of Ĵ_h")
    figs["condition_number"] = fig

    if np.any(np.isfinite(a.weight_rate_ratio) & (a.weight_rate_ratio > 0)):
        fig, ax = plt.subplots(figsize=(8, 3.6))
        ax.semilogy(t, np.abs(a.weight_rate_term), label="|êᵀΛ̇Λê| (neglected)")
        ax.semilogy(t, np.abs(a.main_term), label="|êᵀΛ²JV| (kept)")
        ax.set_xlabel("t (s)")
        ax.set_title("Terms of dL/dt")
        ax.legend(fontsize=8)
        figs["weight_rate_term"] = fig
    return figs


def _shade(ax, t, mask):
    for t0, t1 in _runs(t, mask):
        ax.axvspan(t0, t1, color="red", alpha=0.2, lw=0)


def _runs(t, mask):
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    dt = t[1] - t[0] if t.size > 1 else 0.0
    return [(t[a], t[b - 1] + dt) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def _md_lines_to_html(lines) -> str:
    items = "".join(f"<li>{html.escape(line[2:] if line.startswith('- ') else line).replace('`', '')}</li>"
                    for line in lines)
    return f"<ul>{items}</ul>"


def _f(x) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def _clean(v):
    """JSON cannot hold NaN/inf: they become null."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _config_dict(config):
    if config is None:
        return None
    import dataclasses

    from drakevs.runner import run_settings
    out = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)
           if f.name not in ("weights", "estimation", "faults", "constraints")}
    out["weights"] = dataclasses.asdict(config.weights)
    out["constraints"] = dataclasses.asdict(config.constraints)
    out["estimation"] = dataclasses.asdict(config.estimation)
    out["faults"] = dataclasses.asdict(config.faults)
    out["settings"] = run_settings(config)
    return _clean(out)
