"""Checks of the Python API's own arguments (the model's fields are checked by the core)."""

from __future__ import annotations

import math
import numbers

from ._core import Model
from .errors import invalid


def real(name: str, value: object, *, minimum: float, inclusive: bool, unit: str) -> float:
    """``value`` as a finite float >= (or >) ``minimum``; raises InvalidParameterError."""
    rng = f"{'>=' if inclusive else '>'} {minimum:g}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise invalid(name, value, f"must be a finite real number {rng} ({unit}), not {type(value).__name__}")
    x = float(value)
    ok = math.isfinite(x) and (x >= minimum if inclusive else x > minimum)
    if not ok:
        raise invalid(name, value, f"must be finite and {rng} ({unit})")
    return x


def integer(name: str, value: object, *, minimum: int) -> int:
    """``value`` as an int >= ``minimum``; raises InvalidParameterError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise invalid(name, value, f"must be an integer >= {minimum}, not {type(value).__name__}")
    i = int(value)
    if i < minimum:
        raise invalid(name, value, f"must be an integer >= {minimum}")
    return i


def flag(name: str, value: object) -> bool | None:
    """``None`` (automatic), ``True`` or ``False``."""
    if value is None or isinstance(value, bool):
        return value
    raise invalid(name, value, "must be True, False or None (automatic)")


def model(value: object) -> Model:
    """The model argument: ``None`` means the paper's preset, ``Model.paper()``."""
    if value is None:
        return Model.paper()
    if not isinstance(value, Model):
        raise invalid(
            "model",
            value,
            f"must be a pmill_rs.Model (or None for Model.paper()), not {type(value).__name__}",
        )
    return value
