"""Diagnose the missing effect: which effect of the catalog, added to the model and fitted,
explains the misfit between the model and the measurements — or that none does.

>>> import pmill_rs
>>> d = pmill_rs.diagnose(pmill_rs.Model.paper(), "mill.csv")        # doctest: +SKIP
>>> print(d); d.ranking; d.report("out/")                            # doctest: +SKIP

``pmill_rs.diagnose`` is :func:`diagnose`; this module holds it with its results and tools.

How it works
    0. *Probes*: every mill condition is run briefly from several starts
       (:func:`probe_multistable`); a condition whose starts split into regimes (rolling or
       tumbling) is predicted from an ensemble of starts from then on, by the baseline and
       every candidate alike, and scored as one realisation of that mixture.
    1. *Baseline*: the model as given is compared with the measurements, under the
       counting rule each row states (``counting_rule``, :mod:`pmill_rs.measurements`).
    2. *Screening* (cheap, linearised): each candidate effect is switched on at a probe value
       of its main parameter (one simulation per mill condition per candidate, all in one
       pool of ``workers`` threads). Its *signature* is the change of every prediction per
       unit of the parameter, S = (prediction(probe) − prediction(null)) / (probe − null)
       (the one-sided form of :func:`pmill_rs.calibration.sensitivity`; the null value is
       where the effect does nothing: 0 for a friction or drag, the model's own μ for a
       wall friction, its own Ĉn for a wall damping, 1 for a speed factor; the Hertz law
       has no null value and its signature is the switch from the volume law). Projecting
       the standardised residuals on each signature gives a linear best fit of the
       parameter and the χ² it would remove.
    3. *Refinement*: the ``top`` best screened candidates are fitted in full, one parameter
       each: a grid over the candidate's search range (:data:`SEARCH`), then evenly spaced
       points between the best grid point's neighbours and the vertex of a least-squares
       parabola through them (robust to the chaotic noise of mill observables). The
       uncertainty is where χ² rises by 1 on that parabola. The screening's runners-up
       get a grid two points coarser, and one whose best grid point is far worse than the
       round's best at a resolved minimum keeps its grid fit (the cost of a diagnosis is
       its simulations; these cannot change the verdict).
    4. *Verdict* (``discrepancy="estimated"``, the default): every score is the
       discrepancy score S of :mod:`pmill_rs.discrepancy` — each observable's
       model-discrepancy scale estimated from the data under a log-normal prior and
       profiled out. The best refined candidate is claimed when it beats the discrepancy
       alone by ΔBIC = S_baseline − S_fit − k ln n ≥ ``threshold`` (default 10, "very
       strong evidence") and the discrepancy it leaves is plausible (every scale ≤
       ``plausible`` × its prior centre). Otherwise the model *fits* when the baseline's
       own scales are plausible, and the misfit lies *outside the catalog* when they are
       not. :attr:`Diagnosis.fits` and :attr:`Diagnosis.claimed` carry the verdict.

Several effects and mis-set parameters (``select=True``, ``parameters=True``)
    5. *Forward selection*: after a round's best candidate is chosen (ΔBIC ≥ ``threshold``
       over the model before it) it is set at its fitted value, and the remaining
       candidates are screened and refined again on top of it; the selection stops when
       no candidate gains ΔBIC ≥ ``threshold`` (at most ``max_effects``). A fit that is
       only the best of scattered evaluations (no parabola through them) is credited the
       gain of its better neighbour (:attr:`CandidateResult.selection_gain`): the chaotic
       score can dip at one evaluation by chance. Two or more
       chosen are refitted jointly: a quadratic surrogate of the score over all their
       parameters from a small design round the sequential values, its vertex evaluated,
       the covariance 2 H⁻¹ (uncertainties and correlations). :attr:`Diagnosis.path` is
       the score falling step by step. When round 0 is a near tie (the runner-up within
       :data:`ALTERNATIVE_GAP` × ``threshold`` of the leader) the selection is followed
       from the runner-up too (:attr:`Diagnosis.alternative`); the path that holds the
       most probable set is the selection. Mis-set parameters (:data:`PARAMETERS`: speed
       ratio, ball–ball μ, normal dashpot, ball density; the mill speed through the
       ``mill_speed_factor`` effect) compete beside the effects, and the verdict says
       "mis-set parameter: … calibrate it" or "missing effect: … add it".
    6. *Refinement by surrogate* (the default with ``select=True``): a trust region round
       each screened estimate, a least-squares parabola of the score through few
       evaluations (:func:`pmill_rs._fitting.surrogate_refine`), instead of the grid and brackets. Every
       candidate is simulated from the same starts (common random numbers), so that the
       differences between them are the physics, not the chaos.
    7. *Probabilities* (:attr:`Diagnosis.probabilities`): every candidate set the selection
       considered on either path, "nothing missing" included, with its BIC weight under a
       prior that charges each member the claim threshold (:func:`_probabilities`). The
       claimed set is the most probable one; the verdict names the runner-up and how much
       less probable it is.

Uncertainties and model discrepancy (``discrepancy="fixed"``, the earlier rule)
    Every χ² here uses σ_eff² = σ_measurement² + σ_prediction² + (``floor`` × prediction)²:
    the measurement's uncertainty, the simulation's (batch means) and a model-discrepancy
    floor, default 2 % of each prediction. The floor stands for what no simulation σ
    captures: a different integrator or implementation of the same model (MODEL.md: plain
    symplectic Euler shifts e by 2 %), and the chaos of the ball motion, which moves mill
    observables between runs of nearly equal parameters by more than their batch-means
    standard error. It keeps a diagnosis of data from an independent implementation from
    claiming effects to absorb that discrepancy. Observables that hang on a definition an
    implementation must choose — the slip factor and departure angle (what counts as a
    departure), impacts per revolution (how chattering contacts are split) — get the larger
    floors of :data:`DEFINITION_FLOORS` (``floors=``). ``floor=0, floors={}`` gives the
    plain χ² of :func:`pmill_rs.comparison.compare`. Rows a candidate stops predicting (a charge that stops
    tumbling has no departure angle) count 25 each (5 σ), as in calibration.

The report (:meth:`Diagnosis.report`) writes the ranking table, each candidate's signature
beside the residual pattern, what each fixes or worsens, and the error history (baseline →
with the chosen effect at its screened value → recalibrated).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import polars as pl

from . import _core, _exact
from ._runner import accepts_run_options
from . import discrepancy as _disc
from . import effects as _effects
from . import measurements as _meas
from ._progress import Log
from ._fitting import Axis, points_trend_error, quadratic, resolved, surrogate_refine
from ._fitting import MISS_PENALTY
from .params import set_params
from .comparison import Comparison, EnsembleInfo, _mill_variants, _run_many, compare, ensemble_info, history, predict_many
from .errors import InvalidParameterError, invalid
from .measurements import OBSERVABLES

__all__ = ["diagnose", "Diagnosis", "CandidateResult", "Claim", "Spec", "SEARCH", "spec_for", "chi2_table", "probe_multistable"]


# ---------------------------------------------------------------------------------------
# Candidates: main parameter, null value, probe value, search range
# ---------------------------------------------------------------------------------------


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
    "speed_ratio": lambda m: (m.speed_ratio, m.speed_ratio * 1.02, min(m.speed_ratio * 1.1, m.speed_ratio * 0.9), max(m.speed_ratio * 1.1, m.speed_ratio * 0.9), False),
    # Ball–ball (and ball–wall) Coulomb friction μ.
    "friction": lambda m: (m.friction, 0.8 * m.friction, 0.1, 1.5, True),
    # The normal dashpot Ĉn of every contact (the drop-test calibration).
    "normal_damping": lambda m: (m.normal_damping, 1.5 * m.normal_damping, m.normal_damping / 4.0, m.normal_damping * 4.0, True),
    # Ball material.
    "ball_density": lambda m: (m.ball_density, 1.05 * m.ball_density, 0.85 * m.ball_density, 1.15 * m.ball_density, False),
}

#: Catalog effects that are mis-set parameters rather than missing physics (the catalog's
#: ``is_parameter``): a mill that turns slower than its nominal speed is a speed that was mis-set.
PARAMETER_EFFECTS = frozenset(e["name"] for e in _core.effect_catalog() if _core.effect_search(_core.Model(), e["name"])["is_parameter"])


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


# ---------------------------------------------------------------------------------------
# χ² with the discrepancy floor
# ---------------------------------------------------------------------------------------


#: Share of the baseline's excess misfit (at the prior-centre discrepancy) a candidate must
#: remove to be claimed although some discrepancy scale it leaves is still implausible.
EXPLAINED = 0.75
DECISIVE = 0.9
#: Round 0 is a near tie when its runner-up gains within this many claim thresholds of its
#: leader (ΔBIC): the selection is then followed from the runner-up too. At 1, a runner-up
#: e^(−threshold/2) as probable as the leader (0.7 % at 10) still gets its path: a held-out
#: pair (wall_damping + viscous_drag) was claimed as a global dashpot at P 0.93 because
#: the wall dashpot lost round 0 and its extension was never fitted.
ALTERNATIVE_GAP = 1.0
"""Below this probability of the most probable set the verdict calls it not decisive."""

#: Observables whose value depends on a definition an implementation must choose, not only
#: on the physics: (relative, absolute) model-discrepancy floors that replace ``floor`` for
#: them. The slip factor hangs on what counts as a departure, which the paper leaves open
#: and MODEL.md asks each implementation to choose: across re-arm angles of 45°, 90° and
#: 135° this code's f_s moves by 0.1–0.4 in tumbling charges (e = 0.5, N = 5–14: 0.73 /
#: 0.84 / 0.89 at N = 5, 0.14 / 0.43 / 0.58 at N = 12; ``cargo run --release --example
#: departures``), so an independent implementation's slip factor is only known to about
#: ±0.1 — the absolute floor; the departure angle, which the same choice moves less, gets
#: 0.1 rad. Impacts per revolution count contact episodes, which chattering splits
#: differently under another integrator or time step: 5 %.
DEFINITION_FLOORS: dict[str, tuple[float, float]] = {
    "slip_factor": (0.0, 0.1),
    "departure_angle": (0.0, 0.1),
    "impacts_per_rev": (0.05, 0.0),
}


def _floor_exprs(floor: float, floors: dict[str, tuple[float, float]]) -> tuple[pl.Expr, pl.Expr]:
    rel: pl.Expr = pl.lit(float(floor))
    ab: pl.Expr = pl.lit(0.0)
    for name, (r, a) in floors.items():
        hit = pl.col("observable") == name
        rel = pl.when(hit).then(pl.lit(float(r))).otherwise(rel)
        ab = pl.when(hit).then(pl.lit(float(a))).otherwise(ab)
    return rel, ab


def chi2_table(comp: Comparison, floor: float, floors: dict[str, tuple[float, float]] | None = None) -> pl.DataFrame:
    """The comparison's rows with ``sigma_eff`` = (σ_meas² + σ_pred² + (f × pred)² + a²)^½
    — f = ``floor`` and a = 0, or the (relative, absolute) pair ``floors`` gives the row's
    observable (default :data:`DEFINITION_FLOORS`; ``{}`` for none) — and ``z_eff`` =
    residual / sigma_eff (null where unpredicted)."""
    rel, ab = _floor_exprs(floor, DEFINITION_FLOORS if floors is None else floors)
    t = comp.table
    return t.with_columns(
        (pl.col("combined_sigma") ** 2 + (rel * pl.col("prediction")) ** 2 + ab**2).sqrt().alias("sigma_eff"),
    ).with_columns(pl.when(pl.col("used")).then(pl.col("residual") / pl.col("sigma_eff")).otherwise(None).alias("z_eff"))


@dataclass
class _Score:
    comp: Comparison
    table: pl.DataFrame
    chi2: float
    """What the search minimises: the discrepancy score S (estimated mode) or χ² with the
    fixed floors."""
    n: int
    lost: int
    fit: _disc.Fit | None = None
    plain_chi2: float = math.nan
    """Σ z_eff² at the fitted discrepancy (= ``chi2`` with fixed floors)."""

    @classmethod
    def of(cls, comp: Comparison, floor: float, scored: np.ndarray, floors: dict[str, tuple[float, float]] | None = None, disc: _DiscSettings | None = None) -> _Score:
        if disc is not None and disc.estimated:
            f = _disc.fit(comp.table, scored.tolist(), width=disc.width, prior=disc.prior)
            return cls(comp, f.table, f.score, int(scored.size), f.lost, f, f.chi2)
        t = chi2_table(comp, floor, floors)
        z = dict(zip(t["row"].to_list(), t["z_eff"].to_list()))
        chi2, lost = 0.0, 0
        for r in scored.tolist():
            v = z.get(r)
            if v is None or not math.isfinite(v):
                lost += 1
                chi2 += MISS_PENALTY
            else:
                chi2 += v * v
        return cls(comp, t, chi2, int(scored.size), lost, None, chi2)


@dataclass(frozen=True)
class _DiscSettings:
    estimated: bool
    width: float
    prior: dict[str, tuple[str, float]]
    plausible: float


@dataclass(frozen=True)
class Claim:
    """One claimed missing effect or mis-set parameter (SI units)."""

    effect: str
    path: str
    """The parameter's path (``effect.param``)."""
    value: float
    error: float
    """Standard error (from the score's curvature through the chaotic jitter)."""
    kind: str = "effect"
    """``"effect"`` (physics missing: add it) or ``"parameter"`` (mis-set: calibrate it)."""


# ---------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------


@dataclass(eq=False)
class CandidateResult:
    """One candidate effect: its screening and (if refined) its full fit."""

    effect: str
    path: str
    spec: Spec
    # screening
    signature: np.ndarray = field(repr=False)
    """∂prediction/∂θ per scored row (row unit per parameter unit; for Hertz the switch)."""
    linear_value: float
    linear_error: float
    linear_delta_chi2: float
    # refinement
    refined: bool = False
    value: float = math.nan
    error: float = math.nan
    chi2: float = math.nan
    dof: int = 0
    n_lost: int = 0
    comparison: Comparison | None = field(default=None, repr=False)
    table: pl.DataFrame | None = field(default=None, repr=False)
    fit_points: list[tuple[float, float]] = field(default_factory=list, repr=False)
    note: str = ""
    parabola_error: bool = False
    """The fit is the vertex of a parabola the score follows round it (its error the
    parabola's curvature), not the best of scattered evaluations (see
    :attr:`selection_gain`)."""
    base_chi2: float = math.nan
    n: int = 0
    score: float = math.nan
    """The discrepancy score S at the fit (:mod:`pmill_rs.discrepancy`; NaN with fixed floors)."""
    base_score: float = math.nan
    discrepancy: _disc.Fit | None = field(default=None, repr=False)
    """The discrepancy fitted with the candidate in (None with fixed floors)."""
    linear_delta_score: float = math.nan
    """The screening's Δχ² at the discrepancy fitted to the model it was screened on (the
    first-order score gain of a set never refined; with ``select=True``
    ``linear_delta_chi2`` weighs by the prior-centre discrepancy instead)."""

    @property
    def chi2_dof(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else math.nan

    @property
    def delta_chi2(self) -> float:
        """The evidence gain before the parameter penalty: S_baseline − S_fit with the
        estimated discrepancy (−2 ln of the posterior ratio), χ²_baseline − χ²_fit with fixed
        floors (positive: the effect helps)."""
        if math.isfinite(self.score) and math.isfinite(self.base_score):
            return self.base_score - self.score
        return self.base_chi2 - self.chi2

    @property
    def delta_aic(self) -> float:
        """AIC_baseline − AIC_fit = Δχ² − 2 k (k = 1 fitted parameter)."""
        return self.delta_chi2 - 2.0

    @property
    def delta_bic(self) -> float:
        """BIC_baseline − BIC_fit = Δχ² − k ln n."""
        return self.delta_chi2 - math.log(max(self.n, 1))

    @property
    def null_z(self) -> float:
        """How many fit errors the fitted value lies from the value at which the candidate
        does nothing (its null; for a mis-set parameter its value in the model so far): NaN
        when either is unknown."""
        null = self.spec.null
        if null is None or not (math.isfinite(self.error) and self.error > 0 and math.isfinite(self.value)):
            return math.nan
        return abs(self.value - null) / self.error

    @property
    def selection_gain(self) -> float:
        """The score gain the forward selection and its probabilities credit. A fit whose
        score follows a parabola round its vertex (:attr:`parabola_error`) is credited its
        Δχ². A fit that is only the best of scattered evaluations is credited the gain of
        its better neighbour on the search axis (the nearest evaluation on either side, the
        null among them): a chaotic score can dip at one evaluation by 20–30 units — a
        13-condition run gained Δχ² 27 at rolling resistance 0.006 with neither neighbour
        lower than the model without it — while a real effect's minimum is wider than the
        evaluations' spacing (the same run: mill_speed_factor 0.876, truth 0.88, Δχ² 214)."""
        if self.parabola_error or len(self.fit_points) < 2 or not math.isfinite(self.base_score):
            return self.delta_chi2
        pts = sorted(self.fit_points)
        k = min(range(len(pts)), key=lambda i: pts[i][1])
        near = [pts[i][1] for i in (k - 1, k + 1) if 0 <= i < len(pts)]
        return min(self.delta_chi2, self.base_score - min(near))

    @property
    def selection_delta_bic(self) -> float:
        """:attr:`selection_gain` − k ln n: the forward selection's ΔBIC."""
        return self.selection_gain - math.log(max(self.n, 1))


@dataclass(eq=False)
class Diagnosis:
    """The result of :func:`diagnose` (SI units)."""

    model: Any
    measurements: pl.DataFrame = field(repr=False)
    baseline: Comparison = field(repr=False)
    baseline_table: pl.DataFrame = field(repr=False)
    baseline_chi2: float
    n: int
    """Scored rows (those the baseline predicts)."""
    candidates: list[CandidateResult] = field(repr=False)
    floor: float
    floors: dict[str, tuple[float, float]]
    """The definition-dependent observables' (relative, absolute) floors."""
    threshold: float
    acceptable: float
    best: CandidateResult | None
    """The claimed missing effect, or None."""
    verdict: str
    screened_comparison: Comparison | None = field(default=None, repr=False)
    """The best candidate at its screened (linear) value: the middle step of the history."""
    wall_time_s: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)
    evaluations: int = 0
    """Model variants simulated (each on every condition of the table): the diagnosis's
    cost in simulator calls, the probes apart."""
    mill_runs: int = 0
    """Mill simulations those variants took (conditions × starts; drop tests apart)."""
    fits: bool = False
    """The model as given fits: no candidate is claimed and every discrepancy scale the
    baseline needs is plausible (:mod:`pmill_rs.discrepancy`)."""
    claimed: list[Claim] = field(default_factory=list)
    """What is claimed missing, as (effect, parameter path, value, error) records; empty
    when nothing is."""
    discrepancy: _disc.Fit | None = field(default=None, repr=False)
    """The baseline's fitted discrepancy (None with fixed floors)."""
    ensembles: dict[Any, EnsembleInfo] = field(default_factory=dict, repr=False)
    """The probe of each mill condition's starts, by (n_balls, rpm, restitution_preset,
    counting_rule)."""
    ensemble: dict[tuple[int, float, float], int] = field(default_factory=dict)
    """Starts each multistable condition was predicted from (the others: one)."""
    plausible: float = 5.0
    outside_catalog: bool = False
    """The misfit is more than the discrepancy and no candidate explains it."""
    selected: list[CandidateResult] = field(default_factory=list, repr=False)
    """The forward selection's choices, in order (their one-parameter fits)."""
    alternative: list[CandidateResult] = field(default_factory=list, repr=False)
    """With ``select=True``, the choices of the path not taken: when round 0 was a near
    tie (the runner-up within :data:`ALTERNATIVE_GAP` × ``threshold`` of the leader), the
    selection was followed from the runner-up too, and its sets entered the
    probabilities; empty otherwise."""
    rounds: list[list[CandidateResult]] = field(default_factory=list, repr=False)
    """Every round's candidates (round 0 is :attr:`candidates`)."""
    joint: _JointFit | None = field(default=None, repr=False)
    """The joint refit of the selected set (two or more)."""
    path_steps: list[tuple[str, Comparison, float]] = field(default_factory=list, repr=False)
    """(label, comparison, score S) of baseline → + A → + A + B → joint refit."""
    separating: pl.DataFrame | None = field(default=None, repr=False)
    """With ``select=True``, the drop tests that would tell the most probable set from the
    runner-up (:func:`_separating_tests`: ``observable``, ``surface``, ``impact_speed``,
    ``top``, ``runner_up``, ``sigma``, ``z``), most separating first: what to measure to
    decide when P < :data:`DECISIVE`, or to check a claim that is; None without a fitted
    runner-up."""
    probabilities: pl.DataFrame | None = field(default=None, repr=False)
    """One row per candidate set considered ("nothing missing" included): ``set``,
    ``members``, ``k``, ``score``, ``bic``, ``delta_bic`` (against nothing missing),
    ``probability`` (BIC weights with a multiplicity prior, summing to 1; see
    :func:`_probabilities`), ``source`` (``fit``, ``screened``: the linear screening's Δχ²,
    ``joint``), most probable first."""

    @property
    def path(self) -> pl.DataFrame:
        """The selection path, baseline → + A → + A + B (→ joint refit): ``step``,
        ``version``, ``score`` (S, lower is better), ``chi2_dof`` (plain, of the comparison)
        and ``nrmse``, the error falling at each step."""
        rows = []
        for i, (lbl, comp, sc) in enumerate(self.path_steps):
            rows.append({"step": i, "version": lbl, "score": float(sc), "chi2_dof": comp.chi2_dof, "nrmse": comp.nrmse})
        return pl.DataFrame(rows, schema={"step": pl.Int64, "version": pl.Utf8, "score": pl.Float64, "chi2_dof": pl.Float64, "nrmse": pl.Float64})

    @property
    def multistable(self) -> list[EnsembleInfo]:
        """Conditions whose probe starts split into regimes."""
        return [e for e in self.ensembles.values() if e.multistable]

    @property
    def baseline_dof(self) -> int:
        return self.n

    @property
    def baseline_chi2_dof(self) -> float:
        return self.baseline_chi2 / self.n if self.n else math.nan

    @property
    def fitted_model(self) -> Any:
        """The model with every claim at its fitted value (None without a claim)."""
        if not self.claimed:
            return None
        return set_params(self.model, {c.path: c.value for c in self.claimed})

    @property
    def unexplained(self) -> dict[str, float]:
        """What misfit remains: χ², dof, χ²/dof and the excess χ² − dof of the best refined
        candidate (or the baseline without one), and the fraction of the baseline's excess
        it removed."""
        best = self.best or self._best_refined()
        chi2, dof = (best.chi2, best.dof) if best else (self.baseline_chi2, self.n)
        base_excess = self.baseline_chi2 - self.n
        frac = (self.baseline_chi2 - chi2) / base_excess if base_excess > 0 else math.nan
        return {"chi2": chi2, "dof": float(dof), "chi2_dof": chi2 / dof if dof else math.nan, "excess": chi2 - dof, "explained_fraction": frac}

    def _best_refined(self) -> CandidateResult | None:
        ref = [c for c in self.candidates if c.refined and math.isfinite(c.chi2)]
        return max(ref, key=lambda c: c.delta_bic) if ref else None

    @property
    def ranking(self) -> pl.DataFrame:
        """One row per candidate, best first: refined candidates by ΔBIC, then the others by
        their screened Δχ². Columns: ``rank``, ``effect``, ``param``, ``linear_value``,
        ``linear_error``, ``linear_delta_chi2``, ``refined``, ``value``, ``error``,
        ``chi2``, ``dof``, ``chi2_dof``, ``delta_chi2``, ``delta_aic``, ``delta_bic``,
        ``fixes``, ``worsens``, ``note``."""
        rows = []
        for i, c in enumerate(self.ordered()):
            fx, wo = self.fixes_worsens(c)
            rows.append(
                {
                    "rank": i + 1,
                    "effect": c.effect,
                    "param": c.path,
                    "linear_value": c.linear_value,
                    "linear_error": c.linear_error,
                    "linear_delta_chi2": c.linear_delta_chi2,
                    "refined": c.refined,
                    "value": c.value,
                    "error": c.error,
                    "chi2": c.chi2,
                    "dof": c.dof,
                    "chi2_dof": c.chi2_dof,
                    "delta_chi2": c.delta_chi2 if c.refined else math.nan,
                    "delta_aic": c.delta_aic if c.refined else math.nan,
                    "delta_bic": c.delta_bic if c.refined else math.nan,
                    "fixes": ", ".join(fx),
                    "worsens": ", ".join(wo),
                    "note": c.note,
                }
            )
        return pl.DataFrame(rows)

    def ordered(self) -> list[CandidateResult]:
        ref = sorted((c for c in self.candidates if c.refined), key=lambda c: -(c.delta_bic if math.isfinite(c.chi2) else -math.inf))
        rest = sorted((c for c in self.candidates if not c.refined), key=lambda c: -np.nan_to_num(c.linear_delta_chi2, nan=-1.0))
        return ref + rest

    def rank_of(self, effect: str) -> int:
        """1-based rank of ``effect`` in :attr:`ranking`."""
        for i, c in enumerate(self.ordered()):
            if c.effect == effect:
                return i + 1
        raise KeyError(effect)

    def candidate(self, effect: str) -> CandidateResult:
        for c in self.candidates:
            if c.effect == effect:
                return c
        raise KeyError(f"no candidate {effect!r} (have: {', '.join(c.effect for c in self.candidates)})")

    def by_observable(self, c: CandidateResult | None = None, *, plain: bool = False) -> pl.DataFrame:
        """χ² per observable (with the discrepancy term; ``plain``: without it, measurement
        and simulation σ only): baseline, and with candidate ``c`` fitted."""
        z = "z" if plain else "z_eff"
        base = self.baseline_table.filter(pl.col("row").is_in(self._scored)).group_by("observable", maintain_order=True).agg((pl.col(z) ** 2).sum().alias("chi2_baseline"), pl.len().alias("n"))
        if c is None or c.table is None:
            return base
        fit = c.table.filter(pl.col("row").is_in(self._scored)).group_by("observable", maintain_order=True).agg((pl.col(z).fill_null(5.0) ** 2).sum().alias("chi2_fit"))
        return base.join(fit, on="observable", how="left")

    @property
    def _scored(self) -> list[int]:
        return self.baseline_table.filter(pl.col("used"))["row"].to_list()

    def fixes_worsens(self, c: CandidateResult) -> tuple[list[str], list[str]]:
        """Observables (and mill / drop-test condition groups) whose χ² the fitted candidate
        lowers by at least a third and by more than 4 (fixes), or raises by more than a half
        and by more than 4 (worsens). With the estimated discrepancy the yardstick is the
        plain χ² (measurement and simulation σ), since each fit has its own discrepancy
        scales and a baseline's inflated scale would hide what the candidate fixes."""
        if c.table is None:
            return [], []
        fixes, worse = [], []
        for r in self.by_observable(c, plain=self.discrepancy is not None).iter_rows(named=True):
            b, f = r["chi2_baseline"], r["chi2_fit"]
            if f is None:
                continue
            if b - f > 4 and f < b * 2 / 3:
                fixes.append(r["observable"])
            elif f - b > 4 and f > 1.5 * b:
                worse.append(r["observable"])
        return fixes, worse

    def history(self) -> pl.DataFrame:
        """The score history (plain χ² of :func:`pmill_rs.comparison.compare`): baseline → with
        the chosen effect at its screened value → recalibrated (the full fit)."""
        entries: list[tuple[str, Comparison]] = [("baseline", self.baseline)]
        best = self.best or self._best_refined()
        if best is not None and self.screened_comparison is not None:
            entries.append((f"+ {best.effect} (screened)", self.screened_comparison))
        if best is not None and best.comparison is not None:
            entries.append((f"+ {best.effect} (recalibrated)", best.comparison))
        return history(entries)

    def to_dict(self) -> dict[str, Any]:
        """The result as plain data (what ``pmill diagnose --json`` prints, less the wall
        time): the verdict, the claims, the ranking, the probabilities, the separating drop
        tests, the baseline's χ²/dof and the number of model variants simulated. The same
        data and settings give the same dict on every machine, bit for bit."""

        def rows(df: pl.DataFrame | None) -> list[dict[str, Any]] | None:
            return None if df is None else [dict(r) for r in df.iter_rows(named=True)]

        return {
            "verdict": self.verdict,
            "fits": self.fits,
            "claimed": [{"effect": c.effect, "path": c.path, "value": c.value, "error": c.error, "kind": c.kind} for c in self.claimed],
            "ranking": rows(self.ranking),
            "probabilities": rows(self.probabilities.drop("members")) if self.probabilities is not None else None,
            "separating": rows(self.separating),
            "baseline_chi2_dof": self.baseline_chi2_dof,
            "model_variants": self.evaluations,
        }

    def summary(self) -> str:
        """The verdict and ranking as text."""
        if self.discrepancy is not None:
            head = f"diagnosis over {len(self.candidates)} candidates, {self.n} scored rows, model discrepancy estimated per observable ({self.wall_time_s:.0f} s, {self.evaluations} model variants simulated)"
            lines = [head, f"  baseline χ²/dof = {self.baseline_chi2_dof:.3g} with the discrepancy (plain χ²/dof {self.baseline.chi2_dof:.3g}); fits: {self.fits}"]
            lines.append("  discrepancy scales (baseline; prior centre, plausible up to ×" + f"{self.plausible:g}): " + self.discrepancy_text(self.discrepancy))
        else:
            lines = [
                f"diagnosis over {len(self.candidates)} candidates, {self.n} scored rows, model-discrepancy floor {self.floor:.0%}{self._floors_text()} ({self.wall_time_s:.0f} s)",
                f"  baseline χ²/dof = {self.baseline_chi2_dof:.3g} (χ² = {self.baseline_chi2:.4g}; plain χ²/dof without the floor {self.baseline.chi2_dof:.3g})",
            ]
        for e in self.multistable:
            lines.append(f"  multistable: {e.describe()} (predicted from {self.ensemble.get(e.key[:3], 1)} starts)")
        for i, c in enumerate(self.ordered()):
            if c.refined:
                lines.append(
                    f"  {i + 1}. {c.effect:<19} {c.path} = {c.value:.4g} ± {c.error:.2g}  χ²/dof = {c.chi2_dof:.3g}  Δχ² = {c.delta_chi2:.1f}  ΔBIC = {c.delta_bic:.1f}"
                    + (f"  ({c.note})" if c.note else "")
                )
            elif not np.any(np.nan_to_num(c.signature) != 0):
                lines.append(f"  {i + 1}. {c.effect:<19} screened only: moves none of these predictions (no signature)")
            elif c.spec.null is None:
                lines.append(f"  {i + 1}. {c.effect:<19} screened only: {c.note}, linear Δχ² = {c.linear_delta_chi2:.1f}")
            else:
                lines.append(f"  {i + 1}. {c.effect:<19} screened only: {c.path} ≈ {c.linear_value:.3g} ± {c.linear_error:.2g}, linear Δχ² = {c.linear_delta_chi2:.1f}")
        if len(self.path_steps) > 1:
            lines.append("  selection path: " + " → ".join(f"{lbl} (S {sc:.1f}, plain χ²/dof {comp.chi2_dof:.3g})" for lbl, comp, sc in self.path_steps))
        if self.alternative:
            lines.append("  also followed (round 0 a near tie): " + " → ".join(f"+ {c.effect} ({c.path} = {c.value:.4g})" for c in self.alternative))
        if self.joint is not None:
            j = self.joint
            corr = ", ".join(f"ρ({j.paths[a]}, {j.paths[b]}) = {j.correlation[a, b]:+.2f}" for a in range(len(j.paths)) for b in range(a + 1, len(j.paths)))
            lines.append(f"  joint refit ({j.evaluations} evaluations{'; ' + j.note if j.note else ''}): " + ", ".join(f"{p} = {j.values[p]:.4g} ± {j.errors[p]:.2g}" for p in j.paths) + (f"; {corr}" if corr else ""))
        if self.probabilities is not None and self.probabilities.height:
            lines.append("  most probable sets: " + ", ".join(f"{r['set']} {r['probability']:.3g}" for r in self.probabilities.head(4).iter_rows(named=True)))
        u = self.unexplained
        lines.append(f"  verdict: {self.verdict}")
        lines.append(f"  unexplained misfit: χ²/dof = {u['chi2_dof']:.3g} (excess χ² − dof = {u['excess']:.1f}; {np.nan_to_num(u['explained_fraction'], nan=0.0):.0%} of the baseline's excess explained)")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    @staticmethod
    def discrepancy_text(f: _disc.Fit) -> str:
        def one(o: str) -> str:
            kind, t0 = f.prior[o]
            t = f.tau[o]
            return f"{o} {t:.2%} (τ0 {t0:.0%})" if kind == "relative" else f"{o} {t:.3g} (τ0 {t0:g})"

        return ", ".join(one(o) for o in f.tau)

    def _floors_text(self) -> str:
        used = set(self.baseline_table.filter(pl.col("used"))["observable"].to_list())
        def pair(r: float, a: float) -> str:
            return " + ".join(([f"{r:.0%}"] if r else []) + ([f"{a:g} absolute"] if a else [])) or "none"

        parts = [f"{k} {pair(r, a)}" for k, (r, a) in self.floors.items() if k in used]
        return f" ({', '.join(parts)})" if parts else ""

    # ----------------------------------------------------------------- report

    def plot_signatures(self, path: str | Path | None = None, *, k: int | None = None) -> Any:
        """One panel per candidate (best first, ``k`` of them): the baseline's residual
        pattern z (black, in σ_eff) beside the change the candidate's signature predicts at
        its fitted (or screened) value, in the same units (colour), over the scored rows
        grouped by observable."""
        from matplotlib.figure import Figure

        cands = self.ordered()[: k or len(self.candidates)]
        rows = self._scored
        # Rows grouped by observable (stable, so conditions keep their order within a group);
        # ``order`` carries the signatures, which are in scored-row order, along.
        bt = self.baseline_table.filter(pl.col("row").is_in(rows)).with_row_index("_i").sort("observable", maintain_order=True)
        order = bt["_i"].to_numpy()
        z = bt["z_eff"].to_numpy()
        sig = bt["sigma_eff"].to_numpy()
        obs = bt["observable"].to_list()
        ncol = 2
        nrow = max(1, math.ceil(len(cands) / ncol))
        fig = Figure(figsize=(7.0 * ncol, 2.6 * nrow), layout="constrained")
        x = np.arange(len(rows))
        bounds = [i for i in range(1, len(obs)) if obs[i] != obs[i - 1]]
        for i, c in enumerate(cands):
            ax = fig.add_subplot(nrow, ncol, i + 1)
            theta = c.value if c.refined and math.isfinite(c.value) else c.linear_value
            dtheta = theta - (c.spec.null if c.spec.null is not None else 0.0) if c.spec.null is not None else 1.0
            shift = c.signature[order] * dtheta / sig
            ax.bar(x - 0.2, z, width=0.4, color="0.2", label="residual z (baseline)")
            ax.bar(x + 0.2, np.nan_to_num(shift), width=0.4, color="C1" if c is (self.best or None) else "C0", label="signature × fitted Δθ / σ")
            for b in bounds:
                ax.axvline(b - 0.5, color="0.8", lw=0.8)
            ax.axhline(0, color="0.5", lw=0.6)
            ax.set_title(f"{i + 1}. {c.effect}" + (f"  (χ²/dof {c.chi2_dof:.2g})" if c.refined else "  (screened)"), fontsize=9)
            ax.set_ylabel("σ_eff")
            if i == 0:
                ax.legend(fontsize=7, loc="best")
            centers = []
            start = 0
            for b in bounds + [len(obs)]:
                centers.append(((start + b - 1) / 2, obs[start]))
                start = b
            ax.set_xticks([cc for cc, _ in centers])
            ax.set_xticklabels([o.replace("_", "\n") for _, o in centers], fontsize=6)
        if path is not None:
            p = Path(path)
            p.parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(p, dpi=100)
        return fig

    def plot_fits(self, path: str | Path | None = None) -> Any:
        """χ² (with the floor) against the parameter for every refined candidate."""
        from matplotlib.figure import Figure

        ref = [c for c in self.ordered() if c.refined]
        fig = Figure(figsize=(4.2 * max(1, len(ref)), 3.0), layout="constrained")
        for i, c in enumerate(ref):
            ax = fig.add_subplot(1, max(1, len(ref)), i + 1)
            pts = sorted(c.fit_points)
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=3)
            ax.axhline(self.baseline_chi2, color="0.5", ls="--", lw=0.8, label="baseline")
            if math.isfinite(c.value):
                ax.axvline(c.value, color="C1", lw=0.8)
            ax.set_xscale("log" if c.spec.log else "linear")
            ax.set_yscale("log")
            ax.set_xlabel(c.path)
            ax.set_ylabel("χ² (with floor)")
            ax.set_title(c.effect, fontsize=9)
        if path is not None:
            p = Path(path)
            p.parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(p, dpi=100)
        return fig

    def report(self, directory: str | Path, *, title: str = "Diagnosis: which effect is missing?") -> Path:
        """Write ``diagnosis.md`` (verdict, ranking table, per-observable χ² of the best
        candidates, error history), ``figures/signatures.png``, ``figures/fits.png``,
        ``figures/error_history.png``, ``ranking.csv`` and ``history.csv`` in
        ``directory``, plus the recalibrated comparison's own report under
        ``recalibrated/``. Returns the path of ``diagnosis.md``."""
        from .plot import error_history, markdown_table, write_html

        d = Path(directory)
        (d / "figures").mkdir(parents=True, exist_ok=True)
        self.plot_signatures(d / "figures" / "signatures.png")
        self.plot_fits(d / "figures" / "fits.png")
        h = self.history()
        error_history(h, d / "figures" / "error_history.png")
        rk = self.ranking
        rk.write_csv(d / "ranking.csv")
        h.write_csv(d / "history.csv")
        u = self.unexplained
        lines = [
            f"# {title}",
            "",
            f"**Verdict:** {self.verdict}",
            "",
            (
                f"Baseline: χ²/dof = {self.baseline_chi2_dof:.3g} over {self.n} rows with the model discrepancy estimated per observable "
                f"({self.discrepancy_text(self.discrepancy)}; plausible up to ×{self.plausible:g} the prior centre τ0); without it χ²/dof = {self.baseline.chi2_dof:.3g}. "
                f"The model fits: **{self.fits}**. Claimed: " + (", ".join(f"{c.effect} ({c.path} = {c.value:.4g} ± {c.error:.2g})" for c in self.claimed) or "nothing") + "."
                if self.discrepancy is not None
                else f"Baseline: χ²/dof = {self.baseline_chi2_dof:.3g} over {self.n} rows (σ_eff includes a {self.floor:.0%} model-discrepancy floor{self._floors_text()}; without it χ²/dof = {self.baseline.chi2_dof:.3g})."
            ),
            *[f"Multistable: {e.describe()}; predicted from {self.ensemble.get(e.key[:3], 1)} starts." for e in self.multistable],
            f"Unexplained misfit after the best candidate: χ²/dof = {u['chi2_dof']:.3g}, excess χ² − dof = {u['excess']:.1f} "
            f"({np.nan_to_num(u['explained_fraction'], nan=0.0):.0%} of the baseline's excess explained).",
            (
                f"A candidate is claimed when it beats the discrepancy alone by ΔBIC ≥ {self.threshold:g} and leaves every discrepancy scale plausible (ΔBIC and Δχ² columns: the score S of pmill_rs.discrepancy)."
                if self.discrepancy is not None
                else f"A candidate is claimed when ΔBIC ≥ {self.threshold:g} and its χ²/dof ≤ {self.acceptable:g}."
            ),
            "",
            "## Ranking",
            "",
            markdown_table(rk.drop("note"), None),
            "",
            "Screened: linear projection of the residuals on the signature (`linear_*`); refined: a full fit of the parameter (`value ± error`, χ² with the floor).",
            "",
            "## Signatures beside the residual pattern",
            "",
            "Black: the baseline's residuals z (in σ_eff). Colour: how the candidate moves each prediction at its fitted value, in the same units. "
            "An effect that explains the misfit reproduces the black pattern.",
            "",
            "![signatures](figures/signatures.png)",
            "",
            "![fits](figures/fits.png)",
            "",
            "## χ² by observable (with the floor)",
            "",
        ]
        for c in [c for c in self.ordered() if c.refined][:3]:
            lines += [f"### {c.effect}", "", markdown_table(self.by_observable(c), None), ""]
        lines += ["## Error history", "", markdown_table(h.filter(pl.col("observable") == "overall"), None), "", "![error history](figures/error_history.png)", ""]
        if len(self.path_steps) > 1:
            lines += ["## Selection path", "", "Forward selection: each step adds the candidate that most improves the score S (lower is better) of the model before it.", "", markdown_table(self.path, None), ""]
        if self.alternative:
            lines += [
                "Round 0 was a near tie, so the selection was also followed from its runner-up; its sets are among the probabilities: "
                + " → ".join(f"+ {c.effect} ({c.path} = {c.value:.4g})" for c in self.alternative)
                + ".",
                "",
            ]
        if self.probabilities is not None and self.probabilities.height:
            lines += [
                "## Probabilities of the candidate sets",
                "",
                "BIC weights, P ∝ exp(−BIC/2) with BIC = S + k ln n; `screened` rows use the linear screening's Δχ² (a first-order estimate).",
                "",
                markdown_table(self.probabilities.drop("members").head(12), None),
                "",
            ]
        if self.separating is not None:
            lines += [
                "## What would tell the runner-up apart",
                "",
                "Drop tests predicted by the most probable set (`top`) and by the runner-up, and how many standard uncertainties of such a measurement apart they are (`z`): what to measure to decide between them, or to check the claim.",
                "",
            ]
            z_max = float(self.separating["z"].max()) if self.separating.height else 0.0
            if z_max < SEPARATES_Z:
                lines += [
                    f"None of them separates the two by {SEPARATES_Z:g} σ (at most {z_max:.1f} σ): the sets differ in the mill observables only, and more mill conditions (other fillings or speeds) would tell them apart.",
                    "",
                ]
            lines += [markdown_table(self.separating, None), ""]
        best = self.best or self._best_refined()
        if best is not None and best.comparison is not None:
            best.comparison.report(d / "recalibrated", history=h, title=f"Recalibrated: + {best.effect}")
            lines += [f"The recalibrated model's comparison: [recalibrated/report.md](recalibrated/report.md).", ""]
        p = d / "diagnosis.md"
        p.write_text("\n".join(lines), encoding="utf-8")
        write_html(p)
        return p


# ---------------------------------------------------------------------------------------
# diagnose
# ---------------------------------------------------------------------------------------


def _comparisons(
    models: list[Any],
    meas: pl.DataFrame,
    revolutions: float,
    warmup: float,
    workers: int,
    progress: bool | None,
    rate_constant: float | None,
    n_fitted: int = 0,
    ensemble: Any = None,
    infos: dict[Any, EnsembleInfo] | None = None,
) -> list[Comparison]:
    spread = {k[:3]: e.spread() for k, e in (infos or {}).items() if e.multistable}
    preds = predict_many(models, meas, revolutions, warmup, workers=workers, progress=progress, ensemble=ensemble, spread=spread)
    return [compare(m, meas, predictions=p, rate_constant=rate_constant, n_fitted=n_fitted) for m, p in zip(models, preds)]


def probe_multistable(
    model: Any, measurements: _meas.Source, *, starts: int = 6, revolutions: float = 4, warmup: float = 5, workers: int = 2, progress: bool | None = None
) -> dict[Any, EnsembleInfo]:
    """Short probes of every mill condition of ``measurements`` from ``starts`` starts
    (``Model.start`` 0..starts-1), ``revolutions`` recorded revolutions each after
    ``warmup``: which conditions' outcome depends on the start. Returns the
    :class:`~pmill_rs.comparison.EnsembleInfo` of each condition, by (n_balls, rpm,
    restitution_preset, counting_rule); ``.multistable`` marks those whose starts split into
    regimes (rolling or tumbling at 5–6 balls). A probe costs ``starts`` × (``warmup`` +
    ``revolutions``) revolutions per condition, about as much as two 20-revolution runs."""
    if isinstance(starts, bool) or not isinstance(starts, int) or starts < 2:
        raise invalid("probe_starts", starts, "must be an integer >= 2 (starts to tell regimes apart)")
    meas = _meas.load(measurements)
    variants = _mill_variants(model, meas)
    jobs = [(key, v.replace(start=k)) for key, v in variants.items() for k in range(starts)]
    runs = _run_many([m for _, m in jobs], float(revolutions), float(warmup), workers, progress)
    by: dict[Any, list[Any]] = {}
    for (key, _), r in zip(jobs, runs):
        by.setdefault(key, []).append(r)
    return {key: ensemble_info(key, rs) for key, rs in by.items()}


def _spec_model(model: Any, spec: Spec, x: float) -> Any:
    return set_params(model, {spec.path: x})


def _chi2(sc: _Score) -> float:
    return sc.chi2


def _linear_fit(sig: np.ndarray, r: np.ndarray, sigma: np.ndarray, spec: Spec, clip: bool) -> tuple[float, float, float]:
    """The screening's weighted projection of the residuals ``r`` on a signature: (the
    parameter's offset from its null value — for a switch, the amplitude —, its error, the
    Δχ² it removes). ``clip``: the offset is held to the search range (a switch's amplitude
    to ≥ 0), and Δχ² = 2 a Σwsr − a² Σws² is what that offset removes — an unphysical
    negative friction gains nothing it could not have."""
    w = 1.0 / sigma**2
    ss = _exact.fsum((w * sig**2).tolist())
    sr = _exact.fsum((w * sig * r).tolist())
    if not ss > 0:
        return math.nan, math.nan, 0.0
    a = sr / ss
    err = 1.0 / math.sqrt(ss)
    if not clip:
        return a, err, sr * sr / ss
    if spec.null is not None:
        a = min(max(a, spec.lower - spec.null), spec.upper - spec.null)
    else:
        a = max(a, 0.0)
    return a, err, 2.0 * a * sr - a * a * ss


def _prior_sigma(table: pl.DataFrame, prior: dict[str, tuple[str, float]]) -> np.ndarray:
    """σ of each row of ``table`` with its observable's discrepancy at the prior centre τ0:
    √(σ² + σ_pred² + (τ0 × prediction)²) for a relative prior, √(σ² + σ_pred² + τ0²) for an
    absolute one (rows of an observable without a prior keep ``sigma_eff``)."""
    sm = table["sigma"].to_numpy().astype(float)
    sp = np.nan_to_num(table["prediction_sigma"].fill_null(0.0).to_numpy().astype(float), nan=0.0)
    p = table["prediction"].fill_null(float("nan")).to_numpy().astype(float)
    out = table["sigma_eff"].to_numpy().astype(float).copy()
    for i, o in enumerate(table["observable"].to_list()):
        if o in prior:
            kind, t0 = prior[o]
            d = t0 * abs(p[i]) if kind == "relative" else t0
            out[i] = math.sqrt(sm[i] ** 2 + sp[i] ** 2 + d * d)
    return out


def _surrogate_round(chosen: list[CandidateResult], pts: dict[str, dict[float, _Score]], evaluate: Any, base: _Score, threshold: float, fitted: dict[str, tuple[float, float | None, str]]) -> None:
    """The surrogate refinement of a round's ``chosen`` candidates (see :func:`diagnose`,
    ``refinement``): every candidate's first design in one pool, then
    :func:`pmill_rs._fitting.surrogate_refine` for those that can still win the round. The baseline is the
    evaluation at a candidate's null value, free. Fills ``fitted`` (effect -> (u, error in
    u or None, note))."""
    start: dict[str, tuple[float, float]] = {}
    batch: list[tuple[CandidateResult, float]] = []
    for c in chosen:
        sp = c.spec
        if sp.null is not None and sp.lower <= sp.null <= sp.upper:
            pts[c.effect][float(sp.to_u(sp.null))] = base
        x = c.linear_value if math.isfinite(c.linear_value) else sp.probe
        u_c = float(np.clip(sp.to_u(min(max(x, sp.lower), sp.upper)), 0.0, 1.0))
        s_u = c.linear_error / max(sp.dx_du(u_c), 1e-300) if math.isfinite(c.linear_error) else 0.1
        h = float(np.clip(2.0 * s_u, 0.06, 0.2))
        start[c.effect] = (u_c, h)
        for o in (-1.0, -1.0 / 3.0, 1.0 / 3.0, 1.0):
            u = float(np.clip(u_c + o * h, 0.0, 1.0))
            if all(abs(u - v) > 1e-3 for v in pts[c.effect]) and all(abs(u - v) > 1e-3 for cc, v in batch if cc is c):
                batch.append((c, u))
    evaluate(batch)
    best = {c.effect: min(sc.chi2 for sc in pts[c.effect].values()) for c in chosen}
    lead = min(best.values())
    for c in chosen:
        u_c, h = start[c.effect]
        b = best[c.effect]
        u_b = min(pts[c.effect], key=lambda u: pts[c.effect][u].chi2)
        uu = sorted(pts[c.effect])
        # Bracketed: evaluations within two design widths on both sides of the best one (the
        # baseline at a distant null value does not count), or the best at a bound of the
        # search range. A best point at the design's edge may still be falling steeply
        # towards a minimum that wins the round.
        near = [u for u in uu if abs(u - u_b) <= 2.0 * h]
        bracketed = min(near) < u_b < max(near) or u_b <= 1e-9 or u_b >= 1 - 1e-9
        if c is not chosen[0] and bracketed and b > lead + max(2.0 * threshold, 0.1 * b):
            # A clear loser of the round: the parabola through its design, or its best point.
            q = quadratic(pts[c.effect], _chi2)
            err = None
            if q is not None and q[0][0] > 0:
                err = 1.0 / math.sqrt(q[0][0])
            fitted[c.effect] = (u_b, err, f"fitted on its first design only (its best point scores {b - lead:.0f} above the round's best)")
            continue
        fitted[c.effect] = _surrogate_fit(pts[c.effect], lambda us, c=c: evaluate([(c, u) for u in us]), u_c, h)


def _surrogate_fit(points: dict[float, _Score], evaluate: Any, u_c: float, h: float) -> tuple[float, float | None, str]:
    u, err, sigma, note = surrogate_refine(points, evaluate, u_c, h, score=_chi2)
    jitter = f"score jitter σ_S {sigma:.2g} about the parabola" if math.isfinite(sigma) else ""
    return u, err, "; ".join(x for x in (note, jitter) if x)


@dataclass
class _JointFit:
    """The joint refit of a selected set (see :func:`diagnose`)."""

    paths: list[str]
    values: dict[str, float]
    errors: dict[str, float]
    covariance: np.ndarray
    """Covariance of the parameters (SI units, in ``paths`` order)."""
    correlation: np.ndarray
    score: _Score
    accepted: bool
    """The surrogate's vertex was at least as good as the design's best point; otherwise
    the sequential values stand."""
    evaluations: int
    note: str = ""
    curvature_resolved: bool = False
    """The design resolved the score's curvature above its jitter, so ``errors`` and
    ``covariance`` are the quadratic's (2 H⁻¹ round the design's centre, the sequential
    values), whether or not its vertex was accepted."""


def _respec(current: Any, sp: Spec) -> Spec:
    """``sp`` for the model so far: null values and ranges that hang on the model's own
    parameters (a wall friction's null is the model's μ) follow a parameter chosen earlier."""
    if sp.kind == "parameter" and sp.effect in PARAMETERS:
        return parameter_spec(current, sp.effect)
    if sp.effect in SEARCH:
        return spec_for(current, sp.effect)
    return sp


def _joint_fit(model: Any, selected: list[CandidateResult], *, say: Any, evaluate: Any) -> _JointFit:
    specs = [c.spec for c in selected]
    k = len(specs)
    u0 = np.array([sp.to_u(c.value) for sp, c in zip(specs, selected)])
    # Steps: twice each one-parameter error (in the unit search axis), within [0.03, 0.15]
    # of the range, so that the design spans the minimum without leaving it.
    h = np.array([min(max(2.0 * c.error / max(sp.dx_du(u), 1e-300), 0.03), 0.15) if math.isfinite(c.error) else 0.08 for sp, c, u in zip(specs, selected, u0)])
    design = [np.zeros(k)]
    for i in range(k):
        for sgn in (-1.0, 1.0):
            d = np.zeros(k)
            d[i] = sgn * h[i]
            design.append(d)
    for i in range(k):
        for j in range(i + 1, k):
            for si, sj in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                d = np.zeros(k)
                d[i], d[j] = si * h[i], sj * h[j]
                design.append(d)
    pts = [np.clip(u0 + d, 0.0, 1.0) for d in design]

    def model_at(u: np.ndarray) -> Any:
        return set_params(model, {sp.path: sp.to_x(float(x)) for sp, x in zip(specs, u)})

    say(f"joint refit of {', '.join(sp.path for sp in specs)}: {len(pts)} design points")
    scores = evaluate([model_at(u) for u in pts])
    y = np.array([sc.chi2 for sc in scores])
    # Quadratic surrogate in the offsets d = u − u0: S ≈ c + g·d + ½ dᵀ H d.
    D = np.array([u - u0 for u in pts])
    # The Hessian's entries (i ≤ j) follow the gradient in the coefficients, in this order.
    pairs = [(i, j) for i in range(k) for j in range(i, k)]
    cols = [np.ones(len(pts))] + [D[:, i] for i in range(k)] + [D[:, i] * D[:, j] * (0.5 if i == j else 1.0) for i, j in pairs]
    X = np.column_stack(cols)
    coef = _exact.lstsq(X, y)
    g = coef[1 : 1 + k]
    H = np.zeros((k, k))
    for m, (i, j) in enumerate(pairs):
        H[i, j] = H[j, i] = coef[1 + k + m]
    ib = int(np.argmin(y))
    note = ""
    accepted = False
    u_best, sc_best = pts[ib], scores[ib]
    evals = len(pts)
    try:
        ev, vecs = _exact.eigh(H)
        pd = bool(np.all(ev > 0))
    except np.linalg.LinAlgError:
        ev, vecs, pd = np.full(k, math.nan), np.eye(k), False
    # Whether the design resolves the curvature above the score's jitter: the standard error
    # of each eigenvalue of H from the surrogate's residual scatter (its coefficients'
    # covariance σ² (XᵀX)⁻¹, propagated to vᵀHv). A direction whose curvature is within
    # two errors of zero would make 2 H⁻¹ a statement about the jitter, not the data; a
    # resolved one gives the claim its errors even when the vertex is refused (diagnose).
    resid = y - _exact.matvec(X, coef)
    dof = len(y) - X.shape[1]
    s2 = _exact.sum_sq(resid) / dof if dof > 0 else math.nan
    unresolved: list[tuple[float, float]] = []
    if pd and math.isfinite(s2):
        cov_coef = s2 * _exact.pinv(_exact.matmul(X.T, X))
        for lam, v in zip(ev, vecs.T):
            # ∂(vᵀHv)/∂coef: v_i² for a diagonal entry, 2 v_i v_j for an off-diagonal one.
            grad = np.zeros(len(coef))
            for m, (i, j) in enumerate(pairs):
                grad[1 + k + m] = v[i] * v[j] * (1.0 if i == j else 2.0)
            se = math.sqrt(max(_exact.quad_form(grad, cov_coef), 0.0))
            if lam <= 2.0 * se:
                unresolved.append((float(lam), se))
    resolved = pd and not unresolved
    sequential_cov = np.diag([(c.error / max(sp.dx_du(u), 1e-300)) ** 2 if math.isfinite(c.error) else math.nan for sp, c, u in zip(specs, selected, u0)])
    cov_u = 2.0 * _exact.inv(H) if resolved else sequential_cov
    if pd:
        d_star = np.clip(-_exact.solve(H, g), -2 * h, 2 * h)
        u_star = np.clip(u0 + d_star, 0.0, 1.0)
        sc_star = evaluate([model_at(u_star)])[0]
        evals += 1
        if sc_star.chi2 <= y[ib] + max(4.0, 0.1 * y[ib]):
            u_best, sc_best, accepted = u_star, sc_star, True
        else:
            note = "the surrogate's vertex was worse than the design's best point"
        if unresolved:
            lam, se = min(unresolved)
            note = "; ".join(x for x in (note, f"the design does not resolve the curvature above the score's jitter (an eigenvalue {lam:.3g} ± {se:.2g}): sequential errors kept") if x)
    else:
        note = "the score is not convex over the design: sequential errors kept"
    # Errors in the parameters: sequential ones where they were made; the quadratic's at the
    # values reported (the accepted vertex, else the sequential values, the design's centre).
    at = u_best if accepted and resolved else u0
    J = np.diag([sp.dx_du(float(u)) for sp, u in zip(specs, at)])
    cov = _exact.matmul(_exact.matmul(J, cov_u), J)
    sd = np.sqrt(np.abs(np.diag(cov)))
    corr = cov / np.outer(sd, sd) if np.all(sd > 0) else np.full((k, k), math.nan)
    values = {sp.path: sp.to_x(float(u)) for sp, u in zip(specs, u_best)}
    if not accepted:
        values = {c.path: c.value for c in selected}
    errors = {sp.path: float(e) for sp, e in zip(specs, sd)}
    return _JointFit([sp.path for sp in specs], values, errors, cov, corr, sc_best if accepted else scores[0], accepted, evals, note, resolved)


def _probabilities(rounds: list[Any], selected: list[CandidateResult], joint: _JointFit | None, n: int, threshold: float, select: bool = False, path: list[CandidateResult] | None = None, extra: Sequence[tuple[list[Any], list[CandidateResult]]] = ()) -> pl.DataFrame:
    """Posterior probabilities of every candidate set the selection considered, as BIC
    weights: P(set) ∝ π(set) exp(−BIC/2), BIC = S + k ln n (S the discrepancy score, or χ²
    with fixed floors; a screened-only candidate by S − its linear Δχ², a first-order
    estimate) and a prior π(set) ∝ exp(−k ``threshold``/2) for a set of k members: each
    member must earn the claim threshold in ΔBIC before its set outweighs the set without
    it. The claim rule and the probabilities then agree (the claimed set is the most
    probable one), and the prior carries what a plain BIC weight would miss: a fit to a
    chaotic simulator gains a few units of score by chance (the jitter σ_S), and with M
    candidates the best of them gains more (the single-effect benchmark matrix set the
    threshold at 10 on held-out data: no false claim on null data). A set reached twice
    (sequential and joint) keeps its lower BIC. With ``select`` a refined set is credited
    its :attr:`CandidateResult.selection_gain`, as the selection is.

    Round r scores its candidates against its own baseline, the model with the first r
    choices of ``path`` (default ``selected``; the whole selection path when the claim was
    cut short), with the discrepancy refitted to it, so its scores sit on a scale of their
    own. A set of round r therefore enters as the score its prefix had when it was chosen
    less the gain measured within round r: every set is the round-0 baseline less a chain
    of within-round gains. ``extra``: further (rounds, path) pairs, the alternative path
    of a near tie in round 0 (it shares round 0), whose sets enter the same way."""
    ln_n = math.log(max(n, 1))
    best: dict[frozenset[str], tuple[float, int, str]] = {}

    def put(members: list[str], score: float, source: str) -> None:
        if not math.isfinite(score):
            return
        key = frozenset(members)
        bic = score + len(members) * ln_n
        if key not in best or bic < best[key][0]:
            best[key] = (bic, len(members), source)

    def walk(rounds: list[Any], path: list[CandidateResult]) -> None:
        for r, (base_r, _comp, results_r, _chosen) in enumerate(rounds):
            prefix = [c.effect for c in path[:r]]
            if r == 0:
                put([], base_r.chi2, "fit")
            # Round r re-fits the discrepancy to its own baseline (the prefix), so its scores
            # sit on a scale of their own: each of its sets enters as the prefix's score when
            # it was chosen less the gain measured within the round.
            anchor = best.get(frozenset(prefix))
            offset = (anchor[0] - len(prefix) * ln_n) - base_r.chi2 if anchor is not None and r > 0 else 0.0
            for c in results_r:
                if c.refined:
                    fitted = c.score if math.isfinite(c.score) else c.chi2
                    # The gain not credited to a dip at one evaluation (selection_gain).
                    put(prefix + [c.effect], offset + fitted + (c.delta_chi2 - c.selection_gain if select else 0.0), "fit")
                else:
                    gain = c.linear_delta_score if math.isfinite(c.linear_delta_score) else c.linear_delta_chi2
                    if math.isfinite(gain):
                        put(prefix + [c.effect], offset + base_r.chi2 - max(gain, 0.0), "screened")

    walk(rounds, selected if path is None else path)
    for rounds_x, path_x in extra:
        walk(rounds_x, path_x)
    if joint is not None and joint.accepted:
        put([c.effect for c in selected], joint.score.chi2, "joint")
    items = sorted(best.items(), key=lambda kv: kv[1][0])
    b0 = best.get(frozenset(), (math.nan, 0, ""))[0]
    bics = np.array([v[0] for _, v in items])
    log_prior = np.array([-0.5 * threshold * v[1] for _, v in items])
    lw = -0.5 * bics + log_prior
    w = _exact.exp(lw - lw.max())
    w = w / _exact.fsum(w.tolist())
    order_idx = np.argsort(-w, kind="stable")
    items = [items[i] for i in order_idx]
    bics, w = bics[order_idx], w[order_idx]
    order = {name: i for i, name in enumerate([c.effect for c in selected])}

    def label(key: frozenset[str]) -> str:
        return "nothing missing" if not key else " + ".join(sorted(key, key=lambda e: (order.get(e, 99), e)))

    return pl.DataFrame(
        {
            "set": [label(k) for k, _ in items],
            "members": [sorted(k) for k, _ in items],
            "k": [v[1] for _, v in items],
            "score": [v[0] - v[1] * ln_n for _, v in items],
            "bic": bics,
            "delta_bic": [b0 - v[0] for _, v in items],
            "probability": w,
            "source": [v[2] for _, v in items],
        },
        schema={"set": pl.Utf8, "members": pl.List(pl.Utf8), "k": pl.Int64, "score": pl.Float64, "bic": pl.Float64, "delta_bic": pl.Float64, "probability": pl.Float64, "source": pl.Utf8},
    )


#: Drop tests :func:`_separating_tests` tries: surfaces × impact speeds (m/s).
SEPARATING_DROPS: tuple[tuple[str, float], ...] = tuple((surf, v) for surf in ("wall", "ball") for v in (0.5, 2.0, 4.0))
#: Standard uncertainty assumed for a drop test the table lacks (the independent data's).
DROP_SIGMA: dict[str, float] = {"restitution": 0.01, "contact_duration": 1e-6}
#: A drop test separates two candidate sets when their predictions differ by this many
#: standard uncertainties of the measurement.
SEPARATES_Z = 3.0


def _top_fitted_set(probabilities: pl.DataFrame) -> set[str]:
    """The members of the most probable set that was fitted (not only screened)."""
    fitted = probabilities.filter(pl.col("source") != "screened")
    return set(fitted["members"][0].to_list()) if fitted.height else set()


def _set_values(rounds: list[Any], path_selected: list[CandidateResult], joint: _JointFit | None, extra: Sequence[tuple[list[Any], list[CandidateResult]]] = ()) -> dict[frozenset[str], dict[str, float]]:
    """The fitted parameter values of every fitted candidate set (as in :func:`_probabilities`):
    the chosen prefix at its sequential values plus the round's candidate; the joint refit's
    values for the whole selected set; ``extra`` as there."""
    out: dict[frozenset[str], dict[str, float]] = {frozenset(): {}}
    for rounds_x, path_x in [(rounds, path_selected), *extra]:
        for r, (_base, _comp, results_r, _chosen) in enumerate(rounds_x):
            prefix = {c.path: c.value for c in path_x[:r]}
            names = [c.effect for c in path_x[:r]]
            for c in results_r:
                if c.refined and math.isfinite(c.value):
                    out.setdefault(frozenset(names + [c.effect]), {**prefix, c.path: c.value})
    if joint is not None and joint.accepted:
        out[frozenset(c.effect for c in path_selected[: len(joint.paths)])] = dict(joint.values)
    return out


def _separating_tests(model: Any, meas: pl.DataFrame, a: dict[str, float], b: dict[str, float]) -> pl.DataFrame:
    """Drop tests that would tell two fitted candidate sets apart: each set's prediction of
    restitution and contact duration on the wall and on a ball at 0.5, 2 and 4 m/s, and the
    difference in standard uncertainties of such a measurement (the table's median σ of that
    observable, else :data:`DROP_SIGMA`), largest first. Drop tests cost milliseconds, and
    two sets that the mill cannot tell apart often differ there: a global dashpot against a
    wall dashpot plus a drag differ in the ball-on-ball restitution."""
    from ._api import drop_test

    ma, mb = set_params(model, a), set_params(model, b)
    sig = {}
    for o, default in DROP_SIGMA.items():
        rows = meas.filter(pl.col("observable") == o)["sigma"] if "observable" in meas.columns else pl.Series([], dtype=pl.Float64)
        sig[o] = float(rows.median()) if rows.len() else default
    recs = []
    for surface, v in SEPARATING_DROPS:
        da, db = drop_test(ma, v, surface), drop_test(mb, v, surface)
        for o in DROP_SIGMA:
            xa, xb = float(getattr(da, o)), float(getattr(db, o))
            recs.append({"observable": o, "surface": surface, "impact_speed": v, "top": xa, "runner_up": xb, "sigma": sig[o], "z": abs(xa - xb) / sig[o]})
    return pl.DataFrame(recs).sort("z", descending=True)


@accepts_run_options
def diagnose(
    model: Any,
    measurements: _meas.Source,
    candidates: Sequence[Any] | None = None,
    *,
    top: int = 3,
    grid: int = 6,
    refine: int = 4,
    floor: float = 0.02,
    floors: dict[str, tuple[float, float]] | None = None,
    threshold: float = 10.0,
    acceptable: float = 2.0,
    revolutions: float = 20,
    warmup: float = 5,
    workers: int = 2,
    rate_constant: float | None = None,
    progress: bool | None = None,
    discrepancy: str = "estimated",
    discrepancy_prior: dict[str, tuple[str, float]] | None = None,
    width: float = 1.0,
    plausible: float = 5.0,
    ensemble: Any = "auto",
    ensemble_size: int = 6,
    probe_starts: int = 6,
    probe_revolutions: float = 4,
    select: bool = False,
    max_effects: int = 3,
    parameters: Sequence[str] | bool = False,
    tracks: pl.DataFrame | None = None,
    refinement: str = "auto",
) -> Diagnosis:
    """Which effect of ``candidates`` (default: the whole catalog,
    :func:`pmill_rs.effects.catalog`; names, :class:`~pmill_rs.effects.EffectInfo` or
    :class:`Spec`) is missing from ``model`` to explain ``measurements`` (a path or
    DataFrame)? See the module docstring.

    ``top``: candidates refined with full fits after the screening. ``grid``: grid points
    over the search range of the screening's leader (a runner-up: two fewer, at least 3);
    ``refine``: points between the best grid point's neighbours.
    ``floor``: model-discrepancy floor (fraction of each prediction); ``floors``:
    observable -> (relative, absolute) floors that replace it for definition-dependent
    observables (default :data:`DEFINITION_FLOORS`; ``{}`` for none). ``threshold``: ΔBIC a
    claim needs; ``acceptable``: the largest χ²/dof a claim may leave. ``revolutions``,
    ``warmup``, ``workers``, ``rate_constant``: as :func:`pmill_rs.comparison.compare`; all
    simulations of a phase share one pool of ``workers`` threads. ``progress``: phase
    messages and progress bars on stderr (default: when it is a terminal).

    ``discrepancy``: ``"estimated"`` (default): each observable's model-discrepancy scale
    is estimated from the data with a log-normal prior (:mod:`pmill_rs.discrepancy`;
    ``discrepancy_prior`` overrides its centres, ``width`` its width in ln τ), candidates
    are compared by the score with the discrepancy profiled out, an effect is claimed when
    its ΔBIC ≥ ``threshold`` and the discrepancy it leaves is plausible (every scale ≤
    ``plausible`` × its prior centre), and the model *fits* when nothing is claimed and the
    baseline's scales are plausible. ``"fixed"``: the earlier rule — fixed floors
    (``floor``, ``floors``) and χ²/dof ≤ ``acceptable`` for a claim.

    ``ensemble``: ``"auto"`` (default) probes every mill condition from ``probe_starts``
    starts for ``probe_revolutions`` (:func:`probe_multistable`) and predicts the
    conditions whose starts split into regimes from ``ensemble_size`` starts, for the
    baseline and every candidate alike (the same starts: common random numbers); ``None``
    or 1: one start everywhere; an integer K or a dict {(n_balls, rpm,
    restitution_preset): K}: those starts, no probe.

    ``select``: forward selection — after the best candidate is claimed, the others are
    screened again on top of it, and the next best is added while it gains ΔBIC ≥
    ``threshold`` (at most ``max_effects``); two or more are then refitted jointly (a
    quadratic surrogate of the score). The claim is the most probable set of
    :attr:`Diagnosis.probabilities`. Default False (one candidate at most: the rule the
    single-effect benchmark matrix measured). ``parameters``: mis-set-parameter candidates beside the
    effects (True: all of :data:`PARAMETERS`; a list of their names; default False: none).
    ``tracks``: camera tracks beside the table: the speeds they show join it as rows
    (:func:`pmill_rs.tracks.observables`), which pin a mis-set speed ratio or mill speed.

    ``refinement``: how a refined candidate is fitted. ``"grid"``: the grid and brackets of
    step 3 (about 15 simulations of the conditions per candidate). ``"surrogate"``: a
    least-squares parabola of the score round the screening's linear estimate — four
    points at ± 2σ and ± 2σ/3 of its error (at least 0.06, at most 0.2 of the search axis),
    the baseline at the null value for free, the vertex evaluated; a vertex outside the
    design moves it (:func:`pmill_rs._fitting.surrogate_refine`); about 5–8 simulations per candidate; the
    fit's error adds the vertex's own uncertainty from the score's jitter about the
    parabola (σ_S, noted with the candidate). ``"auto"`` (default): the surrogate with
    ``select=True`` (several rounds of fits), the grid otherwise (the refinement the
    held-out single-effect matrix was measured with).
    """
    t0 = time.perf_counter()
    if not isinstance(model, _core.Model):
        raise invalid("model", type(model).__name__, "must be a pmill_rs.Model (the diagnosis adds effects to it)")
    for name, v, lo in (("floor", floor, 0.0), ("threshold", threshold, -math.inf), ("acceptable", acceptable, 0.0)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < lo:
            raise invalid(name, v, "must be a finite number" + (f" >= {lo:g}" if lo > -math.inf else ""))
    floors = dict(DEFINITION_FLOORS if floors is None else floors)
    for name_, pair in floors.items():
        if name_ not in OBSERVABLES:
            raise invalid("floors", name_, f"must name an observable ({', '.join(sorted(OBSERVABLES))})")
        ok = isinstance(pair, (tuple, list)) and len(pair) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x >= 0 for x in pair)
        if not ok:
            raise invalid(f"floors[{name_!r}]", pair, "must be a pair (relative, absolute) of finite numbers >= 0")
    for name, v, lo in (("top", top, 1), ("grid", grid, 3), ("refine", refine, 0), ("ensemble_size", ensemble_size, 1), ("probe_starts", probe_starts, 2)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise invalid(name, v, f"must be an integer >= {lo}")
    if refinement not in ("auto", "grid", "surrogate"):
        raise invalid("refinement", refinement, 'must be "auto", "grid" or "surrogate"')
    method = ("surrogate" if select else "grid") if refinement == "auto" else refinement
    if discrepancy not in ("estimated", "fixed"):
        raise invalid("discrepancy", discrepancy, 'must be "estimated" (scales fitted to the data) or "fixed" (the floors)')
    for name, v, lo in (("width", width, 0.0), ("plausible", plausible, 1.0), ("probe_revolutions", probe_revolutions, 2.0)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= lo:
            raise invalid(name, v, f"must be a finite number > {lo:g}")
    if not (ensemble is None or ensemble == "auto" or isinstance(ensemble, (int, dict))) or isinstance(ensemble, bool):
        raise invalid("ensemble", ensemble, 'must be "auto", None, an integer >= 1 or a dict {(n_balls, rpm, restitution_preset): starts}')
    if isinstance(ensemble, int) and ensemble < 1:
        raise invalid("ensemble", ensemble, "must be >= 1 (starts per mill condition)")
    disc = _DiscSettings(discrepancy == "estimated", float(width), _disc.check_prior(discrepancy_prior), float(plausible))
    say = Log(progress, "diagnose")
    bars = False  # the phase messages are the progress; the runs' own bars would interleave
    if tracks is not None:
        from .tracks import with_tracks

        measurements = with_tracks(measurements, tracks, model)
    meas = _meas.load(measurements, model)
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
    if isinstance(max_effects, bool) or not isinstance(max_effects, int) or max_effects < 1:
        raise invalid("max_effects", max_effects, "must be an integer >= 1")
    if not specs:
        raise invalid("candidates", [getattr(c, "name", c) for c in cands], "no candidate effect the model does not already have")
    timings: dict[str, float] = {}

    # 0. Which conditions are multistable: short probes from several starts, once, for the
    # model as given; those conditions are then predicted from an ensemble of starts by the
    # baseline and every candidate alike.
    infos: dict[Any, EnsembleInfo] = {}
    ens: dict[tuple[int, float, float], int] = {}
    has_mill = any(OBSERVABLES[o].kind == "mill" for o in meas["observable"].to_list())
    if ensemble == "auto":
        if has_mill and ensemble_size > 1:
            say(f"probing every mill condition from {probe_starts} starts ({probe_revolutions:g} revolutions each)")
            infos = probe_multistable(model, meas, starts=probe_starts, revolutions=probe_revolutions, warmup=warmup, workers=workers, progress=bars)
            ens = {k[:3]: ensemble_size for k, e in infos.items() if e.multistable}
            for e in infos.values():
                if e.multistable:
                    say("  " + e.describe())
    elif isinstance(ensemble, int) and ensemble > 1:
        ens = {k[:3]: ensemble for k in _mill_variants(model, meas)}
    elif isinstance(ensemble, dict):
        ens = {(int(k[0]), float(k[1]), float(k[2])): int(v) for k, v in ensemble.items()}
    timings["probe"] = time.perf_counter() - t0

    # 1–3. Forward selection. Each round screens the remaining candidates on top of the
    # model so far (one probe simulation per condition each, with the baseline in the same
    # pool), refines the best few with full one-parameter fits, and adds the best while it
    # beats the model so far by ΔBIC ≥ threshold (and is claimable); the chosen set is then
    # refitted jointly.
    # Every simulation of the diagnosis goes through here: ``evaluations`` counts model
    # variants, each simulated on every mill condition (its ensemble of starts where
    # multistable) and every drop test of the table.
    evaluations = {"variants": 0, "runs": 0}
    n_runs_per_variant = sum(ens.get(k[:3], 1) for k in _mill_variants(model, meas)) if has_mill else 0

    def comparisons(models: list[Any], n_fitted: int = 0) -> list[Comparison]:
        evaluations["variants"] += len(models)
        evaluations["runs"] += len(models) * n_runs_per_variant
        return _comparisons(models, meas, revolutions, warmup, workers, bars, rate_constant, n_fitted=n_fitted, ensemble=ens, infos=infos)

    def one_round(current: Any, round_specs: list[Spec], label: str, scored: np.ndarray | None, min_lead: float | None, method: str = "grid", current_comp: Comparison | None = None) -> tuple[_Score, Comparison, np.ndarray, list[CandidateResult], list[CandidateResult]]:
        t_round = time.perf_counter()
        # 1. baseline and 2. screening, in one pool.
        say(f"{label}: screening of {len(round_specs)} candidates ({1 + len(round_specs)} model variants)")
        probes = [_spec_model(current, s, s.probe) for s in round_specs]
        # The model so far was simulated already as the last round's fit (same model, same
        # starts: the same predictions); only the probes are new.
        comps = [current_comp, *comparisons(probes)] if current_comp is not None else comparisons([current, *probes])
        base_comp = comps[0]
        if scored is None:
            scored = base_comp.used["row"].to_numpy()
        base = _Score.of(base_comp, floor, scored, floors, disc)
        n = int(scored.size)
        timings["screening"] = timings.get("screening", 0.0) + time.perf_counter() - t_round
        if n == 0:
            raise invalid("measurements", "no predicted rows", "the model predicts none of the measurement rows")
        bt = base.table.filter(pl.col("row").is_in(scored.tolist()))
        r_vec = bt["residual"].to_numpy()
        s_vec = bt["sigma_eff"].to_numpy()
        s_fit = s_vec
        p_base = bt["prediction"].to_numpy()
        if select and base.fit is not None:
            # With the selection, signatures are weighed at the prior-centre discrepancy,
            # not at the scales fitted to the model so far: a scale inflated by a misfit (a
            # restitution 20 % off before the wall damping is found) would hide the very
            # signature that removes it, and the later rounds would not see it.
            s_vec = _prior_sigma(bt, base.fit.prior)
        results: list[CandidateResult] = []
        for s, comp in zip(round_specs, comps[1:]):
            pp = dict(zip(comp.table["row"].to_list(), comp.table["prediction"].to_list()))
            p_probe = np.array([np.nan if pp.get(r) is None else pp[r] for r in scored.tolist()], dtype=float)
            dtheta = (s.probe - s.null) if s.null is not None else 1.0
            sig = (p_probe - p_base) / dtheta
            ok = np.isfinite(sig)
            a, err, dchi = _linear_fit(sig[ok], r_vec[ok], s_vec[ok], s, clip=select)
            # The same projection at the scales fitted to the model so far: the first-order
            # score gain the probabilities use for a set never refined.
            dchi_fit = _linear_fit(sig[ok], r_vec[ok], s_fit[ok], s, clip=True)[2] if select else dchi
            lin = (s.null + a) if s.null is not None else (s.probe if a > 0 else math.nan)
            note = "" if s.null is not None else f"switch amplitude {a:.2g} ± {err:.2g} (1 = the effect at {s.probe:.3g})"
            results.append(CandidateResult(effect=s.effect, path=s.path, spec=s, signature=sig, linear_value=lin, linear_error=err if s.null is not None else math.nan, linear_delta_chi2=dchi, note=note, base_chi2=base.plain_chi2, n=n, base_score=base.chi2 if disc.estimated else math.nan, linear_delta_score=dchi_fit))
        order = sorted(results, key=lambda c: -c.linear_delta_chi2)
        say("screening: " + ", ".join(f"{c.effect} {c.linear_delta_chi2:.0f}" for c in order))

        # 3. refinement of the best few: a grid for all of them in one pool, then the brackets.
        # Candidates whose screened Δχ² is below a tenth of the leader's (and below the claim
        # threshold) cannot win after a full fit unless the linearisation fails badly: only
        # the leader is refined then, which keeps the cost down.
        lead = max(order[0].linear_delta_chi2, 0.0)
        # Below a quarter of the threshold a runner-up is not refined either: on data the model
        # fits, every screened Δχ² is of the order of the jitter and refining all of them would
        # only spend simulations.
        chosen = [c for c in order[: min(top, len(order))] if c is order[0] or c.linear_delta_chi2 >= max(min(0.1 * lead, threshold), threshold / 4)]
        if min_lead is not None and lead < min_lead:
            # A later round of the selection: nothing screened comes near the threshold.
            say(f"{label}: no candidate screens above Δχ² {min_lead:g}: none refined")
            return base, base_comp, scored, results, []
        t1 = time.perf_counter()
        # The screening's leader gets the full grid; a runner-up, refined as a guard against a
        # linearisation that misranks, a coarser one (two points fewer): if it is in truth the
        # better candidate, its coarse grid beats the leader's and its bracket rounds follow.
        runner_grid = max(3, grid - 2)
        pts: dict[str, dict[float, _Score]] = {c.effect: {} for c in chosen}

        def evaluate(batch: list[tuple[CandidateResult, float]]) -> None:
            todo = [(c, u) for c, u in batch if u not in pts[c.effect]]
            if not todo:
                return
            models = [_spec_model(current, c.spec, c.spec.to_x(u)) for c, u in todo]
            say(f"  simulating {len(models)} parameter values")
            cs = comparisons(models, n_fitted=1)
            for (c, u), comp in zip(todo, cs):
                pts[c.effect][u] = _Score.of(comp, floor, scored, floors, disc)

        fitted: dict[str, tuple[float, float | None, str]] = {}
        """effect -> (u of the fit, its error in u or None, note) of the surrogate fits."""
        vertex: dict[str, tuple[float, float] | None] = {c.effect: None for c in chosen}
        gridded: set[str] = set()
        if method == "surrogate":
            say(f"refining {', '.join(c.effect for c in chosen)}: parabola round each screened estimate")
            _surrogate_round(chosen, pts, evaluate, base, threshold, fitted)
        else:
            say(f"refining {', '.join(c.effect for c in chosen)}: grid of {grid} points" + (f" ({runner_grid} for the runners-up)" if len(chosen) > 1 else ""))
            batch: list[tuple[CandidateResult, float]] = []
            for c in chosen:
                batch += [(c, float(u)) for u in np.linspace(0.0, 1.0, grid if c is order[0] else runner_grid)]
                if c.spec.null is not None and c.spec.lower <= c.spec.null <= c.spec.upper:
                    pass  # the null value is the baseline itself; the grid brackets it
                if math.isfinite(c.linear_value) and c.spec.lower < c.linear_value < c.spec.upper:
                    batch.append((c, float(c.spec.to_u(c.linear_value))))
            evaluate(batch)
            brackets: dict[str, tuple[float, float]] = {}
            # A runner-up whose best grid point scores far above the best grid point of any
            # candidate, at a resolved minimum (a neighbour close to it: no deep, narrow dip can
            # hide between the points), cannot win the round or be claimed: its bracket rounds
            # are skipped and its fit is the grid's (trend error). The margin is twice the claim
            # threshold, or a tenth of its score where a poor fit's score jitters more.
            best_grid = {c.effect: min(sc.chi2 for sc in pts[c.effect].values()) for c in chosen}
            lead_grid = min(best_grid.values())
            gridded.clear()
            for c in chosen:
                b = best_grid[c.effect]
                u_b = min(pts[c.effect], key=lambda u: pts[c.effect][u].chi2)
                if b > lead_grid + max(2.0 * threshold, 0.1 * b) and resolved(pts[c.effect], u_b, _chi2):
                    gridded.add(c.effect)
                    c.note = (c.note + "; " if c.note else "") + f"fitted on the grid only (its best point scores {b - lead_grid:.0f} above the round's best)"
            if gridded:
                say("not refined past the grid: " + ", ".join(sorted(gridded)))
            active = [c for c in chosen if c.effect not in gridded]
            for c in chosen:
                vertex[c.effect] = None
            for round_ in range(3):
                # Bracket the best point so far between its neighbours, sample it evenly, take the
                # vertex of a parabola through the bracket (the trend's minimum, not a noise dip).
                # A vertex clearly worse than the best evaluation means χ² is not parabolic there
                # (e.g. a regime change of the charge), and a vertex whose nearest evaluations both lie
                # far above it is not resolved: up to two more rounds bracket the best evaluation.
                batch = []
                for c in active:
                    uu = sorted(pts[c.effect])
                    j = int(np.argmin([pts[c.effect][u].chi2 for u in uu]))
                    lo, hi = uu[max(j - 1, 0)], uu[min(j + 1, len(uu) - 1)]
                    brackets[c.effect] = (lo, hi)
                    batch += [(c, float(u)) for u in np.linspace(lo, hi, refine + 2)[1:-1]]
                say(f"refining (round {round_ + 1}): {refine} points in each bracket")
                evaluate(batch)
                batch = []
                for c in active:
                    lo, hi = brackets[c.effect]
                    sub = [(u, sc.chi2) for u, sc in pts[c.effect].items() if lo - 1e-12 <= u <= hi + 1e-12]
                    v = None
                    if len(sub) >= 3:
                        a2, b2, _ = _exact.polyfit([p[0] for p in sub], [p[1] for p in sub], 2)
                        if a2 > 0:
                            v = (float(np.clip(-b2 / (2 * a2), lo, hi)), 1.0 / math.sqrt(a2))
                    vertex[c.effect] = v
                    if v is not None:
                        batch.append((c, v[0]))
                evaluate(batch)
                again = []
                for c in active:
                    v = vertex[c.effect]
                    best_eval = min(sc.chi2 for sc in pts[c.effect].values())
                    if v is None or pts[c.effect][v[0]].chi2 > best_eval + max(4.0, 0.1 * best_eval):
                        vertex[c.effect] = None
                        again.append(c)
                    elif not resolved(pts[c.effect], v[0], _chi2):
                        again.append(c)  # a steep minimum: bracket it again, more finely
                active = again
                if not active:
                    break
        for c in chosen:
            cand_pts = pts[c.effect]
            if c.effect in fitted:
                u0, err_u, why = fitted[c.effect]
                # Without a parabola at the fit, the trend of all its evaluations (widened
                # until it rises well above their scatter) gives the error.
                trend = err_u if err_u is not None else points_trend_error(cand_pts, _chi2)
                c.parabola_error = err_u is not None
                if why:
                    c.note = (c.note + "; " if c.note else "") + why
            else:
                v = vertex[c.effect]
                trend = points_trend_error(cand_pts, _chi2)
                if v is not None:
                    u0 = v[0]
                else:
                    u0 = min(cand_pts, key=lambda u: cand_pts[u].chi2)
                    if c.effect not in gridded:
                        c.note = (c.note + "; " if c.note else "") + "χ² not parabolic in the bracket: best evaluation taken"
            sc = cand_pts[u0]
            c.value = c.spec.to_x(u0)
            if trend is not None:
                c.error = trend * c.spec.dx_du(u0)
            else:
                # No convex trend at all: the spacing of the evaluations round the best one is
                # the most that can be said.
                uu = sorted(cand_pts)
                j = uu.index(u0)
                half = 0.5 * (uu[min(j + 1, len(uu) - 1)] - uu[max(j - 1, 0)])
                c.error = half * c.spec.dx_du(u0)
                c.note = (c.note + "; " if c.note else "") + "no convex χ² trend: error = half the spacing of the evaluations"
            c.refined = True
            c.chi2 = sc.plain_chi2
            c.score = sc.chi2 if disc.estimated else math.nan
            c.discrepancy = sc.fit
            c.dof = max(n - 1, 1)
            c.n_lost = sc.lost
            c.comparison = sc.comp
            c.table = sc.table
            c.fit_points = [(c.spec.to_x(u), s_.chi2) for u, s_ in cand_pts.items()]
            if sc.lost:
                c.note = (c.note + "; " if c.note else "") + f"{sc.lost} rows unpredicted at the fit"
            if min(abs(u0), abs(1 - u0)) < 1e-3:
                c.note = (c.note + "; " if c.note else "") + "at the edge of the search range"
        for c in sorted(chosen, key=lambda c: -c.delta_bic):
            z = f", {c.null_z:.1f} errors from its null" if math.isfinite(c.null_z) else ""
            say(f"  fit {c.effect}: {c.path} = {c.value:.4g} ± {c.error:.2g} (ΔBIC {c.delta_bic:.1f}{z})" + (f"; {c.note}" if c.note else ""))
        timings["refinement"] = timings.get("refinement", 0.0) + time.perf_counter() - t1
        return base, base_comp, scored, results, chosen


    def share(before: _disc.Fit | None, after: _disc.Fit | None) -> float:
        # The share of the excess misfit before (χ² at the prior-centre discrepancy, above its
        # dof) that is gone after: a yardstick common to both models.
        if before is None or after is None:
            return math.nan
        excess = before.chi2_at_prior - before.n
        return (before.chi2_at_prior - after.chi2_at_prior) / excess if excess > 0 else math.nan

    def explained(c: CandidateResult, base_r: _Score) -> float:
        return share(base_r.fit, c.discrepancy)

    def leaves_plausible(c: CandidateResult) -> bool:
        return c.discrepancy is not None and not c.discrepancy.implausible(plausible) and c.n_lost == 0

    def claimable(c: CandidateResult, base_r: _Score) -> bool:
        if not c.refined or c.delta_bic < threshold:
            return False
        if not disc.estimated:
            return c.chi2_dof <= acceptable
        # Explains the data better than the discrepancy alone can, and either leaves a
        # plausible discrepancy or removes nearly all (EXPLAINED) of the misfit — the rest
        # then points to a further, smaller effect, which the next round looks for.
        return c.n_lost == 0 and (leaves_plausible(c) or explained(c, base_r) >= EXPLAINED)

    Round = tuple[_Score, Comparison, list[CandidateResult], list[CandidateResult]]

    def forward(rounds: list[Round], selected: list[CandidateResult], current: Any, remaining: list[Spec], scored_rows: np.ndarray | None, first: int) -> np.ndarray | None:
        """The forward selection from round ``first`` on, ``selected`` chosen so far (set in
        ``current``): appends to ``rounds`` and ``selected``; returns the scored rows."""
        for step in range(first, max_effects if select else 1):
            label = "baseline" if step == 0 else "with " + " + ".join(c.effect for c in selected)
            round_specs = []
            for sp in remaining:
                sp = _respec(current, sp)
                try:
                    _spec_model(current, sp, sp.probe)
                except InvalidParameterError as e:
                    # A candidate that cannot join what was chosen (wall_damping sets the volume
                    # law's dashpot, which a chosen Hertz law does not have): not a candidate now.
                    say(f"{label}: {sp.effect} cannot be combined with the model so far ({e.expected or e})")
                    continue
                round_specs.append(sp)
            if not round_specs:
                if step == 0:
                    raise invalid("candidates", [sp.effect for sp in remaining], "none of them can be added to this model")
                break
            base_r, comp_r, scored_rows, results_r, chosen_r = one_round(current, round_specs, label, scored_rows, None if step == 0 else threshold / 2, method, selected[-1].comparison if selected else None)
            rounds.append((base_r, comp_r, results_r, chosen_r))
            ref_r = sorted(chosen_r, key=lambda c: -(c.selection_delta_bic if select else c.delta_bic))
            # With the selection on, a round's best only has to beat the model before it: with
            # two effects in the data neither alone leaves a plausible discrepancy, and whether
            # the chosen set as a whole explains the data is judged after the last round.
            ok = bool(ref_r) and (claimable(ref_r[0], base_r) if not select else (ref_r[0].refined and ref_r[0].selection_delta_bic >= threshold and ref_r[0].n_lost == 0))
            if not ok:
                if select and ref_r and ref_r[0].refined and ref_r[0].delta_bic >= threshold:
                    c = ref_r[0]
                    say(f"{label}: {c.effect} not selected: its best evaluation, {c.path} = {c.value:.4g}, gains ΔBIC {c.delta_bic:.1f} but its better neighbour only {c.selection_delta_bic:.1f} (a dip of the chaotic score, not a minimum)")
                break
            selected.append(ref_r[0])
            say(f"selected {ref_r[0].effect}: {ref_r[0].path} = {ref_r[0].value:.4g} (ΔBIC {ref_r[0].delta_bic:.1f})")
            current = set_params(current, {ref_r[0].path: ref_r[0].value})
            remaining = [sp for sp in remaining if sp.effect != ref_r[0].effect]
            if not remaining:
                break
        return scored_rows

    rounds: list[Round] = []
    selected: list[CandidateResult] = []
    scored_rows = forward(rounds, selected, model, list(specs), None, 0)

    # A second path when round 0 is a near tie: two candidates that explain the same rows
    # (a global dashpot against a wall dashpot) can gain within a few units of each other,
    # and the one that loses round 0 by chance may be the one whose extension explains the
    # rest. Its path is followed too, so that its sets enter the probabilities; otherwise
    # the claim's probability would count only the sets of the path that won by chance.
    alt_rounds: list[Round] = []
    alt_selected: list[CandidateResult] = []
    if select and selected and max_effects > 1 and len(specs) > 1:
        ranked = sorted((c for c in rounds[0][3] if c.refined and c.n_lost == 0), key=lambda c: -c.selection_delta_bic)
        if len(ranked) > 1 and ranked[0].effect == selected[0].effect:
            lead, second = ranked[0], ranked[1]
            gap = lead.selection_delta_bic - second.selection_delta_bic
            if second.selection_delta_bic >= threshold and gap < ALTERNATIVE_GAP * threshold:
                say(f"alternative path: {second.effect} gains ΔBIC {second.selection_delta_bic:.1f}, within {gap:.1f} of {lead.effect}: the selection follows it too")
                alt_rounds.append(rounds[0])
                alt_selected.append(second)
                say(f"selected {second.effect} (alternative path): {second.path} = {second.value:.4g} (ΔBIC {second.delta_bic:.1f})")
                forward(alt_rounds, alt_selected, set_params(model, {second.path: second.value}), [sp for sp in specs if sp.effect != second.effect], scored_rows, 1)
    base, base_comp, results, chosen = rounds[0]
    scored = scored_rows if scored_rows is not None else base_comp.used["row"].to_numpy()
    n = int(scored.size)
    if alt_selected:
        # The selection is the path that holds the most probable fitted set.
        pre = _probabilities(rounds, selected, None, n, threshold, select, selected, [(alt_rounds, alt_selected)])
        top_pre = _top_fitted_set(pre)

        def leads(names: list[str]) -> bool:
            return bool(top_pre) and top_pre == set(names[: len(top_pre)])

        if leads([c.effect for c in alt_selected]) and not leads([c.effect for c in selected]):
            say(f"the alternative path holds the most probable set ({' + '.join(c.effect for c in alt_selected[: len(top_pre)])}): it is the selection")
            rounds, alt_rounds = alt_rounds, rounds
            selected, alt_selected = alt_selected, selected
    other = [(alt_rounds, list(alt_selected))] if alt_selected else []

    # Joint refit of the chosen set: a quadratic surrogate of the score over all their
    # parameters at once, from a small design round the sequential values (centre, ± along
    # each axis, ± along each pair's diagonals), its vertex evaluated once more; the
    # covariance is 2 H⁻¹ of the surrogate's Hessian (the score is −2 ln of the posterior).
    joint: _JointFit | None = None
    if len(selected) >= 2:
        t2 = time.perf_counter()
        joint = _joint_fit(model, selected, say=say, evaluate=lambda ms: [_Score.of(c, floor, scored, floors, disc) for c in comparisons(ms, n_fitted=len(selected))])
        timings["joint"] = time.perf_counter() - t2

    # The claim is the most probable set: the forward path and the prior of
    # :func:`_probabilities` agree by construction, but a joint refit can make a shorter
    # prefix of the path the more probable set, and then the later choices are not claimed.
    path_selected, path_joint = list(selected), joint
    probabilities = _probabilities(rounds, selected, joint, n, threshold, select, path_selected, other)
    if select and selected:
        top_set = _top_fitted_set(probabilities)
        names = [c.effect for c in selected]
        k_top = len(top_set)
        if top_set != set(names) and top_set == set(names[:k_top]):
            say(f"most probable set: {' + '.join(names[:k_top]) or 'nothing missing'}; not claimed: {', '.join(names[k_top:])}")
            selected = selected[:k_top]
            if joint is not None and len(joint.paths) != len(selected):
                joint = None
            probabilities = _probabilities(rounds, selected, joint, n, threshold, select, path_selected, other)

    # 4. verdict.
    ref = sorted(chosen, key=lambda c: -c.delta_bic)
    best = ref[0] if ref else None
    claimed: CandidateResult | None = selected[0] if selected else None
    values = {c.path: c.value for c in selected}
    errors = {c.path: c.error for c in selected}
    if joint is not None and joint.accepted:
        values, errors = dict(joint.values), dict(joint.errors)
    elif joint is not None and joint.curvature_resolved:
        # The vertex was not accepted, so the sequential values stand; the design was centred
        # on them and resolved the score's curvature there, which makes its errors (and
        # correlations) the better statement of their uncertainty than a one-parameter fit
        # that took its best evaluation (a held-out Hertz + wall-friction pair: ±150 % and
        # ±200 % sequentially, ±10 % and ±2.3 % jointly, both values within 2 %).
        errors = dict(joint.errors)
    final_fit = joint.score.fit if joint is not None and joint.accepted else (selected[-1].discrepancy if selected else base.fit)
    fits = False
    outside = False
    partial: list[CandidateResult] = []
    if select and selected and disc.estimated and final_fit is not None and base.fit is not None:
        # The chosen set must explain the data as a whole: a plausible discrepancy left, or
        # nearly all (EXPLAINED) of the baseline's misfit removed; otherwise nothing is
        # claimed and the verdict says how far the best set got.
        if final_fit.implausible(plausible) and not share(base.fit, final_fit) >= EXPLAINED:
            partial, selected = selected, []
            claimed = None

    def describe(c: CandidateResult) -> str:
        v, e = values[c.path], errors[c.path]
        if c.spec.kind == "parameter":
            was = c.spec.null if c.spec.null is not None else float("nan")
            return f"mis-set parameter: {c.path} = {v:.4g} ± {e:.2g} (the model has {was:.4g}; calibrate it)"
        return f"missing effect: {c.effect} with {c.path} = {v:.4g} ± {e:.2g}"

    if selected:
        verdict = "; ".join(describe(c) for c in selected)
        verdict += " (ΔBIC " + ", ".join(f"{c.delta_bic:.1f}" for c in selected) + " over the model before each; χ²/dof " + f"{base.plain_chi2 / n:.3g} → {(joint.score.plain_chi2 if joint is not None and joint.accepted else selected[-1].chi2) / max(n - len(selected), 1):.3g})"
        others = [c for c in ref[1:] if claimable(c, base) and selected[0].delta_bic - c.delta_bic < 6.0]
        if others and len(selected) == 1:
            verdict += "; not decisively better than " + ", ".join(f"{c.effect} (ΔBIC {c.delta_bic:.1f})" for c in others)
        left = final_fit.implausible(plausible) if (disc.estimated and final_fit is not None) else {}
        if left:
            verdict += "; still beyond a plausible discrepancy: " + ", ".join(f"{o} (scale {t:.3g} > {b:.3g})" for o, (t, b) in left.items()) + ": a further effect, or one outside the catalog"
    elif disc.estimated:
        assert base.fit is not None
        base_bad = base.fit.implausible(plausible)
        if not base_bad:
            fits = True
            lead = f"; the best candidate, {best.effect}, gains ΔBIC {best.delta_bic:.1f} < {threshold:g}" if best is not None else ""
            verdict = f"the model fits (no missing effect): the misfit is within a plausible model discrepancy{lead}"
        else:
            outside = True
            what = ", ".join(f"{o} (scale {t:.3g} > {b:.3g})" for o, (t, b) in base_bad.items())
            hint = ""
            unstated = [o for o in base_bad if o in _meas.RULED and base.fit.prior[o][1] > disc.prior.get(o, ("", 0.0))[1]]
            if unstated:
                hint = "; the rows state no counting_rule: if the measurement counted departures by another rule, say which (measurements.COUNTING_RULES)"
            if partial:
                verdict = (
                    f"outside the catalog: the model misses {what} by more than implementations differ; the best set found, "
                    + " + ".join(f"{c.effect} ({c.path} = {values.get(c.path, c.value):.3g})" for c in partial)
                    + ", still leaves " + ", ".join(final_fit.implausible(plausible) if final_fit is not None else {})
                    + " implausible: an effect outside the catalog (see pmill_rs.trajectory)" + hint
                )
            elif best is not None and best.delta_bic >= threshold:
                left = best.discrepancy.implausible(plausible) if best.discrepancy is not None else {}
                verdict = (
                    f"outside the catalog: the model misses {what} by more than implementations differ; the best candidate, {best.effect} "
                    f"({best.path} = {best.value:.3g}), gains ΔBIC {best.delta_bic:.1f} but still leaves "
                    + (", ".join(left) or f"{best.n_lost} rows unpredicted")
                    + " implausible: an effect outside the catalog (see pmill_rs.trajectory), or several at once"
                    + hint
                )
            else:
                verdict = f"outside the catalog: the model misses {what} by more than implementations differ, and no candidate improves it by ΔBIC ≥ {threshold:g} (see pmill_rs.trajectory)" + hint
    else:
        if base.chi2 / n <= acceptable and (best is None or best.delta_bic < threshold):
            fits = True
            verdict = f"the model fits (no missing effect): χ²/dof = {base.chi2 / n:.3g} and no candidate beats it by ΔBIC ≥ {threshold:g}"
        elif best is not None and best.delta_bic >= threshold:
            outside = True
            verdict = (
                f"outside the catalog: no candidate explains the misfit: the best, {best.effect} ({best.path} = {best.value:.3g}), improves χ² by {best.delta_chi2:.0f} "
                f"but leaves χ²/dof = {best.chi2_dof:.3g} > {acceptable:g}: an effect outside the catalog (see pmill_rs.trajectory), or several at once"
            )
        else:
            outside = True
            verdict = f"outside the catalog: no candidate explains the misfit (χ²/dof = {base.chi2 / n:.3g}): none improves it by ΔBIC ≥ {threshold:g}; an effect outside the catalog (see pmill_rs.trajectory)?"

    separating: pl.DataFrame | None = None
    if probabilities.height > 1:
        top2 = probabilities.head(2).rows(named=True)
        ratio = top2[0]["probability"] / max(top2[1]["probability"], 1e-300)
        verdict += f"; most probable: {top2[0]['set']} (P = {top2[0]['probability']:.2f}), runner-up {top2[1]['set']} (P = {top2[1]['probability']:.2g}, {ratio:.3g}× less probable)"
        # Which cheap measurement would tell the two apart: to decide when the answer is not
        # decisive, and to check it when it is (a probability is only as good as the
        # candidates and the data: a held-out pair was claimed wrongly at P 0.93).
        fitted_values = _set_values(rounds, path_selected, path_joint, other)
        ka, kb = frozenset(top2[0]["members"]), frozenset(top2[1]["members"])
        if select and ka in fitted_values and kb in fitted_values:
            separating = _separating_tests(model, meas, fitted_values[ka], fitted_values[kb])
            t = separating.row(0, named=True)
            decisive = top2[0]["probability"] >= DECISIVE
            if t["z"] >= SEPARATES_Z:
                unit, scale = ("µs", 1e6) if t["observable"] == "contact_duration" else ("", 1.0)
                verdict += (
                    f"; {'to check it against the runner-up' if decisive else 'not decisive: to decide'}, a drop test: {t['observable']} on the {t['surface']} at {t['impact_speed']:g} m/s "
                    f"is predicted {t['top'] * scale:.3g}{unit} by the first and {t['runner_up'] * scale:.3g}{unit} by the second ({t['z']:.0f} σ apart; Diagnosis.separating)"
                )
            elif not decisive:
                verdict += f"; not decisive, and no drop test separates the two by {SEPARATES_Z:g} σ: more mill conditions (other fillings or speeds) would"
    if infos and any(e.multistable for e in infos.values()):
        verdict += "; multistable: " + "; ".join(e.describe() for e in infos.values() if e.multistable)

    path_rows: list[tuple[str, Comparison, float]] = [("baseline", base_comp, base.chi2)]
    for k, c in enumerate(selected):
        assert c.comparison is not None
        sc_k = rounds[k + 1][0] if k + 1 < len(rounds) else None
        lbl = "+ " + " + ".join(x.effect for x in selected[: k + 1])
        path_rows.append((lbl, sc_k.comp, sc_k.chi2) if sc_k is not None else (lbl, c.comparison, c.score))
    if joint is not None and joint.accepted:
        path_rows.append(("joint refit of " + " + ".join(x.effect for x in selected), joint.score.comp, joint.score.chi2))

    screened = None
    shown = claimed or best
    if shown is not None:
        x = shown.linear_value if math.isfinite(shown.linear_value) else shown.spec.probe
        x = min(max(x, shown.spec.lower), shown.spec.upper)
        screened = comparisons([_spec_model(model, shown.spec, x)])[0]
    say("verdict: " + verdict)
    return Diagnosis(
        model=model,
        measurements=meas,
        baseline=base_comp,
        baseline_table=base.table,
        baseline_chi2=base.plain_chi2,
        n=n,
        candidates=results,
        floor=float(floor),
        floors=floors,
        threshold=float(threshold),
        acceptable=float(acceptable),
        best=claimed,
        verdict=verdict,
        screened_comparison=screened,
        wall_time_s=time.perf_counter() - t0,
        timings=timings,
        evaluations=evaluations["variants"],
        mill_runs=evaluations["runs"],
        fits=fits,
        claimed=[Claim(c.effect, c.path, values[c.path], errors[c.path], c.spec.kind) for c in selected],
        selected=selected,
        alternative=[c for _, path_x in other for c in path_x],
        rounds=[r[2] for r in rounds],
        joint=joint,
        path_steps=path_rows,
        separating=separating,
        probabilities=probabilities,
        discrepancy=base.fit,
        ensembles=infos,
        ensemble=ens,
        plausible=float(plausible),
        outside_catalog=outside,
    )
