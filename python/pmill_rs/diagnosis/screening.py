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


def _linear_fit(
    sig: np.ndarray, r: np.ndarray, sigma: np.ndarray, spec: Spec, clip: bool
) -> tuple[float, float, float]:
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


def screen(
    ctx: _Context,
    current: Any,
    round_specs: list[Spec],
    label: str,
    scored: np.ndarray | None,
    current_comp: Comparison | None,
) -> tuple[_Score, Comparison, np.ndarray, list[CandidateResult]]:
    """1. The baseline of the round (``current``, the model so far) and 2. the screening of
    ``round_specs`` on top of it: (its score, its comparison, the scored rows, one
    :class:`CandidateResult` per spec with its signature and linear fit). ``scored``: the
    rows of round 0 (None in round 0: those the baseline predicts)."""
    say, select, disc = ctx.say, ctx.settings.select, ctx.disc
    t_round = time.perf_counter()
    # 1. baseline and 2. screening, in one pool.
    say(f"{label}: screening of {len(round_specs)} candidates ({1 + len(round_specs)} model variants)")
    probes = [_spec_model(current, s, s.probe) for s in round_specs]
    # The model so far was simulated already as the last round's fit (same model, same
    # starts: the same predictions); only the probes are new.
    comps = (
        [current_comp, *ctx.comparisons(probes)]
        if current_comp is not None
        else ctx.comparisons([current, *probes])
    )
    base_comp = comps[0]
    if scored is None:
        scored = base_comp.used["row"].to_numpy()
    base = ctx.score(base_comp, scored)
    n = int(scored.size)
    ctx.lap("screening", t_round)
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
        note = (
            ""
            if s.null is not None
            else f"switch amplitude {a:.2g} ± {err:.2g} (1 = the effect at {s.probe:.3g})"
        )
        results.append(
            CandidateResult(
                effect=s.effect,
                path=s.path,
                spec=s,
                signature=sig,
                linear_value=lin,
                linear_error=err if s.null is not None else math.nan,
                linear_delta_chi2=dchi,
                note=note,
                base_chi2=base.plain_chi2,
                n=n,
                base_score=base.chi2 if disc.estimated else math.nan,
                linear_delta_score=dchi_fit,
            )
        )
    return base, base_comp, scored, results
