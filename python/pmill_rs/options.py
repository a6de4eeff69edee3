"""Run options: how the simulations behind a comparison, prediction, calibration,
diagnosis or tracks fit are run — one settings object instead of six keywords repeated in
every signature.

>>> from pmill_rs.options import RunOptions
>>> opts = RunOptions(revolutions=30, workers=2)
>>> pmill_rs.compare(model, "mine.csv", run=opts)            # doctest: +SKIP
>>> pmill_rs.compare(model, "mine.csv", revolutions=30)      # the same: keywords still work

Every function that takes ``run=`` also takes each field as a keyword; a keyword given
overrides the field of ``run``, and a field given neither way takes the function's own
default (a diagnosis runs 20 recorded revolutions per model variant, a comparison 50).
The options are validated once, where the call enters the package, with errors that name
the field, the value and the valid range.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import inspect
import math
import os
from dataclasses import dataclass
from typing import Any, Callable, TypeVar

from ._runner import using_cache, using_client
from .errors import invalid

__all__ = ["RunOptions", "takes_run_options", "RUN_FIELDS"]


@dataclass(frozen=True)
class RunOptions:
    """How simulations are run (SI units where they have one)."""

    revolutions: float = 50.0
    """Recorded vial revolutions per simulation (>= 2: batch means need two)."""
    warmup: float = 5.0
    """Vial revolutions simulated and discarded before recording (>= 0)."""
    workers: int = 2
    """Worker threads that step simulations in parallel (>= 1)."""
    progress: bool | None = None
    """Progress bars and phase messages on stderr (None: when stderr is a terminal)."""
    client: Any = None
    """A ``dask.distributed.Client`` to run the simulations on, one condition per task
    (``pip install 'pmill_rs[dask]'``); None: local threads. Results are the same bit for bit."""
    cache_dir: str | os.PathLike[str] | None = None
    """A directory that keeps every finished condition and reuses it on a rerun (resumable
    after Ctrl-C or a crash; :mod:`pmill_rs._runner`); None: nothing kept."""

    def __post_init__(self) -> None:
        r, w, k = self.revolutions, self.warmup, self.workers
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r < 2:
            raise invalid("revolutions", r, "must be finite and >= 2 vial revolutions (batch means need two)")
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0:
            raise invalid("warmup", w, "must be finite and >= 0 vial revolutions")
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise invalid("workers", k, "must be an integer >= 1")
        if self.progress is not None and not isinstance(self.progress, bool):
            raise invalid("progress", self.progress, "must be True, False or None (automatic)")
        c = self.client
        if c is not None and not all(hasattr(c, a) for a in ("submit", "gather", "cancel")):
            raise invalid(
                "client", type(c).__name__, "must be a dask.distributed.Client (or None for local threads)"
            )
        if self.cache_dir is not None and not isinstance(self.cache_dir, (str, os.PathLike)):
            raise invalid(
                "cache_dir", self.cache_dir, "must be a directory path (str or pathlib.Path) or None"
            )

    def replace(self, **changes: Any) -> RunOptions:
        """A validated copy with ``changes``."""
        return dataclasses.replace(self, **changes)

    @contextlib.contextmanager
    def active(self) -> Any:
        """Within the block, the pools send their jobs to :attr:`client` and keep finished
        jobs in :attr:`cache_dir` (None keeps what an enclosing call set)."""
        with contextlib.ExitStack() as stack:
            if self.client is not None:
                stack.enter_context(using_client(self.client))
            if self.cache_dir is not None:
                stack.enter_context(using_cache(self.cache_dir))
            yield self


#: The fields of :class:`RunOptions`, each also a keyword of every function that takes ``run=``.
RUN_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(RunOptions))

F = TypeVar("F", bound=Callable[..., Any])


def takes_run_options(*, positional: tuple[str, ...] = (), **defaults: Any) -> Callable[[F], F]:
    """Decorate a function whose keyword ``run`` is a :class:`RunOptions`: the wrapper also
    takes ``run=`` from the caller and every field of it as a keyword (a keyword given
    overrides ``run``'s field; ``defaults`` are the function's own for fields given
    neither way), validates them once, makes :attr:`RunOptions.client` and
    :attr:`RunOptions.cache_dir` active for the call, and passes the result as ``run``.

    ``positional``: fields that may also be given by position, in this order, after the
    function's own positional parameters (``predict(model, table, 50, 5)`` names
    ``revolutions`` and ``warmup`` so)."""
    unknown = [name for name in positional if name not in RUN_FIELDS]
    if unknown:
        raise TypeError(f"takes_run_options: not RunOptions fields: {', '.join(unknown)}")
    base = RunOptions(**defaults)

    def deco(fn: F) -> F:
        sig = inspect.signature(fn)
        params = [p for p in sig.parameters.values() if p.name != "run"]
        kinds = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
        n_own = sum(1 for p in params if p.kind in kinds)

        @functools.wraps(fn)
        def wrapper(*args: Any, run: RunOptions | None = None, **kwargs: Any) -> Any:
            if run is not None and not isinstance(run, RunOptions):
                raise invalid("run", type(run).__name__, "must be a pmill_rs.options.RunOptions (or None)")
            if len(args) > n_own:
                extra = args[n_own:]
                if len(extra) > len(positional):
                    most = n_own + len(positional)
                    raise TypeError(
                        f"{fn.__name__}() takes at most {most} positional arguments ({len(args)} given)"
                    )
                for name, value in zip(positional, extra):
                    if name in kwargs:
                        raise TypeError(f"{fn.__name__}() got multiple values for argument '{name}'")
                    kwargs[name] = value
                args = args[:n_own]
            given = {k: kwargs.pop(k) for k in RUN_FIELDS if k in kwargs}
            opts = (
                (run if run is not None else base).replace(**given)
                if given
                else (run if run is not None else base)
            )
            with opts.active():
                return fn(*args, run=opts, **kwargs)

        keyword = inspect.Parameter.KEYWORD_ONLY
        by_position = [
            inspect.Parameter(name, inspect.Parameter.POSITIONAL_OR_KEYWORD, default=getattr(base, name))
            for name in positional
        ]
        extra = [inspect.Parameter("run", keyword, default=None, annotation="RunOptions | None")]
        extra += [
            inspect.Parameter(name, keyword, default=getattr(base, name))
            for name in RUN_FIELDS
            if name not in positional
        ]
        have = {p.name for p in params}
        params[n_own:n_own] = [p for p in by_position if p.name not in have]
        at = next((i for i, p in enumerate(params) if p.kind is inspect.Parameter.VAR_KEYWORD), len(params))
        params[at:at] = [p for p in extra if p.name not in have]
        wrapper.__signature__ = sig.replace(parameters=params)  # type: ignore[attr-defined]
        wrapper.__doc__ = (fn.__doc__ or "") + (
            "\n\n    ``run``: a :class:`pmill_rs.options.RunOptions`; its fields (``revolutions``,"
            " ``warmup``, ``workers``,\n    ``progress``, ``client``, ``cache_dir``) may also be"
            " given as keywords, which override it."
        )
        return wrapper  # type: ignore[return-value]

    return deco
