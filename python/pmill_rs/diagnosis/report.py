"""The diagnosis as text and files: :meth:`Diagnosis.summary` and :meth:`Diagnosis.report`
(``diagnosis.md`` with its figures and tables), as functions of a :class:`Diagnosis`."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import polars as pl

from .. import discrepancy as _disc
from ..plot import error_history, markdown_table, write_html
from .verdict import SEPARATES_Z, chi2_dof_after

if TYPE_CHECKING:  # types only: the Diagnosis's methods call these functions
    from .result import Diagnosis

__all__ = [
    "summary",
    "claim_sentences",
    "outcome_lines",
    "discrepancy_text",
    "plot_signatures",
    "plot_fits",
    "write_report",
]


def summary(d: Diagnosis) -> str:
    """The verdict and ranking as text."""
    if d.discrepancy is not None:
        head = (
            f"diagnosis over {len(d.candidates)} candidates, {d.n} scored rows, model discrepancy estimated"
            f" per observable ({d.wall_time_s:.0f} s, {d.evaluations} model variants simulated)"
        )
        lines = [
            head,
            f"  baseline χ²/dof = {d.baseline_chi2_dof:.3g} with the discrepancy (plain χ²/dof"
            f" {d.baseline.chi2_dof:.3g}); fits: {d.fits}",
        ]
        lines.append(
            "  discrepancy scales (baseline; prior centre, plausible up to ×"
            + f"{d.plausible:g}): "
            + discrepancy_text(d.discrepancy)
        )
    else:
        lines = [
            f"diagnosis over {len(d.candidates)} candidates, {d.n} scored rows, model-discrepancy floor"
            f" {d.floor:.0%}{floors_text(d)} ({d.wall_time_s:.0f} s)",
            f"  baseline χ²/dof = {d.baseline_chi2_dof:.3g} (χ² = {d.baseline_chi2:.4g}; plain χ²/dof"
            f" without the floor {d.baseline.chi2_dof:.3g})",
        ]
    for e in d.multistable:
        lines.append(f"  multistable: {e.describe()} (predicted from {d.ensemble.get(e.key[:3], 1)} starts)")
    for i, c in enumerate(d.ordered()):
        if c.refined:
            lines.append(
                f"  {i + 1}. {c.effect:<19} {c.path} = {c.value:.4g} ± {c.error:.2g}  χ²/dof ="
                f" {c.chi2_dof:.3g}  Δχ² = {c.delta_chi2:.1f}  ΔBIC = {c.delta_bic:.1f}"
                + (f"  ({c.note})" if c.note else "")
            )
        elif not np.any(np.nan_to_num(c.signature) != 0):
            lines.append(
                f"  {i + 1}. {c.effect:<19} screened only: moves none of these predictions (no signature)"
            )
        elif c.spec.null is None:
            lines.append(
                f"  {i + 1}. {c.effect:<19} screened only: {c.note}, linear Δχ² = {c.linear_delta_chi2:.1f}"
            )
        else:
            lines.append(
                f"  {i + 1}. {c.effect:<19} screened only: {c.path} ≈ {c.linear_value:.3g} ±"
                f" {c.linear_error:.2g}, linear Δχ² = {c.linear_delta_chi2:.1f}"
            )
    if len(d.path_steps) > 1:
        lines.append(
            "  selection path: "
            + " → ".join(
                f"{lbl} (S {sc:.1f}, plain χ²/dof {comp.chi2_dof:.3g})" for lbl, comp, sc in d.path_steps
            )
        )
    if d.alternative:
        lines.append(
            "  also followed (round 0 a near tie): "
            + " → ".join(f"+ {c.effect} ({c.path} = {c.value:.4g})" for c in d.alternative)
        )
    if d.joint is not None:
        j = d.joint
        corr = ", ".join(
            f"ρ({j.paths[a]}, {j.paths[b]}) = {j.correlation[a, b]:+.2f}"
            for a in range(len(j.paths))
            for b in range(a + 1, len(j.paths))
        )
        lines.append(
            f"  joint refit ({j.evaluations} evaluations{'; ' + j.note if j.note else ''}): "
            + ", ".join(f"{p} = {j.values[p]:.4g} ± {j.errors[p]:.2g}" for p in j.paths)
            + (f"; {corr}" if corr else "")
        )
    if d.probabilities is not None and d.probabilities.height:
        lines.append(
            "  most probable sets: "
            + ", ".join(
                f"{r['set']} {r['probability']:.3g}" for r in d.probabilities.head(4).iter_rows(named=True)
            )
        )
    lines.append(f"  verdict: {d.verdict}")
    lines += ["  " + t for t in outcome_lines(d)]
    misfit = _misfit_text(d)
    if misfit:
        lines.append("  " + misfit)
    return "\n".join(lines)


def _unit(path: str) -> str:
    """The unit of a parameter path (a model field's, or the catalog's for ``effect.param``);
    "" for a dimensionless one or one not known."""
    from .. import _core
    from .. import effects as _effects

    try:
        if "." not in path:
            unit = dict(_core.Model.field_units()).get(path, "")
        else:
            name, _, param = path.partition(".")
            unit = _effects.get(name).params[param].unit
    except (KeyError, AttributeError):
        return ""
    return "" if unit in ("-", "") else unit


def _amount(path: str, value: float, error: float) -> str:
    unit = _unit(path)
    return f"{path} = {value:.4g} ± {error:.2g}" + (f" {unit}" if unit else "")


def _set_probability(d: Diagnosis, members: set[str]) -> float:
    pr = d.probabilities
    if pr is None:
        return math.nan
    for r in pr.iter_rows(named=True):
        if set(r["members"]) == members:
            return float(r["probability"])
    return math.nan


def _changer(d: Diagnosis) -> str:
    """What would change the claim: the drop test that separates it from the runner-up, or
    more mill conditions."""
    sep, pr = d.separating, d.probabilities
    if sep is not None and sep.height and float(cast(float, sep["z"].max())) >= SEPARATES_Z:
        t = sep.row(0, named=True)
        runner = pr["set"][1] if pr is not None and pr.height > 1 else "the runner-up"
        unit, scale = (" µs", 1e6) if t["observable"] == "contact_duration" else ("", 1.0)
        return (
            f"a drop test would overturn it: {t['observable']} on the {t['surface']} at"
            f" {t['impact_speed']:g} m/s reading {t['runner_up'] * scale:.3g}{unit} (the runner-up"
            f" {runner}'s prediction) instead of {t['top'] * scale:.3g}{unit} ({t['z']:.0f} σ apart)"
        )
    return "only more mill conditions (other fillings or speeds) could change it"


def claim_sentences(d: Diagnosis) -> list[str]:
    """Each claim in one plain sentence: what (a missing effect or a mis-set parameter), how
    much (value ± error, with the unit), how sure (ΔBIC over the model before it and the
    probability of the claimed set) and what would change it (the drop test that separates
    the claim from the runner-up, or more mill conditions)."""
    fits = {c.effect: c for c in d.selected}
    members = {c.effect for c in d.claimed}
    p_set = _set_probability(d, members)
    of_set = f" for {' + '.join(c.effect for c in d.claimed)}" if len(d.claimed) > 1 else ""
    sure_set = f"P = {p_set:.2f}{of_set}" if math.isfinite(p_set) else ""
    change = _changer(d)
    out = []
    m = getattr(d, "measured", None)
    for c in d.claimed:
        if m is not None and not m.refused and c.effect == m.effect:
            out.append(_measured_sentence(c, m))
            continue
        r = fits.get(c.effect)
        if c.kind == "parameter":
            was = r.spec.null if r is not None and r.spec.null is not None else math.nan
            what = f"{c.effect} is mis-set (the model has {was:.4g}; calibrate it)"
        else:
            what = f"{c.effect} is missing"
        # Each member's own "or" (a pair's second member may have one from its round).
        alts = [a for a in (r.alternatives if r is not None else []) if a not in members]
        if alts:
            # "A or B": the sentence names both, as the verdict does.
            head = f"{c.effect} is mis-set, or" if c.kind == "parameter" else f"{c.effect} or"
            what = f"{head} {' or '.join(alts)} is missing (the data do not tell them apart)"
        sure = ", ".join(
            x for x in (f"ΔBIC {r.delta_bic:.1f} over the model before it" if r else "", sure_set) if x
        )
        bound = ""
        if r is not None and r.spec is not None and r.spec.at_range_end(c.value):
            bound = ", at the end of its search range (at least this much; the error is the range's)"
        out.append(
            f"{what}: {_amount(c.path, c.value, c.error)}{bound}{_partner_text(d, c.path)}"
            + (f" ({sure})" if sure else "")
            + f"; {change}."
        )
    return out


def _measured_sentence(c: Any, m: Any) -> str:
    """The sentence of a claim the camera tracks measured on their own
    (:mod:`pmill_rs.diagnosis.measured`)."""
    what = f"{c.effect} is mis-set (calibrate it)" if c.kind == "parameter" else f"{c.effect} is missing"
    return (
        f"{what}: {_amount(c.path, c.value, c.error)} (measured by the camera tracks, {m.z:.0f} of their"
        " errors from none, nothing else left in free flight; the table's rows at that value do not"
        " refuse it); camera tracks that show another force, or rows that refuse it, would"
        " change it."
    )


#: A partner is named in the claim's sentence when its weight in the error's model average
#: reaches this (:mod:`pmill_rs.diagnosis.partners`).
PARTNER_NAMED = 0.2


def _partner_text(d: Diagnosis, path: str) -> str:
    """The partners whose weight in the claim's model-averaged error reaches
    :data:`PARTNER_NAMED`, and how far each would move the value; '' when none does."""
    share = next((p for p in getattr(d, "partners", None) or [] if p.path == path), None)
    if share is None:
        return ""
    named = [e for e in sorted(share.weights) if share.weights[e] >= PARTNER_NAMED]
    if not named:
        return ""
    parts = [
        f"{e} (P = {share.weights[e]:.2f}, which would move it by {share.shifts[e]:+.2g})" for e in named
    ]
    return (
        f", its error including what {' or '.join(parts)} beside it would change"
        f" (± {share.conditional_error:.2g} with nothing beside it)"
    )


def _tracks_text(d: Diagnosis) -> str:
    from ..tracks import catalog_effects

    if d.tracks_terms is None:
        return ""
    if not d.tracks_terms:
        return "The camera tracks show no force beyond the model's."
    makers = catalog_effects(d.tracks_terms)
    parts = [
        f"{t} (coefficient {c:.3g} ± {e:.2g}: "
        + (" or ".join(makers[t]) if makers[t] else "no catalog effect makes it")
        + ")"
        for t, (c, e) in d.tracks_terms.items()
    ]
    return "The camera tracks show " + ", ".join(parts) + "."


def outcome_lines(d: Diagnosis) -> list[str]:
    """What the diagnosis concludes, in plain sentences: each claim
    (:func:`claim_sentences`), or that nothing is claimed (with the nearest candidate when
    the data lie outside the catalog), and what the camera tracks show."""
    lines = claim_sentences(d)
    if not lines:
        near = next((c for c in d.candidates if c.effect == d.nearest), None)
        if d.outside_catalog and near is not None:
            lines.append(
                f"Nothing is claimed: the data lie outside the catalog; the nearest candidate is"
                f" {near.effect}"
                f" ({_amount(near.path, near.value, near.error)}, ΔBIC {near.delta_bic:.1f})."
            )
        elif d.outside_catalog:
            lines.append("Nothing is claimed: the data lie outside the catalog.")
        else:
            lines.append("Nothing is claimed" + (": the model fits." if d.fits else "."))
    tracks = _tracks_text(d)
    return lines + ([tracks] if tracks else [])


def _misfit_text(d: Diagnosis) -> str:
    """χ²/dof (at each fit's own discrepancy) of the model as it is and with the claimed set
    (as the verdict states them), or with the best candidate when nothing is claimed."""
    if d.selected:
        after = chi2_dof_after(d.selected, d.n, d.joint)
        return (
            f"χ²/dof: {d.baseline_chi2_dof:.3g} for the model as it is,"
            f" {after:.3g} with {' + '.join(c.effect for c in d.selected)}."
        )
    best = d._best_refined()
    if best is None:
        return ""
    return (
        f"χ²/dof: {d.baseline_chi2_dof:.3g} for the model as it is,"
        f" {best.chi2_dof:.3g} with {best.effect} (not claimed)."
    )


def discrepancy_text(f: _disc.Fit) -> str:
    def one(o: str) -> str:
        kind, t0 = f.prior[o]
        t = f.tau[o]
        return f"{o} {t:.2%} (τ0 {t0:.0%})" if kind == "relative" else f"{o} {t:.3g} (τ0 {t0:g})"

    return ", ".join(one(o) for o in f.tau)


def floors_text(d: Diagnosis) -> str:
    used = set(d.baseline_table.filter(pl.col("used"))["observable"].to_list())

    def pair(r: float, a: float) -> str:
        return " + ".join(([f"{r:.0%}"] if r else []) + ([f"{a:g} absolute"] if a else [])) or "none"

    parts = [f"{k} {pair(r, a)}" for k, (r, a) in d.floors.items() if k in used]
    return f" ({', '.join(parts)})" if parts else ""


def plot_signatures(d: Diagnosis, path: str | Path | None = None, *, k: int | None = None) -> Any:
    """One panel per candidate (best first, ``k`` of them): the baseline's residual
    pattern z (black, in σ_eff) beside the change the candidate's signature predicts at
    its fitted (or screened) value, in the same units (colour), over the scored rows
    grouped by observable."""
    from matplotlib.figure import Figure

    cands = d.ordered()[: k or len(d.candidates)]
    rows = d._scored
    # Rows grouped by observable (stable, so conditions keep their order within a group);
    # ``order`` carries the signatures, which are in scored-row order, along.
    bt = (
        d.baseline_table.filter(pl.col("row").is_in(rows))
        .with_row_index("_i")
        .sort("observable", maintain_order=True)
    )
    order = bt["_i"].to_numpy()
    z = bt["z_eff"].to_numpy()
    sig = bt["sigma_eff"].to_numpy()
    obs = bt["observable"].to_list()
    ncol = 2
    nrow = max(1, math.ceil(len(cands) / ncol))
    fig = Figure(figsize=(7.0 * ncol, 2.6 * nrow), layout="constrained")
    x = np.arange(len(rows))
    bounds = [i for i in range(1, len(obs)) if obs[i] != obs[i - 1]]
    for i, c in enumerate(cands):
        ax = fig.add_subplot(nrow, ncol, i + 1)
        theta = c.value if c.refined and math.isfinite(c.value) else c.linear_value
        dtheta = theta - (c.spec.null if c.spec.null is not None else 0.0) if c.spec.null is not None else 1.0
        shift = c.signature[order] * dtheta / sig
        ax.bar(x - 0.2, z, width=0.4, color="0.2", label="residual z (baseline)")
        ax.bar(
            x + 0.2,
            np.nan_to_num(shift),
            width=0.4,
            color="C1" if c is (d.best or None) else "C0",
            label="signature × fitted Δθ / σ",
        )
        for b in bounds:
            ax.axvline(b - 0.5, color="0.8", lw=0.8)
        ax.axhline(0, color="0.5", lw=0.6)
        ax.set_title(
            f"{i + 1}. {c.effect}" + (f"  (χ²/dof {c.chi2_dof:.2g})" if c.refined else "  (screened)"),
            fontsize=9,
        )
        ax.set_ylabel("σ_eff")
        if i == 0:
            ax.legend(fontsize=7, loc="best")
        centers = []
        start = 0
        for b in bounds + [len(obs)]:
            centers.append(((start + b - 1) / 2, obs[start]))
            start = b
        ax.set_xticks([cc for cc, _ in centers])
        ax.set_xticklabels([o.replace("_", "\n") for _, o in centers], fontsize=6)
    if path is not None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=100)
    return fig


def plot_fits(d: Diagnosis, path: str | Path | None = None) -> Any:
    """The score against the parameter for every refined candidate, with the band of the
    score's own jitter (±2σ_J, the robustness stage's) and its points near the null (×)."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    ref = [c for c in d.ordered() if c.refined]
    fig = Figure(figsize=(4.2 * max(1, len(ref)), 3.0), layout="constrained")
    for i, c in enumerate(ref):
        ax = fig.add_subplot(1, max(1, len(ref)), i + 1)
        pts = sorted(c.fit_points)
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=3)
        r = c.robustness
        if r is not None and pts and r.jitter > 0:
            # The score's own jitter (measured near the null with the same starts): a step
            # of the profile within this band is chaos, not physics.
            xs = [p[0] for p in pts]
            ys = [p[1] for p in pts]
            lo = [max(y - 2 * r.jitter, 1e-3) for y in ys]
            ax.fill_between(xs, lo, [y + 2 * r.jitter for y in ys], color="C0", alpha=0.18, lw=0)
            jp = [p for p in r.points if p[0] > 0 or not c.spec.log]
            if jp:
                ax.plot([p[0] for p in jp], [p[1] for p in jp], "x", color="C3", ms=4)
            ax.text(0.02, 0.04, f"band: ±2σ_J, σ_J = {r.jitter:.2g}", transform=ax.transAxes, fontsize=7)
        ax.axhline(d.baseline_chi2, color="0.5", ls="--", lw=0.8, label="baseline")
        if math.isfinite(c.value):
            ax.axvline(c.value, color="C1", lw=0.8)
        ax.set_xscale("log" if c.spec.log else "linear")
        ax.set_yscale("log")
        # A log axis within one decade labels its minor ticks, which then overlap (the demo's
        # wall damping, 2e8–9e9): the decades alone are labelled.
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(c.path)
        ax.set_ylabel("score S" if d.discrepancy is not None else "χ² (with floor)")
        ax.set_title(c.effect, fontsize=9)
    if path is not None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=100)
    return fig


def write_report(
    d: Diagnosis, directory: str | Path, *, title: str = "Diagnosis: which effect is missing?"
) -> Path:
    """Write ``diagnosis.md`` (verdict, ranking table, per-observable χ² of the best
    candidates, error history), ``figures/signatures.png``, ``figures/fits.png``,
    ``figures/error_history.png``, ``ranking.csv`` and ``history.csv`` in
    ``directory``, plus the recalibrated comparison's own report under
    ``recalibrated/``. Returns the path of ``diagnosis.md``."""
    out = Path(directory)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    plot_signatures(d, out / "figures" / "signatures.png")
    plot_fits(d, out / "figures" / "fits.png")
    h = d.history()
    error_history(h, out / "figures" / "error_history.png")
    rk = d.ranking
    rk.write_csv(out / "ranking.csv")
    h.write_csv(out / "history.csv")
    lines = _head_lines(d, title, rk, h) + _selection_lines(d)
    best = d.best or d._best_refined()
    if best is not None and best.comparison is not None:
        best.comparison.report(out / "recalibrated", history=h, title=f"Recalibrated: + {best.effect}")
        lines += [
            "The recalibrated model's comparison: [recalibrated/report.md](recalibrated/report.md).",
            "",
        ]
    p = out / "diagnosis.md"
    p.write_text("\n".join(lines), encoding="utf-8")
    write_html(p)
    return p


def robustness_lines(d: Diagnosis) -> list[str]:
    """The robustness stage's records, one line each (none when no candidate reached it)."""
    recs = getattr(d, "robustness", [])
    if not recs:
        return []
    return [
        "",
        "Robustness (the score's own jitter σ_J near each candidate's null, with the same starts;"
        " a claim needs ΔBIC above the bar max(threshold, 3√2 σ_J), or above the bar of the steady"
        " conditions without a jittery one or the multistable ones, 2 errors from its null, and"
        " ΔBIC ≥ threshold without any one mill condition):",
        "",
        *[f"- {r.describe()}" for r in recs],
    ]


def _head_lines(d: Diagnosis, title: str, rk: pl.DataFrame, h: pl.DataFrame) -> list[str]:
    """The report's verdict, baseline, settings, ranking, signatures and error history."""
    lines = [
        f"# {title}",
        "",
        f"**Verdict:** {d.verdict}",
        "",
        *[f"- {t}" for t in outcome_lines(d)],
        "",
        (
            f"Baseline: χ²/dof = {d.baseline_chi2_dof:.3g} over {d.n} rows with the model discrepancy"
            " estimated per observable "
            f"({discrepancy_text(d.discrepancy)}; plausible up to ×{d.plausible:g} the prior centre τ0);"
            f" without it χ²/dof = {d.baseline.chi2_dof:.3g}. "
            f"The model fits: **{d.fits}**."
            if d.discrepancy is not None
            else f"Baseline: χ²/dof = {d.baseline_chi2_dof:.3g} over {d.n} rows (σ_eff includes a"
            f" {d.floor:.0%} model-discrepancy floor{floors_text(d)}; without it χ²/dof ="
            f" {d.baseline.chi2_dof:.3g})."
        ),
        *[
            f"Multistable: {e.describe()}; predicted from {d.ensemble.get(e.key[:3], 1)} starts."
            for e in d.multistable
        ],
        *([_misfit_text(d)] if _misfit_text(d) else []),
        (
            f"A candidate is claimed when it beats the discrepancy alone by ΔBIC ≥ {d.threshold:g} and"
            " leaves every discrepancy scale plausible (ΔBIC and Δχ² columns: the score S of"
            " pmill_rs.discrepancy)."
            if d.discrepancy is not None
            else f"A candidate is claimed when ΔBIC ≥ {d.threshold:g} and its χ²/dof ≤ {d.acceptable:g}."
        ),
        *robustness_lines(d),
        "",
        *settings_lines(d),
        "## Ranking",
        "",
        markdown_table(rk.drop("note"), None),
        "",
        "Screened: linear projection of the residuals on the signature (`linear_*`); refined: a full fit of"
        " the parameter (`value ± error`, χ² with the floor).",
        "",
        "## Signatures beside the residual pattern",
        "",
        "Black: the baseline's residuals z (in σ_eff). Colour: how the candidate moves each prediction at"
        " its fitted value, in the same units. "
        "An effect that explains the misfit reproduces the black pattern.",
        "",
        "![signatures](figures/signatures.png)",
        "",
        "![fits](figures/fits.png)",
        "",
        "## χ² by observable (with the floor)",
        "",
    ]
    for c in [c for c in d.ordered() if c.refined][:3]:
        lines += [f"### {c.effect}", "", markdown_table(d.by_observable(c), None), ""]
    lines += [
        "## Error history",
        "",
        markdown_table(h.filter(pl.col("observable") == "overall"), None),
        "",
        "![error history](figures/error_history.png)",
        "",
    ]
    return lines


def _selection_lines(d: Diagnosis) -> list[str]:
    """The report's selection path, probabilities and separating drop tests."""
    lines: list[str] = []
    if len(d.path_steps) > 1:
        lines += [
            "## Selection path",
            "",
            "Forward selection: each step adds the candidate that most improves the score S (lower is"
            " better) of the model before it.",
            "",
            markdown_table(d.path, None),
            "",
        ]
    if d.alternative:
        lines += [
            "Round 0 was a near tie, so the selection was also followed from its runner-up; its sets are"
            " among the probabilities: "
            + " → ".join(f"+ {c.effect} ({c.path} = {c.value:.4g})" for c in d.alternative)
            + ".",
            "",
        ]
    if d.probabilities is not None and d.probabilities.height:
        lines += [
            "## Probabilities of the candidate sets",
            "",
            "BIC weights, P ∝ exp(−BIC/2) with BIC = S + k ln n; `screened` rows use the linear screening's"
            " Δχ² (a first-order estimate).",
            "",
            markdown_table(d.probabilities.drop("members").head(12), None),
            "",
        ]
    if d.separating is not None:
        lines += [
            "## What would tell the runner-up apart",
            "",
            "Drop tests predicted by the most probable set (`top`) and by the runner-up, and how many"
            " standard uncertainties of such a measurement apart they are (`z`): what to measure to decide"
            " between them, or to check the claim.",
            "",
        ]
        z_max = float(cast(float, d.separating["z"].max())) if d.separating.height else 0.0
        if z_max < SEPARATES_Z:
            lines += [
                f"None of them separates the two by {SEPARATES_Z:g} σ (at most {z_max:.1f} σ): the sets"
                " differ in the mill observables only, and more mill conditions (other fillings or speeds)"
                " would tell them apart.",
                "",
            ]
        lines += [markdown_table(d.separating, None), ""]
    return lines


def settings_lines(d: Diagnosis) -> list[str]:
    """The report's "Settings" section: every setting of the diagnosis and how its
    simulations ran (empty for a Diagnosis built without them)."""
    if d.settings is None:
        return []
    rows = [(name, repr(value)) for name, value in d.settings.items()]
    if d.run is not None:
        rows += [(name, repr(getattr(d.run, name))) for name in ("revolutions", "warmup", "workers")]
    table = pl.DataFrame({"setting": [r[0] for r in rows], "value": [r[1] for r in rows]})
    return ["## Settings", "", markdown_table(table, None), ""]
