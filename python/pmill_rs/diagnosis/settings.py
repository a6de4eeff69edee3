"""The settings of a diagnosis: one frozen :class:`DiagnoseSettings`, its defaults in one
place, validated once; :func:`pmill_rs.diagnosis.diagnose` builds it from its keywords.

``top``: candidates refined with full fits after the screening. ``grid``: grid points
over the search range of the screening's leader (a runner-up: two fewer, at least 3);
``refine``: points between the best grid point's neighbours.
``floor``: model-discrepancy floor (fraction of each prediction); ``floors``:
observable -> (relative, absolute) floors that replace it for definition-dependent
observables (default :data:`~pmill_rs.diagnosis.DEFINITION_FLOORS`; ``{}`` for none).
``threshold``: ΔBIC a claim needs; ``acceptable``: the largest χ²/dof a claim may leave
(with fixed floors). ``rate_constant``: as :func:`pmill_rs.comparison.compare`.

``discrepancy``: ``"estimated"`` (default): each observable's model-discrepancy scale
is estimated from the data with a log-normal prior (:mod:`pmill_rs.discrepancy`;
``discrepancy_prior`` overrides its centres, ``width`` its width in ln τ), candidates
are compared by the score with the discrepancy profiled out, an effect is claimed when
its ΔBIC ≥ ``threshold`` and the discrepancy it leaves is plausible (every scale ≤
``plausible`` × its prior centre), and the model *fits* when nothing is claimed and the
baseline's scales are plausible. ``"fixed"``: the earlier rule — fixed floors
(``floor``, ``floors``) and χ²/dof ≤ ``acceptable`` for a claim. The rule in full is
:mod:`pmill_rs.diagnosis.verdict`'s.

``regime``: ε, each mill row's prior probability of lying in a regime the model does not
reach (rolling where it cascades): its term in the score is then a mixture with a broad
component (:mod:`pmill_rs.discrepancy`, *Regimes*), so one such row can neither inflate an
observable's scale nor decide a claim. Default 0 (off: :data:`pmill_rs.discrepancy.REGIME_PRIOR`
says why); 0.05 is the value measured on the development matrix.

``ensemble``: ``"auto"`` (default) probes every mill condition from ``probe_starts``
starts for ``probe_revolutions`` (:func:`~pmill_rs.diagnosis.probe_multistable`) and
predicts the conditions whose starts split into regimes from ``ensemble_size`` starts,
for the baseline and every candidate alike (the same starts: common random numbers);
``None`` or 1: one start everywhere; an integer K or a dict {(n_balls, rpm,
restitution_preset): K}: those starts, no probe.

``select``: forward selection — after the best candidate is claimed, the others are
screened again on top of it, and the next best is added while it gains ΔBIC ≥
``threshold`` (at most ``max_effects``); two or more are then refitted jointly (a
quadratic surrogate of the score). The claim is the most probable set of
:attr:`Diagnosis.probabilities`. Default False: two rounds at most, min(``max_effects``,
:data:`~pmill_rs.diagnosis.selection.DEFAULT_ROUNDS`), refined by the grid, without the
near-tie path (``max_effects=1``: one candidate at most, the single-effect rule).
``parameters``: mis-set-parameter candidates beside the effects (True: all of
:data:`~pmill_rs.diagnosis.PARAMETERS`; a list of their names; default False: none).

``refinement``: how a refined candidate is fitted. ``"grid"``: the grid and brackets of
step 3 (about 15 simulations of the conditions per candidate). ``"surrogate"``: a
least-squares parabola of the score round the screening's linear estimate — four
points at ± 2σ and ± 2σ/3 of its error (at least 0.06, at most 0.2 of the search axis),
the baseline at the null value for free, the vertex evaluated; a vertex outside the
design moves it (:func:`pmill_rs._fitting.surrogate_refine`); about 5–8 simulations per
candidate; the fit's error adds the vertex's own uncertainty from the score's jitter
about the parabola (σ_S, noted with the candidate). ``"auto"`` (default): the surrogate
with ``select=True`` (several rounds of fits), the grid otherwise (the refinement the
held-out single-effect matrix was measured with).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Iterator, Sequence

from .. import discrepancy as _disc
from ..errors import invalid
from ..measurements import OBSERVABLES
from .scoring import DEFINITION_FLOORS, _DiscSettings
from .verdict import ACCEPTABLE, PLAUSIBLE, THRESHOLD, Rule

__all__ = ["DiagnoseSettings"]


@dataclass(frozen=True)
class DiagnoseSettings:
    """How a diagnosis searches and decides (see the module docstring; SI units)."""

    top: int = 3
    grid: int = 6
    refine: int = 4
    floor: float = 0.02
    floors: dict[str, tuple[float, float]] | None = None
    """None: :data:`DEFINITION_FLOORS`; the validated settings hold the dict itself."""
    threshold: float = THRESHOLD
    acceptable: float = ACCEPTABLE
    rate_constant: float | None = None
    discrepancy: str = "estimated"
    discrepancy_prior: dict[str, tuple[str, float]] | None = None
    width: float = 1.0
    plausible: float = PLAUSIBLE
    regime: float = _disc.REGIME_PRIOR
    ensemble: Any = "auto"
    ensemble_size: int = 6
    probe_starts: int = 6
    probe_revolutions: float = 4
    select: bool = False
    max_effects: int = 3
    parameters: Sequence[str] | bool = False
    refinement: str = "auto"

    def __post_init__(self) -> None:
        for name, v, lo in (
            ("floor", self.floor, 0.0),
            ("threshold", self.threshold, -math.inf),
            ("acceptable", self.acceptable, 0.0),
        ):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < lo:
                raise invalid(name, v, "must be a finite number" + (f" >= {lo:g}" if lo > -math.inf else ""))
        floors = dict(DEFINITION_FLOORS if self.floors is None else self.floors)
        for name_, pair in floors.items():
            if name_ not in OBSERVABLES:
                raise invalid("floors", name_, f"must name an observable ({', '.join(sorted(OBSERVABLES))})")
            ok = (
                isinstance(pair, (tuple, list))
                and len(pair) == 2
                and all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x >= 0
                    for x in pair
                )
            )
            if not ok:
                raise invalid(
                    f"floors[{name_!r}]", pair, "must be a pair (relative, absolute) of finite numbers >= 0"
                )
        object.__setattr__(self, "floors", floors)
        for name, v, lo in (
            ("top", self.top, 1),
            ("grid", self.grid, 3),
            ("refine", self.refine, 0),
            ("ensemble_size", self.ensemble_size, 1),
            ("probe_starts", self.probe_starts, 2),
        ):
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise invalid(name, v, f"must be an integer >= {lo}")
        if self.refinement not in ("auto", "grid", "surrogate"):
            raise invalid("refinement", self.refinement, 'must be "auto", "grid" or "surrogate"')
        if self.discrepancy not in ("estimated", "fixed"):
            raise invalid(
                "discrepancy",
                self.discrepancy,
                'must be "estimated" (scales fitted to the data) or "fixed" (the floors)',
            )
        r = self.regime
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (0.0 <= r < 0.5):
            raise invalid(
                "regime", r, "must be a number in [0, 0.5): a row's prior probability of another regime"
            )
        for name, v, lo in (
            ("width", self.width, 0.0),
            ("plausible", self.plausible, 1.0),
            ("probe_revolutions", self.probe_revolutions, 2.0),
        ):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= lo:
                raise invalid(name, v, f"must be a finite number > {lo:g}")
        ensemble = self.ensemble
        if not (ensemble is None or ensemble == "auto" or isinstance(ensemble, (int, dict))) or isinstance(
            ensemble, bool
        ):
            raise invalid(
                "ensemble",
                ensemble,
                'must be "auto", None, an integer >= 1 or a dict'
                " {(n_balls, rpm, restitution_preset): starts}",
            )
        if isinstance(ensemble, int) and ensemble < 1:
            raise invalid("ensemble", ensemble, "must be >= 1 (starts per mill condition)")
        _disc.check_prior(self.discrepancy_prior)
        m = self.max_effects
        if isinstance(m, bool) or not isinstance(m, int) or m < 1:
            raise invalid("max_effects", m, "must be an integer >= 1")

    @property
    def method(self) -> str:
        """The refinement used: ``refinement``, with ``"auto"`` resolved by ``select``."""
        return ("surrogate" if self.select else "grid") if self.refinement == "auto" else self.refinement

    @property
    def estimated(self) -> bool:
        return self.discrepancy == "estimated"

    @property
    def disc(self) -> _DiscSettings:
        """The discrepancy settings the scores use."""
        return _DiscSettings(
            self.estimated,
            float(self.width),
            _disc.check_prior(self.discrepancy_prior),
            float(self.plausible),
            float(self.regime),
        )

    @property
    def rule(self) -> Rule:
        """The settings that decide a claim (:mod:`pmill_rs.diagnosis.verdict`)."""
        prior = _disc.check_prior(self.discrepancy_prior)
        return Rule(self.threshold, self.acceptable, self.plausible, self.estimated, prior)

    def replace(self, **changes: Any) -> DiagnoseSettings:
        """A validated copy with ``changes``."""
        return dataclasses.replace(self, **changes)

    def items(self) -> Iterator[tuple[str, Any]]:
        """(name, value) of every setting, in declaration order (the report's table)."""
        for f in dataclasses.fields(self):
            yield f.name, getattr(self, f.name)


#: The names of the settings, each also a keyword of :func:`pmill_rs.diagnosis.diagnose`.
SETTING_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(DiagnoseSettings))
