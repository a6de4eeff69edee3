"""Resumable `pmill reproduce --quick`: a clean run, a run interrupted (SIGINT) once 14 of
the 28 main conditions are kept, and its rerun; prints the times and whether the rerun wrote
the same sweep.csv (every column but wall time).

    python benches/resume_bench.py
"""

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import polars as pl

py = sys.executable
cmd = [py, "-m", "pmill_rs", "reproduce", "--quick", "--no-progress"]
for d in ("/tmp/rq_clean", "/tmp/rq_int"):
    shutil.rmtree(d, ignore_errors=True)
t0 = time.perf_counter()
c = subprocess.run([*cmd, "--out", "/tmp/rq_clean", "--fresh"], capture_output=True, text=True)
t_clean = time.perf_counter() - t0
assert c.returncode == 0, c.stderr
t0 = time.perf_counter()
p = subprocess.Popen(
    [*cmd, "--out", "/tmp/rq_int"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
)
while len(list(Path("/tmp/rq_int/cache").glob("*/meta.json"))) < 14 and p.poll() is None:
    time.sleep(0.05)
t_int = time.perf_counter() - t0
kept = len(list(Path("/tmp/rq_int/cache").glob("*/meta.json")))
ts = time.perf_counter()
p.send_signal(signal.SIGINT)
out, err = p.communicate()
t_stop = time.perf_counter() - ts
t0 = time.perf_counter()
r = subprocess.run([*cmd, "--out", "/tmp/rq_int"], capture_output=True, text=True)
t_resume = time.perf_counter() - t0
assert r.returncode == 0, r.stderr
a, b = pl.read_csv("/tmp/rq_int/sweep.csv"), pl.read_csv("/tmp/rq_clean/sweep.csv")
same = [x for x in a.columns if "wall" not in x]
print(
    f"clean {t_clean:.1f} s; interrupted after {t_int:.1f} s with {kept} of 28 conditions kept, exit "
    f"{p.returncode} {t_stop:.2f} s after SIGINT; resumed run {t_resume:.1f} s; sweep.csv equal (but wall "
    f"time): {a.select(same).equals(b.select(same))}; rows {a.height}"
)
