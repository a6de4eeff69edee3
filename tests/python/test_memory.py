"""Bounded memory: a stream's peak memory does not grow with the run's length (only
``keep_events=True`` keeps events, about 150 MB per million). Each run is measured in a
process of its own (peak RSS, ``ru_maxrss``).

The 2000-revolution case is marked slow (≈ 1 min on 2 cores)::

    python -m pytest -m slow tests/python/test_memory.py
"""

from __future__ import annotations

import subprocess
import sys

import pytest

SCRIPT = """
import os, resource, sys
import pmill_rs
def resident():  # bytes resident now
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
revs, keep = float(sys.argv[1]), sys.argv[2] == "keep"
m = pmill_rs.Model.paper(8, 0.5, dt="auto")
# Imports and first allocations before the baseline is read.
pmill_rs.simulate(m, revolutions=1, warmup=0, progress=False, keep_events=True)
before = resident()
n = 0
if keep:
    run = pmill_rs.simulate(m, revolutions=revs, warmup=1, progress=False, keep_events=True)
    n = run.events.height
else:
    for batch in pmill_rs.stream(m, revs, 1, progress=False):
        n += batch.num_rows
print(n, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024, resident() - before)
"""


def _run(revolutions: float, keep: bool = False) -> tuple[int, int, int]:
    """(events, peak RSS, resident growth over the run) in bytes, in a fresh process."""
    p = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(revolutions), "keep" if keep else "stream"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    events, peak, grown = p.stdout.split()
    return int(events), int(peak), int(grown)


def _peak(revolutions: float, keep: bool = False) -> tuple[int, int]:
    n, peak, _ = _run(revolutions, keep)
    return n, peak


def _check(long_revs: float) -> None:
    n_short, short = _peak(50)
    n_long, long = _peak(long_revs)
    assert n_long > 8 * n_short  # the long run streams many more events ...
    assert long <= 1.10 * short, (short, long)  # ... in the same memory


def test_stream_memory_does_not_grow_with_the_run() -> None:
    _check(500)


@pytest.mark.slow
def test_a_2000_revolution_stream_peaks_as_a_50_revolution_one() -> None:
    _check(2000)


def test_kept_events_cost_their_size() -> None:
    # Resident memory held by the kept events (the peak may sit at the imports instead).
    # 200 revolutions (90 000 events) give the same bytes per event as 400 (190 and 198).
    n, _, grown = _run(200, keep=True)
    per_event = grown / n
    assert 50 <= per_event <= 400, per_event  # bytes per kept event (README: ~150 MB per million)
