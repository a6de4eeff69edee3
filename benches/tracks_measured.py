"""What the camera tracks measure on their own (``pmill_rs.diagnosis.camera.led``, step 0b of
the diagnosis) on tracks made by the independent implementation (``../shared/refsim``): a
viscous drag at three strengths, four cases each (two speeds), and tracks of nothing, of a
quadratic drag (outside the catalog) and of a floor friction, which must measure nothing,
nothing and the floor friction. Development seeds 95001+ (no matrix uses them): this is a
development study, not a held-out judgement.

    python benches/tracks_measured.py --refsim-python /path/to/python-with-numba

Prints one line per case (what is measured, its error, its error from the truth and z) and,
for the drags, the spread of z: honest errors give an rms z near 1. About 40 s.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import polars as pl

import pmill_rs
from pmill_rs.diagnosis import camera
from pmill_rs.diagnosis.candidates import candidate_specs

ROOT = Path(__file__).resolve().parents[1]

#: (refsim effect or None, truth in pmill_rs's name and value or None), in the run's order.
CASES = [(f"drag={v}", ("viscous_drag", v)) for v in (0.1, 0.2, 0.3) for _ in range(4)] + [
    (None, None),
    (None, None),
    (None, None),
    ("qdrag=0.05", None),
    ("qdrag=0.08", None),
    ("qdrag=0.03", None),
    ("floor=1.0", ("floor_friction", 1.0)),
    ("floor=1.5", ("floor_friction", 1.5)),
    ("floor=1.9", ("floor_friction", 1.9)),
]


def make(refsim: Path, python: str, out: Path, k: int, effect: str | None) -> pl.DataFrame:
    """Case ``k``'s tracks: 6 and 10 balls at 250 rpm (odd k) or 300 rpm, 20 µm noise (refsim's)."""
    name = f"t{k:02d}"
    tracks = "6:250,10:250" if k % 2 else "6:300,10:300"
    argv = [python, str(refsim / "make_case.py"), str(out / name), name, "--mill", "8:250"]
    argv += ["--drops", "", "--revs", "5", "--warm", "2", "--dt", "1e-6", "--workers", "2"]
    argv += ["--seed", str(95000 + k), "--start-seed", str(95100 + k), "--tracks", tracks]
    if effect:
        argv += ["--effect", effect]
    subprocess.run(argv, cwd=refsim, check=True, capture_output=True)
    return pl.read_parquet(out / name / f"{name}_traj.parquet")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--refsim", type=Path, default=ROOT.parent / "shared" / "refsim")
    ap.add_argument("--refsim-python", default=sys.executable, help="a python with numba, numpy, polars")
    opt = ap.parse_args(argv)
    if not (opt.refsim / "make_case.py").exists():
        ap.error(f"no make_case.py in {opt.refsim} (--refsim)")
    model = pmill_rs.Model.paper()
    specs = list(candidate_specs(model, None, False))
    zs, wrong = [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for k, (effect, truth) in enumerate(CASES, start=1):
            found = camera.led(make(opt.refsim, opt.refsim_python, Path(tmp), k, effect), model, specs)
            got = [(sp.effect, t.value, t.error) for sp, t in found]
            text = ", ".join(f"{e} {v:.5g} ± {s:.2g}" for e, v, s in got) or "nothing"
            if truth is not None and len(got) == 1 and got[0][0] == truth[0]:
                z = (got[0][1] - truth[1]) / got[0][2]
                text += f"  ({100 * (got[0][1] - truth[1]) / truth[1]:+.3f} %, z {z:+.2f})"
                if truth[0] == "viscous_drag":
                    zs.append(z)
            elif got:  # another effect, or anything in tracks of nothing
                wrong += 1
                text += "  WRONG"
            print(f"t{k:02d} {effect or 'nothing':<11} measured: {text}", flush=True)
    n = len([c for c in CASES if c[1] and c[1][0] == "viscous_drag"])
    if zs:
        rms = math.sqrt(sum(z * z for z in zs) / len(zs))
        within = [sum(abs(z) < b for z in zs) for b in (1, 2)]
        print(f"drags measured {len(zs)}/{n}; rms z {rms:.2f}; |z| < 1: {within[0]}, < 2: {within[1]}")
    print(f"wrong measurements: {wrong}")


if __name__ == "__main__":
    main()
