"""Stepping simulations in chunks on a pool of worker threads (study, comparison), on a
Dask cluster, and keeping finished conditions on disk.

The engine releases the GIL while it steps; chunks of 20 000 steps (20 ms of mill time)
keep a shared progress counter moving and let a stop request (Ctrl-C in the main thread,
or a failure in another worker) end the worker within a fraction of a second.

Resumable work: inside :func:`using_cache` (``cache_dir=`` of sweeps, comparisons,
calibrations and diagnoses; ``pmill reproduce`` and the commands with ``--out`` use
``OUT/cache``) every finished job is written at once to its own file, named by a hash of
what determines it (the model's every field, effects and expressions, the run settings,
the package version), and a job whose entry exists is read instead of run. An interrupted
or crashed study rerun with the same directory skips what was done and ends with the same
numbers as an uninterrupted one. An entry is a directory of Parquet files (the tables and
arrays) and a ``meta.json`` (the scalars), renamed into place whole.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import hashlib
import importlib
import inspect
import json
import os
import shutil
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Hashable, Iterator, TypeVar

import numpy as np
import polars as pl

from ._core import __version__
from ._progress import Progress
from .errors import invalid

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
        raise invalid(
            "client", type(client).__name__, "must be a dask.distributed.Client (or None for local threads)"
        )
    token = _CLIENT.set(client)
    try:
        yield
    finally:
        _CLIENT.reset(token)


F = TypeVar("F", bound=Callable[..., Any])


def accepts_run_options(fn: F) -> F:
    """Give ``fn`` the keywords ``client=None`` (a ``dask.distributed.Client`` that its
    pools send their runs to, one condition per task; None: local threads) and
    ``cache_dir=None`` (a directory that keeps every finished condition, :func:`using_cache`)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, client: Any = None, cache_dir: Any = None, **kwargs: Any) -> Any:
        # None keeps what an enclosing call set (a diagnosis's comparisons, say).
        with contextlib.ExitStack() as stack:
            if client is not None:
                stack.enter_context(using_client(client))
            if cache_dir is not None:
                stack.enter_context(using_cache(cache_dir))
            return fn(*args, **kwargs)

    sig = inspect.signature(fn)
    params = list(sig.parameters.values())
    at = next((i for i, p in enumerate(params) if p.kind is inspect.Parameter.VAR_KEYWORD), len(params))
    for name in ("cache_dir", "client"):
        params.insert(
            at, inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=None, annotation="Any")
        )
    wrapper.__signature__ = sig.replace(parameters=params)  # type: ignore[attr-defined]
    wrapper.__doc__ = (fn.__doc__ or "") + (
        "\n\n    ``client``: a ``dask.distributed.Client`` to run the simulations on, one condition per task"
        "\n    (``pip install 'pmill_rs[dask]'``); the numbers are those of a local run, bit for bit."
        "\n    ``cache_dir``: keep every finished condition there and reuse it on a rerun (resumable"
        "\n    after Ctrl-C or a crash; see :mod:`pmill_rs._runner`)."
    )
    return wrapper  # type: ignore[return-value]


#: The directory finished jobs are kept in (None: not kept).
_CACHE_DIR: contextvars.ContextVar[Path | None] = contextvars.ContextVar("pmill_rs_cache_dir", default=None)


@contextlib.contextmanager
def using_cache(directory: str | os.PathLike[str] | None) -> Iterator[None]:
    """Within the block, :func:`run_pool` keeps every finished job in ``directory`` and
    reads those already there instead of running them (None: nothing kept)."""
    if directory is None:
        yield
        return
    d = Path(directory)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise invalid("cache_dir", str(d), f"cannot be created: {e.strerror or e}") from None
    token = _CACHE_DIR.set(d)
    try:
        yield
    finally:
        _CACHE_DIR.reset(token)


def cache_name(kind: str, model: Any, **settings: Any) -> str:
    """The text a cached job is named by: its kind, every field of ``model`` (effects and
    expressions included, floats to the bit), the settings and the package version."""
    return json.dumps(
        {"kind": kind, "model": model.to_dict(), "settings": settings, "version": __version__},
        sort_keys=True,
        default=repr,
    )


def _cache_file(directory: Path, name: str) -> Path:
    return directory / hashlib.sha256(name.encode()).hexdigest()[:32]


# A cached result is a directory: ``meta.json`` (the result's type, its scalars, tuples and
# dicts, floats written with the shortest digits that read back to the same bits) and one
# Parquet file per table or array (a polars DataFrame as it is; a numpy array as one
# column ``v`` of its flattened values, its shape and dtype in meta.json).
def _encode(x: Any, path: str, files: dict[str, Any]) -> Any:
    if isinstance(x, pl.DataFrame):
        files[path] = x
        return {"__table__": path}
    if isinstance(x, np.ndarray):
        files[path] = pl.DataFrame({"v": x.ravel()})
        return {"__array__": path, "shape": list(x.shape), "dtype": str(x.dtype)}
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {
            "__dataclass__": f"{type(x).__module__}.{type(x).__qualname__}",
            "fields": {
                f.name: _encode(getattr(x, f.name), f"{path}.{f.name}", files) for f in dataclasses.fields(x)
            },
        }
    if isinstance(x, dict):
        if not all(isinstance(k, str) for k in x):
            raise TypeError("cache: dict keys must be strings")
        return {"__dict__": {k: _encode(v, f"{path}.{k}", files) for k, v in x.items()}}
    if isinstance(x, tuple):
        return {"__tuple__": [_encode(v, f"{path}.{i}", files) for i, v in enumerate(x)]}
    if isinstance(x, list):
        return [_encode(v, f"{path}.{i}", files) for i, v in enumerate(x)]
    if isinstance(x, (bool, int, float, str)) or x is None:
        return x
    if hasattr(x, "item"):  # a numpy scalar
        return x.item()
    raise TypeError(f"cache: cannot store {type(x).__name__}")


def _decode(x: Any, d: Path) -> Any:
    if isinstance(x, list):
        return [_decode(v, d) for v in x]
    if not isinstance(x, dict):
        return x
    if "__table__" in x:
        return pl.read_parquet(d / f"{x['__table__']}.parquet")
    if "__array__" in x:
        v = pl.read_parquet(d / f"{x['__array__']}.parquet")["v"].to_numpy()
        return np.asarray(v, dtype=np.dtype(x["dtype"])).reshape(x["shape"])
    if "__dataclass__" in x:
        module, _, name = x["__dataclass__"].rpartition(".")
        if not module.startswith("pmill_rs."):
            raise TypeError("cache: not a pmill_rs result")
        cls = getattr(importlib.import_module(module), name)
        return cls(**{k: _decode(v, d) for k, v in x["fields"].items()})
    if "__dict__" in x:
        return {k: _decode(v, d) for k, v in x["__dict__"].items()}
    if "__tuple__" in x:
        return tuple(_decode(v, d) for v in x["__tuple__"])
    raise TypeError("cache: unknown entry")


def _read_cached(d: Path) -> Any:
    try:
        meta = json.loads((d / "meta.json").read_text(encoding="utf-8"))
        return _decode(meta["result"], d)
    except Exception:
        return _MISSING  # absent, or unreadable (a crash cannot leave one: entries appear whole): run it


def _write_cached(d: Path, result: Any) -> None:
    files: dict[str, Any] = {}
    meta = {"format": 1, "result": _encode(result, "r", files)}
    tmp = d.with_name(f"{d.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name, table in files.items():
        table.write_parquet(tmp / f"{name}.parquet")
    (tmp / "meta.json").write_text(json.dumps(meta), encoding="utf-8")
    try:
        os.replace(tmp, d)  # the entry appears whole, or not at all
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)  # another worker wrote it first


_MISSING = object()


def _on_worker(job: Callable[[Shared], R]) -> R:
    # On a Dask worker: a job of its own, with its own counter and stop request.
    return job(Shared())


def _collect(
    futures: dict[K, Any],
    on_done: Callable[[K, R], None],
    bar: Progress,
    steps: Callable[[], float],
    abort: Callable[[], None],
    poll: float,
) -> dict[K, R]:
    """Poll ``futures`` (concurrent or Dask: both have ``done`` and ``result``) until all
    are done, handing each result to ``on_done`` as it arrives and moving ``bar`` to
    ``steps()``; on Ctrl-C or a job's exception, ``abort()`` and re-raise."""
    done: dict[K, R] = {}
    try:
        pending = dict(futures)
        while pending:
            for key in [k for k, f in pending.items() if f.done()]:
                done[key] = pending.pop(key).result()
                on_done(key, done[key])
            bar.update(int(steps()))
            if pending:
                time.sleep(poll)
    except BaseException:
        abort()
        raise
    finally:
        bar.update(int(steps()), force=True)
        bar.close()
    return done


def _in_order(done: dict[K, R], order: list[K]) -> dict[K, R]:
    # Completion order depends on thread timing and load; the jobs' order does not.
    return {k: done[k] for k in order}


def run_pool(
    jobs: dict[K, Callable[[Shared], R]],
    *,
    workers: int,
    total_steps: int,
    steps_per_rev: float,
    progress: bool | None,
    poll: float = 0.02,
    weights: dict[K, float] | None = None,
    names: dict[K, str] | None = None,
) -> dict[K, R]:
    """Run every job on ``workers`` threads, in the order given (put the longest first, so
    the workers finish together), with one progress bar over ``total_steps``. A job steps
    its simulations with :func:`advance` on the :class:`Shared` it is given. Ctrl-C or a
    job's exception sets the stop request, cancels what has not started, and is re-raised
    once the running jobs have seen it (within one chunk). Returns each job's result by
    key.

    Inside :func:`using_client`, the jobs go to the Dask cluster instead, one task each
    (``workers`` is then the cluster's business); the bar moves as tasks finish, by their
    ``weights`` (steps; default equal shares). The engine is deterministic, so the results
    are the same bit for bit as on local threads.

    Inside :func:`using_cache`, a job with a name (``names``, see :func:`cache_name`) whose
    file exists is read instead of run, and every other named job is written as soon as it
    finishes.

    The results come back in the order of ``jobs``, whatever order the jobs finished in
    (or were read from the cache), so that a caller that reduces over them does so in a
    fixed order."""
    order = list(jobs)
    w = dict(weights or {k: total_steps / max(len(jobs), 1) for k in jobs})
    cache = _CACHE_DIR.get()
    done: dict[K, R] = {}
    files: dict[K, Path] = {}
    if cache is not None and names:
        files = {k: _cache_file(cache, names[k]) for k in jobs if k in names}
        for k, f in files.items():
            r = _read_cached(f)
            if r is not _MISSING:
                done[k] = r
        jobs = {k: j for k, j in jobs.items() if k not in done}
        total_steps = max(int(total_steps - sum(w.get(k, 0.0) for k in done)), 1)

    def on_done(key: K, result: R) -> None:
        if key in files:
            _write_cached(files[key], result)

    if not jobs:
        return _in_order(done, order)
    client = _CLIENT.get()
    bar = Progress(progress, total_steps, steps_per_rev)
    if client is not None:
        futures = {key: client.submit(_on_worker, job, pure=False) for key, job in jobs.items()}
        # The bar moves by the weights of the tasks finished (no counter crosses processes).
        finished = [0.0]

        def on_task(key: K, result: R) -> None:
            finished[0] += w[key]
            on_done(key, result)

        done.update(
            _collect(
                futures,
                on_task,
                bar,
                lambda: finished[0],
                lambda: client.cancel(list(futures.values())),
                poll,
            )
        )
        return _in_order(done, order)
    shared = Shared()

    def abort() -> None:
        shared.stop.set()
        for fut in local.values():
            fut.cancel()

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        local = {key: pool.submit(job, shared) for key, job in jobs.items()}
        done.update(_collect(local, on_done, bar, lambda: shared.counter[0], abort, poll))
    return _in_order(done, order)
