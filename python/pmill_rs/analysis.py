"""Entry points that join two analyses: ``pmill_rs.compare`` is :func:`compare`, the
comparison of :mod:`pmill_rs.comparison` with camera tracks (:mod:`pmill_rs.tracks`)
merged into the measurement table first.

The merge lives here, above both, so that the comparison never calls the tracks code
(the tracks code may use the comparison's layers, never the reverse).
"""

from __future__ import annotations

import functools
import inspect
from typing import Any

import polars as pl

from . import _core
from . import comparison as _comparison
from . import measurements as _meas
from .comparison import Comparison
from .tracks import with_tracks

__all__ = ["compare"]


@functools.wraps(_comparison.compare)
def compare(
    model: Any, measurements: _meas.Source, *, tracks: pl.DataFrame | None = None, **kw: Any
) -> Comparison:
    if tracks is not None:
        # The tracks are read with the model's geometry (a predictor's own model, if any).
        geometry = model if isinstance(model, _core.Model) else getattr(model, "model", None)
        measurements = with_tracks(measurements, tracks, geometry)
    return _comparison.compare(model, measurements, **kw)


def _with_tracks_keyword(sig: inspect.Signature) -> inspect.Signature:
    # ``tracks`` after the comparison's own keywords, before the run options.
    params = list(sig.parameters.values())
    at = next(i for i, p in enumerate(params) if p.name == "run")
    tracks = inspect.Parameter(
        "tracks", inspect.Parameter.KEYWORD_ONLY, default=None, annotation="pl.DataFrame | None"
    )
    return sig.replace(parameters=[*params[:at], tracks, *params[at:]])


_signature = _with_tracks_keyword(inspect.signature(_comparison.compare))
compare.__signature__ = _signature  # type: ignore[attr-defined]
compare.__doc__ = (_comparison.compare.__doc__ or "") + (
    "\n\n    ``tracks``: camera tracks beside the table; the speeds they show"
    " (:func:`pmill_rs.tracks.observables`:\n    ``arm_speed``, ``wall_speed``) join it as"
    " rows (read with ``model``'s geometry)."
)
