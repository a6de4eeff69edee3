"""The held-out matrices' harness (``benches/diagnosis_matrix.py``): its pure parts. The
committed matrices regenerate byte for byte (a held-out matrix is committed before its first
run, and no later change of the script may move it). A partial run's cases come in the fixed
order. The rates count what the issue asks. Running the matrices is a benchmark, not a test."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import polars as pl
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


dm = _load("diagnosis_matrix_under_test", ROOT / "benches" / "diagnosis_matrix.py")
mm = _load("make_matrices_under_test", ROOT / "benches" / "matrices" / "make_matrices.py")


def test_the_committed_matrices_regenerate_byte_for_byte(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(sys, "argv", ["make_matrices.py", str(tmp_path)])
    mm.main()
    names = sorted(p.name for p in tmp_path.glob("*.json"))
    assert {
        "heldout3.json",
        "heldout4.json",
        "heldout5.json",
        "heldout6.json",
        "heldout7.json",
        "heldout8.json",
        "heldout9.json",
        "heldout10.json",
        "heldout11.json",
        "heldout12.json",
        "heldout13.json",
        "heldout14.json",
        "heldout15.json",
        "development2.json",
        "strengths.json",
        "development.json",
        "heldout.json",
    } <= set(names)
    for name in names:
        assert (tmp_path / name).read_bytes() == (ROOT / "benches" / "matrices" / name).read_bytes(), name


def test_the_held_out_matrices_share_no_seed() -> None:
    seen: dict[tuple[int, int], str] = {}
    for name in dm.MATRIX_NAMES:
        # Through the harness's own loader: the path main() reads each matrix from.
        for c in dm.load_matrix(name)["cases"]:
            key = (c["args"]["seed"], c["args"]["start_seed"])
            assert key not in seen, (c["name"], seen.get(key))
            seen[key] = c["name"]


def test_a_partial_run_takes_the_fixed_order_and_a_list_in_its_order() -> None:
    m = json.loads((ROOT / "benches" / "matrices" / "heldout3.json").read_text())
    order = dm.run_order(len(m["cases"]))
    assert sorted(order) == list(range(38)) and order[:4] == [0, 7, 14, 21]
    first = [c["name"][:3] for c in dm.select_cases(m, None, 5)]
    assert first == ["j00", "j07", "j14", "j21", "j28"]
    given = [c["name"][:3] for c in dm.select_cases(m, "j32,j01,j08", None)]
    assert given == ["j32", "j01", "j08"]
    with pytest.raises(SystemExit, match="j99"):
        dm.select_cases(m, "j99", None)


def test_the_jitter_bar_is_the_truths_own_else_the_highest_examined() -> None:
    assert dm._jitter_bar("floor_friction", {"floor_friction": 43.6, "adhesion": 60.0}, 10.0) == 43.6
    assert dm._jitter_bar("rolling_resistance", {"floor_friction": 43.6, "adhesion": 60.0}, 10.0) == 60.0
    assert dm._jitter_bar("rolling_resistance", {}, 10.0) == 10.0
    assert dm._jitter_bar("rolling_resistance", {"adhesion": 4.0}, 10.0) == 10.0


def _row(case: str, **kw) -> dict:
    base = {k: math.nan for k in dm.COLUMNS} | {
        "case": case,
        "mode": "default",
        "truth_kind": "single",
        "claim": "",
        "claimed_set": "",
        "alternatives": "",
        "verdict_kind": "nothing",
        "outside_catalog": False,
        "tracks_terms": "",
        "time_s": 100.0,
    }
    return base | kw


def test_the_rates_count_right_wrong_and_the_detectable_singles() -> None:
    rows = [
        # right, detectable against both bars, value +2 %, z +0.5
        _row(
            "a",
            truth="wall_friction",
            claim="wall_friction",
            claimed_set="wall_friction",
            rel_error=0.02,
            z=0.5,
            oracle_dbic=50.0,
            jitter_bar=12.0,
            verdict_kind="claim",
        ),
        # missed, its truth above 10 but below the case's jitter bar
        _row("b", truth="viscous_drag", rel_error=math.nan, oracle_dbic=20.0, jitter_bar=43.6),
        # "A or B" with the truth in it: right; 30 % off
        _row(
            "c",
            truth="floor_friction",
            claimed_set="viscous_drag",
            alternatives="floor_friction",
            verdict_kind="A or B",
            rel_error=0.3,
            oracle_dbic=30.0,
            jitter_bar=15.0,
        ),
        # ... its lead's row: not a wrong claim, since the verdict names the truth beside it
        _row(
            "c",
            truth="—",
            claim="viscous_drag (wrong)",
            claimed_set="viscous_drag",
            alternatives="floor_friction",
            verdict_kind="A or B",
        ),
        # an "A or B" of two wrong effects on a null is a wrong claim
        _row(
            "e",
            truth_kind="none",
            truth="none",
            claimed_set="adhesion",
            alternatives="wall_friction",
            verdict_kind="A or B",
        ),
        _row(
            "e",
            truth_kind="none",
            truth="—",
            claim="adhesion (wrong)",
            claimed_set="adhesion",
            alternatives="wall_friction",
            verdict_kind="A or B",
        ),
        # a wrong claim on a null (every row of a case shares its claims, as judge() writes them)
        _row("d", truth_kind="none", truth="none", claimed_set="adhesion", verdict_kind="claim"),
        _row("d", truth_kind="none", truth="—", claim="adhesion (wrong)", claimed_set="adhesion"),
    ]
    rates = {a: b for a, b, _ in dm.rates(pl.DataFrame(rows, infer_schema_length=None), "default")}
    assert rates["cases"] == "5"
    assert rates["in-catalog single effects: right effect (alone or A or B)"] == "2/3 (67%)"
    assert rates["in-catalog single effects: value within 15 %"] == "1/3 (33%)"
    assert rates["singles whose truth gains at least the case's jitter bar: right"] == "2/2 (100%)"
    assert rates["wrong effect claimed (all cases)"] == "2/5 (40%)"
    assert rates["… not counted: an A or B that holds the truth, its lead another effect"] == "1"
    assert rates["nulls: nothing claimed"] == "0/2 (0%)"
    assert rates["coverage ±1σ (claimed true values)"] == "1/1 (100%)"


def test_resume_keeps_the_cases_already_run_and_runs_the_rest(tmp_path: Path, monkeypatch) -> None:
    # A run cut off after d00 (its table is in --out): --resume runs d01 alone, and the rates
    # and table.csv hold both. The diagnosis itself is replaced: this tests the bookkeeping.
    refsim = tmp_path / "refsim"
    refsim.mkdir()
    (refsim / "make_case.py").write_text("")
    out = tmp_path / "out"
    d00 = "d00_mu_wall=0.35"
    (out / d00).mkdir(parents=True)
    dm.frame([_row(d00, truth="wall_friction")]).write_csv(out / d00 / "default.csv")
    ran = []

    def fake_run_case(case, modes, opt):
        ran.append((case["name"], list(modes)))
        (opt.out / case["name"]).mkdir(parents=True, exist_ok=True)
        r = [_row(case["name"], truth="wall_friction")]
        dm.frame(r).write_csv(opt.out / case["name"] / "default.csv")
        return r

    monkeypatch.setattr(dm, "run_case", fake_run_case)
    argv = ["--cases", "d00,d01", "--mode", "default", "--resume", "--out", str(out)]
    dm.main(argv + ["--refsim", str(refsim), "--cache", str(tmp_path / "cases")])
    assert ran == [("d01_mu_wall=0.45", ["default"])]
    table = pl.read_csv(out / "table.csv", infer_schema_length=None)
    assert sorted(table["case"].to_list()) == [d00, "d01_mu_wall=0.45"]
    # Run again: nothing is left to run.
    ran.clear()
    dm.main(argv + ["--refsim", str(refsim), "--cache", str(tmp_path / "cases")])
    assert ran == []


def test_a_case_leaves_its_json_and_a_whole_table(tmp_path: Path, monkeypatch) -> None:
    # run_case's bookkeeping, the diagnosis replaced: the JSON, then the table renamed into
    # place (no ``.part`` left), so that a table present means the case's mode is done.
    from types import SimpleNamespace

    d = SimpleNamespace(tracks_terms=None, verdict="v", nearest="", to_dict=lambda: {"verdict": "v"})
    monkeypatch.setattr(dm, "generate", lambda case, opt: (tmp_path, 0.0))
    monkeypatch.setattr(dm, "load_case", lambda d_case, name: (None, None))
    monkeypatch.setattr(dm, "run_diagnosis", lambda meas, tracks, mode, opt: (d, 1.0))
    monkeypatch.setattr(dm, "judge", lambda case, mode, d, s, t: [_row(case["name"], claims="nothing")])
    opt = SimpleNamespace(tracks_apart=False, oracle=False, out=tmp_path / "out")
    rows = dm.run_case({"name": "d00_x", "truth": {}}, ["default"], opt)
    files = sorted(p.name for p in (tmp_path / "out" / "d00_x").iterdir())
    assert files == ["default.csv", "default.json"]
    assert len(rows) == 1 and pl.read_csv(tmp_path / "out" / "d00_x" / "default.csv")["case"][0] == "d00_x"
