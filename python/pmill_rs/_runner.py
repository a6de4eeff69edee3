"""Stepping a simulation in chunks from a worker thread of a pool (study, comparison).

The engine releases the GIL while it steps; chunks of 20 000 steps (20 ms of mill time)
keep a shared progress counter moving and let a stop request (Ctrl-C in the main thread,
or a failure in another worker) end the worker within a fraction of a second.
"""

from __future__ import annotations

import threading
from typing import Any, Callable

#: Steps per chunk.
CHUNK = 20_000


def advance(
    sim: Any,
    steps: int,
    *,
    counter: list[int],
    lock: threading.Lock,
    stop: threading.Event,
    stopped: type[BaseException] = KeyboardInterrupt,
    after_chunk: Callable[[], None] | None = None,
) -> None:
    """Run ``sim`` for ``steps`` steps, adding each chunk to ``counter[0]`` under ``lock``,
    calling ``after_chunk`` after each, and raising ``stopped`` once ``stop`` is set."""
    done = 0
    while done < steps:
        if stop.is_set():
            raise stopped
        n = min(CHUNK, steps - done)
        sim.run(n)
        done += n
        with lock:
            counter[0] += n
        if after_chunk is not None:
            after_chunk()
