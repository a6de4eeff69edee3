"""The generated matrices: independent cases with hidden effects (made by ``../shared/refsim``), diagnosed
as a user would, and the rates of issue 27 (item 5) over them.

    python benches/diagnosis_matrix.py --matrix development                 # generate, diagnose, rates
    python benches/diagnosis_matrix.py --matrix development --generate-only # the cases only (cached)
    python benches/diagnosis_matrix.py --matrix development --cases d00,d28 --mode default
    python benches/diagnosis_matrix.py --matrix development --cases d05,d28 --quick   # a smoke test
    python benches/diagnosis_matrix.py --matrix heldout --report            # only to report (below)
    python benches/diagnosis_matrix.py --matrix heldout --report --first 12 --mode default  # a partial run
    python benches/diagnosis_matrix.py --matrix development --cases d06 --oracle --run-cache /tmp/runs
    python benches/diagnosis_matrix.py --matrix heldout --report --first 24 --mode default --oracle-only
    python benches/diagnosis_matrix.py --matrix heldout14 --report --mode default --resume  # after a cut

A partial run (``--first K``) takes the cases in a fixed order, every 7th of the list
(:func:`run_order`, fixed before any held-out case was run), so that a prefix is not chosen
after seeing results and mixes every kind of case.

The matrices are data (``benches/matrices/development.json``, ``development2.json``, ``heldout.json``,
``heldout2.json`` to ``heldout15.json``, and the development scan of strengths ``strengths.json``;
``make_matrices.py`` writes them): each case names the arguments of ``make_case.py`` (effects and
strengths, ``--rpm-factor``, ``--ratio``, the mill conditions, the drop tests or none, the revolutions,
``--dt``, the noise ``--seed``, ``--start-seed``, the camera tracks or none) and its truth in pmill_rs's
names (``outside``: not in the catalog). The **development** matrix may be tuned on. The **held-out**
matrix (other seeds, other strengths, its case list committed before its first run) is run only to report
a release's rates: it needs ``--report``, and nothing is to be changed because of what it shows.

Each case is made once by ``make_case.py`` as a subprocess (``--refsim DIR``, default
``../shared/refsim`` beside the repository; ``--refsim-python``: a python with numba, numpy and polars)
and cached under ``--cache DIR`` (it is not made again while its files exist and its key matches).
refsim counts departures by the radial rule (its README), and its tables do not say so: the harness
states ``counting_rule = radial`` on the slip-factor rows, as a user reading that README would. Then
the whole-catalog ``pmill_rs.diagnose`` (``--mode default``, what ``pmill diagnose`` does) and the
forward selection with the mis-set parameters (``--mode select``, ``pmill diagnose --select``), each
with the case's camera tracks when it has them; ``--mode both`` (default) runs both. With tracks the
diagnosis runs the weak-form regression itself (``Diagnosis.tracks_terms``; a term no catalog effect
makes puts its verdict outside the catalog, ``Diagnosis.nearest`` naming the nearest candidate);
``--tracks-apart`` diagnoses without them and runs the regression (``pmill tracks``) on its own.

Written to ``--out DIR`` (default ``benches/out/matrix-<matrix>``): per case and mode
``<case>/<mode>.csv`` (one row per truth item and per wrong claim: truth, claim, value, error, relative
error, z, P, χ²/dof before and after, verdict kind, the nearest candidate, the tracks' terms and those no
catalog effect makes, time) and ``<mode>.json`` (``Diagnosis.to_dict``
and the verdict), then ``table.csv``, ``table.parquet`` and ``summary.md`` over the cases run, and the
rates printed:

- in-catalog single effects: the right effect claimed, alone or in an "A or B" of two; its value
  within 15 % of the truth;
- a wrong effect claimed (% of all cases); nulls with nothing claimed; pairs with both named;
- mis-set speed and gearing within 2 %; out-of-catalog cases flagged as outside (or the tracks' |u|u
  term named);
- coverage of the truth by ±1σ and ±2σ over every claimed true value;
- with ``--oracle`` (or ``--oracle-only`` for the cases already run): how detectable each case is,
  the ΔBIC of the truth itself over the paper model, scored as the default diagnosis scores
  (:func:`oracle_gain`), and the single-effect rate over the cases whose truth clears the claim
  threshold. A hidden effect whose truth gains less than that does not stand out of that data for
  any search of the catalog; the rates over all cases stay the ones the issue judges. The same rate
  over the cases whose truth clears the case's own jitter bar (``jitter_bar``: the ΔBIC a claim of
  the truth had to clear in that diagnosis, κ × threshold from its robustness records), which a
  multistable case raises to 3–4× the threshold.

``--cases`` runs the cases in the order given, so a partial run of a list in the fixed order stays a
prefix of it.

``--run-cache DIR`` keeps every mill run on disk (``RunOptions.cache_dir``) and reuses it: a
development case re-decided after a change to the claim rule then costs only the simulations the
change adds (its times are not fresh).

Verdict kinds: ``claim`` (``Diagnosis.claimed``), ``A or B`` (one claim with alternatives:
``Diagnosis.alternatives`` where the diagnosis has it, else the effects its verdict says it is "not
decisively better than"), ``outside`` (``Diagnosis.outside_catalog``), ``nothing``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import polars as pl

ROOT = Path(__file__).resolve().parents[1]
MATRICES = ROOT / "benches" / "matrices"
#: --quick: the smoke test's cuts (the committed matrices keep their real settings).
QUICK = {"revs": 6, "warm": 2, "diagnose_revolutions": 4.0, "warmup": 2.0}
RIGHT_VALUE = 0.15
SPEED_VALUE = 0.02
#: A single effect is "detectable" when its truth, scored as the diagnosis scores, gains at
#: least the claim threshold (oracle_gain): what no search of the catalog can beat.
ORACLE_BAR = 10.0
MODES = ("default", "select")


def default_refsim() -> Path:
    """``../shared/refsim`` beside the repository; from a git worktree (``/work/wt/NAME``), the
    first ``shared/refsim`` up the tree."""
    for p in ROOT.parents:
        if (p / "shared" / "refsim" / "make_case.py").exists():
            return p / "shared" / "refsim"
    return ROOT.parent / "shared" / "refsim"


# ---------------------------------------------------------------------------------------- generation


def case_args(args: dict, quick: bool) -> dict:
    """The case's make_case.py arguments, with the --quick cuts."""
    a = dict(args)
    if quick:
        a["revs"] = min(a["revs"], QUICK["revs"])
        a["warm"] = min(a["warm"], QUICK["warm"])
    return a


def make_case_argv(name: str, out: Path, a: dict, refsim: Path, python: str, workers: int) -> list[str]:
    """The command line of make_case.py for one case."""
    argv = [python, str(refsim / "make_case.py"), str(out), name]
    for k, v in sorted(a["effects"].items()):
        argv += ["--effect", f"{k}={v!r}"]
    argv += ["--rpm-factor", repr(a["rpm_factor"]), "--ratio", repr(a["ratio"]), "--mill", a["mill"]]
    argv += ["--drops", "" if a["drops"] == "none" else a["drops"]]
    argv += ["--revs", repr(a["revs"]), "--warm", repr(a["warm"]), "--dt", repr(a["dt"])]
    argv += ["--seed", str(a["seed"]), "--start-seed", str(a["start_seed"]), "--workers", str(workers)]
    if a.get("tracks"):
        argv += ["--tracks", a["tracks"]]
    return argv


def _cached(d: Path, name: str, a: dict) -> bool:
    """The case's files exist and its key says it was made with these arguments."""
    key = d / f"{name}_key.json"
    if not (d / f"{name}.csv").exists() or not key.exists():
        return False
    if a.get("tracks") and not (d / f"{name}_traj.parquet").exists():
        return False
    k = json.loads(key.read_text())
    want = {
        "effects": a["effects"],
        "rpm_factor": a["rpm_factor"],
        "ratio": a["ratio"],
        "mill": a["mill"],
        "drops": "" if a["drops"] == "none" else a["drops"],
        "revs": a["revs"],
        "warm": a["warm"],
        "dt": a["dt"],
        "seed": a["seed"],
        "start_seed": a["start_seed"],
        "tracks": a.get("tracks") or "",
    }
    return all(k.get(f) == v for f, v in want.items())


def generate(case: dict, opt: argparse.Namespace) -> tuple[Path, float]:
    """Make the case with make_case.py unless cached: (its directory, seconds spent)."""
    a = case_args(case["args"], opt.quick)
    d = opt.cache / case["name"]
    if _cached(d, case["name"], a):
        return d, 0.0
    argv = make_case_argv(case["name"], d, a, opt.refsim, opt.refsim_python, opt.workers)
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, cwd=opt.refsim)
    dt = time.perf_counter() - t0
    print(f"  made {case['name']} in {dt:.0f} s", flush=True)
    return d, dt


def load_case(d: Path, name: str) -> tuple[pl.DataFrame, pl.DataFrame | None]:
    """The case's table with the counting rule stated on the slip-factor rows (refsim counts
    by the radial rule: its README), and its tracks (None without)."""
    t = pl.read_csv(d / f"{name}.csv", infer_schema=False)
    t = t.with_columns(
        pl.when(pl.col("observable") == "slip_factor")
        .then(pl.lit("radial"))
        .otherwise(None)
        .alias("counting_rule")
    )
    t.write_csv(d / f"{name}_radial.csv")  # what the user passes to `pmill diagnose`
    tr = d / f"{name}_traj.parquet"
    return t, (pl.read_parquet(tr) if tr.exists() else None)


# ---------------------------------------------------------------------------------------- diagnosis


def _alternatives(d, claimed: list[str]) -> list[str]:
    """The effects the claim is "A or B" with: ``Diagnosis.alternatives`` (effect names) where the
    diagnosis has the field, else the effects its verdict says one claim is "not decisively better
    than" (read from the text)."""
    alt = getattr(d, "alternatives", None)
    if alt is not None:
        return [n for n in (getattr(a, "effect", a) for a in alt) if n not in claimed]
    if len(claimed) != 1 or "not decisively better than" not in d.verdict:
        return []
    tail = d.verdict.split("not decisively better than", 1)[1].split(";")[0]
    names = sorted({c.effect for c in d.candidates} | {c.effect for r in d.rounds for c in r})
    return [n for n in names if re.search(rf"\b{re.escape(n)} \(ΔBIC", tail) and n not in claimed]


def _set_probability(d, members: set[str]) -> float:
    pr = d.probabilities
    if pr is None or not pr.height:
        return math.nan
    for r in pr.iter_rows(named=True):
        if set(r["members"]) == members:
            return float(r["probability"])
    return math.nan


def _chi2_after(d) -> float:
    """Plain χ²/dof at the end of the selection path, or of the claim's fit, or the baseline's."""
    if d.path_steps:
        return float(d.path_steps[-1][1].chi2_dof)
    best = d.best
    if best is not None and best.comparison is not None:
        return float(best.comparison.chi2_dof)
    return float(d.baseline.chi2_dof)


def run_keywords(opt: argparse.Namespace) -> dict:
    """The RunOptions fields the harness sets for every diagnosis (and the oracle)."""
    kw: dict = {"workers": opt.workers}
    if opt.run_cache is not None:
        kw["cache_dir"] = opt.run_cache / opt.matrix
    if opt.quick:
        kw.update(revolutions=QUICK["diagnose_revolutions"], warmup=QUICK["warmup"])
    elif opt.revolutions is not None:
        kw["revolutions"] = opt.revolutions
    return kw


def run_diagnosis(meas: pl.DataFrame, tracks, mode: str, opt: argparse.Namespace):
    import pmill_rs

    kw: dict = run_keywords(opt) | {"progress": opt.progress}
    if mode == "select":
        kw.update(select=True, parameters=True)
    if tracks is not None and not opt.tracks_apart:
        kw["tracks"] = tracks
    if not opt.share_runs:
        # As a user's `pmill diagnose` in its own process: no mill run cached by an earlier diagnosis.
        from pmill_rs import predictions

        predictions.clear_cache()
    t0 = time.perf_counter()
    d = pmill_rs.diagnose(pmill_rs.Model.paper(), meas, **kw)
    return d, time.perf_counter() - t0


def oracle_gain(meas: pl.DataFrame, tracks, case: dict, opt: argparse.Namespace) -> float:
    """How detectable the case is for any method that searches this catalog: ΔBIC of the
    paper model with the hidden effects at their true values over the paper model alone,
    scored as the default diagnosis scores (the same probes, ensembles, scored rows and
    estimated discrepancy), one parameter per hidden effect. Below the claim threshold the
    truth itself does not stand out of this data; nan for nulls and out-of-catalog cases."""
    import pmill_rs
    from pmill_rs import measurements as _meas
    from pmill_rs._progress import Log
    from pmill_rs.diagnosis.context import _Context, probe_step
    from pmill_rs.diagnosis.settings import DiagnoseSettings
    from pmill_rs.options import RunOptions
    from pmill_rs.params import set_params
    from pmill_rs.tracks import with_tracks

    items = [t for t in case["truth"]["effects"] if t.get("path")]
    if not items:
        return math.nan
    model = pmill_rs.Model.paper()
    defaults = {"revolutions": 20, "warmup": 5}  # diagnose's own (pipeline.diagnose)
    run = RunOptions(**(defaults | run_keywords(opt)))
    if tracks is not None and not opt.tracks_apart:
        meas = with_tracks(meas, tracks, model)
    s = DiagnoseSettings()
    with run.active():
        ctx = _Context(model, _meas.load(meas, model), s, run, Log(False, "oracle"), s.disc)
        probe_step(ctx)
        truth = set_params(model, {t["path"]: float(t["value"]) for t in items})
        base_c, truth_c = ctx.comparisons([model, truth], n_fitted=len(items))
        scored = base_c.used["row"].to_numpy()
        gain = ctx.score(base_c, scored).chi2 - ctx.score(truth_c, scored).chi2
    return float(gain - len(items) * math.log(max(int(scored.size), 1)))


def tracks_terms(tracks) -> dict[str, tuple[float, float]]:
    """The terms the weak-form regression of the tracks selects (``pmill tracks``): for a diagnosis
    that did not get the tracks (``--tracks-apart``)."""
    import pmill_rs
    from pmill_rs.tracks import regress

    return dict(regress(tracks, pmill_rs.Model.paper()).terms)


def verdict_kind(d, alternatives: list[str]) -> str:
    if d.claimed:
        return "A or B" if alternatives else "claim"
    return "outside" if d.outside_catalog else "nothing"


def _terms_text(terms: dict | None) -> str:
    if terms is None:
        return ""
    return ", ".join(f"{t}={c:.4g}±{e:.2g}" for t, (c, e) in sorted(terms.items())) or "(none)"


def judge(case: dict, mode: str, d, seconds: float, terms: dict | None) -> list[dict]:
    """One row per truth item (a null: one row "none") and one per wrong claim. ``terms``: the
    tracks' terms (``Diagnosis.tracks_terms``, or the harness's own regression), None without."""
    from pmill_rs.tracks import uncatalogued

    truth = case["truth"]
    claims = {c.effect: c for c in d.claimed}
    alt = _alternatives(d, list(claims))
    kind = verdict_kind(d, alt)
    items = truth["effects"]
    true_names = {t["effect"] for t in items}
    p_top = float(d.probabilities["probability"][0]) if d.probabilities is not None else math.nan
    common = {
        "case": case["name"],
        "mode": mode,
        "truth_kind": truth["kind"],
        "multistable": case["multistable"],
        "claims": ", ".join(f"{c.effect}={c.value:.4g}±{c.error:.2g}" for c in d.claimed) or "nothing",
        "claimed_set": ",".join(sorted(claims)),
        "alternatives": ", ".join(alt),
        "verdict_kind": kind,
        "outside_catalog": bool(d.outside_catalog),
        "fits": bool(d.fits),
        "nearest": d.nearest or "",
        "tracks_terms": (", ".join(sorted(terms)) or "(none)") if terms is not None else "",
        "tracks_coefficients": _terms_text(terms),
        "tracks_lacking": ", ".join(sorted(uncatalogued(terms))) if terms is not None else "",
        "P_claim": _set_probability(d, set(claims)) if claims else _set_probability(d, set()),
        "P_truth": _set_probability(d, true_names - {"outside"}),
        "P_top": p_top,
        "chi2_dof_before": float(d.baseline.chi2_dof),
        "chi2_dof_after": _chi2_after(d),
        "time_s": seconds,
        "verdict": d.verdict,
    }
    rows = []
    bars = {r.effect: float(r.bar) for r in d.robustness if math.isfinite(r.bar)}
    for t in items or [{"effect": "none", "value": math.nan, "refsim": "none"}]:
        c = claims.get(t["effect"])
        if c is None and t["effect"] in alt:
            cand = next((x for x in d.candidates if x.effect == t["effect"] and x.refined), None)
            value, error = (cand.value, cand.error) if cand is not None else (math.nan, math.nan)
        else:
            value, error = (c.value, c.error) if c is not None else (math.nan, math.nan)
        v = t["value"]
        rows.append(
            common
            | {
                "truth": t["effect"],
                "refsim": t["refsim"],
                "truth_value": v,
                "claim": t["effect"] if c is not None else ("(alternative)" if t["effect"] in alt else ""),
                "value": value,
                "error": error,
                "rel_error": value / v - 1 if v and math.isfinite(value) else math.nan,
                "z": (value - v) / error if error and math.isfinite(error) and error > 0 else math.nan,
                "jitter_bar": _jitter_bar(t["effect"], bars, float(d.threshold)),
            }
        )
    for name in sorted(set(claims) - true_names):
        c = claims[name]
        rows.append(
            common
            | {
                "truth": "—",
                "refsim": "",
                "truth_value": math.nan,
                "claim": f"{name} (wrong)",
                "value": c.value,
                "error": c.error,
                "rel_error": math.nan,
                "z": math.nan,
            }
        )
    return rows


COLUMNS = [
    "case",
    "mode",
    "truth_kind",
    "multistable",
    "truth",
    "refsim",
    "truth_value",
    "claim",
    "value",
    "error",
    "rel_error",
    "z",
    "P_claim",
    "P_truth",
    "P_top",
    "chi2_dof_before",
    "chi2_dof_after",
    "verdict_kind",
    "claims",
    "claimed_set",
    "alternatives",
    "outside_catalog",
    "fits",
    "nearest",
    "tracks_terms",
    "tracks_coefficients",
    "tracks_lacking",
    "time_s",
    "oracle_dbic",
    "jitter_bar",
    "verdict",
]


def _jitter_bar(effect: str, bars: dict[str, float], threshold: float) -> float:
    """The ΔBIC a claim of ``effect`` had to clear in this diagnosis: its own jitter bar
    (κ × threshold, robustness) when it was examined, else the highest bar of the candidates
    that were (the score's jitter in this data), else the threshold."""
    if effect in bars:
        return bars[effect]
    return max([threshold, *bars.values()])


def _with_jitter_bar(t: pl.DataFrame, js: Path) -> pl.DataFrame:
    """A case table from before the ``jitter_bar`` column, given it from the diagnosis's JSON
    beside it (its robustness records, the threshold 10 of those runs)."""
    if "jitter_bar" in t.columns or not js.exists():
        return t
    recs = json.loads(js.read_text()).get("robustness") or []
    bars = {r["effect"]: float(r["bar"]) for r in recs if _finite(r.get("bar"))}
    col = [_jitter_bar(e, bars, ORACLE_BAR) for e in t["truth"].to_list()]
    return t.with_columns(pl.Series("jitter_bar", col, dtype=pl.Float64))


def frame(rows: list[dict]) -> pl.DataFrame:
    # oracle_dbic: nan when not measured (and in the tables of runs made before it existed).
    return pl.DataFrame([{k: r.get(k, math.nan) for k in COLUMNS} for r in rows], infer_schema_length=None)


# ---------------------------------------------------------------------------------------- rates


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def _frac(k: int, n: int) -> str:
    return f"{k}/{n} ({k / n:.0%})" if n else "—"


def _single_right(rows: list[dict]) -> bool:
    r = rows[0]
    claimed = set(filter(None, r["claimed_set"].split(",")))
    if claimed == {r["truth"]}:
        return True
    alt = set(filter(None, r["alternatives"].split(", ")))
    return r["verdict_kind"] == "A or B" and r["truth"] in claimed | alt and len(claimed | alt) <= 2


def _a_or_b_with_truth(rows: list[dict]) -> bool:
    """An "A or B" verdict one of whose alternatives is a true effect of the case."""
    r = rows[0]
    alt = set(filter(None, r["alternatives"].split(", ")))
    truths = {x["truth"] for x in rows if x["truth"] not in ("—", "none")}
    return r["verdict_kind"] == "A or B" and bool(alt & truths)


def _claims_other(rows: list[dict]) -> bool:
    """A case with a claimed effect that is not a true one (judge()'s "(wrong)" rows)."""
    return any(r["claim"].endswith("(wrong)") for r in rows)


def _wrong(rows: list[dict]) -> bool:
    """A case with a claim that is not a true effect, "A or B" verdicts that hold the truth
    apart (their lead is one of two the verdict names, not a claim on its own)."""
    return _claims_other(rows) and not _a_or_b_with_truth(rows)


def rates(df: pl.DataFrame, mode: str) -> list[tuple[str, str, str]]:
    """(measure, result, the issue's bar) for one mode's rows."""
    by = {}
    for r in df.filter(pl.col("mode") == mode).iter_rows(named=True):
        by.setdefault(r["case"], []).append(r)
    cases = list(by.values())

    def kind(k):
        return [c for c in cases if c[0]["truth_kind"] == k]

    def truth_rows(c):
        return [r for r in c if r["truth"] != "—"]

    singles, nulls, pairs = kind("single"), kind("none"), kind("pair")
    speed, gearing, outside = kind("speed"), kind("gearing"), kind("outside")
    right = sum(_single_right(truth_rows(c)) for c in singles)
    close = sum(abs(truth_rows(c)[0]["rel_error"]) <= RIGHT_VALUE for c in singles)
    wrong = sum(_wrong(c) for c in cases)
    # An "A or B" whose lead is not the truth but whose alternative is: counted right above
    # (the issue's "alone, or in an A or B of two"), so not as a wrong claim; shown apart.
    lead_off = sum(_a_or_b_with_truth(c) and _claims_other(c) for c in cases)
    empty = sum(c[0]["claimed_set"] == "" for c in nulls)
    both = sum(all(r["claim"] == r["truth"] for r in truth_rows(c)) for c in pairs)
    sp = sum(abs(truth_rows(c)[0]["rel_error"]) <= SPEED_VALUE for c in speed)
    gr = sum(abs(truth_rows(c)[0]["rel_error"]) <= SPEED_VALUE for c in gearing)
    flagged = sum(c[0]["outside_catalog"] or "|u|u" in c[0]["tracks_terms"].split(", ") for c in outside)
    zs = [r["z"] for c in cases for r in truth_rows(c) if r["claim"] == r["truth"] and math.isfinite(r["z"])]
    c1, c2 = sum(abs(z) <= 1 for z in zs), sum(abs(z) <= 2 for z in zs)
    times = sorted(c[0]["time_s"] for c in cases)
    # The singles whose truth itself clears the claim threshold (oracle_gain; --oracle).
    seen = [c for c in singles if _finite(c[0].get("oracle_dbic"))]
    detectable = [c for c in seen if c[0]["oracle_dbic"] >= ORACLE_BAR]
    right_d = sum(_single_right(truth_rows(c)) for c in detectable)
    # ... and those whose truth clears the case's own jitter bar, which a multistable case
    # raises to 3–4× the threshold (tables made before the column: nan, not counted).
    above = [c for c in seen if _finite(c[0].get("jitter_bar")) and c[0]["oracle_dbic"] >= c[0]["jitter_bar"]]
    right_b = sum(_single_right(truth_rows(c)) for c in above)
    gear_note = " (speed_ratio is not a candidate without --select)" if mode == "default" else ""
    return [
        ("cases", f"{len(cases)}", ""),
        ("in-catalog single effects: right effect (alone or A or B)", _frac(right, len(singles)), "≥ 85 %"),
        ("in-catalog single effects: value within 15 %", _frac(close, len(singles)), "≥ 80 %"),
        (
            f"singles whose truth gains ΔBIC ≥ {ORACLE_BAR:g} (of {len(seen)} with the oracle): right",
            _frac(right_d, len(detectable)),
            "",
        ),
        ("singles whose truth gains at least the case's jitter bar: right", _frac(right_b, len(above)), ""),
        ("wrong effect claimed (all cases)", _frac(wrong, len(cases)), "≤ 5 %"),
        ("… not counted: an A or B that holds the truth, its lead another effect", f"{lead_off}", ""),
        ("nulls: nothing claimed", _frac(empty, len(nulls)), "≥ 90 %"),
        ("pairs: both named", _frac(both, len(pairs)), "≥ 70 %"),
        ("mis-set speed (mill_speed_factor) within 2 %", _frac(sp, len(speed)), "all"),
        ("mis-set gearing (speed_ratio) within 2 %" + gear_note, _frac(gr, len(gearing)), "all"),
        ("out of catalog: flagged outside or |u|u named", _frac(flagged, len(outside)), "≥ 70 %"),
        ("coverage ±1σ (claimed true values)", _frac(c1, len(zs)), "60–75 %"),
        ("coverage ±2σ (claimed true values)", _frac(c2, len(zs)), "≥ 93 %"),
        ("time per diagnosis, median", f"{times[len(times) // 2]:.0f} s" if times else "—", ""),
    ]


def _g(x: float, fmt: str = ".4g") -> str:
    return "" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def summary_md(df: pl.DataFrame, matrix: str, modes: list[str]) -> str:
    out = [f"# Diagnosis matrix: {matrix}", ""]
    for mode in modes:
        sub = df.filter(pl.col("mode") == mode)
        if not sub.height:
            continue
        out += [f"## {mode}", "", "| measure | result | issue 27 |", "|---|---|---|"]
        out += [f"| {a.replace('|', chr(92) + '|')} | {b} | {c} |" for a, b, c in rates(df, mode)]
        out += [
            "",
            "| case | truth | claim | value ± error | rel. | z | P(claim) | χ²/dof before → after "
            "| verdict | time |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in sub.iter_rows(named=True):
            t = r["truth"] if r["truth"] in ("none", "—") else f"{r['truth']} {_g(r['truth_value'])}"
            out.append(
                f"| {r['case']} | {t} | {r['claim'] or '—'} | {_g(r['value'])} ± {_g(r['error'], '.2g')} "
                f"| {_g(r['rel_error'], '+.1%')} | {_g(r['z'], '+.1f')} | {_g(r['P_claim'], '.2f')} "
                f"| {r['chi2_dof_before']:.3g} → {r['chi2_dof_after']:.3g} | {r['verdict_kind']} "
                f"| {r['time_s']:.0f} s |"
            )
        out.append("")
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------- driver


#: The order in which a partial run takes the cases (``--first K``): every 7th case of the
#: list, cyclically (7 is prime to 38), so that any prefix mixes singles, pairs, speeds and
#: nulls, multistable or not. Fixed here before any held-out case was run.
ORDER_STRIDE = 7


def run_order(n: int) -> list[int]:
    """Indices 0, 7, 14, … mod n: a permutation of the cases when 7 is prime to n."""
    out: list[int] = []
    k = 0
    while len(out) < n:
        i = (k * ORDER_STRIDE) % n
        if i in out:  # 7 divides n: go on from the next free index
            i = min(j for j in range(n) if j not in out)
        out.append(i)
        k += 1
    return out


def select_cases(matrix: dict, names: str | None, first: int | None = None) -> list[dict]:
    cases = matrix["cases"]
    if first is not None:
        return [cases[i] for i in run_order(len(cases))[:first]]
    if not names:
        return cases
    want = [n.strip() for n in names.split(",") if n.strip()]

    def named(c: dict, w: str) -> bool:  # its full name or its prefix (d05)
        return c["name"] == w or c["name"].split("_")[0] == w

    # In the order given: a partial run of a list in the fixed run order stays a prefix of it.
    sel = [c for w in want for c in cases if named(c, w)]
    missing = [w for w in want if not any(named(c, w) for c in cases)]
    if missing:
        raise SystemExit(f"no case {', '.join(missing)} in the {matrix['matrix']} matrix")
    return sel


def run_case(case: dict, modes: list[str], opt: argparse.Namespace) -> list[dict]:
    d_case, _ = generate(case, opt)
    meas, tracks = load_case(d_case, case["name"])
    apart = None
    if tracks is not None and opt.tracks_apart:
        t0 = time.perf_counter()
        apart = tracks_terms(tracks)
        print(f"{case['name']:<34} tracks  {time.perf_counter() - t0:5.0f} s  terms: {_terms_text(apart)}")
    out = opt.out / case["name"]
    out.mkdir(parents=True, exist_ok=True)
    oracle = math.nan
    if opt.oracle:
        t0 = time.perf_counter()
        oracle = oracle_gain(meas, tracks, case, opt)
        print(f"{case['name']:<34} oracle  {time.perf_counter() - t0:5.0f} s  ΔBIC of the truth {oracle:.1f}")
    rows = []
    for mode in modes:
        d, seconds = run_diagnosis(meas, tracks, mode, opt)
        # The diagnosis's own regression of the tracks when it had them, else the harness's.
        terms = d.tracks_terms if d.tracks_terms is not None else apart
        r = [x | {"oracle_dbic": oracle} for x in judge(case, mode, d, seconds, terms)]
        js = d.to_dict() | {"time_s": seconds, "tracks_terms": terms, "truth": case["truth"]}
        (out / f"{mode}.json").write_text(json.dumps(js, indent=1, default=str, ensure_ascii=False))
        # The table last, whole or not at all (written beside, then renamed): its presence marks
        # the case's mode done (``--resume``, ``--summarize``).
        part = out / f"{mode}.csv.part"
        frame(r).write_csv(part)
        os.replace(part, out / f"{mode}.csv")
        print(
            f"{case['name']:<34} {mode:<7} {seconds:5.0f} s  {r[0]['verdict_kind']:<7} {r[0]['claims']}"
            + (f"  nearest: {d.nearest}" if d.nearest else "")
            + (f"  tracks: {_terms_text(terms)}" if terms is not None else "")
        )
        print(f"{'':<34} verdict: {d.verdict}", flush=True)
        rows += r
    return rows


#: The committed matrices (benches/matrices/<name>.json) the harness runs.
MATRIX_NAMES = (
    "development",
    "development2",
    "heldout",
    "heldout2",
    "heldout3",
    "heldout4",
    "heldout5",
    "heldout6",
    "heldout7",
    "heldout8",
    "heldout9",
    "heldout10",
    "heldout11",
    "heldout12",
    "heldout13",
    "heldout14",
    "heldout15",
    "strengths",
)


def load_matrix(name: str) -> dict:
    """The committed matrix ``name`` (one of :data:`MATRIX_NAMES`), as its JSON says."""
    return json.loads((MATRICES / f"{name}.json").read_text())


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--matrix",
        choices=MATRIX_NAMES,
        default="development",
    )
    ap.add_argument(
        "--report", action="store_true", help="required for the held-out matrix: run only to report"
    )
    ap.add_argument("--cache", type=Path, default=None, help="generated cases (default benches/out/cases)")
    ap.add_argument("--cases", default=None, help="a subset: NAME,... (full names or their prefix, e.g. d05)")
    ap.add_argument(
        "--first",
        type=int,
        default=None,
        help="a partial run: the first K cases in the fixed run order (every 7th case, run_order)",
    )
    ap.add_argument("--generate-only", action="store_true")
    ap.add_argument(
        "--resume",
        action="store_true",
        help="keep the cases whose table is already in --out (a run cut off) and run the rest",
    )
    ap.add_argument(
        "--summarize", action="store_true", help="no runs: the tables and rates of the cases already run"
    )
    ap.add_argument("--mode", choices=("default", "select", "both"), default="both")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="default benches/out/matrix-<matrix>")
    ap.add_argument("--refsim", type=Path, default=default_refsim())
    ap.add_argument("--refsim-python", default=sys.executable, help="a python with numba, numpy, polars")
    ap.add_argument("--revolutions", type=float, default=None, help="diagnose(revolutions=): default its own")
    ap.add_argument("--quick", action="store_true", help=f"smoke test: cut revolutions ({QUICK})")
    ap.add_argument(
        "--share-runs",
        action="store_true",
        help="keep the in-process cache of mill runs between diagnoses (faster; times no longer fresh)",
    )
    ap.add_argument(
        "--tracks-apart",
        action="store_true",
        help="diagnose without the camera tracks and regress them on their own (pmill tracks)",
    )
    ap.add_argument(
        "--run-cache",
        type=Path,
        default=None,
        help="keep every mill run on disk here and reuse it (RunOptions.cache_dir): for re-deciding"
        " the development cases after a change to the rule; times are then not fresh",
    )
    ap.add_argument(
        "--oracle",
        action="store_true",
        help="also score the truth itself (oracle_gain): is the hidden effect detectable in this data?",
    )
    ap.add_argument(
        "--oracle-only",
        action="store_true",
        help="no diagnosis: add the oracle to the tables of the cases already run, then --summarize",
    )
    ap.add_argument("--progress", action="store_true")
    opt = ap.parse_args(argv)
    if opt.matrix.startswith("heldout") and not opt.report:
        ap.error("the held-out matrix is run only to report a release's rates: add --report")
    tag = opt.matrix + ("-quick" if opt.quick else "")
    opt.cache = (opt.cache or ROOT / "benches" / "out" / "cases") / tag
    opt.out = opt.out or ROOT / "benches" / "out" / f"matrix-{tag}"
    opt.refsim = opt.refsim.resolve()
    if not (opt.refsim / "make_case.py").exists():
        ap.error(f"no make_case.py in {opt.refsim} (--refsim)")
    return opt


def main(argv: list[str] | None = None) -> None:
    opt = parse(argv)
    matrix = load_matrix(opt.matrix)
    cases = select_cases(matrix, opt.cases, opt.first)
    modes = list(MODES) if opt.mode == "both" else [opt.mode]
    t0 = time.perf_counter()
    if opt.generate_only:
        spent = sum(generate(c, opt)[1] for c in cases)
        print(f"{len(cases)} cases in {opt.cache} ({spent:.0f} s of generation)")
        return
    if opt.oracle_only:
        # The oracle of cases already run, added to their tables (no diagnosis is re-run).
        for case in cases:
            files = [f for m in modes if (f := opt.out / case["name"] / f"{m}.csv").exists()]
            if not files:
                continue
            d_case, _ = generate(case, opt)
            meas, tracks = load_case(d_case, case["name"])
            g = oracle_gain(meas, tracks, case, opt)
            print(f"{case['name']:<34} oracle ΔBIC of the truth {g:.1f}", flush=True)
            for f in files:
                t = pl.read_csv(f, infer_schema_length=None)
                t.with_columns(pl.lit(g, dtype=pl.Float64).alias("oracle_dbic")).write_csv(f)
        opt.summarize = True
    if opt.resume and not opt.summarize:
        # A run cut off (a machine restart, Ctrl-C): the cases and modes whose table is already
        # in --out are kept as they are, the others are run, and the rates are those of all.
        for case in cases:
            todo = [m for m in modes if not (opt.out / case["name"] / f"{m}.csv").exists()]
            if todo:
                run_case(case, todo, opt)
            else:
                print(f"{case['name']:<34} kept: its table is in {opt.out / case['name']}", flush=True)
        opt.summarize = True
    if opt.summarize:
        # The tables and rates of the cases already run (e.g. a partial run stopped early),
        # from their own files, in the run's order.
        parts = [
            _with_jitter_bar(pl.read_csv(f, infer_schema_length=None), f.with_suffix(".json"))
            for case in cases
            for mode in modes
            if (f := opt.out / case["name"] / f"{mode}.csv").exists()
        ]
        if not parts:
            raise SystemExit(f"no case tables under {opt.out}")
        df = pl.concat(parts, how="diagonal_relaxed")
        cases = [c for c in cases if any((opt.out / c["name"] / f"{m}.csv").exists() for m in modes)]
    else:
        rows = []
        for case in cases:
            rows += run_case(case, modes, opt)
        df = frame(rows)
    opt.out.mkdir(parents=True, exist_ok=True)
    df.write_csv(opt.out / "table.csv")
    df.write_parquet(opt.out / "table.parquet")
    md = summary_md(df, matrix["matrix"] + (" (--quick)" if opt.quick else ""), modes)
    (opt.out / "summary.md").write_text(md, encoding="utf-8")
    for mode in modes:
        print(f"\n{mode}:\n| measure | result | issue 27 |\n|---|---|---|")
        for a, b, c in rates(df, mode):
            print(f"| {a} | {b} | {c} |")
    print(f"\n{len(cases)} cases in {(time.perf_counter() - t0) / 60:.1f} min; tables in {opt.out}")


if __name__ == "__main__":
    main()
