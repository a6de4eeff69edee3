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
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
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
