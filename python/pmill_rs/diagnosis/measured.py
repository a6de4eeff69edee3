"""Step 0b, with camera tracks only: an effect the tracks measure on their own.

The tracks read the body force on balls in free flight directly; the mill rows see it
only through the charge's motion, and a multistable row that flips between rolling and
cascading can hide it below every claim bar. heldout13 z26 (a viscous drag 0.2): the mill
rows gained ΔBIC −1.5 from the drag, so the rounds never claimed it, and the verdict was
"outside the catalog, nearest: adhesion", while the tracks measured the drag at 0.1998 ±
0.0003, 640 of their errors from none, and nothing else.

So before the rounds, when the tracks show a force of the catalog against the model as
given and exactly one candidate explains it at a value they measure far from its null
(:func:`pmill_rs.diagnosis.camera.led`: the regression there selects no term, the value
:data:`~pmill_rs.diagnosis.camera.LED_Z` errors from the null or farther), the mill rows
are asked only whether they **refuse** it: the model with it at the tracks' value against
the model without it, on the same starts (common random numbers). Refused when their
plain χ² rises (a claim that raises χ²/dof is not one) or their score S rises by the claim
threshold. Otherwise the effect is claimed at the tracks' value, and the diagnosis runs on
top of it: the model with it is the baseline of every round, so that a second effect in
the mill rows and drop tests is looked for beside it. Two candidates that both explain the
tracks (a drag and a floor friction of one shape) are neither claimed from them alone."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import polars as pl

from ..params import set_params
from . import camera as _camera
from .candidates import Spec
from .context import _Context
from .result import Claim

__all__ = ["Measured", "measured_step", "with_measured"]


@dataclass
class Measured:
    """An effect the camera tracks measure on their own, and what the mill rows say of it at
    that value (SI units of its parameter; χ² and S over the scored mill rows)."""

    spec: Spec
    value: float
    error: float
    test: _camera.TrackTest
    n: int
    """Scored rows of the table."""
    chi2_without: float
    """Plain χ² of the model as given."""
    chi2_with: float
    """Plain χ² with the effect at :attr:`value`."""
    score_without: float
    score_with: float
    refused: str = ""
    """Why the mill rows refuse it ("" if they do not)."""
    given: Any = None
    """The model as given (without the effect)."""

    @property
    def effect(self) -> str:
        return self.spec.effect

    @property
    def z(self) -> float:
        """How many of the tracks' errors the value lies from the effect's null."""
        return abs(self.value - (self.spec.null or 0.0)) / self.error

    @property
    def claim(self) -> Claim:
        return Claim(self.spec.effect, self.spec.path, self.value, self.error, self.spec.kind)

    def to_dict(self) -> dict[str, Any]:
        return {
            "effect": self.effect,
            "path": self.spec.path,
            "value": self.value,
            "error": self.error,
            "n": self.n,
            "chi2_without": self.chi2_without,
            "chi2_with": self.chi2_with,
            "score_without": self.score_without,
            "score_with": self.score_with,
            "refused": self.refused,
        }

    def clause(self) -> str:
        """The verdict's sentence on it: what, how much, how sure, what the mill rows say."""
        sp = self.spec
        before, after = self.chi2_without / max(self.n, 1), self.chi2_with / max(self.n, 1)
        what = "mis-set parameter" if sp.kind == "parameter" else "missing effect"
        return (
            f"{what} measured by the camera tracks: {self.effect} with {sp.path} = {self.value:.4g}"
            f" ± {self.error:.2g} ({self.z:.0f} of their errors from none; nothing else left in free"
            f" flight); the table's rows at that value: χ²/dof {before:.3g} → {after:.3g}, score"
            f" {self.score_without - self.score_with:+.1f}: they do not refuse it"
        )


def measured_step(ctx: _Context, specs: list[Spec]) -> tuple[list[Spec], Measured | None]:
    """Step 0b (module docstring): with camera tracks, an effect they measure on their own
    joins the model (``ctx.model``, in place) before the rounds when the mill rows do not
    refuse it. Returns the candidates left for the rounds and the measurement (None when
    nothing was measured; one the mill rows refuse is returned with :attr:`Measured.refused`
    and the model unchanged). With a single candidate nothing is measured here: the rounds
    need one to screen."""
    if ctx.tracks is None or len(specs) < 2:
        return specs, None
    found = _camera.led(ctx.tracks, ctx.model, specs)
    if len(found) != 1:
        if found:
            ctx.say(
                "camera tracks: " + " or ".join(sp.effect for sp, _ in found) + " explains them alike:"
                " neither is claimed from the tracks alone"
            )
        return specs, None
    sp, t = found[0]
    given = ctx.model
    with_it = set_params(given, {sp.path: t.value})
    ctx.say(f"camera tracks measure {sp.effect}: {sp.path} = {t.value:.4g} ± {t.error:.2g}; the rows at it")
    c0, c1 = ctx.comparisons([given, with_it])
    scored = c0.used["row"].to_numpy()
    s0, s1 = ctx.score(c0, scored), ctx.score(c1, scored)
    m = Measured(
        sp, t.value, t.error, t, int(scored.size), s0.plain_chi2, s1.plain_chi2, s0.chi2, s1.chi2, given=given
    )
    threshold = ctx.settings.threshold
    if not (math.isfinite(m.chi2_with) and math.isfinite(m.score_with)):
        m.refused = "the model with it predicts not every mill row"
    elif m.chi2_with > m.chi2_without:
        m.refused = f"their χ² rises ({m.chi2_without:.4g} → {m.chi2_with:.4g})"
    elif m.score_with - m.score_without >= threshold:
        m.refused = f"their score rises by {m.score_with - m.score_without:.1f} ≥ {threshold:g}"
    if m.refused:
        ctx.say(f"  the table's rows refuse it: {m.refused}; the rounds run on the model as given")
        return specs, m
    ctx.say(f"  {m.clause()}; the rounds run on top of it")
    ctx.model = with_it
    return [s for s in specs if s.effect != sp.effect], m


def with_measured(probabilities: pl.DataFrame | None, m: Measured | None) -> pl.DataFrame | None:
    """The probabilities of sets found on top of a measured effect, named as sets of the model
    as given: every set holds it ("nothing missing" is the measured effect alone)."""
    if probabilities is None or m is None or m.refused:
        return probabilities
    e = m.effect
    return probabilities.with_columns(
        pl.col("members").list.concat(pl.lit([e])).list.sort(),
        pl.when(pl.col("k") == 0).then(pl.lit(e)).otherwise(pl.lit(e + " + ") + pl.col("set")).alias("set"),
        pl.col("k") + 1,
    )
