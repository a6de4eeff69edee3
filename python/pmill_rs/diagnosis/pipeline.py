""":func:`diagnose`: the stages of :mod:`pmill_rs.diagnosis` in order — probes, rounds of
screening and refinement along the forward selection (and its alternative path), the
joint refit, the probabilities, the verdict, the separating drop tests."""

from __future__ import annotations

import math
import time
from typing import Any, Sequence

import polars as pl

from .. import _core
from .. import discrepancy as _disc
from .. import measurements as _meas
from .._progress import Log
from ..comparison import Comparison
from ..errors import InvalidParameterError, invalid
from ..options import RunOptions, takes_run_options
from ..params import set_params
from ..tracks import regress, uncatalogued, with_tracks
from . import camera as _camera
from . import verdict as _verdict
from .candidates import Spec, _spec_model, candidate_specs
from .context import _Context, probe_step
from .joint import _joint_fit, claim_values
from .measured import Measured, measured_step, with_measured
from .partners import partner_errors
from .probabilities import _probabilities, _separating_tests, _set_values, _top_fitted_set
from .result import CandidateResult, Claim, Diagnosis, _JointFit
from .scoring import _Score
from .selection import Path, alternative, choose_path, forward
from .settings import SETTING_FIELDS, DiagnoseSettings

__all__ = ["diagnose"]

_DEFAULTS = DiagnoseSettings()


def _settings(settings: DiagnoseSettings | None, keywords: dict[str, Any]) -> DiagnoseSettings:
    """The settings from ``diagnose``'s keywords; with ``settings``, the keywords that
    differ from their defaults override its fields."""
    if settings is None:
        return DiagnoseSettings(**keywords)
    if not isinstance(settings, DiagnoseSettings):
        raise invalid(
            "settings", type(settings).__name__, "must be a pmill_rs.diagnosis.DiagnoseSettings (or None)"
        )
    given = {}
    for name, value in keywords.items():
        default = getattr(_DEFAULTS, name) if name != "floors" else None
        if not (value is default or (type(value) is type(default) and value == default)):
            given[name] = value
    return settings.replace(**given) if given else settings


@takes_run_options(revolutions=20, warmup=5, workers=2)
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
    threshold: float = _verdict.THRESHOLD,
    acceptable: float = _verdict.ACCEPTABLE,
    rate_constant: float | None = None,
    discrepancy: str = "estimated",
    discrepancy_prior: dict[str, tuple[str, float]] | None = None,
    width: float = 1.0,
    plausible: float = _verdict.PLAUSIBLE,
    regime: float = _disc.REGIME_PRIOR,
    ensemble: Any = "auto",
    ensemble_size: int = 6,
    probe_starts: int = 6,
    probe_revolutions: float = 4,
    select: bool = False,
    max_effects: int = 3,
    parameters: Sequence[str] | bool = False,
    tracks: pl.DataFrame | None = None,
    refinement: str = "auto",
    settings: DiagnoseSettings | None = None,
    run: RunOptions,
) -> Diagnosis:
    """Which effect of ``candidates`` (default: the whole catalog,
    :func:`pmill_rs.effects.catalog`; names, :class:`~pmill_rs.effects.EffectInfo` or
    :class:`Spec`) is missing from ``model`` to explain ``measurements`` (a path or
    DataFrame)? How it works: :mod:`pmill_rs.diagnosis`; when it claims:
    :mod:`pmill_rs.diagnosis.verdict`. Every other keyword is a field of
    :class:`~pmill_rs.diagnosis.settings.DiagnoseSettings` (its docstring says what each
    does); ``settings``: a DiagnoseSettings, whose fields the keywords that differ from
    their defaults override. ``tracks``: camera tracks beside the table: the speeds they
    show join it as rows (:func:`pmill_rs.tracks.observables`), which pin a mis-set speed
    ratio or mill speed. The simulations (``revolutions``, ``warmup``, ``workers``,
    ``progress``, ``client``, ``cache_dir``; all of a phase share one pool of ``workers``
    threads) are :class:`~pmill_rs.options.RunOptions`."""
    keywords = {name: value for name, value in locals().items() if name in SETTING_FIELDS}
    t0 = time.perf_counter()
    if not isinstance(model, _core.Model):
        raise invalid(
            "model", type(model).__name__, "must be a pmill_rs.Model (the diagnosis adds effects to it)"
        )
    s = _settings(settings, keywords)
    track_terms = None
    if tracks is not None:
        # The tracks' regression, once: its terms go on the Diagnosis (a force the catalog
        # lacks puts the verdict outside it), and the speeds the tracks show, read against it,
        # join the table as rows of their own (merged here, once).
        track_fit = regress(tracks, model)
        track_terms = dict(track_fit.terms)
        measurements = with_tracks(measurements, tracks, model, fit=track_fit)
    meas = _meas.load(measurements, model)
    specs = candidate_specs(model, candidates, s.parameters)
    ctx = _Context(model, meas, s, run, Log(run.progress, "diagnose"), s.disc, t0, tracks=tracks)
    probe_step(ctx)
    specs, measured = measured_step(ctx, specs)
    return _pipeline(ctx, specs, track_terms, measured)


def _pipeline(
    ctx: _Context,
    specs: list[Spec],
    track_terms: dict[str, tuple[float, float]] | None = None,
    measured: Measured | None = None,
) -> Diagnosis:
    """Steps 1–7 on the probed context: the rounds, the joint refit, the probabilities, the
    verdict and the separating drop tests, as a :class:`Diagnosis`. ``track_terms``: the
    terms the camera tracks' regression selected (None without tracks); ``measured``: what
    they measured on their own (step 0b, :mod:`~pmill_rs.diagnosis.measured`)."""
    s, model = ctx.settings, ctx.model
    applied = measured is not None and not measured.refused
    # 1–3. Forward selection. Each round screens the remaining candidates on top of the
    # model so far (one probe simulation per condition each, with the baseline in the same
    # pool), refines the best few with full one-parameter fits, and adds the best while it
    # beats the model so far by ΔBIC ≥ threshold (and is claimable); the chosen set is then
    # refitted jointly.
    main = Path()
    scored_rows = forward(ctx, main, model, list(specs), None, 0)
    alt = alternative(ctx, main, specs, scored_rows)
    base, base_comp, results, chosen = main.rounds[0]
    scored = scored_rows if scored_rows is not None else base_comp.used["row"].to_numpy()
    n = int(scored.size)
    main, alt = choose_path(ctx, main, alt, n)
    other = [(alt.rounds, list(alt.selected))] if alt.selected else []
    path_joint = _joint_step(ctx, main.selected, scored)
    selected, joint, probabilities, undecided = _most_probable(ctx, main, other, path_joint, n)

    # 4. verdict.
    ranked = sorted(chosen, key=lambda c: -c.delta_bic)
    values, errors, partners = _claim_errors(ctx, selected, joint, main, scored, n)
    camera_clauses = _camera.with_track_values(selected, values, errors)  # the tracks' values too
    accepted = joint is not None and joint.accepted
    final_fit = (
        joint.score.fit
        if joint is not None and accepted
        else (selected[-1].discrepancy if selected else base.fit)
    )
    rule = s.rule
    v = _verdict.verdict(
        selected,
        ranked,
        base,
        n,
        rule,
        select=s.select,
        joint=joint,
        values=values,
        errors=errors,
        final_fit=final_fit,
        pools=[main.rounds[k][3] for k in range(min(len(selected), len(main.rounds)))],
    )
    # Rules 5 and 6: a claim the plain χ² does not bear out is none; a force in the camera
    # tracks that no catalog effect makes puts the verdict outside the catalog.
    v = _verdict.worse_than_baseline(v, ranked, base, n, rule, joint=joint, values=values, errors=errors)
    lacking = uncatalogued(track_terms or {})
    v = _verdict.tracks_outside(v, lacking, ranked, values=values, errors=errors)
    near = _verdict.nearest(ranked[0] if ranked else None, v.partial) if v.outside_catalog else None
    selected = v.selected
    sets = with_measured(probabilities, measured)  # sets of the model as given
    assert sets is not None
    text, separating = _probability_text(ctx, v, probabilities, sets, main, other, path_joint, undecided)
    if len(selected) == 1 and selected[0].alternatives and separating is None:
        separating, clause = _a_or_b_test(ctx, selected[0], ranked)
        text += clause
    camera_text = "".join(camera_clauses.get(c.path, "") for c in selected)
    if not lacking and not applied:
        text += camera_text or _verdict.tracks_clause(track_terms, float(model.ball_mass))
    text = _measured_text(measured, text)
    if ctx.infos:
        text += _verdict.multistable_clause(ctx.infos.values())

    shown = (selected[0] if selected else None) or (ranked[0] if ranked else None)
    screened = _screened(ctx, shown)
    ctx.say("verdict: " + text)
    return Diagnosis(
        model=measured.given if applied else model,
        measurements=ctx.meas,
        baseline=base_comp,
        baseline_table=base.table,
        baseline_chi2=base.plain_chi2,
        n=n,
        candidates=results,
        floor=float(s.floor),
        floors=dict(s.floors or {}),
        threshold=float(s.threshold),
        acceptable=float(s.acceptable),
        best=selected[0] if selected else None,
        verdict=text,
        screened_comparison=screened,
        wall_time_s=time.perf_counter() - ctx.t0,
        timings=ctx.timings,
        evaluations=ctx.variants,
        mill_runs=ctx.runs,
        fits=v.fits,
        claimed=([measured.claim] if applied else [])
        + [Claim(c.effect, c.path, values[c.path], errors[c.path], c.spec.kind) for c in selected],
        selected=selected,
        alternative=[c for _, path_x in other for c in path_x],
        rounds=[r[2] for r in main.rounds],
        joint=joint,
        path_steps=_path_steps(base, base_comp, main.rounds, selected, joint),
        separating=separating,
        probabilities=sets,
        discrepancy=base.fit,
        ensembles=ctx.infos,
        ensemble=ctx.ens,
        plausible=float(s.plausible),
        outside_catalog=v.outside_catalog,
        alternatives=_members_alternatives(selected),
        robustness=_robustness_records([main.rounds] + [r for r, _ in other]),
        nearest=near.effect if near is not None else None,
        tracks_terms=track_terms,
        partners=partners,
        measured=measured,
        settings=s,
        run=ctx.run,
    )


def _probability_text(
    ctx: _Context,
    v: Any,
    probabilities: pl.DataFrame,
    shown: pl.DataFrame,
    main: Path,
    other: list[Any],
    path_joint: _JointFit | None,
    undecided: str,
) -> tuple[str, pl.DataFrame | None]:
    """The verdict ``v``'s text with the probabilities' clause (``shown``: their sets named as
    sets of the model as given, :func:`~pmill_rs.diagnosis.measured.with_measured`) and
    ``undecided`` (a later member's), and the drop tests that separate the two most probable
    sets of the rounds' ``probabilities`` (None without ``select``)."""
    text, separating = v.text, None
    if probabilities.height < 2:
        return text, separating
    top2 = probabilities.head(2).rows(named=True)
    text += _verdict.probability_clause(shown.head(2).rows(named=True), outside=v.outside_catalog) + undecided
    # Which cheap measurement would tell the two apart: to decide when the answer is not
    # decisive, and to check it when it is (a probability is only as good as the
    # candidates and the data: a held-out pair was claimed wrongly at P 0.93).
    fitted_values = _set_values(main.rounds, main.selected, path_joint, other)
    ka, kb = frozenset(top2[0]["members"]), frozenset(top2[1]["members"])
    if ctx.settings.select and ka in fitted_values and kb in fitted_values:
        separating = _separating_tests(ctx.model, ctx.meas, fitted_values[ka], fitted_values[kb])
        if not v.outside_catalog:  # no claim to check or decide
            text += _verdict.separating_clause(separating, top2[0]["probability"])
    return text, separating


def _measured_text(measured: Measured | None, text: str) -> str:
    """The verdict with what the camera tracks measured on their own: its sentence first and
    the rounds' verdict on top of it, or, when the mill rows refuse it, a clause after."""
    if measured is None:
        return text
    if measured.refused:
        t = measured.test
        return text + (
            f"; the camera tracks measure {measured.effect} at {t.value:.4g} ± {t.error:.2g}, but the"
            f" table's rows refuse it there: {measured.refused}"
        )
    return f"{measured.clause()}; on top of it: {text}"


def _claim_errors(
    ctx: _Context, selected: list[CandidateResult], joint: _JointFit | None, main: Path, scored: Any, n: int
) -> tuple[dict[str, float], dict[str, float], list[Any]]:
    """The claims' values and errors by path (:func:`claim_values`; the joint refit's errors
    tempered as the single fits' are, × √κ), the errors averaged over the partners each claim
    might have (:func:`~pmill_rs.diagnosis.partners.partner_errors`), and those shares."""
    values, errors = claim_values(selected, joint)
    if joint is not None and ctx.temper > 1.0:
        errors = {p: e * math.sqrt(ctx.temper) if p in joint.errors else e for p, e in errors.items()}

    def ridge(points: list[dict[str, float]]) -> list[float]:
        # The claim as fitted, each point's settings over it, scored with the same starts.
        try:
            ms = [set_params(ctx.model, values | p) for p in points]
        except InvalidParameterError:  # a partner that cannot join the claim: not measured
            return [math.nan] * len(points)
        return [ctx.score(c, scored).chi2 for c in ctx.comparisons(ms, n_fitted=len(selected) + 1)]

    t0 = time.perf_counter()
    errors, partners = partner_errors(
        selected, main.rounds, main.selected, scored, errors, n, ctx.temper, ridge=ridge
    )
    ctx.lap("partners", t0)
    return values, errors, partners


def _members_alternatives(selected: list[CandidateResult]) -> list[str]:
    """The "A or B" of the claim: each member's alternatives in the members' order, each
    once, none of them a member."""
    names = {c.effect for c in selected}
    out: list[str] = []
    for c in selected:
        out += [a for a in c.alternatives if a not in names and a not in out]
    return out


def _a_or_b_test(
    ctx: _Context, lead: CandidateResult, ranked: list[CandidateResult]
) -> tuple[pl.DataFrame | None, str]:
    """ "A or B": the drop test that would tell the claim from its first alternative, and its
    clause of the verdict."""
    alt_c = next((c for c in ranked if c.effect == lead.alternatives[0]), None)
    if alt_c is None:
        return None, ""
    separating = _separating_tests(ctx.model, ctx.meas, {lead.path: lead.value}, {alt_c.path: alt_c.value})
    return separating, _verdict.separating_clause(separating, 0.0)


def _robustness_records(paths: list[list[Any]]) -> list[Any]:
    """The robustness records of every round of the paths, in order, each once (the
    alternative path shares round 0)."""
    out: list[Any] = []
    for rounds in paths:
        for _, _, _, chosen_r in rounds:
            for c in chosen_r:
                if c.robustness is not None and all(r is not c.robustness for r in out):
                    out.append(c.robustness)
    return out


def _most_probable(
    ctx: _Context,
    main: Path,
    other: list[tuple[list[Any], list[CandidateResult]]],
    joint: _JointFit | None,
    n: int,
) -> tuple[list[CandidateResult], _JointFit | None, pl.DataFrame, str]:
    """(the selection cut to the most probable set, its joint refit, the probabilities, the
    verdict's clause on a later member not claimed). The claim is the most probable set: the
    forward path and the prior of :func:`_probabilities` agree by construction, but a joint
    refit can make a shorter prefix of the path the more probable set, and then the later
    choices are not claimed. Without ``select`` a later member must also be decisive
    (:func:`~pmill_rs.diagnosis.verdict.decisive_extension`), or needed: the set without it
    left implausible, the set with it plausible (:func:`~pmill_rs.diagnosis.verdict.completes`).
    A needed last member is claimed even when the set without it is the more probable: the
    probabilities weigh its gain against one temper for all sets, the first member's when
    that is the larger, and the set without it is not a model of these data."""
    s = ctx.settings
    rounds, selected = main.rounds, main.selected
    path_selected = list(selected)
    probabilities = _probabilities(
        rounds, selected, joint, n, s.threshold, s.select, path_selected, other, temper=ctx.temper
    )
    undecided = ""
    if (s.select or len(selected) > 1) and selected:
        names = [c.effect for c in selected]
        k_top = _verdict.most_probable_prefix(_top_fitted_set(probabilities), names)
        if not s.select:
            p_with, p_without = _set_p(probabilities, names), _set_p(probabilities, names[:-1])
            k_top, why_last = _verdict.last_member_cut(
                k_top, len(names), p_without, lambda: _verdict.completes(selected, s.rule)
            )
            if why_last == "needed":
                undecided = _verdict.needed_clause(selected, s.rule, p_with, p_without)
            elif why_last == "undecided":
                undecided = _verdict.undecided_clause(names[-1], p_with, p_without)
        if k_top is not None:
            why = (
                "not decisive"
                if undecided
                else f"most probable set: {' + '.join(names[:k_top]) or 'nothing missing'}"
            )
            ctx.say(f"{why}; not claimed: {', '.join(names[k_top:])}")
            selected = selected[:k_top]
            if joint is not None and len(joint.paths) != len(selected):
                joint = None
            probabilities = _probabilities(
                rounds, selected, joint, n, s.threshold, s.select, path_selected, other, temper=ctx.temper
            )
    return selected, joint, probabilities, undecided


def _set_p(probabilities: pl.DataFrame, names: list[str]) -> float:
    """P of the set of ``names`` in the probabilities (0 when it is not there)."""
    want = sorted(names)
    for members, p in zip(probabilities["members"].to_list(), probabilities["probability"].to_list()):
        if sorted(members) == want:
            return float(p)
    return 0.0


def _joint_step(ctx: _Context, selected: list[CandidateResult], scored: Any) -> _JointFit | None:
    """Joint refit of the chosen set (two or more): a quadratic surrogate of the score over
    all their parameters at once, from a small design round the sequential values (centre,
    ± along each axis, ± along each pair's diagonals), its vertex evaluated once more; the
    covariance is 2 H⁻¹ of the surrogate's Hessian (the score is −2 ln of the posterior)."""
    if len(selected) < 2:
        return None
    t2 = time.perf_counter()

    def evaluate(ms: list[Any]) -> list[_Score]:
        return [ctx.score(c, scored) for c in ctx.comparisons(ms, n_fitted=len(selected))]

    joint = _joint_fit(ctx.model, selected, say=ctx.say, evaluate=evaluate)
    ctx.timings["joint"] = time.perf_counter() - t2
    return joint


def _path_steps(
    base: _Score,
    base_comp: Comparison,
    rounds: list[Any],
    selected: list[CandidateResult],
    joint: _JointFit | None,
) -> list[tuple[str, Comparison, float]]:
    """(label, comparison, score S) of baseline → + A → + A + B → joint refit."""
    path_rows: list[tuple[str, Comparison, float]] = [("baseline", base_comp, base.chi2)]
    for k, c in enumerate(selected):
        assert c.comparison is not None
        sc_k = rounds[k + 1][0] if k + 1 < len(rounds) else None
        lbl = "+ " + " + ".join(x.effect for x in selected[: k + 1])
        path_rows.append((lbl, sc_k.comp, sc_k.chi2) if sc_k is not None else (lbl, c.comparison, c.score))
    if joint is not None and joint.accepted:
        label = "joint refit of " + " + ".join(x.effect for x in selected)
        path_rows.append((label, joint.score.comp, joint.score.chi2))
    return path_rows


def _screened(ctx: _Context, shown: CandidateResult | None) -> Comparison | None:
    """The claimed (or best) candidate at its screened (linear) value, on the model as
    given: the middle step of the error history."""
    if shown is None:
        return None
    x = shown.linear_value if math.isfinite(shown.linear_value) else shown.spec.probe
    x = min(max(x, shown.spec.lower), shown.spec.upper)
    return ctx.comparisons([_spec_model(ctx.model, shown.spec, x)])[0]
