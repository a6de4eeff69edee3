"""Candidates of the diagnosis: each effect of the catalog, or model parameter that may be
mis-set, with its fitted parameter, null value, probe value and search range
(:class:`Spec`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from .. import _core
from .. import effects as _effects
from .._fitting import Axis
from ..errors import invalid
from ..params import set_params

__all__ = ["Spec", "SEARCH", "PARAMETERS", "PARAMETER_EFFECTS", "parameter_spec", "spec_for"]


#: A value within this share of the search axis of its upper end is at the edge of the range.
EDGE_U = 0.95


@dataclass(frozen=True)
class Spec:
    """How the diagnosis treats one candidate effect (SI units)."""

    effect: str
    param: str
    """The fitted parameter (other parameters keep their catalog defaults)."""
    null: float | None
    """Value at which the effect does nothing (None: no such value, e.g. Hertz)."""
    probe: float
    """Value of the screening run."""
    lower: float
    upper: float
    log: bool
    """Search on a logarithmic scale."""
    kind: str = "effect"
    """``"effect"``: physics the model lacks (add it); ``"parameter"``: a model parameter
    that may be mis-set (calibrate it)."""

    @property
    def path(self) -> str:
        """The parameter's path for :func:`pmill_rs.calibration.set_params`: ``effect.param``,
        or the model field itself for a plain-field parameter."""
        return self.param if self.effect == self.param else f"{self.effect}.{self.param}"

    @property
    def axis(self) -> Axis:
        """The search axis over [lower, upper] (:class:`pmill_rs._fitting.Axis`)."""
        return Axis(self.lower, self.upper, self.log)

    def to_x(self, u: float) -> float:
        return self.axis.to_x(u)

    def to_u(self, x: float) -> float:
        return self.axis.to_u(x)

    def dx_du(self, u: float) -> float:
        return self.axis.dx_du(u)

    @property
    def grows_from_nothing(self) -> bool:
        """An effect whose null is the lower end of a linear search range from 0 (a friction,
        a drag, a rolling resistance, an adhesion): more of it is always possible."""
        return (
            self.kind == "effect"
            and not self.log
            and self.null is not None
            and self.null == self.lower == 0.0
            and self.upper > 0.0
        )

    @property
    def catalog_upper(self) -> float:
        """The largest value the catalog accepts for :attr:`param` (the bound the model
        validates; beyond the search range), ∞ for a parameter the catalog does not hold."""
        try:
            return float(_effects.get(self.effect).params[self.param].upper)
        except KeyError:
            return math.inf

    def at_range_end(self, x: float) -> bool:
        """``x`` within :data:`EDGE_U` of the upper end of a range that grows from nothing."""
        return self.grows_from_nothing and math.isfinite(x) and self.to_u(x) >= EDGE_U


def _catalog_search(name: str) -> Any:
    def search(m: Any) -> tuple[str, float | None, float, float, float, bool]:
        s = _core.effect_search(m, name)
        return (s["param"], s["null"], s["probe"], s["lower"], s["upper"], s["log"])

    return search


#: Search ranges of the catalog's effects, from the catalog's own metadata (each effect's
#: ``search`` in ``src/catalog/``; functions of the model, whose own μ and Ĉn set the wall
#: effects' null values): name -> model -> (parameter, null, probe, lower, upper, log).
SEARCH: dict[str, Any] = {e["name"]: _catalog_search(e["name"]) for e in _core.effect_catalog()}


#: Model parameters that a real mill may have mis-set, as candidates beside the effects:
#: name -> function of the model giving (null = the model's own value, probe, lower, upper,
#: log). Ranges are wide enough for a mis-set gear or a wrong material, not a new mill.
PARAMETERS: dict[str, Any] = {
    # The gearing: the vial's absolute speed as a multiple of the arm's (P5: −1.25).
    "speed_ratio": lambda m: (
        m.speed_ratio,
        m.speed_ratio * 1.02,
        min(m.speed_ratio * 1.1, m.speed_ratio * 0.9),
        max(m.speed_ratio * 1.1, m.speed_ratio * 0.9),
        False,
    ),
    # Ball–ball (and ball–wall) Coulomb friction μ.
    "friction": lambda m: (m.friction, 0.8 * m.friction, 0.1, 1.5, True),
    # The normal dashpot Ĉn of every contact (the drop-test calibration).
    "normal_damping": lambda m: (
        m.normal_damping,
        1.5 * m.normal_damping,
        m.normal_damping / 4.0,
        m.normal_damping * 4.0,
        True,
    ),
    # Ball material.
    "ball_density": lambda m: (
        m.ball_density,
        1.05 * m.ball_density,
        0.85 * m.ball_density,
        1.15 * m.ball_density,
        False,
    ),
}

#: Catalog effects that are mis-set parameters rather than missing physics (the catalog's
#: ``is_parameter``): a mill that turns slower than its nominal speed is a speed that was mis-set.
PARAMETER_EFFECTS = frozenset(
    e["name"] for e in _core.effect_catalog() if _core.effect_search(_core.Model(), e["name"])["is_parameter"]
)


def parameter_spec(model: Any, name: str) -> Spec:
    """The :class:`Spec` of mis-set-parameter candidate ``name`` (:data:`PARAMETERS`)."""
    if name not in PARAMETERS:
        raise invalid("parameters", name, f"must be one of {', '.join(PARAMETERS)}")
    null, probe, lo, hi, log = PARAMETERS[name](model)
    return Spec(name, name, null, probe, lo, hi, log, kind="parameter")


def spec_for(model: Any, effect: Any) -> Spec:
    """The :class:`Spec` of ``effect`` (a catalog name or :class:`~pmill_rs.effects.EffectInfo`)
    for ``model``: :data:`SEARCH`, or for an effect it does not list its first parameter,
    null value 0 if its lower bound is 0, probe at the catalog default, the catalog bounds."""
    info = _effects.get(effect) if isinstance(effect, str) else effect
    name = info.name
    kind = "parameter" if name in PARAMETER_EFFECTS else "effect"
    if name in SEARCH:
        param, null, probe, lo, hi, log = SEARCH[name](model)
        return Spec(name, param, null, probe, lo, hi, log, kind=kind)
    p = next(iter(info.params.values()))
    null = 0.0 if p.lower == 0.0 else None
    log = p.lower > 0 and p.upper / p.lower >= 20
    return Spec(name, p.name, null, p.default, p.lower, p.upper, log, kind=kind)


def _respec(current: Any, sp: Spec) -> Spec:
    """``sp`` for the model so far: null values and ranges that hang on the model's own
    parameters (a wall friction's null is the model's μ) follow a parameter chosen earlier."""
    if sp.kind == "parameter" and sp.effect in PARAMETERS:
        return parameter_spec(current, sp.effect)
    if sp.effect in SEARCH:
        return spec_for(current, sp.effect)
    return sp


def _spec_model(model: Any, spec: Spec, x: float) -> Any:
    return set_params(model, {spec.path: x})


def candidate_specs(
    model: Any, candidates: Sequence[Any] | None, parameters: Sequence[str] | bool
) -> list[Spec]:
    """The specs of ``candidates`` (default: the whole catalog) the model does not already
    have, then the mis-set-parameter candidates ``parameters`` names (True: all of
    :data:`PARAMETERS` when ``candidates`` is the catalog)."""
    cands = list(_effects.catalog()) if candidates is None else list(candidates)
    specs: list[Spec] = []
    have = set((model.effects or {}).keys())
    for c in cands:
        s = c if isinstance(c, Spec) else spec_for(model, c)
        if s.effect in have:
            continue  # already in the model: not a missing effect
        specs.append(s)
    if parameters is True:
        pnames = list(PARAMETERS) if candidates is None else []
    elif parameters is False or parameters is None:
        pnames = []
    else:
        pnames = list(parameters)
    for pn in pnames:
        specs.append(parameter_spec(model, pn))
    if not specs:
        raise invalid(
            "candidates",
            [getattr(c, "name", c) for c in cands],
            "no candidate effect the model does not already have",
        )
    return specs
