"""Does the diagnosis depend on which BLAS kernel or SIMD path numpy picks? A check by hand
(the tests must not change ``OPENBLAS_*``, which the machines set): the discrepancy fit of
300 random comparison tables, and optionally the fixed small diagnosis of
``tests/python/test_determinism.py``, each in a subprocess under several OpenBLAS kernels
and with numpy's AVX-512 code paths switched off, and a digest of every result.

    python benches/kernel_check.py                 # the fits (seconds)
    python benches/kernel_check.py --diagnosis     # and the fixed diagnosis (minutes)

One digest per column means the same numbers, bit for bit, on every kernel tried.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: (label, environment changes): OpenBLAS kernels of x86-64 CPUs of three generations, and
#: numpy without its AVX-512 (x86-64-v4) dispatch targets.
SETTINGS = [
    ("OpenBLAS SkylakeX", {"OPENBLAS_CORETYPE": "SkylakeX"}),
    ("OpenBLAS Haswell", {"OPENBLAS_CORETYPE": "Haswell"}),
    ("OpenBLAS Sandybridge", {"OPENBLAS_CORETYPE": "Sandybridge"}),
    ("numpy without AVX-512", {"NPY_DISABLE_CPU_FEATURES": "X86_V4"}),
]

FITS = """
import hashlib, struct
import numpy as np, polars as pl
from pmill_rs import discrepancy
rng = np.random.default_rng(7)
obs = ["power_input", "slip_factor", "impacts_per_rev", "restitution", "departure_angle"]
h = hashlib.sha256()
for k in range(300):
    n = 25
    pred = rng.uniform(0.5, 10, n)
    val = pred * (1 + rng.normal(0, 0.05, n))
    t = pl.DataFrame({"row": list(range(n)), "observable": [obs[i % 5] for i in range(n)],
                      "value": val, "sigma": 0.02 * pred, "prediction": pred,
                      "prediction_sigma": 0.01 * pred, "used": [True] * n,
                      "counting_rule": ["first_contact"] * n})
    f = discrepancy.fit(t, list(range(n)))
    h.update(struct.pack("<dd", f.score, f.chi2))
    h.update(repr(sorted(f.tau.items())).encode())
print(h.hexdigest()[:16])
"""

DIAGNOSIS = f"""
import hashlib, sys
sys.path.insert(0, {str(ROOT / "tests" / "python")!r})
import test_determinism as t
print(hashlib.sha256(t.fixed_diagnosis_json().encode()).hexdigest()[:16])
"""


def digest(code: str, env: dict[str, str]) -> str:
    keep = {k: v for k, v in os.environ.items() if not k.startswith(("OPENBLAS_", "NPY_DISABLE"))}
    out = subprocess.run([sys.executable, "-c", code], env={**keep, **env}, capture_output=True, text=True)
    return out.stdout.strip() if out.returncode == 0 else "failed: " + out.stderr.strip()[-200:]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--diagnosis", action="store_true", help="also the fixed small diagnosis (minutes)")
    a = ap.parse_args()
    print(f"{'setting':<24} {'fits':<18} {'diagnosis' if a.diagnosis else ''}")
    for label, env in SETTINGS:
        row = [digest(FITS, env)]
        if a.diagnosis:
            row.append(digest(DIAGNOSIS, env))
        print(f"{label:<24} " + " ".join(f"{x:<18}" for x in row), flush=True)


if __name__ == "__main__":
    main()
