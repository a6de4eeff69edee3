"""Ctrl-C: a long run answers SIGINT with KeyboardInterrupt within a second or two."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_sigint_raises_keyboard_interrupt() -> None:
    code = "import pmill_rs; pmill_rs.simulate(revolutions=1000, progress=False)"
    p = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        time.sleep(2.0)
        assert p.poll() is None, "the run ended before the signal"
        t0 = time.perf_counter()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=2.0)
        waited = time.perf_counter() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode != 0
    assert "KeyboardInterrupt" in err, err
    assert "PanicException" not in err
    assert waited < 2.0


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_reproduce_interrupted_half_way_resumes_to_the_same_numbers(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # `pmill reproduce` on 8 conditions; Ctrl-C once half of them are finished; the rerun
    # reuses those (OUT/cache) and writes the same sweep.csv as a clean run.
    import polars as pl

    args = ["--balls", "3", "4", "5", "6", "--revolutions", "20", "--warmup", "1", "--no-progress"]
    cmd = [sys.executable, "-m", "pmill_rs", "reproduce", *args]
    out = tmp_path / "interrupted"
    p = subprocess.Popen([*cmd, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.perf_counter() + 120
        while (
            time.perf_counter() < deadline
            and len(list((out / "cache").glob("*/meta.json"))) < 4
            and p.poll() is None
        ):
            time.sleep(0.05)
        assert p.poll() is None, "the study ended before the signal"
        kept = len(list((out / "cache").glob("*/meta.json")))
        t0 = time.perf_counter()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=5.0)
        waited = time.perf_counter() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 130 and "interrupted" in err, err
    assert waited < 1.5, waited
    assert 4 <= kept < 8
    resumed = subprocess.run([*cmd, "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    clean = subprocess.run(
        [*cmd, "--out", str(tmp_path / "clean"), "--fresh"], capture_output=True, text=True, timeout=300
    )
    assert clean.returncode == 0, clean.stderr
    a, b = (pl.read_csv(d / "sweep.csv") for d in (out, tmp_path / "clean"))
    same = [c for c in a.columns if "wall" not in c]
    assert a.select(same).equals(b.select(same))
    assert not (tmp_path / "clean" / "cache").exists()
