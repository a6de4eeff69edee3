"""Machine-independent numerics for everything that feeds a score, a fit or a verdict.

numpy hands small linear algebra to BLAS and LAPACK (``@``, ``lstsq``, ``polyfit``,
``inv``, ``eigh``, ``svd``) and its transcendental functions to SIMD kernels chosen at run
time (``np.exp``, ``np.log``, ``np.sin``, ``np.cos`` use other code paths on AVX-512 than on
AVX2). Each choice can change the last digit of a result, and the diagnosis has shown that
a 16th-digit difference in a scored baseline can grow into another claim: the same data
gave wall friction 0.600 on one machine and 0.381 on another, with OpenBLAS picking a
different kernel. This module does the same jobs in plain Python floats, whose every
operation is one correctly rounded IEEE 754 operation, in a fixed order:

- sums are :func:`math.fsum` (exactly rounded, so independent of order as well);
- ``exp``, ``log``, ``sin``, ``cos`` are :mod:`math`'s, one element at a time;
- least squares, pseudo-inverses and symmetric eigenproblems are Jacobi rotations (one-sided
  for the SVD), inverses and solves Gauss–Jordan elimination with partial pivoting.

The matrices here are small (a surrogate's design: at most a few dozen rows by ten
columns), so the Python loops cost microseconds against a simulation's seconds. Results
are numpy arrays, so callers read as before.
"""

from __future__ import annotations

import math
from typing import Callable, Iterable, Sequence

import numpy as np

__all__ = [
    "fsum",
    "dot",
    "sum_sq",
    "mean",
    "var",
    "elementwise",
    "exp",
    "log",
    "sin",
    "cos",
    "matmul",
    "matvec",
    "quad_form",
    "svd",
    "lstsq",
    "pinv",
    "inv",
    "solve",
    "eigh",
    "polyfit",
    "polyval",
    "parabola3",
]

fsum = math.fsum

#: Jacobi sweeps stop when every off-diagonal term is this small against its pivots.
_EPS = 2.0**-52
_MAX_SWEEPS = 60


def dot(a: Iterable[float], b: Iterable[float]) -> float:
    """Σ a_i b_i, each product rounded once and the sum exactly rounded."""
    return math.fsum(float(x) * float(y) for x, y in zip(a, b))


def sum_sq(a: Iterable[float]) -> float:
    """Σ a_i², exactly rounded."""
    return math.fsum(float(x) * float(x) for x in a)


def mean(a: Sequence[float] | np.ndarray) -> float:
    """The arithmetic mean, its sum exactly rounded (NaN for no values)."""
    n = len(a)
    return math.fsum(float(x) for x in a) / n if n else math.nan


def var(a: Sequence[float] | np.ndarray, ddof: int = 0) -> float:
    """The variance Σ (a_i − ā)² / (n − ``ddof``), ā the exactly rounded :func:`mean` and the
    sum of squared deviations exactly rounded (NaN for n <= ``ddof``), as ``np.var``."""
    xs = [float(x) for x in a]
    n = len(xs)
    if n <= ddof:
        return math.nan
    m = math.fsum(xs) / n
    return math.fsum((x - m) * (x - m) for x in xs) / (n - ddof)


def elementwise(f: Callable[[float], float], x: float | Sequence[float] | np.ndarray) -> np.ndarray:
    """``f`` applied to every element of ``x`` (shape kept), one :mod:`math` call each."""
    arr = np.asarray(x, dtype=float)
    flat = [f(float(v)) for v in arr.ravel()]
    return np.array(flat, dtype=float).reshape(arr.shape)


def _safe(f: Callable[[float], float]) -> Callable[[float], float]:
    # numpy's conventions where math raises: log(0) = -inf, log(<0) = nan, exp overflow = inf.
    def g(v: float) -> float:
        if math.isnan(v):
            return math.nan
        try:
            return f(v)
        except (ValueError, OverflowError):
            if f is math.log:
                return -math.inf if v == 0.0 else math.nan
            if f is math.exp:
                return math.inf
            return math.nan

    return g


_exp, _log, _sin, _cos = _safe(math.exp), _safe(math.log), _safe(math.sin), _safe(math.cos)


def exp(x: float | Sequence[float] | np.ndarray) -> np.ndarray:
    """e^x elementwise (libm's, not a SIMD kernel chosen by the CPU)."""
    return elementwise(_exp, x)


def log(x: float | Sequence[float] | np.ndarray) -> np.ndarray:
    """ln x elementwise (−inf at 0, NaN below)."""
    return elementwise(_log, x)


def sin(x: float | Sequence[float] | np.ndarray) -> np.ndarray:
    """sin x elementwise."""
    return elementwise(_sin, x)


def cos(x: float | Sequence[float] | np.ndarray) -> np.ndarray:
    """cos x elementwise."""
    return elementwise(_cos, x)


def _rows(a: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.atleast_2d(np.asarray(a, dtype=float))]


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A B for 2-D ``a`` and ``b``, every entry an exactly rounded sum."""
    ra = _rows(a)
    cb = [list(col) for col in zip(*_rows(b))]
    return np.array([[dot(r, c) for c in cb] for r in ra], dtype=float).reshape(len(ra), len(cb))


def matvec(a: np.ndarray, x: Sequence[float] | np.ndarray) -> np.ndarray:
    """A x for 2-D ``a`` and 1-D ``x``."""
    xs = [float(v) for v in np.asarray(x, dtype=float)]
    return np.array([dot(r, xs) for r in _rows(a)], dtype=float)


def quad_form(g: Sequence[float] | np.ndarray, m: np.ndarray) -> float:
    """gᵀ M g, one exactly rounded sum over every term g_i M_ij g_j."""
    gs = [float(v) for v in np.asarray(g, dtype=float)]
    rows = _rows(m)
    return math.fsum(gs[i] * rows[i][j] * gs[j] for i in range(len(gs)) for j in range(len(gs)))


def svd(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The thin SVD A = U diag(s) Vᵀ by one-sided Jacobi rotations (Hestenes), singular
    values in descending order. Columns of a rank-deficient A give zero singular values
    and zero columns of U."""
    arr = np.asarray(a, dtype=float)
    m, n = arr.shape
    if m < n:
        u, s, vt = svd(arr.T)
        return vt.T, s, u.T
    cols = [[float(arr[i, j]) for i in range(m)] for j in range(n)]
    v = [[1.0 if i == j else 0.0 for i in range(n)] for j in range(n)]  # columns of V
    for _ in range(_MAX_SWEEPS):
        rotated = False
        for p in range(n - 1):
            for q in range(p + 1, n):
                alpha, beta = sum_sq(cols[p]), sum_sq(cols[q])
                gamma = dot(cols[p], cols[q])
                if gamma == 0.0 or abs(gamma) <= _EPS * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                cp, cq = cols[p], cols[q]
                cols[p] = [c * x - s * y for x, y in zip(cp, cq)]
                cols[q] = [s * x + c * y for x, y in zip(cp, cq)]
                vp, vq = v[p], v[q]
                v[p] = [c * x - s * y for x, y in zip(vp, vq)]
                v[q] = [s * x + c * y for x, y in zip(vp, vq)]
        if not rotated:
            break
    sv = [math.sqrt(sum_sq(col)) for col in cols]
    order = sorted(range(n), key=lambda j: (-sv[j], j))
    s_out = np.array([sv[j] for j in order], dtype=float)
    u_out = np.zeros((m, n))
    vt_out = np.zeros((n, n))
    for k, j in enumerate(order):
        if sv[j] > 0.0:
            u_out[:, k] = [x / sv[j] for x in cols[j]]
        vt_out[k, :] = v[j]
    return u_out, s_out, vt_out


def _pinv_from_svd(u: np.ndarray, s: np.ndarray, vt: np.ndarray, cutoff: float) -> np.ndarray:
    n, m = vt.shape[1], u.shape[0]
    out = np.zeros((n, m))
    keep = [k for k in range(s.size) if s[k] > cutoff]
    for i in range(n):
        for j in range(m):
            out[i, j] = math.fsum(float(vt[k, i]) * float(u[j, k]) / float(s[k]) for k in keep)
    return out


def lstsq(x: np.ndarray, y: Sequence[float] | np.ndarray) -> np.ndarray:
    """The minimum-norm least-squares solution of X c ≈ y (numpy's ``lstsq`` with
    ``rcond=None``: singular values below ε max(m, n) s_max count as zero)."""
    arr = np.asarray(x, dtype=float)
    u, s, vt = svd(arr)
    cutoff = _EPS * max(arr.shape) * (float(s[0]) if s.size else 0.0)
    return matvec(_pinv_from_svd(u, s, vt, cutoff), y)


def pinv(a: np.ndarray, rtol: float = 1e-15) -> np.ndarray:
    """The Moore–Penrose pseudo-inverse (numpy's default cutoff ``rtol`` × s_max)."""
    arr = np.asarray(a, dtype=float)
    u, s, vt = svd(arr)
    return _pinv_from_svd(u, s, vt, rtol * (float(s[0]) if s.size else 0.0))


def _gauss_jordan(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    m = [
        [float(v) for v in row] + [float(v) for v in brow]
        for row, brow in zip(np.asarray(a, float), np.asarray(b, float))
    ]
    n = len(m)
    if any(len(np.atleast_1d(row)) != n for row in np.asarray(a, float)):
        raise np.linalg.LinAlgError("the matrix must be square")
    for col in range(n):
        piv = max(range(col, n), key=lambda r: (abs(m[r][col]), -r))
        if m[piv][col] == 0.0 or not math.isfinite(m[piv][col]):
            raise np.linalg.LinAlgError("Singular matrix")
        m[col], m[piv] = m[piv], m[col]
        p = m[col][col]
        m[col] = [v / p for v in m[col]]
        for r in range(n):
            if r != col and m[r][col] != 0.0:
                f = m[r][col]
                m[r] = [vr - f * vc for vr, vc in zip(m[r], m[col])]
    return np.array([row[n:] for row in m], dtype=float)


def inv(a: np.ndarray) -> np.ndarray:
    """A⁻¹ by Gauss–Jordan elimination with partial pivoting; raises
    ``numpy.linalg.LinAlgError`` for a singular matrix."""
    arr = np.asarray(a, dtype=float)
    return _gauss_jordan(arr, np.eye(arr.shape[0]))


def solve(a: np.ndarray, b: Sequence[float] | np.ndarray) -> np.ndarray:
    """x with A x = b (1-D ``b``)."""
    bb = np.asarray(b, dtype=float).reshape(-1, 1)
    return _gauss_jordan(np.asarray(a, dtype=float), bb)[:, 0]


def eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and eigenvectors (columns) of the symmetric matrix ``a`` by
    cyclic Jacobi rotations."""
    m = [[float(v) for v in row] for row in np.asarray(a, dtype=float)]
    n = len(m)
    v = [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]
    for _ in range(_MAX_SWEEPS):
        off = math.fsum(m[i][j] * m[i][j] for i in range(n) for j in range(n) if i != j)
        scale = math.fsum(m[i][i] * m[i][i] for i in range(n))
        if off == 0.0 or off <= (_EPS * _EPS) * scale:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = m[p][q]
                if apq == 0.0:
                    continue
                theta = (m[q][q] - m[p][p]) / (2.0 * apq)
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(1.0 + theta * theta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = t * c
                for k in range(n):  # columns p, q
                    mkp, mkq = m[k][p], m[k][q]
                    m[k][p], m[k][q] = c * mkp - s * mkq, s * mkp + c * mkq
                for k in range(n):  # rows p, q
                    mpk, mqk = m[p][k], m[q][k]
                    m[p][k], m[q][k] = c * mpk - s * mqk, s * mpk + c * mqk
                for k in range(n):
                    vkp, vkq = v[k][p], v[k][q]
                    v[k][p], v[k][q] = c * vkp - s * vkq, s * vkp + c * vkq
    w = [m[i][i] for i in range(n)]
    order = sorted(range(n), key=lambda i: (w[i], i))
    vals = np.array([w[i] for i in order], dtype=float)
    vecs = np.array([[v[k][i] for i in order] for k in range(n)], dtype=float).reshape(n, n)
    return vals, vecs


def polyfit(  # type: ignore[no-untyped-def]
    x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray, deg: int, *, cov: bool = False
):
    """numpy's ``polyfit`` (highest power first; with ``cov``, the covariance scaled by the
    residual variance Σr² / (n − deg − 1)) in the arithmetic of this module."""
    xs = np.asarray(x, dtype=float)
    ys = np.asarray(y, dtype=float)
    order = deg + 1
    lhs = np.column_stack([xs ** (deg - k) for k in range(order)])
    # Columns scaled to unit length, as numpy does, so the SVD sees a well-conditioned matrix.
    scale = np.array([math.sqrt(sum_sq(lhs[:, k])) for k in range(order)])
    scale[scale == 0.0] = 1.0
    lhs_s = lhs / scale
    c = lstsq(lhs_s, ys) / scale
    if not cov:
        return c
    if xs.size <= order:
        raise ValueError("the number of data points must exceed order to scale the covariance matrix")
    resid = sum_sq(ys - matvec(lhs, c))
    base = inv(matmul(lhs_s.T, lhs_s)) / np.outer(scale, scale)
    return c, base * (resid / (xs.size - order))


def polyval(c: Sequence[float] | np.ndarray, x: float | Sequence[float] | np.ndarray) -> np.ndarray:
    """Horner's rule, highest power first, elementwise."""
    coef = [float(v) for v in np.asarray(c, dtype=float)]

    def one(v: float) -> float:
        acc = 0.0
        for a in coef:
            acc = acc * v + a
        return acc

    return elementwise(one, x)


def parabola3(x: Sequence[float], y: Sequence[float]) -> tuple[float, float, float]:
    """(a, b, c) of the parabola a x² + b x + c through three points (divided
    differences; what ``polyfit(x, y, 2)`` gives for three points, in closed form)."""
    x0, x1, x2 = (float(v) for v in x)
    y0, y1, y2 = (float(v) for v in y)
    d01 = (y1 - y0) / (x1 - x0)
    d12 = (y2 - y1) / (x2 - x1)
    a = (d12 - d01) / (x2 - x0)
    b = d01 - a * (x0 + x1)
    c = y0 - x0 * (b + a * x0)
    return a, b, c
