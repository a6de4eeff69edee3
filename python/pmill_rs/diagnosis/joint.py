"""The joint refit of a selected set of two or more (step 5): a quadratic surrogate of the
score over all their parameters from a small design round the sequential values, its
vertex evaluated, the covariance 2 H⁻¹ of its Hessian (the score is −2 ln of the
posterior)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import _exact
from .._fitting import snap
from ..params import set_params
from .result import CandidateResult, _JointFit

__all__: list[str] = []


def _joint_fit(model: Any, selected: list[CandidateResult], *, say: Any, evaluate: Any) -> _JointFit:
    specs = [c.spec for c in selected]
    k = len(specs)
    u0 = np.array([sp.to_u(c.value) for sp, c in zip(specs, selected)])
    # Steps: twice each one-parameter error (in the unit search axis), within [0.03, 0.15]
    # of the range, so that the design spans the minimum without leaving it.
    h = np.array(
        [
            snap(min(max(2.0 * c.error / max(sp.dx_du(u), 1e-300), 0.03), 0.15))
            if math.isfinite(c.error)
            else 0.08
            for sp, c, u in zip(specs, selected, u0)
        ]
    )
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
    # Every simulated point on the lattice (a last-digit change of the data moves none).
    pts = [np.array([snap(x) for x in np.clip(u0 + d, 0.0, 1.0)]) for d in design]

    def model_at(u: np.ndarray) -> Any:
        return set_params(model, {sp.path: sp.to_x(float(x)) for sp, x in zip(specs, u)})

    say(f"joint refit of {', '.join(sp.path for sp in specs)}: {len(pts)} design points")
    scores = evaluate([model_at(u) for u in pts])
    y = np.array([sc.chi2 for sc in scores])
    # Quadratic surrogate in the offsets d = u − u0: S ≈ c + g·d + ½ dᵀ H d.
    D = np.array([u - u0 for u in pts])
    # The Hessian's entries (i ≤ j) follow the gradient in the coefficients, in this order.
    pairs = [(i, j) for i in range(k) for j in range(i, k)]
    cols = (
        [np.ones(len(pts))]
        + [D[:, i] for i in range(k)]
        + [D[:, i] * D[:, j] * (0.5 if i == j else 1.0) for i, j in pairs]
    )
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
    unresolved = _unresolved(X, y, coef, ev, vecs, pairs, k) if pd else []
    resolved = pd and not unresolved
    sequential_cov = np.diag(
        [
            (c.error / max(sp.dx_du(u), 1e-300)) ** 2 if math.isfinite(c.error) else math.nan
            for sp, c, u in zip(specs, selected, u0)
        ]
    )
    cov_u = 2.0 * _exact.inv(H) if resolved else sequential_cov
    if pd:
        d_star = np.clip(-_exact.solve(H, g), -2 * h, 2 * h)
        u_star = np.array([snap(x) for x in np.clip(u0 + d_star, 0.0, 1.0)])
        sc_star = evaluate([model_at(u_star)])[0]
        evals += 1
        if sc_star.chi2 <= y[ib] + max(4.0, 0.1 * y[ib]):
            u_best, sc_best, accepted = u_star, sc_star, True
        else:
            note = "the surrogate's vertex was worse than the design's best point"
        if unresolved:
            lam, se = min(unresolved)
            note = "; ".join(
                x
                for x in (
                    note,
                    "the design does not resolve the curvature above the score's jitter"
                    f" (an eigenvalue {lam:.3g} ± {se:.2g}): sequential errors kept",
                )
                if x
            )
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
    return _JointFit(
        [sp.path for sp in specs],
        values,
        errors,
        cov,
        corr,
        sc_best if accepted else scores[0],
        accepted,
        evals,
        note,
        resolved,
    )


def _unresolved(
    X: np.ndarray,
    y: np.ndarray,
    coef: np.ndarray,
    ev: np.ndarray,
    vecs: np.ndarray,
    pairs: list[tuple[int, int]],
    k: int,
) -> list[tuple[float, float]]:
    """The eigenvalues of the surrogate's Hessian the design does not resolve above the
    score's jitter, with their standard errors: (λ, se) where λ ≤ 2 se.

    The standard error of each eigenvalue of H comes from the surrogate's residual scatter
    (its coefficients' covariance σ² (XᵀX)⁻¹, propagated to vᵀHv). A direction whose
    curvature is within two errors of zero would make 2 H⁻¹ a statement about the jitter,
    not the data; a resolved one gives the claim its errors even when the vertex is refused
    (diagnose)."""
    resid = y - _exact.matvec(X, coef)
    dof = len(y) - X.shape[1]
    s2 = _exact.sum_sq(resid) / dof if dof > 0 else math.nan
    unresolved: list[tuple[float, float]] = []
    if math.isfinite(s2):
        cov_coef = s2 * _exact.pinv(_exact.matmul(X.T, X))
        for lam, v in zip(ev, vecs.T):
            # ∂(vᵀHv)/∂coef: v_i² for a diagonal entry, 2 v_i v_j for an off-diagonal one.
            grad = np.zeros(len(coef))
            for m, (i, j) in enumerate(pairs):
                grad[1 + k + m] = v[i] * v[j] * (1.0 if i == j else 2.0)
            se = math.sqrt(max(_exact.quad_form(grad, cov_coef), 0.0))
            if lam <= 2.0 * se:
                unresolved.append((float(lam), se))
    return unresolved


def claim_values(
    selected: list[CandidateResult], joint: _JointFit | None
) -> tuple[dict[str, float], dict[str, float]]:
    """The claims' values and errors by parameter path: the sequential fits, or the joint
    refit's where it was accepted, or its errors where it resolved the curvature."""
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
    return values, errors
