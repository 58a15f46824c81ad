"""The report's closed-loop section: its figure (the hand's distance from the planned path
against time for the first seed; the mean RMS tracking error per source with its 95 %
interval, exact and wrong model), its table, its summary sentences and report.json's entry.
Views of ``loopclaims``' results.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from armlib.pipeline.loopclaims import FD, Estimate, LoopSummary, LoopVerdict
from armlib.pipeline.results import ClosedLoop, KdMargin, loop_label
from armlib.pipeline.tables import html_table

__all__ = ["loop_figure", "loop_table", "report_entry", "summary_lines"]


def _fmt(e: Estimate, scale: float = 1.0, digits: int = 2) -> str:
    """'mean [low, high]' of ``e`` times ``scale``; '–' where there is no mean."""
    if not np.isfinite(e.mean):
        return "–"
    if not np.isfinite(e.low):
        return f"{scale * e.mean:.{digits}f}"
    return (f"{scale * e.mean:.{digits}f} [{scale * e.low:.{digits}f}, "
            f"{scale * e.high:.{digits}f}]")


def _pair(es: tuple[Estimate, Estimate], scale: float = 1.0, digits: int = 2) -> str:
    return " / ".join(_fmt(e, scale, digits) for e in es)


def _margin(m: KdMargin | None) -> str:
    if m is None:
        return "–"
    if not np.isfinite(m.stable):
        return f"< {m.unstable:.3g}"
    if not np.isfinite(m.unstable):
        return f"≥ {m.stable:.3g}"
    return f"{m.stable:.3g} (unstable at {m.unstable:.3g})"


def _key(x: Any) -> tuple[str, int]:
    return x.source, x.ensemble_size


def loop_table(loop: ClosedLoop, summaries: Sequence[LoopSummary]) -> str:
    """One row per velocity source: the hand's RMS tracking error (mm) with the exact and
    the wrong model, the joints' RMS error (mrad), RMS torque (N m), chatter (N m/s) and
    velocity RMSE (mrad/s) with the exact model (each a mean over the seeds with its 95 %
    interval), the diverged seeds, the largest stable kd (1/s)."""
    exact = {_key(s): s for s in summaries if s.model_error == 1.0}
    wrong = {_key(s): s for s in summaries if s.model_error == loop.model_error}
    margins = {_key(m): m for m in loop.margins}
    head = ["velocity source", "hand RMS error (mm), exact model",
            f"hand RMS error (mm), model ×{loop.model_error:g}",
            "joint RMS error θ1 / θ2 (mrad)", "RMS torque τ1 / τ2 (N m)",
            "chatter τ1 / τ2 (N m/s)", "velocity RMSE ω1 / ω2 (mrad/s)",
            "diverged (exact / wrong model)", "largest stable kd (1/s)"]
    rows = []
    for key, s in exact.items():
        w = wrong.get(key)
        rows.append([s.label, _fmt(s.hand_rms_mm), _fmt(w.hand_rms_mm) if w else "–",
                     _pair(s.joint_rms, 1e3), _pair(s.effort, 1.0, 3), _pair(s.chatter, 1.0, 1),
                     _pair(s.velocity_rmse, 1e3, 1),
                     f"{s.diverged} / {w.diverged if w else '–'} of {s.seeds}",
                     _margin(margins.get(key))])
    kd = ", ".join(f"{k:g}" for k in loop.kd)
    kp = ", ".join(f"{k:g}" for k in loop.kp)
    return html_table(head, rows, caption=(
        f"The closed loop: computed torque (kp = {kp} 1/s², kd = {kd} 1/s) on the reach "
        f"scenario's plan, {loop.steps} steps of {loop.dt:g} s; mean over the seeds that did "
        f"not diverge [95 % interval]; a loop diverged once a joint's error passed "
        f"{loop.bound:g} rad; the largest stable kd by bisection between {loop.kd_low:g} and "
        f"{loop.kd_high:g} 1/s ({loop.kd_iterations} steps, kp kept, the exact model, "
        f"{len(loop.margins[0].seeds) if loop.margins else 0} seeds, the plan's first "
        f"{loop.kd_steps * loop.dt:g} s)"))


def loop_figure(loop: ClosedLoop, summaries: Sequence[LoopSummary]) -> plt.Figure:
    """Left: the first seed's hand distance from the planned path against time (mm), per
    source, exact model. Right: each source's mean hand RMS error with its 95 % interval,
    exact and wrong model."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4), constrained_layout=True,
                                 gridspec_kw={"width_ratios": [3, 2]})
    t = np.arange(1, loop.steps + 1) * loop.dt
    for k, c in enumerate(loop.cells.select(model_error=1.0)):
        ax.plot(t, c.trace, lw=0.9, color=f"C{k}", label=c.label)
    first = loop.cells[0].seeds[0] if len(loop.cells) else "–"
    ax.set_xlabel("t (s)")
    ax.set_ylabel("hand distance from the plan (mm)")
    ax.set_yscale("log")
    ax.set_title(f"Tracking error, seed {first}, exact model", fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    labels = list(dict.fromkeys(s.label for s in summaries))
    for j, (factor, name) in enumerate(((1.0, "exact model"),
                                        (loop.model_error, f"model ×{loop.model_error:g}"))):
        chosen = {s.label: s.hand_rms_mm for s in summaries if s.model_error == factor}
        y = np.arange(len(labels)) + (0.18 if j else -0.18)
        mean = np.array([chosen.get(lab, Estimate(np.nan, np.nan, np.nan)).mean
                         for lab in labels])
        low = np.array([chosen.get(lab, Estimate(np.nan, np.nan, np.nan)).low for lab in labels])
        high = np.array([chosen.get(lab, Estimate(np.nan, np.nan, np.nan)).high
                         for lab in labels])
        err = np.nan_to_num(np.stack([mean - low, high - mean]), nan=0.0)
        bx.errorbar(mean, y, xerr=err, fmt="o", ms=4, capsize=3, label=name)
    bx.set_yticks(range(len(labels)), labels, fontsize=8)
    bx.invert_yaxis()
    bx.set_xlabel("hand RMS error (mm), mean and 95 % interval")
    bx.set_title("Per source (a diverged source has no point)", fontsize=10)
    bx.grid(True, axis="x", alpha=0.3)
    bx.legend(fontsize=8)
    return fig


def _mm(v: LoopVerdict) -> str:
    if not np.isfinite(v.low):
        return f"{v.a_label}: {v.verdict}"
    return (f"{v.a_label}: {v.mean:+.2f} mm [{v.low:+.2f}, {v.high:+.2f}] "
            f"({v.verdict.split(' at ')[0]})")


def summary_lines(loop: ClosedLoop | None, summaries: Sequence[LoopSummary],
                  verdicts: Sequence[LoopVerdict]) -> list[str]:
    """The summary's sentences on the closed loop, computed from its results: what the
    choice of velocity source does to the tracking (against the finite difference, EnKF-SR
    against EnKF, the divergences and Kd margins), and what the model error does."""
    if loop is None:
        return ["Closed loop: no results yet."]
    exact = [s for s in summaries if s.model_error == 1.0]
    seeds = exact[0].seeds if exact else 0
    ran = [f"{s.label}: {s.hand_rms_mm.mean:.2f}" for s in exact
           if np.isfinite(s.hand_rms_mm.mean)]
    lost = [f"{s.label} on {s.diverged} of {s.seeds}" for s in exact if s.diverged]
    fd = [v for v in verdicts if v.kind == "vs_fd"]
    better = [v for v in fd if v.verdict == "supported"]
    sr = [v for v in verdicts if v.kind == "sr_vs_enkf" and v.a_model == 1.0]
    out = [f"Closed loop (computed torque on the reach plan, {loop.steps * loop.dt:g} s, {seeds} "
           f"seeds, the measured angle fed back): the hand's RMS distance from the planned path "
           "is, in mm, " + "; ".join(ran) + "."
           + (f" The loop diverged with {'; '.join(lost)} seeds." if lost else "")
           + (" Against the finite difference (source − finite difference): "
              + "; ".join(_mm(v) for v in fd)
              + f"; better supported for {len(better)} of {len(fd)} sources." if fd else "")
           + (" EnKF-SR − EnKF: " + "; ".join(
               f"N = {v.a_size}: {v.mean:+.3f} mm [{v.low:+.3f}, {v.high:+.3f}] "
               f"({v.verdict.split(' at ')[0]})" if np.isfinite(v.low)
               else f"N = {v.a_size}: {v.verdict}" for v in sr) + "." if sr else "")]
    margins = [f"{m.label}: {_margin(m)}" for m in loop.margins]
    if margins:
        out.append("The largest stable kd (1/s, kp kept; the ideal sampled loop's limit is "
                   f"2 / dt = {2 / loop.dt:g}): " + "; ".join(margins) + ".")
    me = [v for v in verdicts if v.kind == "model_error"]
    if me:
        worse = [v for v in me if v.verdict == "supported"]
        out.append(f"With the controller's and the estimators' arm model off by a factor "
                   f"{loop.model_error:g} on the masses and the viscosity, the hand's RMS error "
                   f"changes by (wrong − exact model) " + "; ".join(_mm(v) for v in me)
                   + f": worse for {len(worse)} of {len(me)} sources (supported).")
    return out


def _json(x: Any) -> Any:
    """``x`` with its non-finite numbers as JSON can hold them: NaN as None, ±inf as text."""
    if isinstance(x, dict):
        return {k: _json(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json(v) for v in x]
    if isinstance(x, float | np.floating) and not np.isfinite(x):
        return None if np.isnan(x) else str(float(x))
    return x


def report_entry(loop: ClosedLoop | None, summaries: Sequence[LoopSummary],
                 verdicts: Sequence[LoopVerdict]) -> dict[str, Any]:
    """report.json's ``closed_loop`` entry: the verdicts, each cell's mean hand RMS error
    (mm), the Kd margins and the settings (empty without results)."""
    if loop is None:
        return {}
    return _json({"verdicts": [dataclasses.asdict(v) for v in verdicts],
            "hand_rms_mm": [{"source": s.source, "ensemble_size": s.ensemble_size,
                             "model_error": s.model_error, "label": s.label,
                             "mean": s.hand_rms_mm.mean, "low": s.hand_rms_mm.low,
                             "high": s.hand_rms_mm.high, "diverged": s.diverged,
                             "seeds": s.seeds} for s in summaries],
            "kd_margins": [{"source": m.source, "ensemble_size": m.ensemble_size,
                            "label": loop_label(m.source, m.ensemble_size),
                            "stable": m.stable, "unstable": m.unstable} for m in loop.margins],
            "steps": loop.steps, "dt": loop.dt, "model_error": loop.model_error,
            "kp": np.asarray(loop.kp).tolist(), "kd": np.asarray(loop.kd).tolist(),
            "finite_difference": FD})
