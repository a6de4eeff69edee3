"""Figures and the Markdown report of a comparison: measured vs predicted over a condition
axis, residuals, and the score history across model versions ("watch the error fall").

Figures are built on ``matplotlib.figure.Figure`` directly (no pyplot state, safe from
threads and without a display). Every function returns the Figure and saves it when
given a path (PNG, PDF, SVG by the suffix).
"""

from __future__ import annotations

import base64
import html
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np
import polars as pl

from .errors import invalid
from .measurements import CONDITIONS, OBSERVABLES

if TYPE_CHECKING:
    from .comparison import Comparison

__all__ = [
    "measured_vs_predicted",
    "residuals",
    "error_history",
    "score_history",
    "write_report",
    "markdown_table",
]

#: Axis labels of the condition columns, with units.
CONDITION_LABELS: dict[str, str] = {
    "n_balls": "number of balls N_b",
    "rpm": "arm speed (rev/min)",
    "restitution_preset": "restitution preset e",
    "impact_speed": "impact speed (m/s)",
    "surface": "surface",
    "time_s": "milling time (s)",
    "powder_mass_kg": "powder mass (kg)",
    "energy_bin_mj": "normal energy per impact, 1 mJ bin (mJ)",
}


def _figure(n_panels: int, width: float = 4.2, height: float = 3.2) -> tuple[Any, list[Any]]:
    from matplotlib.figure import Figure

    cols = min(3, max(1, n_panels))
    rows = max(1, math.ceil(n_panels / cols))
    fig = Figure(figsize=(width * cols, height * rows), layout="constrained")
    axes = [fig.add_subplot(rows, cols, i + 1) for i in range(n_panels)]
    return fig, axes


def _save(fig: Any, path: str | Path | None) -> None:
    if path is not None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=110)


#: Short names of the conditions in legends.
SHORT: dict[str, str] = {
    "n_balls": "N_b",
    "rpm": "rpm",
    "restitution_preset": "e",
    "impact_speed": "v",
    "surface": "on",
    "time_s": "t",
    "powder_mass_kg": "m_powder",
    "energy_bin_mj": "bin mJ",
}


def _series_label(row: dict[str, Any], others: Sequence[str]) -> str:
    parts = [
        f"{SHORT[c]}={row[c]:g}" if isinstance(row[c], float) else f"{SHORT[c]}={row[c]}"
        for c in others
        if row.get(c) is not None
    ]
    return ", ".join(parts)


def measured_vs_predicted(
    comp: Comparison,
    condition: str,
    path: str | Path | None = None,
    *,
    observables: Sequence[str] | None = None,
) -> Any:
    """One panel per observable that uses ``condition``: measured values (points with ±σ
    error bars) and predictions (line with ±σ_pred bars) against ``condition``, one series
    per combination of that observable's other conditions. Rows without a prediction
    show as measured points only."""
    if condition not in CONDITIONS:
        raise invalid("condition", condition, f"must be one of: {', '.join(CONDITIONS)}")
    t = comp.table
    present = [o for o in OBSERVABLES if o in set(t["observable"].to_list())]
    names = [o for o in (observables or present) if o in present and condition in OBSERVABLES[o].conditions]
    names = [
        o for o in names if t.filter((pl.col("observable") == o) & pl.col(condition).is_not_null()).height > 0
    ]
    if not names:
        raise invalid(
            "condition",
            condition,
            "no observable of this comparison varies with it "
            f"(axes: {', '.join(comp.condition_axes()) or 'none'})",
        )
    fig, axes = _figure(len(names))
    categorical = CONDITIONS[condition].dtype == pl.Utf8
    for ax, name in zip(axes, names):
        o = OBSERVABLES[name]
        sub = t.filter((pl.col("observable") == name) & pl.col(condition).is_not_null())
        others = [c for c in o.conditions if c != condition and sub[c].n_unique() > 1]
        cats: list[str] = sorted(set(sub[condition].to_list())) if categorical else []
        groups = sub.partition_by(others, maintain_order=True) if others else [sub]
        for gi, g in enumerate(groups):
            g = g.sort(condition)
            x = (
                np.array([cats.index(v) for v in g[condition].to_list()], dtype=float)
                if categorical
                else g[condition].cast(pl.Float64).to_numpy()
            )
            label = _series_label(g.row(0, named=True), others)
            color = f"C{gi % 10}"
            ax.errorbar(
                x,
                g["value"].to_numpy(),
                yerr=g["sigma"].to_numpy(),
                fmt="o",
                ms=4,
                capsize=2,
                color=color,
                label=f"measured {label}".strip(),
            )
            u = g.filter(pl.col("used"))
            if u.height:
                xu = (
                    np.array([cats.index(v) for v in u[condition].to_list()], dtype=float)
                    if categorical
                    else u[condition].cast(pl.Float64).to_numpy()
                )
                ax.errorbar(
                    xu,
                    u["prediction"].to_numpy(),
                    yerr=u["prediction_sigma"].to_numpy(),
                    fmt="s" if categorical else "-s",
                    ms=3,
                    capsize=2,
                    color=color,
                    alpha=0.6,
                    mfc="none",
                    label=f"{comp.model_name} {label}".strip(),
                )
        if categorical:
            ax.set_xticks(range(len(cats)), cats)
            ax.set_xlim(-0.5, len(cats) - 0.5)
        ax.set_xlabel(CONDITION_LABELS[condition])
        ax.set_ylabel(f"{name} ({o.unit})")
        ax.set_title(name, fontsize=10)
        ax.legend(fontsize=6)
    _save(fig, path)
    return fig


def residuals(comp: Comparison, path: str | Path | None = None) -> Any:
    """z = (measured - predicted) / combined σ of every scored row, one column of points per
    observable, with bands at ±1, ±2 and ±3; the five worst rows are labelled by row id."""
    fig, (ax,) = _figure(1, width=max(6.0, 0.9 * len(OBSERVABLES)), height=3.6)
    u = comp.used
    names = [o for o in OBSERVABLES if o in set(u["observable"].to_list())]
    for band, alpha in ((3, 0.06), (2, 0.1), (1, 0.16)):
        ax.axhspan(-band, band, color="C2", alpha=alpha, lw=0)
    ax.axhline(0.0, color="k", lw=0.8)
    rng = np.random.default_rng(0)  # jitter only, for legibility
    for i, name in enumerate(names):
        z = u.filter(pl.col("observable") == name)["z"].to_numpy()
        ax.plot(i + rng.uniform(-0.18, 0.18, z.size), z, "o", ms=4, color=f"C{i % 10}")
    worst = comp.worst(5)
    for r in worst.iter_rows(named=True):
        if r["observable"] in names:
            ax.annotate(
                str(r["row"]),
                (names.index(r["observable"]), r["z"]),
                fontsize=7,
                xytext=(4, 0),
                textcoords="offset points",
            )
    ax.set_xticks(range(len(names)), names, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("z = (measured − predicted) / σ")
    ax.set_title(f"{comp.model_name}: χ²/dof = {comp.chi2_dof:.3g}", fontsize=10)
    zmax = float(np.max(np.abs(u["z"].to_numpy()))) if u.height else 3.0
    if zmax > 30:
        ax.set_yscale("symlog", linthresh=3.0)
    _save(fig, path)
    return fig


def score_history(entries: Iterable[tuple[str, Comparison]]) -> pl.DataFrame:
    """The table of :func:`pmill_rs.comparison.history` (which checks that every entry is
    a Comparison): per (label, comparison) entry, its :attr:`Comparison.scores` with
    ``step``, ``version`` and ``model``."""
    frames = []
    for i, (label, comp) in enumerate(entries):
        if not (hasattr(comp, "scores") and hasattr(comp, "model_name")):
            raise invalid("history", type(comp).__name__, "entries must be (label, Comparison) pairs")
        s = comp.scores.select("observable", "n", "dof", "chi2", "chi2_dof", "nrmse")
        frames.append(
            s.with_columns(
                pl.lit(i, dtype=pl.Int64).alias("step"),
                pl.lit(str(label)).alias("version"),
                pl.lit(comp.model_name).alias("model"),
            )
        )
    if not frames:
        raise invalid("history", [], "needs at least one (label, Comparison) entry")
    columns = ("step", "version", "model", "observable", "n", "dof", "chi2", "chi2_dof", "nrmse")
    return pl.concat(frames).select(*columns)


def _history_table(history: Any) -> pl.DataFrame:
    if isinstance(history, pl.DataFrame):
        need = {"step", "version", "observable", "chi2_dof", "nrmse"}
        if not need <= set(history.columns):
            raise invalid(
                "history",
                history.columns,
                f"a history table needs the columns {sorted(need)} (see pmill_rs.comparison.history)",
            )
        return history
    return score_history(history)


def error_history(history: Any, path: str | Path | None = None) -> Any:
    """The score history across model versions ("watch the error fall"): χ²/dof (log scale,
    with the line χ²/dof = 1) and the normalised RMSE against the version, overall (bold)
    and per observable. ``history``: a :func:`pmill_rs.comparison.history` table or a list of
    (label, Comparison)."""
    h = _history_table(history)
    versions = h.select("step", "version").unique().sort("step")
    labels = versions["version"].to_list()
    steps = versions["step"].to_list()
    fig, (a1, a2) = _figure(2, width=max(4.5, 1.1 * len(labels) + 2.5), height=3.4)
    names = [o for o in h["observable"].unique(maintain_order=True).to_list() if o != "overall"]
    for i, name in enumerate(names + ["overall"]):
        g = h.filter(pl.col("observable") == name).sort("step")
        x = [steps.index(s) for s in g["step"].to_list()]
        bold = name == "overall"
        style = (
            {"color": "k", "lw": 2.4, "marker": "o", "zorder": 5}
            if bold
            else {"color": f"C{i % 10}", "lw": 1.0, "marker": ".", "alpha": 0.8}
        )
        c2 = g["chi2_dof"].to_numpy()
        a1.plot(x, np.where(c2 > 0, c2, np.nan), label=name, **style)
        a2.plot(x, g["nrmse"].to_numpy(), label=name, **style)
    a1.axhline(1.0, color="C2", ls="--", lw=1)
    a1.set_yscale("log")
    a1.set_ylabel("χ²/dof")
    a2.set_ylabel("normalised RMSE")
    for a in (a1, a2):
        a.set_xticks(range(len(labels)), labels, rotation=20, ha="right", fontsize=8)
        a.set_xlabel("model version")
    a1.legend(fontsize=6)
    a1.set_title("the error falls as the model grows", fontsize=10)
    _save(fig, path)
    return fig


# ---------------------------------------------------------------------------------------
# Markdown
# ---------------------------------------------------------------------------------------


def _cell(x: Any) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        if x == 0:
            return "0"
        a = abs(x)
        return f"{x:.4g}" if 1e-3 <= a < 1e6 else f"{x:.3e}"
    return str(x).replace("|", "\\|")


def markdown_table(df: pl.DataFrame, columns: Sequence[str] | None = None) -> str:
    """``df`` (or its ``columns``) as a Markdown table, numbers to 4 significant digits."""
    cols = list(columns or df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for r in df.select(cols).iter_rows():
        lines.append("| " + " | ".join(_cell(v) for v in r) + " |")
    return "\n".join(lines)


def write_report(
    comp: Comparison, directory: Path, *, history: Any = None, title: str | None = None, worst: int = 10
) -> Path:
    """See :meth:`pmill_rs.comparison.Comparison.report`."""
    directory.mkdir(parents=True, exist_ok=True)
    figdir = directory / "figures"
    figdir.mkdir(exist_ok=True)
    comp.table.write_csv(directory / "comparison.csv")
    comp.scores.write_csv(directory / "scores.csv")
    md = [f"# {title or 'Comparison: ' + comp.model_name + ' vs measurements'}", ""]
    md.append(
        f"Model: **{comp.model_name}**. {comp.table.height} measurement rows, {comp.used.height} scored"
        + (f", {comp.unpredicted.height} without a prediction" if comp.unpredicted.height else "")
        + f". Overall χ²/dof = **{_cell(comp.chi2_dof)}** (χ² = {_cell(comp.chi2)}, dof = {comp.dof}), "
        f"normalised RMSE = {_cell(comp.nrmse)}."
    )
    md += [
        "",
        "z = (measured − predicted) / √(σ² + σ_pred²); σ_pred is the simulation's standard error "
        "(batch means over revolutions; Poisson for histogram bins; 0 for drop tests).",
    ]
    md += ["", "## Scores", "", markdown_table(comp.scores), ""]
    if comp.fitted:
        md += ["## Parameters fitted in the comparison", ""]
        for name, (v, e) in comp.fitted.items():
            unit = (
                " kg/J (kinetic law f = exp(−k E), E = P_total t / m_powder)"
                if name == "rate_constant"
                else ""
            )
            md.append(f"- {name} = {_cell(v)} ± {_cell(e)}{unit}")
        md.append("")
    md += [f"## Where it fails: the {worst} largest |z|", "", markdown_table(comp.worst(worst)), ""]
    if comp.unpredicted.height:
        md += [
            "## Rows without a prediction",
            "",
            markdown_table(comp.unpredicted.select("row", "observable", "value", "unit", "note")),
            "",
        ]
    md += ["## Figures", ""]
    for axis in comp.condition_axes():
        name = f"vs_{axis}.png"
        fig = measured_vs_predicted(comp, axis, figdir / name)
        del fig
        md += [
            f"### Measured and predicted against {CONDITION_LABELS[axis]}",
            "",
            f"![{axis}](figures/{name})",
            "",
        ]
    residuals(comp, figdir / "residuals.png")
    md += ["### Residuals", "", "![residuals](figures/residuals.png)", ""]
    if history is not None:
        h = _history_table(history)
        h.write_csv(directory / "history.csv")
        error_history(h, figdir / "error_history.png")
        overall = h.filter(pl.col("observable") == "overall").sort("step")
        md += [
            "## Watch the error fall",
            "",
            markdown_table(overall, ["step", "version", "model", "n", "dof", "chi2", "chi2_dof", "nrmse"]),
            "",
        ]
        md += ["![error history](figures/error_history.png)", ""]
    path = directory / "report.md"
    path.write_text("\n".join(md), encoding="utf-8")
    write_html(path)
    return path


def _inline(text: str) -> str:
    t = html.escape(text, quote=False)
    t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\[([^\]]+)\]\(([^)]+)\)", r'<a href="\2">\1</a>', t)


def markdown_html(md: str, base: Path, title: str = "pmill_rs report") -> str:
    """One self-contained HTML page from a report's Markdown (the subset the reports use:
    headings, paragraphs, lists, pipe tables, fenced code, **bold**, `code`, links and
    images), every image embedded as base64 PNG, so that the page can be mailed or archived
    alone."""
    out = [
        "<!doctype html>",
        '<html><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        "<style>body{font-family:sans-serif;max-width:70em;margin:2em auto;line-height:1.4}"
        "table{border-collapse:collapse;font-size:90%}td,th{border:1px solid #bbb;padding:2px 6px}"
        "img{max-width:100%}code{background:#f3f3f3}</style></head><body>",
    ]
    lines = md.splitlines()
    i = 0
    while i < len(lines):
        ln = lines[i]
        img = re.fullmatch(r"!\[([^\]]*)\]\(([^)]+)\)", ln.strip())
        if ln.startswith("```"):
            block = []
            i += 1
            while i < len(lines) and not lines[i].startswith("```"):
                block.append(lines[i])
                i += 1
            out.append("<pre>" + html.escape("\n".join(block)) + "</pre>")
        elif img:
            f = base / img.group(2)
            if f.is_file():
                data = base64.b64encode(f.read_bytes()).decode("ascii")
                out.append(
                    f'<p><img alt="{html.escape(img.group(1))}" src="data:image/png;base64,{data}"></p>'
                )
            else:
                out.append(f"<p>[missing figure {html.escape(img.group(2))}]</p>")
        elif ln.startswith("#"):
            level = len(ln) - len(ln.lstrip("#"))
            out.append(f"<h{level}>{_inline(ln[level:].strip())}</h{level}>")
        elif ln.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                cells = [c.strip() for c in lines[i].strip().strip("|").split("|")]
                if not all(re.fullmatch(r":?-{3,}:?", c) for c in cells):
                    rows.append(cells)
                i += 1
            i -= 1
            head, *body = rows or [[]]
            out.append("<table><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head) + "</tr>")
            out += ["<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in body]
            out.append("</table>")
        elif ln.startswith("- "):
            out.append("<ul>")
            while i < len(lines) and lines[i].startswith("- "):
                out.append(f"<li>{_inline(lines[i][2:])}</li>")
                i += 1
            i -= 1
            out.append("</ul>")
        elif ln.strip():
            out.append(f"<p>{_inline(ln)}</p>")
        i += 1
    out.append("</body></html>")
    return "\n".join(out)


def write_html(markdown_path: Path) -> Path:
    """Beside a report's ``NAME.md``, ``NAME.html``: the same page with its figures inside."""
    text = markdown_path.read_text(encoding="utf-8")
    first = next(
        (ln.lstrip("# ").strip() for ln in text.splitlines() if ln.startswith("#")), "pmill_rs report"
    )
    out = markdown_path.with_suffix(".html")
    out.write_text(markdown_html(text, markdown_path.parent, first), encoding="utf-8")
    return out
