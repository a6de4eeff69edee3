"""The exceptions of pmill_rs (defined in the compiled core, re-exported here).

``PmillError`` is the base of all of them:

- ``InvalidParameterError(PmillError, ValueError)``: a parameter or argument outside its
  valid range, of the wrong type, or an unknown name. Attributes ``field``, ``value``
  (formatted) and ``expected`` (the valid range or names).
- ``SimulationDiverged(PmillError, RuntimeError)``: non-finite state or an overlap beyond
  ``max_overlap_fraction`` of the ball radius. Attributes ``step``, ``ball``, ``time`` (s) and
  ``reason``. Events finished before that step are valid.
- ``CheckpointError(PmillError)``: a checkpoint could not be written or read.
"""

from __future__ import annotations

from ._core import CheckpointError, InvalidParameterError, PmillError, SimulationDiverged

__all__ = ["PmillError", "InvalidParameterError", "SimulationDiverged", "CheckpointError"]


def invalid(field: str, value: object, expected: str) -> InvalidParameterError:
    """An ``InvalidParameterError`` for argument ``field`` (to raise), worded like the core's."""
    shown = repr(value)
    err = InvalidParameterError(f"invalid parameter `{field}` = {shown}: {expected}")
    err.field = field
    err.value = shown
    err.expected = expected
    return err
