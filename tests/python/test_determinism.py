"""Same inputs, same answer: a fixed small diagnosis (a fixed seed and synthetic table,
``select=True``) gives byte-identical JSON — against the JSON recorded in
``tests/python/data/diagnosis_golden.json`` (so a restructuring of the analysis layer that
changes a claim, a value, a probability or the ranking fails here), in a subprocess with
another ``PYTHONHASHSEED`` and another worker count, and against the exact numerics that
replace BLAS, LAPACK and numpy's SIMD transcendental kernels on the score's path
(``pmill_rs._exact``).

To re-record the golden JSON after a change that is *meant* to change the diagnosis:
``python tests/python/test_determinism.py --record`` (say why in the commit).

Same answer for (almost) the same inputs: a small diagnosis run on a table and on the same
table with every measured value multiplied by 1 + 1e-12 makes the same claims, at values
equal to 1e-6, with the same kind of verdict (the diagnosis issue)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import pmill_rs
from pmill_rs import _exact, synthetic

sys.path.insert(0, str(Path(__file__).parent))  # run as a script (--record) too
import small_pair  # noqa: E402

GOLDEN = Path(__file__).parent / "data" / "diagnosis_golden.json"

#: The fixed small diagnosis: the shared small pair case (:mod:`small_pair`: a wall dashpot
#: and a wall friction hidden in three fillings, 6 balls among them, a filling that can be
#: multistable), forward selection over four candidates and one mis-set parameter: probes,
#: ensembles, several rounds, the joint refit, probabilities and separating drop tests all run.
SETTINGS = {**small_pair.SETTINGS, "parameters": ["friction"], "select": True}


def fixed_diagnosis_json(workers: int = 2) -> str:
    """The fixed small diagnosis as canonical JSON text."""
    d = pmill_rs.diagnose(pmill_rs.Model.paper(), small_pair.measurements(), workers=workers, **SETTINGS)
    return canonical(d.to_dict())


def canonical(x: object) -> str:
    """JSON with sorted keys and floats written to the bit (repr), NaN and inf as strings."""

    def clean(v: object) -> object:
        if isinstance(v, float):
            return v if math.isfinite(v) else repr(v)
        if isinstance(v, dict):
            return {str(k): clean(w) for k, w in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(w) for w in v]
        return v

    return json.dumps(clean(x), sort_keys=True, indent=1, ensure_ascii=False) + "\n"


@pytest.fixture(scope="module")
def here() -> str:
    return fixed_diagnosis_json()


def test_matches_the_recorded_diagnosis(here: str) -> None:
    assert GOLDEN.exists(), f"record it: python {__file__} --record"
    want = GOLDEN.read_text(encoding="utf-8")
    if here != want:
        got, ref = json.loads(here), json.loads(want)
        diff = {k: (ref.get(k), got.get(k)) for k in sorted(set(got) | set(ref)) if got.get(k) != ref.get(k)}
        pytest.fail(f"the fixed diagnosis changed: {json.dumps(diff, indent=1)[:4000]}")


def test_same_json_with_another_hash_seed_and_worker_count(here: str) -> None:
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
        "import test_determinism as t; sys.stdout.write(t.fixed_diagnosis_json(workers=3))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900, check=True
    )
    assert out.stdout == here


def test_the_claim_is_what_the_recording_says(here: str) -> None:
    # What the golden JSON holds, read as a user would: the wall dashpot is claimed close to
    # its hidden value (the drop tests keep their own weight). The wall friction and a
    # mis-set ball-ball friction are a near-degenerate pair on mill data: the set with the
    # other one is the runner-up and the verdict says the claim is not decisive; each claim
    # passed the robustness stage.
    d = json.loads(here)
    got = {c["effect"]: c["value"] for c in d["claimed"]}
    assert "wall_damping" in got and abs(got["wall_damping"] / 1.6e9 - 1) < 0.25, d["verdict"]
    assert set(got) - {"wall_damping"} <= {"wall_friction", "friction"}, d["verdict"]
    assert d["probabilities"][0]["probability"] > 0.5
    tested = {r["effect"]: r for r in d["robustness"]}
    assert set(got) <= set(tested) and all(tested[e]["passes"] for e in got), d["robustness"]


# --- a perturbation of the measured values far below their noise changes no claim

#: The perturbation test's small diagnosis: a wall dashpot hidden in two fillings (4 and 6
#: balls: the probe of the 6-ball filling can split into regimes) and a drop test on the wall,
#: three candidates, grid refinement, short runs.
PERTURBATION_HIDDEN = {"wall_damping": {"normal_damping": 1.6e9}}
PERTURBATION_DATA = {
    "n_balls": (4, 6),
    "impact_speeds": (2.0,),
    "surfaces": ("wall",),
    "revolutions": 8,
    "warmup": 2,
    "noise": 0.03,
    "seed": 7,
}
PERTURBATION_SETTINGS = {
    "candidates": ["wall_damping", "viscous_drag", "wall_friction"],
    "revolutions": 3,
    "warmup": 1,
    "top": 2,
    "grid": 4,
    "refine": 2,
    "probe_starts": 3,
    "probe_revolutions": 3,
    "ensemble_size": 3,
    "progress": False,
}
PERTURBATION = 1e-12


def verdict_kind(d: pmill_rs.diagnosis.Diagnosis) -> str:
    """What a verdict says, in one word: an effect claimed, the model fits, the misfit lies
    outside the catalog, or none of these."""
    if d.claimed:
        return "claimed"
    return "fits" if d.fits else "outside" if d.outside_catalog else "neither"


def test_values_times_one_plus_1e_12_give_the_same_claims() -> None:
    meas = synthetic.measurements(hidden=PERTURBATION_HIDDEN, progress=False, **PERTURBATION_DATA)
    moved = meas.with_columns(pl.col("value") * (1.0 + PERTURBATION))
    assert (moved["value"] != meas["value"]).all()
    a, b = (
        pmill_rs.diagnose(pmill_rs.Model.paper(), m, workers=2, **PERTURBATION_SETTINGS)
        for m in (meas, moved)
    )
    # The hidden dashpot is found, so that the claims compared are not empty.
    assert verdict_kind(a) == "claimed" and a.claimed[0].effect == "wall_damping", a.verdict
    assert verdict_kind(b) == verdict_kind(a), (a.verdict, b.verdict)
    assert [(c.effect, c.path) for c in b.claimed] == [(c.effect, c.path) for c in a.claimed], (
        a.verdict,
        b.verdict,
    )
    for ca, cb in zip(a.claimed, b.claimed):
        assert cb.value == pytest.approx(ca.value, rel=1e-6), (ca, cb)


# --- the exact numerics against numpy (agreement to rounding; identity across CPUs is the
# --- point of the module and is what the tests above check end to end)


def test_exact_sums_and_functions_agree_with_numpy() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=257)
    assert _exact.fsum(x.tolist()) == pytest.approx(float(np.sum(x)), abs=1e-12)
    assert _exact.dot(x, x[::-1]) == pytest.approx(float(x @ x[::-1]), rel=1e-13)
    for ddof in (0, 1):
        assert _exact.var(x, ddof=ddof) == pytest.approx(float(np.var(x, ddof=ddof)), rel=1e-14)
        assert _exact.var(x[:3] + 1e3, ddof=ddof) == pytest.approx(
            float(np.var(x[:3] + 1e3, ddof=ddof)), rel=1e-9
        )
    assert math.isnan(_exact.var([1.0], ddof=1)) and _exact.var([2.0, 2.0, 2.0]) == 0.0
    for f, g in ((_exact.exp, np.exp), (_exact.sin, np.sin), (_exact.cos, np.cos)):
        np.testing.assert_allclose(f(x), g(x), rtol=1e-15, atol=1e-300)
    np.testing.assert_allclose(_exact.log(np.abs(x)), np.log(np.abs(x)), rtol=1e-14)
    assert _exact.log([0.0])[0] == -math.inf and math.isnan(_exact.log([-1.0])[0])


def test_exact_linear_algebra_agrees_with_lapack() -> None:
    rng = np.random.default_rng(2)
    a = rng.normal(size=(19, 10))
    y = rng.normal(size=19)
    np.testing.assert_allclose(
        _exact.lstsq(a, y), np.linalg.lstsq(a, y, rcond=None)[0], rtol=1e-9, atol=1e-12
    )
    u, s, vt = _exact.svd(a)
    np.testing.assert_allclose(s, np.linalg.svd(a, compute_uv=False), rtol=1e-12)
    np.testing.assert_allclose(u @ np.diag(s) @ vt, a, atol=1e-12)
    np.testing.assert_allclose(_exact.pinv(a.T @ a), np.linalg.pinv(a.T @ a), rtol=1e-8, atol=1e-12)
    h = a.T @ a
    w, v = _exact.eigh(h)
    np.testing.assert_allclose(w, np.linalg.eigvalsh(h), rtol=1e-11)
    np.testing.assert_allclose(h @ v, v * w, atol=1e-9)
    np.testing.assert_allclose(_exact.inv(h) @ h, np.eye(10), atol=1e-10)
    b = rng.normal(size=10)
    np.testing.assert_allclose(_exact.solve(h, b), np.linalg.solve(h, b), rtol=1e-9)
    with pytest.raises(np.linalg.LinAlgError):
        _exact.inv(np.zeros((2, 2)))
    # Rank-deficient: the minimum-norm solution, as LAPACK's.
    r = np.column_stack([a[:, 0], a[:, 0], a[:, 1]])
    np.testing.assert_allclose(
        _exact.lstsq(r, y), np.linalg.lstsq(r, y, rcond=None)[0], rtol=1e-9, atol=1e-12
    )


def test_exact_polyfit_agrees_with_numpy() -> None:
    rng = np.random.default_rng(3)
    x = np.sort(rng.uniform(0.2, 0.4, size=7))
    y = 3.0 * (x - 0.31) ** 2 + 0.01 * rng.normal(size=7)
    c, cov = _exact.polyfit(x, y, 2, cov=True)
    c_np, cov_np = np.polyfit(x, y, 2, cov=True)
    np.testing.assert_allclose(c, c_np, rtol=1e-8)
    np.testing.assert_allclose(cov, cov_np, rtol=1e-7)
    np.testing.assert_allclose(_exact.polyval(c, x), np.polyval(c_np, x), rtol=1e-10)
    a, b, k = _exact.parabola3(x[:3], y[:3])
    np.testing.assert_allclose([a, b, k], np.polyfit(x[:3], y[:3], 2), rtol=1e-7)


if __name__ == "__main__":
    if sys.argv[1:] == ["--record"]:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        GOLDEN.write_text(fixed_diagnosis_json(), encoding="utf-8")
        print(f"recorded {GOLDEN}")
    else:
        sys.stdout.write(fixed_diagnosis_json())
