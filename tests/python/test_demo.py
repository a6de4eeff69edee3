"""``pmill demo``: bundled data, the subcommand, and a short run of the whole loop."""

from __future__ import annotations

import polars as pl

from pmill_rs import cli, demo


def test_bundled_measurements_load() -> None:
    m = demo.load()
    assert m.height >= 40
    assert set(m["observable"]) >= {"restitution", "contact_duration", "slip_factor", "power_total"}
    assert m.filter(pl.col("n_balls").is_not_null())["n_balls"].n_unique() == 4


def test_parser_has_demo() -> None:
    a = cli._parser().parse_args(["demo", "--out", "x", "--revolutions", "4"])
    assert a.command == "demo" and a.revolutions == 4


def test_short_demo_writes_a_report(tmp_path) -> None:
    lines: list[str] = []
    r = demo.run(tmp_path / "demo", revolutions=3, warmup=1, progress=False, echo=lines.append)
    assert r.report.exists() and (tmp_path / "demo" / "baseline" / "report.md").exists()
    assert (tmp_path / "demo" / "figures" / "error_history.png").exists()
    text = "\n".join(lines)
    assert "χ²/dof" in text and "verdict" in text
    # The hidden wall damping shows in the drop tests even in so short a run.
    assert r.diagnosis.rank_of("wall_damping") == 1
    assert r.baseline.chi2_dof > 10
