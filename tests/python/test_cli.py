"""The command line: `pmill run`, `pmill drop-test`, errors as one line with exit code 2."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import polars as pl
import pytest

from pmill_rs.cli import main


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pmill_rs", *args], capture_output=True, text=True, timeout=120
    )


def test_run_json() -> None:
    p = _cli("run", "--revolutions", "1", "--warmup", "0", "--balls", "4", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert "slip_factor" in out["summary"]
    assert out["summary"]["revolutions"] == 1 and out["summary"]["n_balls"] == 4
    assert out["units"]["power_total"] == "W"
    assert out["model"]["n_balls"] == 4


def test_pmill_script_is_installed() -> None:
    # pip puts the console script beside this interpreter's own scripts, whatever PATH says.
    exe = shutil.which("pmill", path=sysconfig.get_path("scripts")) or shutil.which("pmill")
    assert exe is not None, (
        f"no pmill script in {sysconfig.get_path('scripts')} or on PATH: is the package installed?"
    )
    p = subprocess.run([exe, "drop-test", "--json"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["restitution"] == pytest.approx(0.506, abs=0.003)


def test_run_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--revolutions", "1", "--warmup", "0", "--balls", "3", "--no-progress"]) == 0
    out = capsys.readouterr().out
    for word in ("slip_factor", "energy_normal", "J/rev", "power_total", "W", "3 balls"):
        assert word in out


@pytest.mark.parametrize(
    ("args", "word"),
    [
        (["run", "--balls", "50"], "n_balls"),
        (["run", "--dt", "1e-3"], "dt"),
        (["run", "--frame", "inertial"], "frame"),
        (["run", "--restitution", "0.4"], "restitution"),
        (["run", "--revolutions", "-1"], "revolutions"),
        (["run", "--events", "out.txt", "--revolutions", "1"], "events"),
        (["drop-test", "--surface", "floor"], "surface"),
        (["drop-test", "--speed", "0"], "impact_speed"),
    ],
)
def test_errors_are_one_line_exit_2(args: list[str], word: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(args) == 2
    err = capsys.readouterr().err
    assert word in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_balls_50_in_a_subprocess() -> None:
    p = _cli("run", "--balls", "50")
    assert p.returncode == 2
    assert "n_balls" in p.stderr and "19" in p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_events_file(tmp_path: Path, suffix: str, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / f"events{suffix}"
    assert (
        main(["run", "--revolutions", "1", "--warmup", "0", "--balls", "4", "--events", str(path), "--json"])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    df = pl.read_csv(path) if suffix == ".csv" else pl.read_parquet(path)
    assert df.height == out["events_written"] > 0
    assert "e_normal" in df.columns and "ball_j" in df.columns
    assert df.height == round(out["summary"]["impacts_per_rev"])


def test_drop_test_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["drop-test", "--speed", "2", "--surface", "ball", "--restitution", "0.3"]) == 0
    out = capsys.readouterr().out
    assert "restitution" in out and "0.308" in out and "contact_duration" in out


def test_tracks_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from pmill_rs import Model, synthetic

    m = Model.paper(n_balls=8)
    tr = synthetic.trajectory(
        m,
        lambda mm: mm.with_expression("drag", fx="-c*mass*ux", fy="-c*mass*uy", c=5.0),
        revolutions=0.2 / m.revolution_period,
        warmup=3,
        position_noise=20e-6,
        seed=3,
        spin=True,
    )
    f = tmp_path / "tracks.parquet"
    tr.write_parquet(f)
    assert main(["tracks", str(f), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["terms"]) == {"u"}
    assert out["terms"]["u"]["coefficient"] == pytest.approx(-5.0, rel=0.1)
    assert out["speed_ratio"][0] == pytest.approx(-1.25, rel=0.005)
    assert main(["tracks", str(f), "--out", str(tmp_path / "rep")]) == 0
    assert "weak track regression" in capsys.readouterr().out
    page = (tmp_path / "rep" / "tracks.html").read_text()
    assert "<pre>" in page and "weak track regression" in page
    assert "u" in pl.read_csv(tmp_path / "rep" / "terms.csv")["term"].to_list()
    assert main(["tracks", str(tmp_path / "missing.parquet")]) == 2
    assert "does not exist" in capsys.readouterr().err
