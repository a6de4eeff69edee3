"""Steps 1–2 of a round: the model so far (the baseline of the round) and the linearised
screening of every candidate on top of it, in one pool of simulations."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import polars as pl

from .. import _exact
from ..comparison import Comparison
from ..errors import invalid
from .candidates import Spec, _spec_model
from .context import _Context
from .result import CandidateResult
from .scoring import _prior_sigma, _Score

__all__: list[str] = []


def _linear_fit(sig: np.ndarray, r: np.ndarray, sigma: np.ndarray, spec: Spec) -> tuple[float, float, float]:
    """The screening's weighted projection of the residuals ``r`` on a signature: (the
    parameter's offset from its null value — for a switch, the amplitude —, its error, the
    Δχ² it removes). The offset is held to the search range (a switch's amplitude to ≥ 0),
    and Δχ² = 2 a Σwsr − a² Σws² is what that offset removes: an unphysical negative
    friction gains nothing it could not have."""
    w = 1.0 / sigma**2
    ss = _exact.fsum((w * sig**2).tolist())
    sr = _exact.fsum((w * sig * r).tolist())
    if not ss > 0:
        return math.nan, math.nan, 0.0
    a = sr / ss
    err = 1.0 / math.sqrt(ss)
    if spec.null is not None:
        a = min(max(a, spec.lower - spec.null), spec.upper - spec.null)
    else:
        a = max(a, 0.0)
    # + 0.0: a clipped offset of 0 gains 0, not −0 (the log printed "-0").
    return a, err, 2.0 * a * sr - a * a * ss + 0.0


def screen(
    ctx: _Context,
    current: Any,
    round_specs: list[Spec],
    label: str,
    scored: np.ndarray | None,
    current_comp: Comparison | None,
    reuse: dict[str, CandidateResult] | None = None,
) -> tuple[_Score, Comparison, np.ndarray, list[CandidateResult]]:
    """1. The baseline of the round (``current``, the model so far) and 2. the screening of
    ``round_specs`` on top of it: (its score, its comparison, the scored rows, one
    :class:`CandidateResult` per spec with its signature and linear fit). ``scored``: the
    rows of round 0 (None in round 0: those the baseline predicts). ``reuse``: round 0's
    screening by effect, in a later round whose baseline is ``current_comp``: a candidate
    that screened below :data:`REUSE_BELOW` there, and whose round-0 signature projected on
    this round's residuals does too, keeps that projection without a probe of its own
    (:func:`reusable`); the others are probed on top of the choice."""
    t_round = time.perf_counter()
    kept = {sp.effect: reuse[sp.effect] for sp in round_specs if reusable(reuse, sp, scored)}
    plan: list[tuple[Spec, float]] = []
    now: dict[str, tuple[float, float, float, float]] = {}  # the kept ones' fits on this round
    if current_comp is None or not kept:
        kept = {}
        plan = [(sp, probe_value(sp, reuse, later=current_comp is not None)) for sp in round_specs]
        # 1. baseline and 2. screening, in one pool. The model so far was simulated already
        # as the last round's fit (same model, same starts: the same predictions).
        ctx.say(
            f"{label}: screening of {len(round_specs)} candidates"
            f" ({int(current_comp is None) + len(plan)} model variants)"
        )
        models = [_spec_model(current, sp, x) for sp, x in plan]
        comps = (
            [current_comp, *ctx.comparisons(models)]
            if current_comp is not None
            else ctx.comparisons([current, *models])
        )
        base_comp, probed = comps[0], comps[1:]
    else:
        base_comp, probed = current_comp, []
    if scored is None:
        scored = base_comp.used["row"].to_numpy()
    lin = _Linear(ctx, base_comp, scored)
    if kept:
        # A candidate the round-0 signature says is near nothing here either keeps it; the
        # rest are probed on top of the choice (the choice can change their signatures:
        # a wall friction's screened 11 → 5 by its round-0 signature, 19 probed on a wall
        # dashpot 2.3× the model's, in the small pair case).
        below = REUSE_BELOW * ctx.settings.threshold
        now = {e: lin.fit(c.signature, c.spec) for e, c in kept.items()}
        kept = {e: c for e, c in kept.items() if max(c.linear_delta_chi2, now[e][2]) < below}
        plan = [(sp, probe_value(sp, reuse, later=True)) for sp in round_specs if sp.effect not in kept]
        ctx.say(
            f"{label}: screening of {len(round_specs)} candidates ({len(plan)} model variants; "
            f"{', '.join(sorted(kept)) or 'none'} by their round-0 signatures, near nothing in both)"
        )
        probed = ctx.comparisons([_spec_model(current, sp, x) for sp, x in plan])
    # Each spec's secants (probe value, signature, its linear fit); it screens by the one that
    # fits best.
    secants: dict[str, list[tuple[float, np.ndarray, tuple[float, float, float, float]]]] = {
        e: [(c.probe, c.signature, now[e])] for e, c in kept.items()
    }
    _add_secants(secants, plan, probed, scored, lin)
    left = {} if current_comp is None else still_missing(ctx, lin.base)
    if current_comp is None or left:
        # Round 0, or a later round whose baseline (the choice so far) still leaves some
        # discrepancy scale implausible, with no candidate near the threshold at its probe:
        # a strong effect whose signature changes shape on the way from its null may be
        # among them, and each effect that grows from nothing is probed at
        # SECOND_PROBE_SHARE of its range too (unless it was screened there already).
        lead = max((f[2] for sec in secants.values() for _, _, f in sec), default=0.0)
        second = [
            (sp, x)
            for sp in round_specs
            if (x := second_probe(sp)) is not None and all(x != u for u, _, _ in secants.get(sp.effect, []))
        ]
        if second and not lead >= SECOND_PROBE_BELOW * ctx.settings.threshold:
            why = "" if not left else f" and the choice still leaves {', '.join(sorted(left))} implausible"
            ctx.say(
                f"  no candidate screens Δχ² ≥ {SECOND_PROBE_BELOW * ctx.settings.threshold:g} at its probe"
                f"{why}: probing {', '.join(sp.effect for sp, _ in second)} at {SECOND_PROBE_SHARE:g} of"
                f" their ranges too ({len(second)} model variants)"
            )
            probed2 = ctx.comparisons([_spec_model(current, sp, x) for sp, x in second])
            _add_secants(secants, second, probed2, scored, lin)
    ctx.lap("screening", t_round)
    results: list[CandidateResult] = []
    for sp in round_specs:
        # The better secant (the first on a tie): a strong effect whose signature changes
        # shape on the way from its null screens by the second probe.
        x_used, sig, (a, err, dchi, dchi_fit) = max(
            secants[sp.effect], key=lambda f: f[2][2] if math.isfinite(f[2][2]) else -1.0
        )
        value = (sp.null + a) if sp.null is not None else (sp.probe if a > 0 else math.nan)
        note = (
            ""
            if sp.null is not None
            else f"switch amplitude {a:.2g} ± {err:.2g} (1 = the effect at {sp.probe:.3g})"
        )
        results.append(
            CandidateResult(
                effect=sp.effect,
                path=sp.path,
                spec=sp,
                signature=sig,
                linear_value=value,
                linear_error=err if sp.null is not None else math.nan,
                linear_delta_chi2=dchi,
                probe=x_used,
                note=note,
                base_chi2=lin.base.plain_chi2,
                n=lin.n,
                base_score=lin.base.chi2 if ctx.disc.estimated else math.nan,
                linear_delta_score=dchi_fit,
            )
        )
    return lin.base, base_comp, scored, results


#: In round 0, when no candidate screens above this many claim thresholds at its probe, a
#: candidate that grows from nothing (a friction, a drag, a rolling resistance, an adhesion:
#: :attr:`~pmill_rs.diagnosis.candidates.Spec.grows_from_nothing`) is probed at
#: :data:`SECOND_PROBE_SHARE` of its search range too, and screened by the secant that fits
#: better. The other implementation's rolling resistance 0.3 screened 1.3 at the probe 0.05
#: (fitted 0.06: the small probe's signature has another shape) and 11.1 (0.35) at 0.1; a
#: viscous drag 0.3, 2.1 at 0.05 and 15.1 (0.27) at 0.15 (development2 p05, p09). A round
#: whose leader screens above the threshold has found its lead: probing every case twice made
#: the own-model benchmark's floor friction screen 7 beside the mill speed's 42 and refined
#: two candidates more (×1.6 in all). A later round probes twice by the same gate when the
#: choice so far still leaves some discrepancy scale implausible (:func:`still_missing`):
#: heldout9 v22's rolling resistance 0.2 beside a wall damping screened 7 at the probe 0.05
#: and 13 at 0.1, and was refined to 0.185 ± 0.039; a choice that leaves every scale
#: plausible costs nothing more.
SECOND_PROBE_BELOW = 1.0
SECOND_PROBE_SHARE = 0.5


def still_missing(ctx: _Context, base: _Score) -> dict[str, tuple[float, float]]:
    """The observables whose discrepancy scale the round's baseline ``base`` leaves above
    the plausible bound (name -> (τ, bound); empty without an estimated discrepancy): in a
    later round, what the choice so far leaves for a second effect to explain."""
    if base.fit is None:
        return {}
    return base.fit.implausible(float(ctx.settings.plausible))


def second_probe(sp: Spec) -> float | None:
    """The second probe value of an effect that grows from nothing (None for another
    candidate): :data:`SECOND_PROBE_SHARE` of its range."""
    if not sp.grows_from_nothing:
        return None
    x = sp.null + SECOND_PROBE_SHARE * (sp.upper - sp.null)
    return x if x != sp.probe else None


def probe_value(sp: Spec, reuse: dict[str, CandidateResult] | None = None, later: bool = False) -> float:
    """The value ``sp`` is probed at first: its probe; in a ``later`` round the value round 0
    screened it by (``reuse``: round 0's screening; its probe or :func:`second_probe`)."""
    used = reuse[sp.effect].probe if later and reuse and sp.effect in reuse else math.nan
    return used if math.isfinite(used) else sp.probe


def _add_secants(
    secants: dict[str, list[tuple[float, np.ndarray, tuple[float, float, float, float]]]],
    plan: list[tuple[Spec, float]],
    probed: list[Comparison],
    scored: np.ndarray,
    lin: _Linear,
) -> None:
    """Each probe's secant (probe value, signature per unit of the parameter, its linear fit
    :meth:`_Linear.fit`) appended to its effect's."""
    for (sp, x), comp in zip(plan, probed):
        pp = dict(zip(comp.table["row"].to_list(), comp.table["prediction"].to_list()))
        p_probe = np.array([np.nan if pp.get(r) is None else pp[r] for r in scored.tolist()], dtype=float)
        dtheta = (x - sp.null) if sp.null is not None else 1.0
        sig = (p_probe - lin.p_base) / dtheta
        secants.setdefault(sp.effect, []).append((x, sig, lin.fit(sig, sp)))


#: A later round without ``select`` keeps a candidate's round-0 signature (no probe) when it
#: screened below this share of the claim threshold in round 0 and does so on this round's
#: residuals too: the quarter below which no candidate is refined in any round
#: (:func:`pmill_rs.diagnosis.selection.one_round`). Only such a candidate is left unprobed.
REUSE_BELOW = 0.25


class _Linear:
    """The round's baseline score over the scored rows and the screening's linear projection
    of its residuals on a signature."""

    def __init__(self, ctx: _Context, base_comp: Comparison, scored: np.ndarray) -> None:
        self.base = base = ctx.score(base_comp, scored)
        self.n = int(scored.size)
        if self.n == 0:
            raise invalid(
                "measurements", "no predicted rows", "the model predicts none of the measurement rows"
            )
        bt = base.table.filter(pl.col("row").is_in(scored.tolist()))
        self.r_vec = bt["residual"].to_numpy()
        self.s_vec = self.s_fit = bt["sigma_eff"].to_numpy()
        self.p_base = bt["prediction"].to_numpy()
        self.select = ctx.settings.select
        if self.select and base.fit is not None:
            # With the selection, signatures are weighed at the prior-centre discrepancy,
            # not at the scales fitted to the model so far: a scale inflated by a misfit (a
            # restitution 20 % off before the wall damping is found) would hide the very
            # signature that removes it, and the later rounds would not see it.
            self.s_vec = _prior_sigma(bt, base.fit.prior)

    def fit(self, sig: np.ndarray, sp: Spec) -> tuple[float, float, float, float]:
        """(offset or amplitude, its error, Δχ², the same Δχ² at the scales fitted to the
        model so far: the first-order score gain the probabilities use for a set never
        refined) of :func:`_linear_fit` for signature ``sig``."""
        ok = np.isfinite(sig)
        # Held to the range in every mode (the selection always was): an unphysical offset
        # (a negative friction, drag or dashpot change past its range) gains nothing.
        # Unclipped, heldout8 u00's wall friction (linear value 0.274, the truth 0.25)
        # screened 4.1 behind five candidates whose negative offsets "gained" 4–7; those
        # five were refined, each to its null, and the case went outside the catalog.
        # Clipped, the wall friction leads and is claimed.
        a, err, dchi = _linear_fit(sig[ok], self.r_vec[ok], self.s_vec[ok], sp)
        dchi_fit = _linear_fit(sig[ok], self.r_vec[ok], self.s_fit[ok], sp)[2] if self.select else dchi
        return a, err, dchi, dchi_fit


def reusable(reuse: dict[str, CandidateResult] | None, spec: Spec, scored: np.ndarray | None) -> bool:
    """Round 0's screening of ``spec``'s effect holds a signature for it: probed at the same
    null and probe value, over the same scored rows. That signature is the derivative of the
    predictions at the baseline, the Jacobian column a Gauss–Newton step (or orthogonal
    matching pursuit) projects the residuals a choice leaves on."""
    if not reuse or spec.effect not in reuse or scored is None:
        return False
    c = reuse[spec.effect]
    same = (c.spec.param, c.spec.null, c.spec.probe) == (spec.param, spec.null, spec.probe)
    return same and c.signature is not None and c.signature.size == scored.size
