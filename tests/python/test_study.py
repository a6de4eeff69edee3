"""The paper's study as a feature: sweep bookkeeping, the claims rules, and `pmill reproduce`."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import polars as pl
import pytest

import pmill_rs
from pmill_rs.study import NOT_REPRODUCED, PARTLY, REPRODUCED, claims, frame_agreement, peak_location, sweep


def _synthetic(normal_peak: float = 0.63, tangential_peak: float = 0.37, slope: float = -1.2) -> pl.DataFrame:
    """A sweep table built to satisfy (or, with other peaks, violate) the paper's claims."""
    rows = []
    for e, shift in ((0.5, 0.0), (0.3, 1.0)):
        for n in range(3, 17):
            nv = n / 19
            fs = 1.0 if n <= 4 else min(0.85, max(0.0, 1.15 + slope * nv - 0.05 * shift))
            en = 0.0 if n <= 4 else 0.35 * np.exp(-(((nv - normal_peak) / 0.2) ** 2)) + 0.02 * shift
            et = 0.32 * np.exp(-(((nv - tangential_peak) / 0.25) ** 2)) - 0.01 * shift
            rows.append(
                {
                    "n_balls": n,
                    "filling_fraction": nv,
                    "restitution": e,
                    "frame": "rotating",
                    "slip_factor": fs,
                    "slip_factor_stderr": 0.01,
                    "energy_normal": en,
                    "energy_normal_stderr": 0.003,
                    "energy_tangential": et,
                    "energy_tangential_stderr": 0.003,
                    "energy_total": en + et,
                    "energy_total_stderr": 0.004,
                    "impacts_per_rev": 100.0 * n,
                    "impacts_per_rev_stderr": 1.0,
                    "normal_energy_mean": 1e-3 / nv,
                    "normal_energy_p99": 1e-2 / n,
                    "shoulder_angle": 80 + 100 * nv,
                    "toe_angle": 60 * nv,
                }
            )
    return pl.DataFrame(rows)


def _verdicts(table: pl.DataFrame) -> dict[str, str]:
    return {c.id: c.verdict for c in claims(table)}


def test_claims_rules_pass_a_table_built_to_satisfy_them() -> None:
    v = _verdicts(_synthetic())
    assert v["C1"] == REPRODUCED
    assert v["C3"] == REPRODUCED
    assert v["C4"] == REPRODUCED
    assert v["C5"] == REPRODUCED
    assert v["C9"] == REPRODUCED
    assert v["C10"] == REPRODUCED


def test_claims_rules_fail_a_table_built_to_violate_them() -> None:
    # Normal energy peaking at the lowest tumbling filling violates C4.
    v = _verdicts(_synthetic(normal_peak=0.26))
    assert v["C4"] == NOT_REPRODUCED
    # Slip rising with filling violates C3.
    v = _verdicts(_synthetic(slope=+0.5))
    assert v["C3"] == NOT_REPRODUCED
    # A peak two balls off is only partly reproduced.
    v = _verdicts(_synthetic(normal_peak=0.63 + 2.5 / 19))
    assert v["C4"] in (PARTLY, NOT_REPRODUCED)


def test_peak_location_uncertainty() -> None:
    nv = np.arange(3, 17) / 19
    y = -((nv - 0.5) ** 2)
    at, sd = peak_location(nv, y, np.zeros_like(y))
    assert abs(at - 8 / 19) < 1e-12 or abs(at - 10 / 19) < 1e-12 or abs(at - 9 / 19) < 1e-12
    assert sd == 0.0
    _, sd_noisy = peak_location(nv, y, np.full_like(y, 0.05))
    assert sd_noisy > 0.0


def test_sweep_rows_maps_and_scaling() -> None:
    s = sweep(n_balls=[3, 6], restitution=(0.5,), revolutions=2, warmup=1, progress=False)
    assert s.table.height == 2
    for n in (3, 6):
        row = s.condition(n, 0.5)
        m = s.maps[(n, 0.5, "rotating")]
        h = s.histograms[(n, 0.5, "rotating")]
        # Maps hold every counted impact; histograms bin every impact once, normal and tangential.
        assert m["count"].sum() == row["impacts"]
        assert h["normal"].sum() == row["impacts"] == h["tangential"].sum()
        # Per-revolution figures scale with the revolution period.
        assert row["power_total"] == pytest.approx(row["energy_total"] / row["period"], rel=1e-9)
        assert row["revolutions"] == 2
        assert 0.0 <= row["slip_factor"] <= 1.0
        # Slip factor from departures (Eqn 3).
        assert row["slip_factor"] == pytest.approx(1 - row["departures"] / (n * row["revolutions"]))
    assert s.departures[(6, 0.5, "rotating")].height == s.condition(6, 0.5)["departures"]


def test_lab_frame_agrees_with_rotating_frame_on_short_runs() -> None:
    rot = sweep(n_balls=[6], restitution=(0.5,), revolutions=6, warmup=2, progress=False)
    lab = sweep(n_balls=[6], restitution=(0.5,), revolutions=6, warmup=2, frames=("lab",), progress=False)
    table = pl.concat([rot.table, lab.table], how="diagonal_relaxed")
    agreement = frame_agreement(table)
    assert set(agreement["figure"]) == {"slip_factor", "power_total", "power_input", "impacts_per_rev"}
    # Chaotic runs decorrelate, so agreement is statistical: within 4 combined standard errors.
    assert agreement["z"].abs().max() < 4.0, agreement


def test_reproduce_quick_end_to_end(tmp_path) -> None:
    out = tmp_path / "repro"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "pmill_rs",
            "reproduce",
            "--quick",
            "--revolutions",
            "2",
            "--warmup",
            "1",
            "--balls",
            "3",
            "5",
            "8",
            "12",
            "--out",
            str(out),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    for name in (
        "claims.md",
        "sweep.parquet",
        "sweep.csv",
        "fig2_slip.png",
        "fig3_impact_maps.png",
        "fig4_energy.png",
        "fig5_normal_energy_maps.png",
        "fig6_histograms.png",
        "trajectories.png",
    ):
        assert (out / name).exists(), name
    text = (out / "claims.md").read_text()
    for cid in ("C1", "C4", "C10"):
        assert f"| {cid} |" in text
    assert "n_v = 0.42" in text
    table = pl.read_parquet(out / "sweep.parquet")
    assert set(table["restitution"]) == {0.5, 0.3}
    assert "lab" in set(table["frame"])


def test_sweep_bad_arguments() -> None:
    with pytest.raises(pmill_rs.InvalidParameterError, match="restitution"):
        sweep(restitution=(0.4,), revolutions=1, progress=False)
    with pytest.raises(pmill_rs.InvalidParameterError, match="n_balls"):
        sweep(n_balls=[20], revolutions=1, progress=False)
    with pytest.raises(pmill_rs.InvalidParameterError, match="revolutions"):
        sweep(n_balls=[3], revolutions=0, progress=False)


def test_findings_explain_only_what_did_not_reproduce() -> None:
    """The report's "what the claims show" section: empty for a table that satisfies every
    claim it tests; for a table whose normal energy peaks at 0.79 on a plateau, a C4 entry
    quoting the plateau's range from the table."""
    from pmill_rs.reproduce import _findings

    def with_events(t: pl.DataFrame) -> pl.DataFrame:
        return t.with_columns(pl.col("energy_tangential").alias("energy_tangential_events"))

    good = with_events(_synthetic())
    assert not [f for f in _findings(good, claims(good)) if f.startswith("- **C4**")]
    # A broad plateau of normal energy whose top is at the wrong filling.
    bad = with_events(_synthetic(normal_peak=0.79))
    cs = {c.id: c for c in claims(bad)}
    assert cs["C4"].verdict != REPRODUCED
    c4 = [f for f in _findings(bad, list(cs.values())) if f.startswith("- **C4**")]
    assert len(c4) == 1 and "flat within 5 %" in c4[0]
    nv = bad.filter((pl.col("restitution") == 0.5) & (pl.col("slip_factor") < 0.9))
    top = nv.sort("energy_normal", descending=True).row(0, named=True)
    assert f"at n_v = {top['filling_fraction']:.2f}" in c4[0]
