"""The rivals of a claim after the robustness stage (:mod:`pmill_rs.diagnosis.robustness`):
which candidates it tests (:func:`to_test`), which rivals the data do not tell apart from the
lead (:func:`alternatives`), which gain more but failed (:func:`outranked`) or nearly as much
(:func:`near_failed`), and the margin of an "A or B" (:func:`a_or_b_margin`)."""

from __future__ import annotations

from typing import Any

from .result import CandidateResult
from .robustness import ALTERNATIVE_BAR, TESTED, TESTED_NEAR, Robustness

__all__ = ["to_test", "alternatives", "outranked", "near_failed", "a_or_b_margin"]


def to_test(claimable: list[CandidateResult], gain: Any) -> list[CandidateResult]:
    """The candidates the robustness stage tests, from the ``claimable`` ones best first: the
    first :data:`TESTED`, and up to :data:`TESTED_NEAR` when the next gain within the
    verdict's "not decisively better" margin of the best. Such a candidate is one the data do
    not tell apart from the claim; untested it could only be named beside the claim, never
    be "A or B" with it."""
    from .verdict import NOT_DECISIVELY_BETTER

    if not claimable:
        return []
    top = gain(claimable[0])
    near = [c for c in claimable[TESTED:TESTED_NEAR] if top - gain(c) < NOT_DECISIVELY_BETTER]
    return claimable[:TESTED] + near


def alternatives(
    lead: CandidateResult, others: list[CandidateResult], robust: dict[str, Robustness], gain: Any
) -> list[CandidateResult]:
    """The candidates the data do not tell apart from ``lead``: each passes the robustness
    test itself and gains within :func:`a_or_b_margin` of it."""
    r0 = robust.get(lead.effect)
    if r0 is None:
        return []
    margin = a_or_b_margin(r0)
    out = []
    for c in others:
        r = robust.get(c.effect)
        if c is lead or r is None or not r.passes:
            continue
        if gain(lead) - gain(c) < margin:
            out.append(c)
    return out


def outranked(lead: CandidateResult, tested: list[CandidateResult], gain: Any) -> list[CandidateResult]:
    """The tested candidates that gain more than ``lead`` but failed the robustness stage.
    Their failure says the data cannot claim them; it does not say the data prefer the lead,
    whose own gain is the lower: the lead is not claimed by elimination but as "A or B"
    with them (in ``tested``'s order)."""
    return [
        c
        for c in tested
        if c is not lead
        and c.robustness is not None
        and not c.robustness.passes
        and not c.robustness.refuted_by_tracks
        and gain(c) > gain(lead)
    ]


def near_failed(
    lead: CandidateResult, tested: list[CandidateResult], robust: dict[str, Robustness], gain: Any
) -> list[CandidateResult]:
    """The tested candidates that failed the robustness stage and gain no more than ``lead``
    but within the margin of :func:`alternatives` below it (in ``tested``'s order). The lead
    does not fit the data better than such a rival beyond the score's jitter, and the rival's
    failure (an error too wide to stand clear of its null, a condition that carries it) says
    it cannot be claimed alone, not that the data prefer the lead: the verdict is "lead or
    it" (development2 p05: drag passed at 29.5, rolling resistance gained 25.1, 1.4 errors
    from its null; the drag alone had been claimed)."""
    r0 = robust.get(lead.effect)
    if r0 is None:
        return []
    margin = a_or_b_margin(r0)
    return [
        c
        for c in tested
        if c is not lead
        and c.robustness is not None
        and not c.robustness.passes
        and not c.robustness.refuted_by_tracks
        and gain(c) <= gain(lead)
        and gain(lead) - gain(c) < margin
    ]


def a_or_b_margin(r: Robustness) -> float:
    """ΔBIC below a claim (record ``r``) that is "A or B": max(NOT_DECISIVELY_BETTER, ALTERNATIVE_BAR σ_J)."""
    from .verdict import NOT_DECISIVELY_BETTER

    return max(NOT_DECISIVELY_BETTER, ALTERNATIVE_BAR * r.jitter)
