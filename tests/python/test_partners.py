"""The claim's error averaged over the partners it might have (diagnosis.partners): the
truncated normal's moments against quadrature, and the linear algebra against a case whose
answer is known exactly (data made of two signatures, the claim fitted alone)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import polars as pl
import pytest

from pmill_rs import diagnosis
from pmill_rs.diagnosis.partners import partner_errors, truncated_second_moment

N = 40


def _quad_m2(mu: float, sd: float, lo: float, hi: float) -> float:
    lo_, hi_ = max(lo, mu - 12 * sd), min(hi, mu + 12 * sd)
    x = np.linspace(lo_, hi_, 200001)
    p = np.exp(-0.5 * ((x - mu) / sd) ** 2)
    return float(np.trapezoid(x * x * p, x) / np.trapezoid(p, x))


@pytest.mark.parametrize(
    "mu, sd, lo, hi",
    [(0.3, 0.1, -math.inf, math.inf), (-0.05, 0.1, 0.0, 1.0), (0.2, 0.3, 0.0, 0.4), (0.9, 0.05, 0.0, 1.0)],
)
def test_truncated_second_moment_matches_quadrature(mu: float, sd: float, lo: float, hi: float) -> None:
    got = truncated_second_moment(mu, sd, lo, hi)
    assert got == pytest.approx(_quad_m2(mu, sd, lo, hi), rel=1e-5)
    if math.isinf(lo) and math.isinf(hi):
        assert got == pytest.approx(mu * mu + sd * sd, rel=1e-12)


def test_far_outside_the_range_is_the_nearest_bound() -> None:
    assert truncated_second_moment(-5.0, 0.01, 0.0, 1.0) == 0.0
    assert truncated_second_moment(9.0, 0.01, 0.0, 2.0) == 4.0


def _cand(effect: str, sig: np.ndarray, lower: float = 0.0, upper: float = 1.0) -> diagnosis.CandidateResult:
    spec = diagnosis.Spec(effect, "coefficient", 0.0, 0.05, lower, upper, False)
    return diagnosis.CandidateResult(
        effect=effect,
        path=spec.path,
        spec=spec,
        signature=sig,
        linear_value=0.0,
        linear_error=0.1,
        linear_delta_chi2=0.0,
    )


def _setup(phi: float, noise: float = 0.0):
    rng = np.random.default_rng(4)
    x = np.linspace(0.0, 1.0, N)
    s_c = 1.0 + 3.0 * x  # the claim's signature
    s_k = 1.0 + 2.0 * x + 0.8 * np.sin(7 * x)  # a partner's, correlated with it
    sigma = np.full(N, 0.05)
    theta = 0.3
    y = s_c * theta + s_k * phi + noise * sigma * rng.standard_normal(N)
    w = 1 / sigma**2
    theta_alone = float(np.sum(w * s_c * y) / np.sum(w * s_c**2))  # the claim fitted alone
    r = y - s_c * theta_alone
    table = pl.DataFrame({"row": np.arange(N), "residual": r, "sigma_eff": sigma})
    rounds = [(None, None, [], []), (SimpleNamespace(table=table), None, [_cand("k", s_k)], [])]
    c = _cand("c", s_c)
    c.value = theta_alone
    return c, rounds, theta, theta_alone


def test_a_strong_partner_moves_the_error_to_the_shift_it_would_make() -> None:
    c, rounds, theta, theta_alone = _setup(phi=0.4)
    errors, shares = partner_errors([c], rounds, [c], np.arange(N), {c.path: 1e-3}, N, 1.0)
    (share,) = shares
    # The joint linear fit recovers the truth exactly: the shift is truth − value alone.
    assert share.shifts["k"] == pytest.approx(theta - theta_alone, rel=1e-9)
    assert share.weights["k"] == pytest.approx(1.0, abs=1e-9)
    assert share.conditional_error == 1e-3
    assert errors[c.path] == pytest.approx(math.hypot(1e-3, theta - theta_alone), rel=1e-3)
    assert abs(theta - theta_alone) > 0.1  # the claim alone is far off: the test could fail


def test_an_absent_partner_barely_widens_the_error() -> None:
    c, rounds, _, theta_alone = _setup(phi=0.0, noise=1.0)
    err = 0.02
    errors, (share,) = partner_errors([c], rounds, [c], np.arange(N), {c.path: err}, N, 1.0)
    assert share.weights["k"] < 0.3
    assert err <= errors[c.path] < 1.5 * err


def test_no_round_after_the_claim_keeps_the_error() -> None:
    c, rounds, _, _ = _setup(phi=0.4)
    errors, shares = partner_errors([c], rounds[:1], [c], np.arange(N), {c.path: 1e-3}, N, 1.0)
    assert errors == {c.path: 1e-3} and shares == []
    other = _cand("other", c.signature)
    errors, shares = partner_errors([other], rounds, [c], np.arange(N), {other.path: 1e-3}, N, 1.0)
    assert errors == {other.path: 1e-3} and shares == []


def test_a_pair_shares_what_the_partner_would_take() -> None:
    # Two claims fitted together, a third effect in the data: the joint linear fit of all three
    # moves each claim from its pair-alone value to the truth.
    x = np.linspace(0.0, 1.0, N)
    s1, s2 = 1.0 + 3.0 * x, np.cos(3 * x)
    s_k = 1.0 + 2.0 * x + 0.8 * np.sin(7 * x)
    sigma = np.full(N, 0.05)
    y = 0.3 * s1 - 0.2 * s2 + 0.4 * s_k
    design = np.column_stack([s1, s2])
    alone = np.linalg.lstsq(design, y, rcond=None)[0]
    table = pl.DataFrame({"row": np.arange(N), "residual": y - design @ alone, "sigma_eff": sigma})
    c1, c2 = _cand("c1", s1, -1.0, 1.0), _cand("c2", s2, -1.0, 1.0)
    rounds = [
        (None, None, [], []),
        (None, None, [], []),
        (SimpleNamespace(table=table), None, [_cand("k", s_k)], []),
    ]
    errors = {c1.path: 1e-3, c2.path: 1e-3}
    out, shares = partner_errors([c1, c2], rounds, [c1, c2], np.arange(N), errors, N, 1.0)
    assert [sh.path for sh in shares] == [c1.path, c2.path]
    assert shares[0].shifts["k"] == pytest.approx(0.3 - alone[0], rel=1e-6)
    assert shares[1].shifts["k"] == pytest.approx(-0.2 - alone[1], rel=1e-6)
    assert min(abs(0.3 - alone[0]), abs(-0.2 - alone[1])) > 0.05


# ------------------------------------------------------------------ measured along the ridge


def _saturating_setup(take: float):
    """A claim and a partner that feed one saturating channel (both dissipate: the rows grow as
    tanh of their sum), the partner with a little of its own shape beside it. The data hold
    the claim at 0.25 and the partner at ``take``; fitted alone the claim absorbs the partner
    (0.25 + 0.7 × 0.2 = 0.39). The partner is screened on top of the claim, where the channel
    is saturated, so the linear β (from the claim's signature at its null) says it would move
    the claim by far less than it does."""
    x = np.linspace(0.0, 1.0, N)
    s_c = 1.0 + 3.0 * x
    s_o = np.sin(5 * x)  # the partner's own shape
    sigma = np.full(N, 0.5)  # the flat valley of a mill score: σ_eff wide against the signatures
    sat, eps = 0.5, 1.5

    def rows(theta: float, phi: float) -> np.ndarray:
        return s_c * sat * np.tanh((theta + 0.7 * phi) / sat) + eps * s_o * phi

    y = rows(0.25, take)

    def score(points: list[dict[str, float]]) -> list[float]:
        return [
            float(np.sum(((y - rows(p["c.coefficient"], p.get("k.coefficient", 0.0))) / sigma) ** 2))
            for p in points
        ]

    thetas = np.linspace(0.0, 1.0, 20001)
    alone = float(thetas[np.argmin(score([{"c.coefficient": float(v)} for v in thetas]))])
    # The partner's signature as screened on top of the claim fitted alone (probe 0.05), and as
    # the claim's own round screened it, from the null.
    s_k = (rows(alone, 0.05) - rows(alone, 0.0)) / 0.05
    s_k0 = (rows(0.0, 0.05) - rows(0.0, 0.0)) / 0.05
    table = pl.DataFrame({"row": np.arange(N), "residual": y - rows(alone, 0.0), "sigma_eff": sigma})
    table0 = pl.DataFrame({"row": np.arange(N), "residual": y - rows(0.0, 0.0), "sigma_eff": sigma})
    rounds = [
        (SimpleNamespace(table=table0), None, [_cand("k", s_k0)], []),
        (SimpleNamespace(table=table), None, [_cand("k", s_k)], []),
    ]
    c = _cand("c", s_c)
    c.value = alone
    return c, rounds, score


def test_a_partner_the_linearisation_misses_is_measured_along_the_ridge() -> None:
    c, rounds, score = _saturating_setup(take=0.2)
    err = 0.02
    lin, (lin_share,) = partner_errors([c], rounds, [c], np.arange(N), {c.path: err}, N, 1.0)
    out, (share,) = partner_errors([c], rounds, [c], np.arange(N), {c.path: err}, N, 1.0, ridge=score)
    assert c.value > 0.35  # fitted alone, the claim absorbs the partner
    truth_shift = 0.25 - c.value
    # Linearised on top of the saturated claim, the partner's shift falls short and ±1σ misses
    # the truth: the test could fail.
    assert abs(truth_shift) > lin[c.path] and lin_share.measured == []
    assert share.measured == ["k"]
    # Measured along the ridge, the shift is nearer the truth's, the pair carries the weight,
    # the error widens and ±2σ covers the truth.
    assert abs(share.shifts["k"] - truth_shift) < abs(lin_share.shifts["k"] - truth_shift)
    assert share.weights["k"] > 0.5
    assert out[c.path] > lin[c.path]
    assert abs(truth_shift) < 2.0 * out[c.path]


def test_an_absent_partner_measured_along_the_ridge_barely_widens_the_error() -> None:
    c, rounds, score = _saturating_setup(take=0.0)
    err = 0.02
    out, (share,) = partner_errors([c], rounds, [c], np.arange(N), {c.path: err}, N, 1.0, ridge=score)
    assert c.value == pytest.approx(0.25, abs=1e-3)
    assert share.measured == ["k"]
    assert share.weights["k"] < 0.1  # the data hold no partner: its points on the ridge fit worse
    assert err <= out[c.path] < 1.5 * err


def test_the_ridge_is_not_measured_for_a_partner_that_would_undo_the_claim() -> None:
    c, rounds, score = _saturating_setup(take=0.2)
    (_, _, screened, _) = rounds[0]
    screened[0].signature = -screened[0].signature  # β < 0 from the null: it could only add to the claim
    calls: list[int] = []

    def counted(points: list[dict[str, float]]) -> list[float]:
        calls.append(len(points))
        return score(points)

    _, (share,) = partner_errors([c], rounds, [c], np.arange(N), {c.path: 1e-3}, N, 1.0, ridge=counted)
    assert share.measured == [] and calls == []
