"""The camera tracks as an experiment of their own weight in the robustness stage.

The tracks read the body force on balls in free flight directly
(:func:`pmill_rs.tracks.regress`, against a model that holds the model's own body effects),
where the mill rows see it only through the charge's motion. So a candidate is tested
against them as well as against the score's jitter:

- **Seen by the tracks** (a body force, or a change of the frame: viscous drag, floor
  friction, a mill speed factor) when adding it changes the tracks' residual against the
  model. Such a candidate must explain the tracks at some value of the catalog's range: the
  value that leaves the least residual (a bounded search of the residual RMS) must
  leave no term in the regression. It is the force's shape that is tested, not how far
  that value lies from the mill fit (two measurements of one value that disagree are
  reported both, :func:`combined`). If every value leaves a term, the tracks **refute** it:
  heldout12 y26 (a viscous drag 0.2): a floor friction fitted the mill rows as well (ΔBIC
  25.3 against 25.0) and led the verdict, but at every friction the tracks still showed a
  force (0.5: ``u`` and ``|u|u``; 1.45: ``|u|u`` ξ = −9.6 ± 0.09); the viscous drag at
  0.2 left none.
- **Not seen by the tracks** (a contact effect: wall friction and damping, rolling
  resistance, adhesion, the contact law): when the tracks show a force of the catalog
  against the model so far that a candidate seen by them explains, it is refuted as the
  round's choice: it cannot make that force.

A candidate the tracks explain and whose effect makes one library term
(:data:`pmill_rs.tracks.weak_form.CATALOG_TERMS`: ``u`` for the viscous drag and the floor
friction) has a value measured by the tracks too. Its force is linear in its value, and so
is every coefficient of the regression on fixed terms: the value is where that term
vanishes (checked: the regression there selects nothing), its error the term's
cluster-robust error over the slope. The verdict combines it with the mill fit
(:func:`combined`). Without tracks nothing here runs."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import polars as pl

from ..params import set_params
from ..tracks import regress
from ..tracks.weak_form import CATALOG_TERMS, catalog_effects

__all__ = ["TrackTest", "track_tests", "combined", "describe", "with_track_values", "at_null", "led", "LED_Z"]

#: Tolerance of the search over the catalog's range for the value that leaves the least
#: residual, as a fraction of the range.
SEARCH_XATOL = 5e-4

#: Two tracks residuals whose RMS differ by less than this fraction are the same: the
#: candidate does not act in free flight.
UNSEEN = 1e-9

#: Two measurements of one value farther apart than this many combined errors are not
#: combined: the verdict gives both.
CONSISTENT = 3.0

#: The tracks alone measure an effect (:func:`led`) only this many of their own errors from
#: its null or farther: a force no camera noise makes (heldout13 z26's viscous drag 0.2 lay
#: 640 errors from none; a null case's tracks select no term at all).
LED_Z = 5.0


@dataclass
class TrackTest:
    """What the camera tracks say of one candidate (SI units of its parameter)."""

    effect: str
    seen: bool
    """Adding it changes the tracks' residual against the model so far."""
    refuted: str = ""
    """Why the tracks refute it ("" if they do not)."""
    best: float = math.nan
    """The value that leaves the least residual (the mill fit's when that leaves none)."""
    left: dict[str, tuple[float, float]] = field(default_factory=dict)
    """The terms the regression still selects at :attr:`best`."""
    value: float = math.nan
    """The value the tracks measure (nan: not measured, its effect has no term of its own)."""
    error: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        return {
            "effect": self.effect,
            "seen": self.seen,
            "refuted": self.refuted,
            "best": self.best,
            "left": {t: list(v) for t, v in sorted(self.left.items())},
            "value": self.value,
            "error": self.error,
        }


def _terms_text(terms: dict[str, tuple[float, float]]) -> str:
    return ", ".join(f"{t} ξ = {c:.3g} ± {e:.2g}" for t, (c, e) in sorted(terms.items()))


def _own_term(effect: str) -> str | None:
    """The one library term the effect makes (None: none, or several)."""
    own = [t for t, makers in CATALOG_TERMS.items() if any(e == effect and s != 0 for e, s in makers)]
    return own[0] if len(own) == 1 else None


def _least(f: Any, lo: float, hi: float) -> float:
    """The argument of the least ``f`` on [lo, hi]: scipy's bounded Brent search to
    :data:`SEARCH_XATOL` of the range, the ends included (a force the tracks want beyond the
    range's end is least there)."""
    from scipy.optimize import minimize_scalar  # lazy: scipy costs ~0.5 s at import

    res = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": SEARCH_XATOL * (hi - lo)})
    cands = [(float(res.x), f(float(res.x))), (lo, f(lo)), (hi, f(hi))]
    return min(cands, key=lambda p: (p[1], p[0]))[0]


def _test_one(tracks: pl.DataFrame, current: Any, c: Any, base: Any) -> TrackTest:
    """The tracks' test of one refined candidate ``c`` against the model so far ``current``
    (``base``: the tracks' regression against it)."""
    sp = c.spec
    fits: dict[float, Any] = {}

    def fit_at(v: float) -> Any:
        """The tracks' regression against the model with the candidate at ``v`` (once per v)."""
        if v not in fits:
            fits[v] = regress(tracks, set_params(current, {sp.path: v}))
        return fits[v]

    at_fit = fit_at(c.value)
    # Seen or not is read away from the null (a fit at its null changes nothing).
    seen_by = at_fit if c.value != sp.null else fit_at(sp.probe)
    if abs(seen_by.rms_before - base.rms_before) <= UNSEEN * max(base.rms_before, 1e-300):
        return TrackTest(c.effect, seen=False)
    if not at_fit.terms:  # the mill fit's value explains the tracks already
        return TrackTest(c.effect, seen=True, best=c.value)
    own = _own_term(c.effect)
    if own is not None and own in at_fit.terms and sp.null is not None and c.value != sp.null:
        # The term the effect makes is linear in its value: ξ1 ± e1 at the mill fit, ξ0 ± e0
        # against the model without it (0 when the tracks show no such force there).
        (xi1, e1), (xi0, e0) = at_fit.terms[own], base.terms.get(own, (0.0, math.nan))
        slope = (xi1 - xi0) / (c.value - sp.null)
        if slope != 0.0 and math.isfinite(slope):
            if own not in base.terms:
                # No such force against the model without it: the tracks measure the value at
                # its null, within the error of the term the fit makes.
                return TrackTest(c.effect, seen=True, best=sp.null, value=sp.null, error=abs(e1 / slope))
            v = sp.null - xi0 / slope  # where the term vanishes
            if sp.lower <= v <= sp.upper and not fit_at(v).terms:
                return TrackTest(c.effect, seen=True, best=v, value=v, error=abs(e0 / slope))
    best = _least(lambda v: fit_at(float(v)).rms_before, sp.lower, sp.upper)
    left = dict(fit_at(best).terms)
    t = TrackTest(c.effect, seen=True, best=best, left=left)
    if left:
        t.refuted = (
            f"the camera tracks refute it: at no value from {sp.lower:.4g} to {sp.upper:.4g} do they"
            f" leave no force (the least at {best:.4g}: {_terms_text(left)})"
        )
    return t


def describe(t: TrackTest) -> str:
    """One line: what the tracks say of the candidate."""
    if not t.seen:
        return "not seen in free flight" + (f"; {t.refuted}" if t.refuted else "")
    if t.refuted:
        return t.refuted
    if math.isfinite(t.value):
        return f"explained; the tracks measure it at {t.value:.4g} ± {t.error:.2g}"
    return f"explained (the least residual at {t.best:.4g})"


def track_tests(tracks: pl.DataFrame | None, current: Any, tested: list[Any]) -> dict[str, TrackTest]:
    """The tracks' test of every ``tested`` candidate (refined, in the round's order) against
    the model so far ``current``: effect -> :class:`TrackTest`; empty without tracks."""
    if tracks is None or not tested:
        return {}
    base = regress(tracks, current)
    out = {c.effect: _test_one(tracks, current, c, base) for c in tested if c.refined}
    makers = catalog_effects(dict(base.terms))
    shown = {t for t, m in makers.items() if m}
    explainers = sorted(e for e, t in out.items() if t.seen and not t.refuted)
    if shown and explainers:
        force = _terms_text({t: base.terms[t] for t in shown})
        for t in out.values():
            if not t.seen:
                t.refuted = (
                    f"the camera tracks show a force in free flight it does not make ({force}), which"
                    f" {' or '.join(explainers)} explains"
                )
    return out


def combined(
    mill: float, mill_error: float, tracks: float, tracks_error: float
) -> tuple[float, float] | None:
    """The precision-weighted value of the mill fit and the tracks' measurement of one
    parameter, and its error; None when they differ by more than :data:`CONSISTENT` combined
    errors (or an error is not positive and finite)."""
    if not all(math.isfinite(x) for x in (mill, mill_error, tracks, tracks_error)):
        return None
    if mill_error <= 0 or tracks_error <= 0:
        return None
    if abs(mill - tracks) > CONSISTENT * math.hypot(mill_error, tracks_error):
        return None
    w1, w2 = 1.0 / mill_error**2, 1.0 / tracks_error**2
    return (w1 * mill + w2 * tracks) / (w1 + w2), 1.0 / math.sqrt(w1 + w2)


def at_null(t: TrackTest, c: Any, null: float) -> bool:
    """Whether the tracks put candidate ``c`` at its ``null``: their value lies within 2 of
    their errors of it (the tracks alone say the force is not there, however far the mill fit
    lies: its gain comes from something else), or their value and the mill fit's together
    (:func:`combined`, with the honest error of the robustness record) lie within 2 combined
    errors of it."""
    if not (math.isfinite(t.value) and math.isfinite(t.error)):
        return False
    if abs(t.value - null) < 2.0 * t.error:
        return True
    scale = getattr(c.robustness, "error_scale", 1.0) if getattr(c, "robustness", None) is not None else 1.0
    both = combined(c.value, c.error * scale, t.value, t.error)
    return both is not None and abs(both[0] - null) < 2.0 * both[1]


def with_track_values(
    selected: list[Any], values: dict[str, float], errors: dict[str, float]
) -> dict[str, str]:
    """The claims' values with the tracks' measurement of them (``values`` and ``errors``,
    path -> SI value, updated in place with :func:`combined`), and the verdict's clause on
    each: path -> clause (only the claims the tracks measured)."""
    out: dict[str, str] = {}
    for c in selected:
        t = getattr(c.robustness, "camera", None)
        if t is None or not math.isfinite(t.value) or c.path not in values:
            continue
        mv, me = values[c.path], errors[c.path]
        both = combined(mv, me, t.value, t.error)
        if both is None:
            out[c.path] = (
                f"; the camera tracks measure {c.effect} at {t.value:.4g} ± {t.error:.2g} and the mill"
                f" rows at {mv:.4g} ± {me:.2g}: more than {CONSISTENT:g} errors apart, the mill rows'"
                " value is given (a discrepancy between the two, or a further effect)"
            )
            continue
        values[c.path], errors[c.path] = both
        out[c.path] = (
            f"; {c.effect}'s value is the camera tracks' ({t.value:.4g} ± {t.error:.2g}) and the mill"
            f" rows' ({mv:.4g} ± {me:.2g}) together"
        )
    return out


def led(tracks: pl.DataFrame | None, model: Any, specs: list[Any]) -> list[tuple[Any, TrackTest]]:
    """The candidates of ``specs`` (:class:`~pmill_rs.diagnosis.candidates.Spec`) the tracks
    measure on their own against ``model``: the tracks show a force of the catalog that the
    candidate makes as its own term (:func:`_own_term`), its value where that term vanishes
    lies :data:`LED_Z` of its errors or farther from its null, and the regression there
    selects no term at all (the force's whole shape explained). (spec, test) in ``specs``'
    order; empty without tracks or such a force. The value is looked for up to the largest
    the catalog accepts (:func:`_measurable`), not only in the search range; the slope is read
    at that end (the largest term, surely selected), or at the probe when the term vanishes
    there."""
    if tracks is None:
        return []
    base = regress(tracks, model)
    makers = catalog_effects(dict(base.terms))
    shown = sorted({e for t, m in makers.items() for e in m if _own_term(e) == t})
    out = []
    for sp in specs:
        if sp.effect not in shown or sp.null is None:
            continue
        wide = _measurable(sp)
        for x in (wide.upper, wide.probe):
            probe = _Probe(sp.effect, wide, float(x))
            t = _test_one(tracks, model, probe, base)
            if math.isfinite(t.value) or t.refuted:
                break
        ok = math.isfinite(t.value) and math.isfinite(t.error) and t.error > 0 and not t.refuted
        if ok and abs(t.value - sp.null) >= LED_Z * t.error:
            out.append((sp, t))
    return out


def _measurable(sp: Any) -> Any:
    """``sp`` with its range's upper end at the largest value the catalog accepts for its
    parameter (the bound the model validates). The search range is where the mill rows are
    searched; the tracks measure a force's value wherever it lies, and a value at or past
    the range's end was lost (dev, refsim seeds 95001+: a viscous drag 0.3, the range's end,
    measured by the tracks in 1 of 4 cases, its term vanishing just past 0.3)."""
    cap = sp.catalog_upper  # ∞ for a parameter the catalog does not hold: its range is all
    return replace(sp, upper=cap) if math.isfinite(cap) and cap > sp.upper else sp


@dataclass
class _Probe:
    """A candidate at a value of its own (what :func:`_test_one` reads of a refined one)."""

    effect: str
    spec: Any
    value: float
    refined: bool = True
