"""Stepping simulations in chunks on a pool of worker threads (study, comparison).

The engine releases the GIL while it steps; chunks of 20 000 steps (20 ms of mill time)
keep a shared progress counter moving and let a stop request (Ctrl-C in the main thread,
or a failure in another worker) end the worker within a fraction of a second.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import inspect
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable, Hashable, Iterator, TypeVar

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


#: The Dask client the pools of this context send their jobs to (None: local threads).
_CLIENT: contextvars.ContextVar[Any] = contextvars.ContextVar("pmill_rs_client", default=None)


@contextlib.contextmanager
def using_client(client: Any) -> Iterator[None]:
    """Within the block, every :func:`run_pool` sends its jobs to ``client`` (a
    ``dask.distributed.Client``; None keeps local threads)."""
    if client is not None and not all(hasattr(client, a) for a in ("submit", "gather", "cancel")):
        from .errors import invalid

        raise invalid("client", type(client).__name__, "must be a dask.distributed.Client (or None for local threads)")
    token = _CLIENT.set(client)
    try:
        yield
    finally:
        _CLIENT.reset(token)


F = TypeVar("F", bound=Callable[..., Any])


def accepts_client(fn: F) -> F:
    """Give ``fn`` a keyword ``client=None``: a ``dask.distributed.Client`` that its pools
    send their runs to (one condition per task), or None for local threads."""

    @functools.wraps(fn)
    def wrapper(*args: Any, client: Any = None, **kwargs: Any) -> Any:
        if client is None:  # inside another call's client, keep it
            return fn(*args, **kwargs)
        with using_client(client):
            return fn(*args, **kwargs)

    sig = inspect.signature(fn)
    params = list(sig.parameters.values())
    at = next((i for i, p in enumerate(params) if p.kind is inspect.Parameter.VAR_KEYWORD), len(params))
    params.insert(at, inspect.Parameter("client", inspect.Parameter.KEYWORD_ONLY, default=None, annotation="Any"))
    wrapper.__signature__ = sig.replace(parameters=params)  # type: ignore[attr-defined]
    wrapper.__doc__ = (fn.__doc__ or "") + "\n\n    ``client``: a ``dask.distributed.Client`` to run the simulations on, one condition per task\n    (``pip install 'pmill_rs[dask]'``); the numbers are those of a local run, bit for bit."
    return wrapper  # type: ignore[return-value]


def _on_worker(job: Callable[[Shared], R]) -> R:
    # On a Dask worker: a job of its own, with its own counter and stop request.
    return job(Shared())


def _run_on_client(client: Any, jobs: dict[K, Callable[[Shared], R]], bar: Progress, weights: dict[K, float], poll: float) -> dict[K, R]:
    futures = {key: client.submit(_on_worker, job, pure=False) for key, job in jobs.items()}
    done: dict[K, R] = {}
    steps = 0.0
    try:
        pending = dict(futures)
        while pending:
            for key in [k for k, f in pending.items() if f.done()]:
                done[key] = pending.pop(key).result()
                steps += weights[key]
            bar.update(int(steps))
            if pending:
                time.sleep(poll)
    except BaseException:
        client.cancel(list(futures.values()))
        raise
    finally:
        bar.update(int(steps), force=True)
        bar.close()
    return done


def run_pool(jobs: dict[K, Callable[[Shared], R]], *, workers: int, total_steps: int, steps_per_rev: float, progress: bool | None, poll: float = 0.02, weights: dict[K, float] | None = None) -> dict[K, R]:
    """Run every job on ``workers`` threads, in the order given (put the longest first, so
    the workers finish together), with one progress bar over ``total_steps``. A job steps
    its simulations with :func:`advance` on the :class:`Shared` it is given. Ctrl-C or a
    job's exception sets the stop request, cancels what has not started, and is re-raised
    once the running jobs have seen it (within one chunk). Returns each job's result by
    key.

    Inside :func:`using_client`, the jobs go to the Dask cluster instead, one task each
    (``workers`` is then the cluster's business); the bar moves as tasks finish, by their
    ``weights`` (steps; default equal shares). The engine is deterministic, so the results
    are the same bit for bit as on local threads."""
    client = _CLIENT.get()
    if client is not None:
        w = weights or {k: total_steps / max(len(jobs), 1) for k in jobs}
        return _run_on_client(client, jobs, Progress(progress, total_steps, steps_per_rev), w, poll)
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
