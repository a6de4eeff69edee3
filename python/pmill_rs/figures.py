"""Figures of the paper (Figs 2–6) and ball trajectories, from a :class:`~pmill_rs.study.Sweep`.

Every function writes one PNG and returns its path. Axes are labelled with units. Maps
are drawn in the vial frame (origin at the vial centre, +x away from the mill axis).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
import polars as pl

#: The paper's four fillings for Figs 3, 5 and 6 (n_v = 0.26, 0.42, 0.63, 0.84).
PAPER_FILLINGS = (5, 8, 12, 16)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    _plt().close(fig)
    return path


def _rows(table: pl.DataFrame, e: float) -> pl.DataFrame:
    return table.filter((pl.col("restitution") == e) & (pl.col("frame") == "rotating")).sort("n_balls")


def fig2_slip(table: pl.DataFrame, path: Path) -> Path:
    """Fig 2: slip factor f_s vs filling fraction n_v, e = 0.5 (closed) and 0.3 (open)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for e, style in (
        (0.5, dict(marker="o", color="k")),
        (0.3, dict(marker="o", mfc="none", color="k", ls="--")),
    ):
        t = _rows(table, e)
        if t.height:
            ax.errorbar(
                t["filling_fraction"],
                t["slip_factor"],
                yerr=t["slip_factor_stderr"].fill_nan(0),
                capsize=2,
                label=f"e = {e}",
                **style,
            )
    ax.set_xlabel("filling fraction $n_v$ (–)")
    ax.set_ylabel("slip factor $f_s$ (–)")
    ax.set_ylim(-0.05, 1.05)
    ax.legend()
    ax.set_title("Fig 2: slip factor")
    return _save(fig, path)


def fig4_energy(table: pl.DataFrame, path: Path) -> Path:
    """Fig 4: normal, tangential and total energy dissipated per revolution vs n_v."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    colors = {"energy_normal": "tab:blue", "energy_tangential": "tab:orange", "energy_total": "k"}
    names = {"energy_normal": "normal", "energy_tangential": "tangential", "energy_total": "total"}
    for e, filled in ((0.5, True), (0.3, False)):
        t = _rows(table, e)
        if not t.height:
            continue
        for col, c in colors.items():
            ax.errorbar(
                t["filling_fraction"],
                t[col] * 1e3,
                yerr=t[f"{col}_stderr"].fill_nan(0) * 1e3,
                marker="o",
                color=c,
                mfc=c if filled else "none",
                ls="-" if filled else "--",
                capsize=2,
                label=f"{names[col]}, e = {e}",
            )
    ax.set_xlabel("filling fraction $n_v$ (–)")
    ax.set_ylabel("energy dissipated per revolution (mJ)")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("Fig 4: energy dissipation")
    return _save(fig, path)


def _map_grid(
    sweep: Any, key: str, fillings: Sequence[int], title: str, path: Path, e: float = 0.5, unit: str = ""
) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(1, len(fillings), figsize=(3.9 * len(fillings), 3.4), layout="constrained")
    axes = np.atleast_1d(axes)
    for ax, n in zip(axes, fillings):
        m = sweep.maps.get((n, e, "rotating"))
        if m is None:
            ax.set_axis_off()
            continue
        data = np.asarray(m[key], dtype=float)
        hw = m["half_width"] * 1e3
        im = ax.imshow(
            np.where(data > 0, data, np.nan), origin="lower", extent=(-hw, hw, -hw, hw), cmap="viridis"
        )
        ax.add_patch(plt.Circle((0, 0), hw, fill=False, color="0.4", lw=0.8))
        nv = sweep.condition(n, e)["filling_fraction"]
        ax.set_title(f"$n_v$ = {nv:.2f}")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        fig.colorbar(im, ax=ax, shrink=0.75, label=unit)
    fig.suptitle(title)
    return _save(fig, path)


def fig3_impact_maps(sweep: Any, path: Path, fillings: Sequence[int] = PAPER_FILLINGS) -> Path:
    """Fig 3: 41×41 maps of impact count by impact point."""
    return _map_grid(sweep, "count", fillings, "Fig 3: impacts per cell", path, unit="impacts")


def fig5_energy_maps(
    sweep: Any, path_normal: Path, path_tangential: Path, fillings: Sequence[int] = PAPER_FILLINGS
) -> tuple[Path, Path]:
    """Fig 5: 41×41 maps of normal and tangential energy dissipated by impact point."""
    a = _map_grid(sweep, "e_normal", fillings, "Fig 5: normal energy per cell", path_normal, unit="J")
    b = _map_grid(
        sweep, "e_tangential", fillings, "Fig 5: tangential energy per cell", path_tangential, unit="J"
    )
    return a, b


def fig6_histograms(
    sweep: Any, path: Path, fillings: Sequence[int] = PAPER_FILLINGS, e: float = 0.5, max_mj: int = 30
) -> Path:
    """Fig 6: impacts per revolution vs energy dissipated per impact, 1 mJ bins."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True, layout="constrained")
    for n in fillings:
        h = sweep.histograms.get((n, e, "rotating"))
        if h is None:
            continue
        row = sweep.condition(n, e)
        revs = max(row["revolutions"], 1)
        width = h["bin_width"] * 1e3
        for ax, key in zip(axes, ("normal", "tangential")):
            counts = np.asarray(h[key], dtype=float)[:max_mj] / revs
            centres = (np.arange(counts.size) + 0.5) * width
            ax.semilogy(
                centres,
                np.where(counts > 0, counts, np.nan),
                marker="o",
                ms=3,
                label=f"$n_v$ = {row['filling_fraction']:.2f}",
            )
    for ax, key in zip(axes, ("normal", "tangential")):
        ax.set_xlabel(f"{key} energy per impact (mJ, 1 mJ bins)")
        ax.legend(fontsize=8)
    axes[0].set_ylabel("impacts per revolution")
    fig.suptitle("Fig 6: impact frequency vs energy per impact")
    return _save(fig, path)


def trajectories(
    sweep: Any, path: Path, fillings: Sequence[int] = (3, 8, 16), e: float = 0.5, revolutions: float = 1.0
) -> Path:
    """Strobe image of one revolution of ball centres (vial frame) for a rolling, a tumbling
    and an over-filled charge; colour is time within the revolution."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(fillings), figsize=(4.0 * len(fillings), 3.6), layout="constrained")
    axes = np.atleast_1d(axes)
    for ax, n in zip(axes, fillings):
        tr = sweep.trajectories.get((n, e, "rotating"))
        ax.set_aspect("equal")
        if tr is None or tr.height == 0:
            ax.set_axis_off()
            continue
        row = sweep.condition(n, e)
        period = row["period"]
        t_end = tr["time"].max()
        seg = tr.filter(pl.col("time") >= t_end - revolutions * period)
        t0 = seg["time"].min()
        sc = ax.scatter(seg["x"] * 1e3, seg["y"] * 1e3, c=(seg["time"] - t0) / period, s=1.5, cmap="plasma")
        ax.add_patch(plt.Circle((0, 0), 32, fill=False, color="0.3", lw=1))
        ax.set_xlim(-33, 33)
        ax.set_ylim(-33, 33)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        kind = (
            "rolling"
            if row["slip_factor"] > 0.9
            else "over-filled"
            if row["filling_fraction"] > 0.75
            else "tumbling"
        )
        ax.set_title(f"N = {n} ($n_v$ = {row['filling_fraction']:.2f}), {kind}")
        fig.colorbar(sc, ax=ax, shrink=0.7, label="time (revolutions)")
    fig.suptitle("Ball centres over one vial revolution (vial frame; mill axis towards −x)")
    return _save(fig, path)
