"""Parameter paths: how a model's parameters are named, read and set — a model field
(``"normal_damping"``) or an effect's parameter (``"wall_friction.friction"``), with their
default search bounds (SI units). Calibration, comparison, the diagnosis and the tracks
fit all name parameters this way.

>>> from pmill_rs.params import get_param, set_params
>>> m = set_params(pmill_rs.Model.paper(), {"wall_friction.friction": 0.3})   # doctest: +SKIP
>>> get_param(m, "wall_friction.friction")                                  # doctest: +SKIP
0.3
"""

from __future__ import annotations

from typing import Any

from . import _core
from . import effects as _effects
from .errors import invalid

__all__ = ["get_param", "set_params", "default_bounds", "check_path", "is_field", "DEFAULT_BOUNDS"]

#: Default search bounds of model fields (SI units).
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "normal_stiffness": (1e11, 1e16),  # N m^-3
    "normal_damping": (1e6, 1e11),  # N s m^-3
    "tangential_stiffness": (1e4, 1e9),  # N/m
    "tangential_damping": (1.0, 1e5),  # N s/m
    "friction": (0.0, 2.0),  # -
    "rpm": (30.0, 1000.0),  # rev/min
    "speed_ratio": (-4.0, -0.25),  # -
}

_INTEGER_FIELDS = {"n_balls", "map_bins", "histogram_bins"}


# ---------------------------------------------------------------------------------------
# Parameter paths
# ---------------------------------------------------------------------------------------


def is_field(path: str) -> bool:
    """Whether ``path`` names a model field (not ``effect.param``)."""
    return "." not in path


def _fields(model: Any) -> dict[str, str]:
    return dict(type(model).field_units()) if hasattr(type(model), "field_units") else {}


def check_path(model: Any, path: Any) -> str:
    """``path`` checked against ``model``: a continuous model field or ``effect.param``;
    raises InvalidParameterError (field ``params``) naming what is wrong."""
    if not isinstance(path, str) or not path:
        raise invalid("params", path, "parameter paths are strings: a model field or 'effect_name.param'")
    if is_field(path):
        if isinstance(model, _core.Model):
            fields = _fields(model)
            if path not in fields:
                continuous = ", ".join(f for f in fields if f not in _INTEGER_FIELDS and f != "frame")
                raise invalid("params", path, f"must be a model field ({continuous}) or 'effect_name.param'")
            if path in _INTEGER_FIELDS or path == "frame":
                raise invalid("params", path, "is not a continuous parameter and cannot be calibrated")
        return path
    if not hasattr(model, "with_params"):
        raise invalid(
            "params",
            path,
            "effect parameters need Model.with_effect / Model.with_params, which this build of pmill_rs "
            "lacks",
        )
    name, _, param = path.partition(".")
    if not name or not param or "." in param:
        raise invalid("params", path, "effect parameters are written 'effect_name.param'")
    return path


def _catalog_entry(name: str) -> Any:
    for e in _effects.catalog():
        if getattr(e, "name", None) == name:
            return e
    return None


def _ensure_effect(model: Any, path: str) -> Any:
    name = path.partition(".")[0]
    current = getattr(model, "effects", None) or {}
    if name not in current and hasattr(model, "with_effect"):
        return model.with_effect(name)
    return model


def get_param(model: Any, path: str) -> float:
    """Value of parameter ``path`` of ``model`` (a field, or ``effect.param``: the effect's
    value if the model has it, else its catalog default)."""
    path = check_path(model, path)
    if is_field(path):
        if hasattr(model, "get") and not isinstance(model, _core.Model):
            return float(model.get(path))
        v = getattr(model, path, None)
        if v is None and hasattr(model, "to_dict"):
            v = model.to_dict().get(path)
        if v is None:
            raise invalid("params", path, "not a field of this model")
        return float(v)
    return float(_ensure_effect(model, path).get(path))


def set_params(model: Any, values: dict[str, float]) -> Any:
    """A copy of ``model`` with the parameters ``values`` (path -> value, SI) set; effects
    named in the paths are added (with their catalog defaults) if missing."""
    if not values:
        return model
    if not isinstance(model, _core.Model):
        if not hasattr(model, "with_params"):
            raise invalid(
                "model", type(model).__name__, "must be a pmill_rs.Model or have a with_params(dict) method"
            )
        return model.with_params({p: float(v) for p, v in values.items()})
    plain = {p: float(v) for p, v in values.items() if is_field(check_path(model, p))}
    eff = {p: float(v) for p, v in values.items() if not is_field(p)}
    m = model.replace(**plain) if plain else model
    if eff:
        for p in eff:
            m = _ensure_effect(m, p)
        m = m.with_params(eff)  # type: ignore[attr-defined]
    return m


def default_bounds(model: Any, path: str) -> tuple[float, float]:
    """Search bounds of ``path``: :data:`DEFAULT_BOUNDS` for model fields, the catalog's
    (lower, upper) for effect parameters."""
    if is_field(path):
        if path in DEFAULT_BOUNDS:
            return DEFAULT_BOUNDS[path]
        raise invalid("bounds", path, "no default bounds for this field: give bounds={path: (lower, upper)}")
    name, _, param = path.partition(".")
    entry = _catalog_entry(name)
    if entry is None:
        raise invalid(
            "bounds",
            path,
            f"no effect {name!r} in pmill_rs.effects.catalog(): give bounds={{path: (lower, upper)}}",
        )
    params = getattr(entry, "params", {})
    if param not in params:
        raise invalid("params", path, f"effect {name!r} has the parameters {', '.join(params)}")
    q = params[param]
    # An EffectParam (``.lower``, ``.upper``) or a (default, unit, lower, upper) tuple.
    if hasattr(q, "lower"):
        return float(q.lower), float(q.upper)
    _, _, lo, hi = q
    return float(lo), float(hi)
