"""pmill_rs: PMILL, the two-dimensional distinct-element model of grinding balls in a
planetary ball mill (Dallimore & McCormick), on a Rust core.

All quantities are SI: m, kg, s, N, J, W, rad (rad/s for angular speeds).

>>> import pmill_rs
>>> model = pmill_rs.Model.paper(n_balls=8, restitution=0.5)   # Fritsch P5 at 300 rpm
>>> run = pmill_rs.simulate(model, revolutions=20, warmup=5)     # doctest: +SKIP
>>> print(run.summary)                                          # doctest: +SKIP
>>> pmill_rs.drop_test(model, impact_speed=2.0).restitution      # doctest: +ELLIPSIS
0.50...

- :class:`Model`: immutable parameters with the paper's preset; ``replace`` derives copies.
- :func:`simulate`: a run with its summary, maps, histograms, departures (and events).
- :func:`stream`: the collision events in bounded Arrow batches.
- :func:`drop_test`: the paper's calibration experiment.
- :class:`Simulation`: the stepping engine itself (run, checkpoint, restore).
- :func:`compare`, :func:`calibrate`, :func:`diagnose`: the model against measurements;
  their results and tools live in the modules :mod:`comparison`, :mod:`calibration` and
  :mod:`diagnosis`.
"""

from __future__ import annotations

from . import (
    analysis,
    calibration,
    comparison,
    diagnosis,
    effects,
    kinematic,
    measurements,
    observables,
    options,
    plot,
    predictions,
    study,
    synthetic,
    tracks,
    trajectory,
)
from ._api import DropTestResult, EventStream, Run, Summary, drop_test, simulate, stream
from ._core import (
    Batch,
    CheckpointError,
    InvalidParameterError,
    Model,
    PmillError,
    Simulation,
    SimulationDiverged,
    __version__,
)
from ._core import event_columns as _event_columns
from .analysis import compare
from .calibration import calibrate
from .diagnosis import diagnose
from .many import simulate_many

#: Columns of the collision-event tables (``stream`` batches, ``Run.events``) and their
#: units, in the core's schema order. ``ball_j`` is null for ball-wall events; positions
#: are in the vial frame.
EVENT_COLUMNS: dict[str, str] = dict(_event_columns())

__all__ = [
    "effects",
    "measurements",
    "observables",
    "options",
    "predictions",
    "analysis",
    "compare",
    "comparison",
    "calibrate",
    "calibration",
    "kinematic",
    "plot",
    "study",
    "diagnose",
    "diagnosis",
    "synthetic",
    "tracks",
    "trajectory",
    "Model",
    "Simulation",
    "simulate",
    "simulate_many",
    "Batch",
    "stream",
    "drop_test",
    "Run",
    "Summary",
    "EventStream",
    "DropTestResult",
    "EVENT_COLUMNS",
    "PmillError",
    "InvalidParameterError",
    "SimulationDiverged",
    "CheckpointError",
    "__version__",
]
