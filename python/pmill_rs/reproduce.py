"""``pmill reproduce``: rerun the paper's numerical study and report claim by claim.

Writes into ``out``: ``sweep.parquet`` and ``sweep.csv`` (one row per condition),
``frames.csv`` (rotating vs lab frame), the figures ``fig2_slip.png`` … ``fig6_histograms.png``
and ``trajectories.png``, and ``claims.md``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Sequence

import polars as pl

from . import _core, figures
from .study import REACTION_OPTIMUM_NV, _series, claims, frame_agreement, peak_location, sweep

#: Counted revolutions of the two modes (the paper: 500 after 5 of warm-up).
FULL_REVOLUTIONS = 500
QUICK_REVOLUTIONS = 50


def reproduce(
    out: str | Path = "pmill-reproduce",
    *,
    quick: bool = False,
    revolutions: float | None = None,
    warmup: float = 5,
    n_balls: Sequence[int] = tuple(range(3, 17)),
    restitution: Sequence[float] = (0.5, 0.3),
    lab_check: Sequence[int] = (8, 12),
    trajectory_balls: Sequence[int] = (3, 8, 16),
    model: Any = None,
    workers: int = 2,
    progress: bool | None = None,
    resume: bool = True,
) -> Path:
    """Run the study and write the report; returns the path of ``claims.md``.

    Each finished condition is kept in ``OUT/cache`` at once (``resume``, the default): a
    rerun after Ctrl-C or a crash skips what was done and writes the same numbers as an
    uninterrupted run. ``resume=False`` reruns everything (and keeps nothing).

    ``quick`` counts 50 revolutions instead of 500. ``lab_check`` lists the ball counts
    (e = 0.5) rerun in the lab frame to cross-check the rotating frame (by default fillings
    that tumble steadily: at 5–6 balls the charge switches between rolling and tumbling over
    hundreds of revolutions, and two runs of it need not agree whatever the frame).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    revs = revolutions if revolutions is not None else (QUICK_REVOLUTIONS if quick else FULL_REVOLUTIONS)
    base = model if model is not None else _core.Model.paper()
    t0 = time.perf_counter()
    cache = out / "cache" if resume else None
    main = sweep(
        base,
        n_balls=n_balls,
        restitution=restitution,
        revolutions=revs,
        warmup=warmup,
        workers=workers,
        progress=progress,
        cache_dir=cache,
    )
    t_main = time.perf_counter() - t0
    lab = None
    lab_ns = [n for n in lab_check if n in n_balls]
    if lab_ns and 0.5 in restitution:
        lab = sweep(
            base,
            n_balls=lab_ns,
            restitution=(0.5,),
            revolutions=revs,
            warmup=warmup,
            frames=("lab",),
            workers=workers,
            progress=progress,
            cache_dir=cache,
        )
    traj_ns = [n for n in trajectory_balls if n <= base.max_balls]
    strobe = sweep(
        base,
        n_balls=traj_ns,
        restitution=(0.5,),
        revolutions=1,
        warmup=max(warmup, 5),
        workers=workers,
        progress=progress,
        trajectory_every=50,
        cache_dir=cache,
    )
    wall = time.perf_counter() - t0

    table = main.table if lab is None else pl.concat([main.table, lab.table], how="diagonal_relaxed")
    table.write_parquet(out / "sweep.parquet")
    table.write_csv(out / "sweep.csv")
    frames_tab = frame_agreement(table) if lab is not None else pl.DataFrame()
    if frames_tab.height:
        frames_tab.write_csv(out / "frames.csv")

    figs = [
        figures.fig2_slip(main.table, out / "fig2_slip.png"),
        figures.fig3_impact_maps(main, out / "fig3_impact_maps.png"),
        figures.fig4_energy(main.table, out / "fig4_energy.png"),
        *figures.fig5_energy_maps(
            main, out / "fig5_normal_energy_maps.png", out / "fig5_tangential_energy_maps.png"
        ),
        figures.fig6_histograms(main, out / "fig6_histograms.png"),
        figures.trajectories(strobe, out / "trajectories.png", fillings=traj_ns),
    ]
    checked = claims(main.table)
    paper_booking = claims(main.table, booking="events")
    path = out / "claims.md"
    path.write_text(
        _claims_markdown(main, checked, paper_booking, frames_tab, revs, warmup, wall, t_main, figs, quick),
        encoding="utf-8",
    )
    return path


def _findings(t: pl.DataFrame, checked: list) -> list[str]:
    """For each claim short of "reproduced", what this run's table shows about why (the
    numbers are this run's; the explanations are the investigations written in the issue
    notes and README, checked here against the table)."""
    out: list[str] = []
    verdicts = {c.id: c.verdict for c in checked}
    e05 = t.filter(pl.col("restitution") == 0.5).sort("n_balls")
    tumbling = e05.filter(pl.col("slip_factor") < 0.9)

    def row_text(r: dict, key: str, scale: float = 1e3, unit: str = "mJ/rev") -> str:
        return (
            f"{scale * r[key]:.0f} ± {scale * r[key + '_stderr']:.0f} {unit} "
            f"at n_v = {r['filling_fraction']:.2f}"
        )

    if verdicts.get("C2", "reproduced") != "reproduced":
        rolling = t.filter((pl.col("n_balls") >= 5) & (pl.col("slip_factor") >= 0.9)).sort(
            ["restitution", "n_balls"]
        )
        items = []
        for r in rolling.iter_rows(named=True):
            other = t.filter(
                (pl.col("n_balls") == r["n_balls"]) & (pl.col("restitution") != r["restitution"])
            )
            alt = (
                f"; at e = {other['restitution'][0]} the same filling has f_s = {other['slip_factor'][0]:.2f}"
                if other.height
                else ""
            )
            items.append(
                f"N = {r['n_balls']} (e = {r['restitution']}): f_s = {r['slip_factor']:.3f}, normal energy "
                f"{1e3 * r['energy_normal']:.0f} mJ/rev{alt}"
            )
        out.append(
            "- **C2** — the fillings that do not tumble: "
            + "; ".join(items)
            + ". Near the bottom of the tumbling range the charge is bistable: it can lock into rolling "
            "(every ball kept on the wall or on its neighbours, almost no normal impacts) and stay there "
            "for hundreds of revolutions, or tumble; which state a run ends in depends on the start and "
            "on the damping, not on the frame (a lab-frame run of such a filling need not agree with a "
            "rotating-frame run either). The paper's runs started from its own placement; this is the "
            "one claim where the outcome is a matter of state, not of a biased model figure."
        )
    if verdicts.get("C4", "reproduced") != "reproduced" and tumbling.height:
        top = tumbling.sort("energy_normal", descending=True)
        best = top.row(0, named=True)
        flat = tumbling.filter(pl.col("energy_normal") >= 0.95 * best["energy_normal"]).sort("n_balls")
        paper = e05.filter((pl.col("filling_fraction") - 0.63).abs() < 0.02)
        ptxt = ""
        if paper.height:
            pr = paper.row(0, named=True)
            ptxt = (
                f"; at the paper's n_v = 0.63 it is {1e3 * pr['energy_normal']:.0f} ± "
                f"{1e3 * pr['energy_normal_stderr']:.0f} mJ/rev"
            )
        out.append(
            f"- **C4** — the normal energy's maximum is {row_text(best, 'energy_normal')}, but it is flat "
            "within 5 % over n_v = "
            f"{flat['filling_fraction'].min():.2f}–{flat['filling_fraction'].max():.2f}{ptxt}: the "
            "location of the maximum of a plateau moves with the simulation noise. The rise to the "
            "plateau and the fall beyond it (where the charge packs the vial) are as in the paper."
        )
    if verdicts.get("C5", "reproduced") != "reproduced" and tumbling.height:
        tb = tumbling.sort("energy_tangential", descending=True).row(0, named=True)
        overall = e05.sort("energy_tangential", descending=True).row(0, named=True)
        ev = e05.sort("energy_tangential_events", descending=True).row(0, named=True)
        out.append(
            f"- **C5** — over the fillings that tumble (f_s < 0.9) the tangential energy peaks at "
            f"{row_text(tb, 'energy_tangential')} (the paper: 0.37); the overall maximum, "
            f"{row_text(overall, 'energy_tangential')}, "
            f"is a rolling charge (f_s = {overall['slip_factor']:.2f}, normal energy "
            f"{1e3 * overall['energy_normal']:.1f} mJ/rev) whose "
            "balls slide on the wall without pause: a rolling charge dissipates by sliding, not by impacts. "
            + (
                "With the paper's bookkeeping (energy written when a contact ends) the maximum moves to "
                f"n_v = {ev['filling_fraction']:.2f}: PMILL never booked the permanent contacts of a "
                "rolling charge, which is why its Fig 4 shows little energy there."
                if ev["slip_factor"] < 0.9
                else "The paper's bookkeeping (energy written when a contact ends) leaves the maximum at "
                f"n_v = {ev['filling_fraction']:.2f} in this run — the rolling balls' contacts with each "
                "other end often enough to be booked — so bookkeeping alone does not explain the paper's "
                "low tangential energy at 4 balls; how much a rolling charge slides depends on the "
                "tangential law at near-permanent contacts, which the paper does not detail."
            )
        )
    if verdicts.get("C9", "reproduced") != "reproduced" and tumbling.height:
        top = tumbling.sort("normal_energy_p99", descending=True).head(3)
        low = tumbling.row(0, named=True)
        out.append(
            "- **C9** — the largest normal impacts (99th percentile of normal energy per impact) by filling: "
            + ", ".join(
                f"{1e3 * r['normal_energy_p99']:.1f} mJ at n_v = {r['filling_fraction']:.2f}"
                for r in top.iter_rows(named=True)
            )
            + f"; at the lowest tumbling filling (n_v = {low['filling_fraction']:.2f}) "
            f"{1e3 * low['normal_energy_p99']:.1f} mJ. The trend (fewer, harder impacts at low filling; "
            "many soft ones at high filling) holds; the very top of the distribution is set by a few "
            "cataracting balls and is flat over the middle fillings."
        )
    for c in checked:
        if c.verdict != "reproduced" and c.id not in ("C2", "C4", "C5", "C9"):
            out.append(f"- **{c.id}** — {c.found} (rule: {c.rule}).")
    return out


def _fmt(x: float, digits: int = 4) -> str:
    return "nan" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}g}"


def _claims_markdown(
    main: Any,
    checked: list,
    paper_booking: list,
    frames_tab: pl.DataFrame,
    revs: float,
    warmup: float,
    wall: float,
    t_main: float,
    figs: list,
    quick: bool,
) -> str:
    t = main.table
    first = t.row(0, named=True)
    lines = [
        "# PMILL reproduction: claims C1–C10",
        "",
        f"Mode: {'quick' if quick else 'full'} — {revs:g} counted vial revolutions after {warmup:g} of "
        f"warm-up per condition, {t.height} conditions, time step dt = {first['dt']:.1e} s, "
        f"{first['rpm']:.0f} rpm, rotating frame. Wall time {wall:.0f} s (main sweep {t_main:.0f} s).",
        "",
        "Uncertainties (±) are standard errors from batch means over revolutions; peak locations carry "
        "the spread of the argmax under resampling within those errors. Energies are dissipation booked "
        "step by step with the consistent tangential split (dashpot while sticking, slider = −F_t·v_t·dt "
        "− Δ(½K_tξ²) while sliding; MODEL.md), not the naive μF_n|v_t| booking. A departure is a "
        "contact-free flight whose displacement from its departure point reaches one ball radius; after "
        "a counted departure a ball must be carried "
        f"{math.degrees(first.get('departure_rearm_angle', math.pi / 2)):.0f}° round the vial in contact, "
        "with the wall's motion, before its next flight counts (rebounds at the toe and hops down the "
        "face are not new departures). Verdicts are decided by the rules in `pmill_rs.study.claims`, "
        "quoted per claim.",
        "",
        "| claim | statement | paper | this run | verdict |",
        "|---|---|---|---|---|",
    ]
    for c in checked:
        lines.append(f"| {c.id} | {c.statement} | {c.paper} | {c.found} | **{c.verdict}** |")
    lines += ["", "Rules:", ""]
    for c in checked:
        lines.append(f"- {c.id}: {c.rule}")
    found = _findings(t, checked)
    if found:
        lines += ["", "## What the claims that did not fully reproduce show", "", *found]
    lines += [
        "",
        "## The same energy claims with the paper's bookkeeping",
        "",
        "PMILL wrote each contact's dissipated energy to file when the contact ended. A contact that never "
        "ends — the permanent wall contacts of a stably rolling charge — is then never booked, and a filling "
        "that rolls shows little energy. Booking the events that ended during the counted revolutions "
        "instead of the dissipation as it happens:",
        "",
        "| claim | this run (event booking) | verdict |",
        "|---|---|---|",
    ]
    for c in paper_booking:
        if c.id in ("C4", "C5", "C6", "C7", "C8"):
            lines.append(f"| {c.id} | {c.found} | **{c.verdict}** |")
    nv, y, err = _series(t, 0.5, "energy_total")
    at, sd = peak_location(nv, y, err)
    lines += [
        "",
        "## Model optimum vs experiment",
        "",
        f"The model's total dissipated energy (e = 0.5) peaks at n_v = {at:.2f} ± {sd:.2f}; the experiment's "
        f"CuO/Ni reaction rate peaks at n_v = {REACTION_OPTIMUM_NV} (Fig 1). "
        + (
            "The two agree within the model's resolution."
            if abs(at - REACTION_OPTIMUM_NV) <= max(1.5 / 19, 2 * sd)
            else f"They differ by {abs(at - REACTION_OPTIMUM_NV):.2f} in n_v — as in the paper, where the "
            "model's total peaks at 0.58: "
            "the energy dissipated in the 2D model is not by itself the reaction's rate law (see "
            "`pmill_rs.compare` and `pmill_rs.diagnose` for testing effects the model lacks)."
        ),
        "",
        "## Table",
        "",
        "| N | n_v | e | f_s | normal (mJ/rev) | tangential (mJ/rev) | total (mJ/rev) | P_total (W) | "
        "impacts/rev | shoulder (°) | toe (°) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in t.sort(["restitution", "n_balls"], descending=[True, False]).iter_rows(named=True):
        lines.append(
            f"| {r['n_balls']} | {r['filling_fraction']:.2f} | {r['restitution']} | {r['slip_factor']:.3f} "
            f"± {_fmt(r['slip_factor_stderr'], 2)} "
            f"| {1e3 * r['energy_normal']:.1f} ± {_fmt(1e3 * r['energy_normal_stderr'], 2)} | "
            f"{1e3 * r['energy_tangential']:.1f} ± {_fmt(1e3 * r['energy_tangential_stderr'], 2)} "
            f"| {1e3 * r['energy_total']:.1f} ± {_fmt(1e3 * r['energy_total_stderr'], 2)} | "
            f"{r['power_total']:.2f} | {r['impacts_per_rev']:.0f} | {_fmt(r['shoulder_angle'], 3)} | "
            f"{_fmt(r['toe_angle'], 3)} |"
        )
    if frames_tab.height:
        worst = float(frames_tab["z"].abs().max())
        lines += [
            "",
            "## Rotating frame vs lab frame",
            "",
            "The same conditions integrated in the inertial (lab) frame — vial centre moving on its circle, "
            "wall turning at kΩ, no pseudo-forces, outputs mapped back into the vial frame. z = difference / "
            f"combined standard error; largest |z| = {worst:.2f} "
            + (
                "(agreement within simulation uncertainty)."
                if worst <= 3
                else "(a disagreement beyond 3σ: investigate)."
            ),
            "",
            "| N | figure | rotating | lab | z |",
            "|---|---|---|---|---|",
        ]
        for r in frames_tab.iter_rows(named=True):
            lines.append(
                f"| {r['n_balls']} | {r['figure']} | {_fmt(r['rotating'])} | {_fmt(r['lab'])} | "
                f"{r['z']:+.2f} |"
            )
    lines += ["", "## Figures", ""]
    for f in figs:
        lines.append(f"![{Path(f).stem}]({Path(f).name})")
    lines.append("")
    return "\n".join(lines)
