"""The command line on the user's own data: `pmill template`, `compare`, `diagnose`,
`calibrate` with `--mill MILL.toml` and `--json`, and their exit codes.

Each command runs in this process through :func:`pmill_rs.cli.main` (what ``python -m
pmill_rs`` calls; ``test_cli.py`` runs that entry point in subprocesses), with its own
stdout and stderr and an empty run cache, as a fresh process would have."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
from pathlib import Path

import polars as pl
import pytest

import pmill_rs
from pmill_rs import measurements, predictions
from pmill_rs.cli import main

SHORT = ("--revolutions", "2", "--warmup", "1", "--no-progress")


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    """``pmill ARGS``: its exit code, stdout and stderr."""
    out, err = io.StringIO(), io.StringIO()
    predictions.clear_cache()  # nothing carried over from an earlier command
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as e:  # argparse's own errors
            code = e.code if isinstance(e.code, int) else 2
    return subprocess.CompletedProcess(["pmill", *args], code, out.getvalue(), err.getvalue())


def test_template_reads_back_and_two_filled_rows_compare(tmp_path: Path) -> None:
    p = _cli("template")
    assert p.returncode == 0, p.stderr
    t = tmp_path / "t.csv"
    t.write_text(p.stdout)
    table = measurements.load(t)
    assert set(table["observable"]) == set(measurements.OBSERVABLES)  # one example row each
    # Keep the comment block and header, fill two rows as a user would.
    lines = p.stdout.splitlines()
    head = [ln for ln in lines if ln.startswith("#")] + [next(ln for ln in lines if ln.startswith("row,"))]
    rows = [ln for ln in lines if ln.startswith(("1,restitution", "4,slip_factor"))]
    assert len(rows) == 2
    t.write_text("\n".join(head + rows) + "\n")
    p = _cli("compare", str(t), "--json", *SHORT)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert {r["observable"] for r in out["by_observable"]} >= {"restitution", "slip_factor"}
    assert out["dof"] >= 1 and out["chi2"] >= 0.0


def _drop_table(path: Path) -> Path:
    # Drop tests of a mill whose wall dashpot is 1.3e9 (a D1-like hidden effect), 1 % noise free.
    m = pmill_rs.Model.paper().with_effect("wall_damping", normal_damping=1.3e9)
    rows = [
        {
            "row": k,
            "observable": "restitution",
            "impact_speed": v,
            "surface": "wall",
            "value": pmill_rs.drop_test(m, v).restitution,
            "sigma": 0.01,
            "unit": "-",
        }
        for k, v in enumerate((0.75, 1.5, 3.0), start=1)
    ]
    pl.DataFrame(rows).write_csv(path)
    return path


def test_diagnose_json_and_the_p5_mill_file_equals_the_default(tmp_path: Path) -> None:
    table = _drop_table(tmp_path / "drops.csv")
    default = _cli("diagnose", str(table), "--json", *SHORT)
    assert default.returncode == 0, default.stderr
    d = json.loads(default.stdout)
    assert isinstance(d["verdict"], str) and d["claimed"], d["verdict"]
    assert d["claimed"][0]["effect"] in ("wall_damping", "normal_damping")
    mill = tmp_path / "p5.toml"
    pmill_rs.Model.paper().to_toml(mill)
    with_mill = _cli("diagnose", str(table), "--json", "--mill", str(mill), *SHORT)
    assert with_mill.returncode == 0, with_mill.stderr
    a, b = json.loads(with_mill.stdout), d
    for k in ("verdict", "claimed", "ranking", "probabilities"):
        assert a[k] == b[k], k


def test_calibrate_json(tmp_path: Path) -> None:
    table = _drop_table(tmp_path / "drops.csv")
    p = _cli("calibrate", str(table), "--param", "wall_damping.normal_damping", "--json", *SHORT)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["params"]["wall_damping.normal_damping"] == pytest.approx(1.3e9, rel=0.02)
    assert out["chi2_after"] < out["chi2_before"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("compare", "missing.csv"), "does not exist"),
        (("diagnose", "TABLE", "--mill", "BADMILL"), "balls.count"),
        (("diagnose", "TABLE", "--max-effects", "0"), "max_effects"),
        (("calibrate", "TABLE", "--param", "colour"), "colour"),
    ],
)
def test_bad_input_exits_2_naming_the_problem(tmp_path: Path, args: tuple[str, ...], needle: str) -> None:
    table = _drop_table(tmp_path / "drops.csv")
    bad = tmp_path / "bad.toml"
    bad.write_text("[balls]\ncount = -1\n")
    argv = [str(table) if a == "TABLE" else str(bad) if a == "BADMILL" else a for a in args]
    p = _cli(*argv, *SHORT)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert needle in p.stderr and p.stderr.count("\n") == 1, p.stderr
    if "BADMILL" in args:
        assert "line 2" in p.stderr


def test_animate_writes_a_gif_with_one_frame_per_sample(tmp_path: Path) -> None:
    from PIL import Image

    from pmill_rs import animate

    m = pmill_rs.Model.paper(8, 0.5)
    tr, ev, frame_dt = animate.frames(m, seconds=0.04, warmup=2, fps=10, slow_motion=10)
    assert frame_dt == pytest.approx(0.01, rel=1e-9)
    assert tr["frame"].n_unique() == 4 and tr.height == 4 * 8
    assert ev.height > 0 and ev["frame"].min() >= 0 and ev["frame"].max() <= 3  # the charge collides
    out = tmp_path / "c.gif"
    p = _cli(
        "animate", "--out", str(out), "--seconds", "0.04", "--warmup", "2", "--fps", "10", "--slow", "10"
    )
    assert p.returncode == 0, p.stderr
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 4
    bad = _cli("animate", "--out", str(tmp_path / "c.avi"))
    assert bad.returncode == 2 and ".gif or .mp4" in bad.stderr
