"""Writes benches/matrices/development.json and development2.json, the held-out matrices (heldout.json,
heldout2.json to heldout15.json) and the strengths scan: deterministic, no
randomness.

    python benches/matrices/make_matrices.py benches/matrices

The files are committed; the held-out one (its seeds and case list) before its first run. Changing
this script changes no committed matrix: a new held-out matrix gets a new file, committed before
its first run."""

import json
import sys
from pathlib import Path

#: refsim key -> (pmill_rs effect, parameter path); qdrag is outside the catalog.
MAP = {
    "mu_wall": ("wall_friction", "wall_friction.friction"),
    "cn_wall": ("wall_damping", "wall_damping.normal_damping"),
    "roll": ("rolling_resistance", "rolling_resistance.coefficient"),
    "floor": ("floor_friction", "floor_friction.friction"),
    "drag": ("viscous_drag", "viscous_drag.coefficient"),
    "qdrag": ("outside", None),
    "rpm_factor": ("mill_speed_factor", "mill_speed_factor.factor"),
    "ratio": ("speed_ratio", "speed_ratio"),
}
#: Condition sets: the multistable ones hold the 5- and 6-ball fillings.
MULTISTABLE = [
    "5:300,6:300,8:300,10:300,12:300",
    "5:250,6:250,9:250,6:350,10:350,14:350",
    "5:250,6:250,11:250",
    "5:300,6:300,9:300,13:300",
]
STABLE = [
    "7:300,9:300,11:300,13:300",
    "7:250,10:250,13:250,8:350,12:350",
    "8:250,11:250,14:250",
    "7:300,10:300,12:300,14:300,9:350,13:350",
]
DROPS = ["0.5,1,2,4", "none", "0.75,1.5,3"]

DEV = {
    "singles": {
        "mu_wall": (0.35, 0.45),
        "cn_wall": (1.3e9, 1.8e9),
        "roll": (0.02, 0.05),
        "floor": (0.15, 0.3),
        "drag": (0.05, 0.15),
        "qdrag": (0.03, 0.08),
    },
    "speed": [("rpm_factor", 0.95), ("rpm_factor", 1.04), ("ratio", -1.20), ("ratio", -1.20)],
    "pairs": [
        {"mu_wall": 0.45, "roll": 0.03},
        {"mu_wall": 0.35, "cn_wall": 1.5e9},
        {"cn_wall": 1.3e9, "drag": 0.1},
        {"floor": 0.2, "rpm_factor": 0.95},
        {"roll": 0.05, "drag": 0.08},
        {"mu_wall": 0.4, "floor": 0.25},
        {"cn_wall": 1.6e9, "roll": 0.04},
        {"drag": 0.1, "rpm_factor": 1.04},
        {"floor": 0.3, "cn_wall": 1.4e9},
        {"roll": 0.03, "floor": 0.15},
    ],
    "extra": [("drag", 0.1), ("qdrag", 0.05)],
    "nulls": 10,
    "seed0": 1001,
    "start0": 1,
    "flip": 0,
}
HELDOUT = {
    "singles": {
        "mu_wall": (0.3, 0.5),
        "cn_wall": (1.2e9, 1.7e9),
        "roll": (0.025, 0.06),
        "floor": (0.12, 0.35),
        "drag": (0.06, 0.13),
        "qdrag": (0.04, 0.07),
    },
    "speed": [("rpm_factor", 0.95), ("rpm_factor", 1.04), ("ratio", -1.20), ("ratio", -1.20)],
    "pairs": [
        {"mu_wall": 0.4, "roll": 0.02},
        {"mu_wall": 0.3, "cn_wall": 1.6e9},
        {"cn_wall": 1.4e9, "drag": 0.12},
        {"floor": 0.25, "rpm_factor": 0.95},
        {"roll": 0.04, "drag": 0.1},
        {"mu_wall": 0.45, "floor": 0.2},
        {"cn_wall": 1.5e9, "roll": 0.05},
        {"drag": 0.07, "rpm_factor": 1.04},
        {"floor": 0.3, "cn_wall": 1.3e9},
        {"roll": 0.035, "floor": 0.25},
    ],
    "extra": [("drag", 0.09), ("qdrag", 0.06)],
    "nulls": 10,
    "seed0": 2001,
    "start0": 101,
    "flip": 1,
}


#: The second held-out matrix (committed before its first run, 2026-12-23). Its strengths are
#: those at which the development scan and matrix found the truth itself gaining ΔBIC ≳ 20
#: (``diagnosis_matrix.py --oracle``; docs/diagnosis.md), so that it measures the method, not
#: the data's resolution: the first held-out matrix's strengths were mostly below detection.
#: Wall damping is only seen through the drop tests (1.3e9 without them gains −3.8, with them
#: 500), so its cases always have drop tests (``drops_with_cn_wall``). Its cases are named k00–k37.
HELDOUT2 = {
    "singles": {
        "mu_wall": (0.25, 0.35),
        "cn_wall": (1.2e9, 2.0e9),
        "roll": (0.2, 0.3),
        "floor": (1.2, 1.8),
        "drag": (0.15, 0.3),
        "qdrag": (0.05, 0.08),
    },
    "speed": [("rpm_factor", 0.95), ("rpm_factor", 1.04), ("ratio", -1.20), ("ratio", -1.20)],
    "pairs": [
        {"mu_wall": 0.3, "roll": 0.25},
        {"mu_wall": 0.25, "cn_wall": 1.6e9},
        {"cn_wall": 1.4e9, "drag": 0.2},
        {"floor": 1.5, "rpm_factor": 0.95},
        {"roll": 0.25, "drag": 0.2},
        {"mu_wall": 0.35, "floor": 1.5},
        {"cn_wall": 1.8e9, "roll": 0.2},
        {"drag": 0.25, "rpm_factor": 1.04},
        {"floor": 1.2, "cn_wall": 1.3e9},
        {"roll": 0.3, "floor": 1.8},
    ],
    "extra": [("drag", 0.2), ("qdrag", 0.06)],
    "nulls": 10,
    "seed0": 4001,
    "start0": 301,
    "flip": 0,
    "drops_with_cn_wall": True,
    "prefix": "k",
}


#: The third held-out matrix: the second's strengths (chosen from the development oracle and
#: scan) on new seeds and starts, with the stable and multistable condition sets and the drop
#: tests swapped between the cases (flip 1). Its cases are named j00–j37. Committed before
#: its first run, to judge the release that adds the aliases' refinement and the inliers'
#: errors of the regime mixture, which were developed on the development matrix and scan
#: after the second held-out matrix had been run in part.
HELDOUT3 = HELDOUT2 | {"seed0": 5001, "start0": 401, "flip": 1, "prefix": "j"}

#: The fourth held-out matrix: the same strengths on new seeds and starts, the multistable
#: cases where the second matrix had them and the drop tests rotated by two (flip 2), so that
#: each effect meets another pairing of conditions and drop tests. Its cases are named
#: m00–m37. Committed before its first run, to judge the release whose rules against a claim
#: by elimination, for a fit at the edge of its range and for one temper were prompted by
#: the third matrix's first partial run (j04, j09), and what follows them.
HELDOUT4 = HELDOUT2 | {"seed0": 6001, "start0": 501, "flip": 2, "prefix": "m"}

#: A second development matrix (it may be tuned on): the held-out strengths on seeds and starts
#: of its own (flip 3: the multistable arrangement of the third matrix, the drop tests of the
#: second), to develop the second round of the default diagnosis on pairs strong enough to be
#: seen (the first development matrix's pairs are mostly below detection). Cases p00–p37.
DEVELOPMENT2 = HELDOUT2 | {"seed0": 7001, "start0": 601, "flip": 3, "prefix": "p"}

#: The fifth held-out matrix: the same strengths on new seeds and starts (flip 4: the
#: multistable arrangement of the second matrix, the drop tests rotated by one). Its cases are
#: named q00–q37. Committed before its first run, to judge the release that gives the default
#: diagnosis a second round (pairs), developed on ``development2``.
HELDOUT5 = HELDOUT2 | {"seed0": 8001, "start0": 701, "flip": 4, "prefix": "q"}

#: The sixth held-out matrix: the same strengths on new seeds and starts (flip 5: the
#: multistable arrangement of the third matrix, the drop tests of the fourth, a pairing of the
#: two no matrix had). Its cases are named r00–r37. Committed before its first run, to judge
#: the release whose claims may stand on the steady conditions when a multistable one jitters
#: (``robustness.steady_bar``), developed on ``development2``.
HELDOUT6 = HELDOUT2 | {"seed0": 9001, "start0": 801, "flip": 5, "prefix": "r"}

#: The seventh held-out matrix: the same strengths on new seeds and starts (flip 6: the
#: arrangement of the second matrix, flip 0, on seeds 9501–9538 and starts 901–938). Its cases
#: are named t00–t37. Committed before its first run, to judge the release whose screening
#: probes an effect that grows from nothing twice, whose later round probes only what could
#: matter on top of the choice and whose profile errors are read on a resolved profile,
#: developed on ``development2``.
HELDOUT7 = HELDOUT2 | {"seed0": 9501, "start0": 901, "flip": 6, "prefix": "t"}

#: The eighth held-out matrix: the same strengths on new seeds and starts (flip 7: the
#: multistable arrangement of the third matrix, the drop tests rotated by seven, on seeds
#: 9601–9638 and starts 1001–1038). Its cases are named u00–u37. Committed before its first
#: run and before the release it judges, whose errors take in what an unclaimed partner
#: effect could shift, developed on ``development2`` and the seventh matrix's tables.
HELDOUT8 = HELDOUT2 | {"seed0": 9601, "start0": 1001, "flip": 7, "prefix": "u"}

#: The ninth held-out matrix: the same strengths on new seeds and starts (flip 8: the
#: arrangement of the fourth matrix, on seeds 9701–9738 and starts 1101–1138). Its cases are
#: named v00–v37. Committed before its first run and before the release it judges, whose
#: screening gains are clipped in every mode and whose rolling resistance is a constant
#: torque, developed on ``development2`` and the eighth matrix's tables.
HELDOUT9 = HELDOUT2 | {"seed0": 9701, "start0": 1101, "flip": 8, "prefix": "v"}

#: The tenth held-out matrix: the same strengths on new seeds and starts (flip 9: the
#: arrangement of ``development2``, flip 3, on seeds 9801–9838 and starts 1201–1238). Its
#: cases are named w00–w37. Committed before its first run and before the release it judges,
#: whose later round probes twice when the choice still leaves a scale implausible,
#: developed on ``development2`` and the ninth matrix's tables.
HELDOUT10 = HELDOUT2 | {"seed0": 9801, "start0": 1201, "flip": 9, "prefix": "w"}

#: The eleventh held-out matrix: the same strengths on new seeds and starts (flip 10: the
#: arrangement of the fifth matrix, flip 4, on seeds 9901–9938 and starts 1301–1338). Its
#: cases are named x00–x37. Committed before its first run and before the release it judges,
#: whose single claim measures its closest partners along the ridge, developed on the tenth
#: matrix's tables (w20, w25).
HELDOUT11 = HELDOUT2 | {"seed0": 9901, "start0": 1301, "flip": 10, "prefix": "x"}

#: The twelfth held-out matrix: the same strengths on new seeds and starts (flip 11: the
#: arrangement of the sixth matrix, flip 5, on seeds 10001–10038 and starts 1401–1438). Its
#: cases are named y00–y37. Committed before its first run and before the release it judges,
#: developed on the eleventh matrix's tables (x05, x25: a value at the widened range's edge)
#: and on the demo's profile.
HELDOUT12 = HELDOUT2 | {"seed0": 10001, "start0": 1401, "flip": 11, "prefix": "y"}

#: The thirteenth held-out matrix: the same strengths on new seeds and starts (flip 12: the
#: arrangement of the seventh matrix, flip 6, on seeds 10101–10138 and starts 1501–1538). Its
#: cases are named z00–z37. Committed before its first run and before the release it judges,
#: developed on the twelfth matrix's tables (y17: a pair whose second member passed its own
#: robustness stage, refused through the set cut before the needed check).
HELDOUT13 = HELDOUT2 | {"seed0": 10101, "start0": 1501, "flip": 12, "prefix": "z"}

#: The fourteenth held-out matrix: the same strengths on new seeds and starts (flip 13: the
#: arrangement of the third matrix, flip 1, on seeds 10201–10238 and starts 1601–1638). Its
#: cases are named a00–a37. Committed before its first run and before the release it judges,
#: developed on the thirteenth matrix's tables (z26: a drag the camera tracks measure and the
#: mill rows do not see) and on 4d1636d (camera.at_null), which no held-out matrix has run.
HELDOUT14 = HELDOUT2 | {"seed0": 10201, "start0": 1601, "flip": 13, "prefix": "a"}

#: The fifteenth held-out matrix: the same strengths on new seeds and starts (flip 14: the
#: arrangement of the fourth matrix, flip 2, on seeds 10301–10338 and starts 1701–1738). Its
#: cases are named b00–b37. Committed before its first run and before the release it judges
#: (what follows a04ef51, the effect the camera tracks measure on their own, which the
#: fourteenth matrix judges).
HELDOUT15 = HELDOUT2 | {"seed0": 10301, "start0": 1701, "flip": 14, "prefix": "b"}


#: The strengths scan, a development matrix (it may be tuned on): the single effects the two
#: first matrices left below detection (their truth gains less than the claim threshold,
#: ``diagnosis_matrix.py --oracle``) at stronger values, each on one stable and one
#: multistable condition set with drop tests, to choose the next held-out matrix's strengths.
SCAN = {
    "singles": {
        "cn_wall": (1.3e9, 2.5e9),
        "roll": (0.1, 0.2),
        "floor": (0.6, 1.2),
        "drag": (0.1, 0.25),
    },
    "mills": ("7:300,9:300,11:300,13:300", "5:300,6:300,9:300,13:300"),
    "drops": "0.75,1.5,3",
    "seed0": 3001,
    "start0": 201,
}


def build_scan(spec: dict, matrix: str) -> dict:
    cases = []
    for k, strengths in spec["singles"].items():
        for v in strengths:
            for ms, mill in enumerate(spec["mills"]):
                i = len(cases)
                args = case_args({k: v}, mill, spec["drops"], 60, spec, i, None)
                name = f"s{i:02d}_{label({k: v})}" + ("_ms" if ms else "")
                cases.append({"name": name, "multistable": bool(ms), "args": args, "truth": truth_of({k: v})})
    return matrix_of(
        matrix, "A development scan of strengths (see SCAN in make_matrices.py); it may be tuned on.", cases
    )


def tracks_for(mill: str) -> str:
    rpm = mill.split(",")[0].split(":")[1]
    return f"6:{rpm},10:{rpm}"


def truth_of(effects: dict) -> dict:
    items = []
    for k, v in sorted(effects.items()):
        eff, path = MAP[k]
        kind = "outside" if eff == "outside" else ("parameter" if k in ("rpm_factor", "ratio") else "effect")
        t = {"refsim": k, "effect": eff, "path": path, "value": v, "kind": kind}
        if k == "qdrag":
            t["tracks_term"] = "|u|u"
            t["tracks_coefficient"] = -v / 8.3657e-3  # force per unit mass per |u|u: -c_q / m_ball
        items.append(t)
    if not items:
        kind = "none"
    elif len(items) == 2:
        kind = "pair"
    elif items[0]["kind"] == "outside":
        kind = "outside"
    elif items[0]["refsim"] in ("rpm_factor", "ratio"):
        kind = "speed" if items[0]["refsim"] == "rpm_factor" else "gearing"
    else:
        kind = "single"
    return {"kind": kind, "effects": items}


def label(effects: dict) -> str:
    return "+".join(f"{k}={v:g}" for k, v in sorted(effects.items())) or "null"


def case_args(
    effects: dict, mill: str, drops: str, revs: int, spec: dict, i: int, tracks: str | None
) -> dict:
    """The make_case.py arguments of case ``i``: refsim's effects, the mis-set speed and
    gearing (refsim's defaults when not hidden), the conditions and the case's own seeds."""
    return {
        "effects": {k: v for k, v in effects.items() if k not in ("rpm_factor", "ratio")},
        "rpm_factor": effects.get("rpm_factor", 1.0),
        "ratio": effects.get("ratio", -1.25),
        "mill": mill,
        "drops": drops,
        "revs": revs,
        "warm": 5,
        "dt": 1e-6,
        "seed": spec["seed0"] + i,
        "start_seed": spec["start0"] + i,
        "tracks": tracks,
    }


def matrix_of(matrix: str, note: str, cases: list[dict]) -> dict:
    return {
        "matrix": matrix,
        "generator": "../shared/refsim/make_case.py",
        "counting_rule": "radial",
        "note": note,
        "cases": cases,
    }


def build(spec: dict, matrix: str) -> dict:
    raw = []  # (effects, tracks?)
    for k, (a, b) in spec["singles"].items():
        raw.append(({k: a}, k == "qdrag"))
        raw.append(({k: b}, k == "qdrag"))
    for i, (k, v) in enumerate(spec["speed"]):
        raw.append(({k: v}, i % 2 == 0))
    for i, p in enumerate(spec["pairs"]):
        raw.append((dict(p), i == 0))
    for k, v in spec["extra"]:
        raw.append(({k: v}, True))
    for i in range(spec["nulls"]):
        raw.append(({}, i < 2))
    cases, n_ms, n_st = [], 0, 0
    for i, (effects, tracks) in enumerate(raw):
        ms = (i + spec["flip"]) % 2 == 0
        if ms:
            mill = MULTISTABLE[n_ms % len(MULTISTABLE)]
            n_ms += 1
        else:
            mill = STABLE[n_st % len(STABLE)]
            n_st += 1
        drops = DROPS[(i // 2 + i % 2 + spec["flip"]) % len(DROPS)]
        if spec.get("drops_with_cn_wall") and "cn_wall" in effects and drops == "none":
            drops = DROPS[(i + 1) % 2 * 2]  # "0.5,1,2,4" or "0.75,1.5,3"
        revs = 40 if len(mill.split(",")) > 4 else 60
        args = case_args(effects, mill, drops, revs, spec, i, tracks_for(mill) if tracks else None)
        name = f"{spec.get('prefix', matrix[0])}{i:02d}_{label(effects)}"
        cases.append(
            {
                "name": name,
                "multistable": ms,
                "args": args,
                "truth": truth_of(effects),
            }
        )
    note = (
        "refsim counts departures with the radial rule (one radius inward, no re-arm): the harness "
        "states counting_rule = radial on the slip-factor rows. drops 'none': no drop tests. "
        "Truth values are refsim's (SI units); 'outside' = not in pmill_rs's catalog."
    )
    return matrix_of(matrix, note, cases)


def main() -> None:
    out = Path(sys.argv[1])
    for matrix, spec in (
        ("development", DEV),
        ("heldout", HELDOUT),
        ("heldout2", HELDOUT2),
        ("heldout3", HELDOUT3),
        ("heldout4", HELDOUT4),
        ("development2", DEVELOPMENT2),
        ("heldout5", HELDOUT5),
        ("heldout6", HELDOUT6),
        ("heldout7", HELDOUT7),
        ("heldout8", HELDOUT8),
        ("heldout9", HELDOUT9),
        ("heldout10", HELDOUT10),
        ("heldout11", HELDOUT11),
        ("heldout12", HELDOUT12),
        ("heldout13", HELDOUT13),
        ("heldout14", HELDOUT14),
        ("heldout15", HELDOUT15),
    ):
        m = build(spec, matrix)
        (out / f"{matrix}.json").write_text(json.dumps(m, indent=1, ensure_ascii=False) + "\n")
    m = build_scan(SCAN, "strengths")
    (out / "strengths.json").write_text(json.dumps(m, indent=1, ensure_ascii=False) + "\n")


if __name__ == "__main__":
    main()
