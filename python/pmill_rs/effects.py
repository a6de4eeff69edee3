"""The catalog of physical effects the paper's 2D model leaves out.

Each effect is a Rust-native part of the engine — a contact-law part (Hertz normal law,
rolling resistance, adhesion, a separate ball-wall friction or damping), a body force
(floor friction under gravity, viscous drag) or a change of kinematics (mill speed factor)
— off by default and added with :meth:`pmill_rs.Model.with_effect`::

    >>> import pmill_rs
    >>> m = pmill_rs.Model.paper(n_balls=8).with_effect("rolling_resistance", coefficient=0.02)
    >>> m.get("rolling_resistance.coefficient")
    0.02

Parameters are SI; ``catalog()`` lists every effect with its parameters' units, defaults
and bounds. Parameters are addressed by the path ``"effect.param"`` in
:meth:`~pmill_rs.Model.get`, :meth:`~pmill_rs.Model.with_params` and calibration.
"""

from __future__ import annotations

from dataclasses import dataclass

from . import _core


@dataclass(frozen=True)
class EffectParam:
    """One parameter of an effect (SI)."""

    name: str
    unit: str
    default: float
    lower: float
    upper: float
    description: str


@dataclass(frozen=True)
class EffectInfo:
    """One effect of the catalog."""

    name: str
    description: str
    params: dict[str, EffectParam]

    def path(self, param: str) -> str:
        """The parameter path ``"effect.param"`` used by ``Model.get`` and calibration."""
        if param not in self.params:
            raise KeyError(f"effect {self.name!r} has no parameter {param!r}; it has {sorted(self.params)}")
        return f"{self.name}.{param}"


def catalog() -> list[EffectInfo]:
    """Every effect of the catalog, in a fixed order."""
    out = []
    for e in _core.effect_catalog():
        params = {k: EffectParam(name=k, **v) for k, v in e["params"].items()}
        out.append(EffectInfo(name=e["name"], description=e["description"], params=params))
    return out


def get(name: str) -> EffectInfo:
    """The catalog entry of effect ``name``."""
    for e in catalog():
        if e.name == name:
            return e
    raise KeyError(f"unknown effect {name!r}; the catalog has {[e.name for e in catalog()]}")


__all__ = ["EffectInfo", "EffectParam", "catalog", "get"]
