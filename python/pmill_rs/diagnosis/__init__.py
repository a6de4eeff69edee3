"""Diagnose the missing effect: which effect of the catalog, added to the model and fitted,
explains the misfit between the model and the measurements — or that none does.

>>> import pmill_rs
>>> d = pmill_rs.diagnose(pmill_rs.Model.paper(), "mill.csv")        # doctest: +SKIP
>>> print(d); d.ranking; d.report("out/")                            # doctest: +SKIP

``pmill_rs.diagnose`` is :func:`diagnose`; this package holds it with its results and tools, one
module per stage (the layout at the end).

How it works
    0. *Probes*: every mill condition is run briefly from several starts
       (:func:`probe_multistable`); a condition whose starts split into regimes (rolling or
       tumbling) is predicted from an ensemble of starts from then on, by the baseline and
       every candidate alike, and scored as one realisation of that mixture.
    0b. *Tracks first* (with ``tracks=``, :mod:`~pmill_rs.diagnosis.measured`): an effect
       the camera tracks measure on their own, far from its null, with nothing left in free
       flight, is claimed at their value unless the mill rows refuse it there, and every
       later step runs on the model with it (:attr:`Diagnosis.measured`).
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
       its simulations; these cannot change the verdict). A candidate outside the top few
       whose signature, whitened by σ_eff, lies within cosine
       :data:`~pmill_rs.diagnosis.selection.ALIAS_COSINE` of a refined one's is refined too
       (at most two a round): the linear screening cannot rank two effects that move the same
       rows the same way, and only their full fits decide between them, or say "A or B".
       An effect that grows from nothing and is fitted at the upper edge of its range (or
       whose error reaches past it from the upper half) is refitted on a range twice as
       wide, its evaluations kept (:func:`~pmill_rs.diagnosis.refinement.widen_at_edge`):
       the fit is otherwise the range's, not the data's. Before a claim, its challengers:
       when the round's best full fit clears the threshold, an unrefined candidate whose
       signature lies within cosine :data:`~pmill_rs.diagnosis.selection.CHALLENGER_COSINE`
       of the leader's is refined too (at most two), so that the claim is weighed against
       full fits, not screened estimates.
    3b. *Robustness* (:mod:`~pmill_rs.diagnosis.robustness`): the round's best candidates
       that the rule would claim (two, or three when the third gains within the verdict's
       "not decisively better" margin of the best) are tested against the score's own chaos,
       with the same starts: the score at the candidate's null and three tiny offsets from
       it gives the jitter σ_J (the scatter about a line); a claim needs ΔBIC ≥ max(
       ``threshold``, 3√2 σ_J) — or the same bar of the steady conditions' own σ_J when
       one jittery condition, or the multistable ones, are left out — a value at least 2
       errors from its null, and the gain ≥
       ``threshold`` with any one mill condition left out. Its error is the ΔS = κ
       half-width of its score's profile, κ = max(1, 3√2 σ_J / ``threshold``), the same
       temper the probabilities use. One that fails is "not distinguishable from nothing",
       with its numbers; two that pass within 2√2 σ_J of each other are "A or B"
       (:attr:`Diagnosis.alternatives`), with the drop test that would separate them, and
       one that passes while one that gains more, or nearly as much, fails is "A or B" with
       it too (nothing is claimed by elimination).
       Drop tests keep their own weight: their discrepancy is held at its prior centre
       (:mod:`pmill_rs.discrepancy`), so a mill row cannot overrule one.
    4. *Verdict* (``discrepancy="estimated"``, the default): every score is the
       discrepancy score S of :mod:`pmill_rs.discrepancy` — each observable's
       model-discrepancy scale estimated from the data under a log-normal prior and
       profiled out. The best refined candidate is claimed when it beats the discrepancy
       alone by ΔBIC = S_baseline − S_fit − k ln n ≥ ``threshold`` (default 10, "very
       strong evidence") and the discrepancy it leaves is plausible (every scale ≤
       ``plausible`` × its prior centre). Otherwise the model *fits* when the baseline's
       own scales are plausible, and the misfit lies *outside the catalog* when they are
       not, the nearest candidate named (:attr:`Diagnosis.nearest`). A claim that leaves
       χ²/dof above the baseline's is none; camera tracks (``tracks=``) whose regression
       finds a force no catalog effect makes (:attr:`Diagnosis.tracks_terms`) put the
       verdict outside the catalog, a claim becoming the nearest candidate.
       :attr:`Diagnosis.fits`, :attr:`Diagnosis.claimed` and
       :attr:`Diagnosis.outside_catalog` carry the verdict.
    4b. *A second round* (without ``select`` too,
       :data:`~pmill_rs.diagnosis.selection.DEFAULT_ROUNDS`): a round-0 best that gains
       ΔBIC ≥ ``threshold``, predicts every row and passes the robustness stage is set at its
       fitted value, and the other candidates are screened again on top of it; the best of
       them joins by the same rule (refined only when it screens above the threshold).
       Two chosen are refitted jointly (step 5), and the set is claimed when the discrepancy
       it leaves *as a whole* is plausible. With two effects in the data the first alone
       leaves some scale implausible, which one round could only call outside the catalog.
       ``max_effects=1`` gives the single-effect diagnosis.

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

Layout (one module per stage; the public names are importable from here)
    :mod:`~pmill_rs.diagnosis.candidates` (:class:`Spec`, :data:`SEARCH`, :data:`PARAMETERS`),
    :mod:`~pmill_rs.diagnosis.scoring` (floors, χ² tables, the score),
    :mod:`~pmill_rs.diagnosis.settings` (:class:`DiagnoseSettings`: every setting, its default
    and its check), :mod:`~pmill_rs.diagnosis.context` (the state the stages share, the
    probes), :mod:`~pmill_rs.diagnosis.screening`, :mod:`~pmill_rs.diagnosis.refinement`,
    :mod:`~pmill_rs.diagnosis.selection` (forward and alternative paths),
    :mod:`~pmill_rs.diagnosis.camera` and :mod:`~pmill_rs.diagnosis.measured` (the camera
    tracks' tests and measurements),
    :mod:`~pmill_rs.diagnosis.joint`, :mod:`~pmill_rs.diagnosis.probabilities` (and the
    separating drop tests), :mod:`~pmill_rs.diagnosis.verdict` (**when it claims**: the rule
    and every constant that decides it), :mod:`~pmill_rs.diagnosis.result`
    (:class:`Diagnosis`), :mod:`~pmill_rs.diagnosis.report` (its text and files) and
    :mod:`~pmill_rs.diagnosis.pipeline` (:func:`diagnose`, the stages in order).
"""

from __future__ import annotations

# Beside the public names, the private helpers tests and benchmarks reach through this
# package by their old names (explicit re-exports: ``_x as _x``).
from ..params import set_params
from .candidates import PARAMETER_EFFECTS, PARAMETERS, SEARCH, Spec, parameter_spec, spec_for
from .candidates import _respec as _respec
from .candidates import _spec_model as _spec_model
from .context import _comparisons as _comparisons
from .context import probe_multistable
from .joint import _joint_fit as _joint_fit
from .pipeline import diagnose
from .probabilities import DROP_SIGMA, SEPARATING_DROPS
from .probabilities import _probabilities as _probabilities
from .probabilities import _separating_tests as _separating_tests
from .probabilities import _set_values as _set_values
from .probabilities import _top_fitted_set as _top_fitted_set
from .refinement import _surrogate_fit as _surrogate_fit
from .refinement import _surrogate_round as _surrogate_round
from .result import CandidateResult, Claim, Diagnosis
from .result import _JointFit as _JointFit
from .scoring import DEFINITION_FLOORS, chi2_table
from .scoring import _chi2 as _chi2
from .scoring import _DiscSettings as _DiscSettings
from .scoring import _floor_exprs as _floor_exprs
from .scoring import _prior_sigma as _prior_sigma
from .scoring import _Score as _Score
from .screening import _linear_fit as _linear_fit
from .settings import DiagnoseSettings
from .verdict import ALTERNATIVE_GAP, DECISIVE, EXPLAINED, SEPARATES_Z

__all__ = [
    "diagnose",
    "Diagnosis",
    "DiagnoseSettings",
    "CandidateResult",
    "Claim",
    "Spec",
    "SEARCH",
    "PARAMETERS",
    "PARAMETER_EFFECTS",
    "spec_for",
    "parameter_spec",
    "chi2_table",
    "probe_multistable",
    "DEFINITION_FLOORS",
    "EXPLAINED",
    "DECISIVE",
    "ALTERNATIVE_GAP",
    "SEPARATING_DROPS",
    "DROP_SIGMA",
    "SEPARATES_Z",
    "set_params",
]
