"""Stepping simulations in chunks on a pool of worker threads (study, comparison).

The engine releases the GIL while it steps; chunks of 20 000 steps (20 ms of mill time)
keep a shared progress counter moving and let a stop request (Ctrl-C in the main thread,
or a failure in another worker) end the worker within a fraction of a second.
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable, Hashable, TypeVar

from ._progress import Progress

K = TypeVar("K", bound=Hashable)
R = TypeVar("R")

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


@dataclass
class Shared:
    """What every job of :func:`run_pool` shares: the steps counter behind the progress bar
    (``counter[0]``, under ``lock``) and the stop request (set on Ctrl-C or a failure)."""

    counter: list[int] = field(default_factory=lambda: [0])
    lock: threading.Lock = field(default_factory=threading.Lock)
    stop: threading.Event = field(default_factory=threading.Event)


def run_pool(jobs: dict[K, Callable[[Shared], R]], *, workers: int, total_steps: int, steps_per_rev: float, progress: bool | None, poll: float = 0.02) -> dict[K, R]:
    """Run every job on ``workers`` threads, in the order given (put the longest first, so
    the workers finish together), with one progress bar over ``total_steps``. A job steps
    its simulations with :func:`advance` on the :class:`Shared` it is given. Ctrl-C or a
    job's exception sets the stop request, cancels what has not started, and is re-raised
    once the running jobs have seen it (within one chunk). Returns each job's result by
    key."""
    shared = Shared()
    bar = Progress(progress, total_steps, steps_per_rev)
    done: dict[K, R] = {}
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = {key: pool.submit(job, shared) for key, job in jobs.items()}
        try:
            pending = set(futures)
            while pending:
                for key in list(pending):
                    fut = futures[key]
                    if fut.done():
                        done[key] = fut.result()
                        pending.discard(key)
                bar.update(shared.counter[0])
                if pending:
                    time.sleep(poll)
        except BaseException:
            shared.stop.set()
            for fut in futures.values():
                fut.cancel()
            raise
        finally:
            bar.update(shared.counter[0], force=True)
            bar.close()
    return done
