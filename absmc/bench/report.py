"""The bench's report: leaderboard.md, heatmap.png, pareto.png, boxplots.png, summary.json.

Everything is computed by :mod:`absmc.bench.stats` (docs/design.md §14.3) from the rows
alone, seeded, so the same rows give the same bytes; :func:`write_report` writes each
file atomically (absmc.output) into a folder the caller made (the bench's run folder).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from absmc.bench.stats import (
    A_BETTER,
    ALPHA,
    B_BETTER,
    NO_DIFFERENCE,
    Interval,
    bench_stats,
    typed_row,
)
from absmc.controllers import controller_label

#: The paper's method, whose wins and losses the leaderboard states.
PAPER_METHOD = "ndo_absmc"
#: The files :func:`write_report` writes.
REPORT_FILES = ("leaderboard.md", "heatmap.png", "pareto.png", "boxplots.png", "summary.json")
#: Columns of a figure's grid of panels, one panel per scenario.
PANEL_COLUMNS = 3


def write_report(out: Path, rows: list[dict], grid=None) -> dict[str, Path]:
    """Write the bench's report from its rows into the folder ``out``.

    Args:
        out: An existing folder (the bench's run folder); each file is written atomically.
        rows: One dict per trial (absmc.bench.rows' fields; rows.csv read back is fine).
        grid: The bench's grid, or None. Used, where it has them, for its attributes
            ``controllers``, ``robots``, ``plants`` and ``scenarios`` (the order of the
            tables; names or objects with a ``name``) and ``to_dict()`` (summary.json).

    Returns:
        {file name: path} of :data:`REPORT_FILES`.

    Raises:
        ValueError: No rows, two rows of one trial, or a row without a cell key.
        OutputError: A file cannot be written.
    """
    from absmc.figures import write_figures
    from absmc.output import write_json, write_text

    if not rows:
        raise ValueError("the bench has no rows to report")
    out = Path(out)
    rows = [typed_row(r) for r in rows]
    stats = bench_stats(rows, grid_order(grid))
    paths = {"leaderboard.md": write_text(out / "leaderboard.md", leaderboard(stats))}
    paths.update(write_figures({
        "heatmap.png": (out / "heatmap.png", lambda p: heatmap_figure(stats, p)),
        "pareto.png": (out / "pareto.png", lambda p: pareto_figure(stats, p)),
        "boxplots.png": (out / "boxplots.png", lambda p: boxplot_figure(rows, stats, p)),
    }))
    paths["summary.json"] = write_json(out / "summary.json", summary(stats, grid))
    return {name: paths[name] for name in REPORT_FILES}


def grid_order(grid) -> dict[str, list[str]]:
    """The grid's orders of controllers, robots, plants and scenarios, as far as it has them."""
    order = {}
    for key in ("controllers", "robots", "plants", "scenarios"):
        values = getattr(grid, key, None)
        if values:
            order[key] = [v if isinstance(v, str) else str(getattr(v, "name", v))
                          for v in values]
    return order


# --- numbers as text ---------------------------------------------------------------------


def number(x: float | None, digits: int = 3) -> str:
    """``x`` in ``digits`` significant digits; ∞ for +inf, — for NaN or None."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    return f"{x:.{digits}g}"


def p_value(p: float) -> str:
    """A p-value: two significant digits, "< 1e-4" below that, — when there is none."""
    if math.isnan(p):
        return "—"
    return "< 1e-4" if p < 1e-4 else f"{p:.2g}"


def with_interval(iv: Interval) -> str:
    """"median [low, high]", or the median and why there is no interval."""
    if iv.n == 0:
        return "—"
    if iv.note == "bootstrap":
        return f"{number(iv.median)} [{number(iv.low)}, {number(iv.high)}]"
    if iv.note == "all values equal":
        return f"{number(iv.median)} (all equal)"
    return f"{number(iv.median)} (n = {iv.n}, no interval)"


def count(n: int, thing: str) -> str:
    """"1 trial", "2 trials": ``n`` and ``thing``, plural but for 1."""
    return f"{n} {thing}" if n == 1 else f"{n} {thing}s"


def names(controllers: list[str]) -> str:
    """Controller names for a sentence: "a, b and c" (their short names, in code)."""
    shown = [f"`{c}`" for c in controllers]
    return shown[0] if len(shown) == 1 else ", ".join(shown[:-1]) + " and " + shown[-1]


# --- leaderboard.md ----------------------------------------------------------------------


def leaderboard(stats: dict) -> str:
    """leaderboard.md's text.

    How to read it, a sentence per scenario on the paper's method, then per scenario the
    ranking, the pairwise matrix and the pairs.
    """
    o = stats["orders"]
    failed = sum(c["failed"] for c in stats["cells"])
    lines = [
        "# absmc bench: leaderboard", "",
        f"{count(stats['trials'], 'trial')}: {count(len(o['controllers']), 'controller')} × "
        f"{count(len(o['robots']), 'robot')} ({', '.join(o['robots'])}) × "
        f"{count(len(o['plants']), 'plant')} ({', '.join(o['plants'])}) × "
        f"{count(len(o['scenarios']), 'scenario')}; {failed} failed (diverged or faulted).",
        "",
        "How to read it (docs/design.md §14.3): per scenario, *A beats B* only where the "
        "paired Wilcoxon signed-rank test on cost J over the units (robot, plant, seed) both "
        f"ran rejects at α = {ALPHA} after Holm's correction over the scenario's pairs; a "
        "failed trial (diverged or faulted) counts as worse than any completed one. `#` is "
        "1 + the number of controllers shown to beat it: equal `#` claim no difference, and "
        "only the *beats* column and the pairs claim one. Medians are over the completed "
        "trials, with 95 % percentile-bootstrap intervals.", "",
        f"## Where the paper's method, {controller_label(PAPER_METHOD)} (`{PAPER_METHOD}`), "
        "wins and where it does not", "",
    ]
    lines += [f"- {sentence}" for sentence in paper_sentences(stats)]
    for name in o["scenarios"]:
        lines += ["", *scenario_section(stats["scenarios"][name])]
    return "\n".join(lines) + "\n"


def paper_sentences(stats: dict) -> list[str]:
    """One sentence per scenario: whom the paper's method was shown to beat, to lose to."""
    out = []
    for name, ranking in stats["scenarios"].items():
        entry = next((e for e in ranking["entries"] if e["controller"] == PAPER_METHOD), None)
        if entry is None:
            out.append(f"`{name}`: `{PAPER_METHOD}` did not run.")
            continue
        others = [e["controller"] for e in ranking["entries"] if e is not entry]
        beats, lost = entry["beats"], entry["beaten_by"]
        same = [c for c in others if c not in beats and c not in lost]
        parts = []
        if beats:
            parts.append(f"beats {names(beats)}")
        if lost:
            parts.append(f"**is beaten by** {names(lost)}")
        if same:
            parts.append(f"shows no difference from {names(same)}")
        verdict = ("mixed" if beats and lost else "wins" if beats else "loses" if lost
                   else "no difference shown" if others else "alone")
        text = "; ".join(parts) if parts else "has no other controller to compare with"
        note = "" if ranking["reachable"] else (
            f" (too few paired units, {ranking['units']}, for any difference to be shown)")
        if entry["failed"]:
            note += f"; it failed in {entry['failed']} of its {entry['trials']} trials"
        out.append(f"`{name}` ({verdict}): it {text}{note}.")
    return out


def scenario_section(ranking: dict) -> list[str]:
    """One scenario's ranking table, its pairwise matrix and the pairs in a details block."""
    m = len(ranking["pairs"])
    lines = [f"## Scenario `{ranking['scenario']}`", "",
             f"{count(ranking['units'], 'paired unit')} (robot × plant × seed), "
             f"{count(m, 'pair')} tested."]
    if not ranking["reachable"]:
        lines.append(f"With so few units no two-sided signed-rank p-value reaches α / {m} = "
                     f"{ALPHA / m:.2g}: no difference can be shown here.")
    lines += ["", "| # | controller | median J, completed trials [95 % CI] | "
              "median RMS error [rad] | median TV of τ [N·m/s] | diverged | faulted | beats |",
              "|---|---|---|---|---|---|---|---|"]
    for e in ranking["entries"]:
        mets = e["metrics"]
        lines.append(
            f"| {e['rank']} | {controller_label(e['controller'])} (`{e['controller']}`) | "
            f"{with_interval(mets['cost_J'])} | {number(mets['rms_error_rad'].median)} | "
            f"{number(mets['torque_variation_Nm_per_s'].median)} | "
            f"{e['diverged']}/{e['trials']} | {e['faulted']}/{e['trials']} | "
            f"{', '.join(f'`{c}`' for c in e['beats']) or '—'} |")
    if not m:
        return lines
    return lines + ["", *pair_matrix(ranking), "", *pair_table(ranking)]


def pair_matrix(ranking: dict) -> list[str]:
    """The verdicts as a matrix: row's ▲ = the row beats the column, ▼ = it loses, · = none."""
    order = [e["controller"] for e in ranking["entries"]]
    verdict = {}
    for p in ranking["pairs"]:
        if p["winner"] is not None:
            loser = p["b"] if p["winner"] == p["a"] else p["a"]
            verdict[p["winner"], loser], verdict[loser, p["winner"]] = "▲", "▼"
    index = {c: i + 1 for i, c in enumerate(order)}
    lines = ["Shown differences (row against column; ▲ the row beats it, ▼ it beats the "
             "row, · none shown; columns numbered as the rows):", "",
             "| | " + " | ".join(str(index[c]) for c in order) + " |",
             "|---|" + "---|" * len(order)]
    for a in order:
        cells = ["" if a == b else verdict.get((a, b), "·") for b in order]
        lines.append(f"| {index[a]} `{a}` | " + " | ".join(cells) + " |")
    return lines


_VERDICT_TEXT = {A_BETTER: "{a} better", B_BETTER: "{b} better",
                 NO_DIFFERENCE: "no difference shown"}


def pair_table(ranking: dict) -> list[str]:
    """Every pair: common units, median J_A − J_B, p, Holm's p̃, the verdict."""
    lines = ["<details><summary>Every pair (Wilcoxon signed-rank, Holm over "
             f"{len(ranking['pairs'])})</summary>", "",
             "| A | B | units | median J_A − J_B | p | p (Holm) | verdict |",
             "|---|---|---|---|---|---|---|"]
    for p in ranking["pairs"]:
        text = _VERDICT_TEXT.get(p["verdict"], "not compared (no common unit)")
        lines.append(f"| `{p['a']}` | `{p['b']}` | {p['units']} | "
                     f"{number(p['median_difference'])} | {p_value(p['p'])} | "
                     f"{p_value(p['p_holm'])} | {text.format(a=p['a'], b=p['b'])} |")
    return lines + ["", "</details>"]


# --- summary.json ------------------------------------------------------------------------


def json_safe(obj):
    """``obj`` for JSON: Intervals as dicts, tuples as lists, ±inf as "inf"/"-inf", NaN None."""
    if isinstance(obj, Interval):
        return json_safe(obj.to_dict())
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf") if math.isinf(x) else x
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def summary(stats: dict, grid=None) -> dict:
    """summary.json: the method's constants, the grid (if it has ``to_dict``) and the numbers."""
    from absmc.bench import stats as method

    doc = {"format": 1,
           "method": {"confidence": method.CONFIDENCE, "alpha": method.ALPHA,
                      "bootstrap": {"method": "percentile", "statistic": "median",
                                    "resamples": method.BOOTSTRAP_RESAMPLES,
                                    "seed": "BOOTSTRAP_SEED + crc32(cell names, metric)",
                                    "min_n": method.MIN_BOOTSTRAP_N},
                      "test": "paired Wilcoxon signed-rank, two-sided, zeros dropped, "
                              f"exact null up to {method.EXACT_MAX_UNITS} units (ties too)",
                      "correction": "Holm over the pairs of a scenario",
                      "failed_trial": "diverged, faulted or cost_J not finite: ranks worst",
                      "score": "median ranking cost / the best's per (robot, plant, scenario)"}}
    to_dict = getattr(grid, "to_dict", None)
    if callable(to_dict):
        doc["grid"] = to_dict()
    doc.update(orders=stats["orders"], trials=stats["trials"], cells=stats["cells"],
               scenarios=stats["scenarios"], scores=stats["scores"])
    return json_safe(doc)


# --- figures -----------------------------------------------------------------------------


def panel_grid(plt, count: int, width: float, height: float, columns: int = PANEL_COLUMNS):
    """A figure with ``count`` panels of width × height [in] in rows of ``columns``."""
    cols = max(1, min(count, columns))
    rows = -(-count // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(width * cols, height * rows), squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[count:]:
        ax.set_visible(False)
    return fig, flat[:count]


def heatmap_figure(stats: dict, path: Path) -> Path:
    """Controllers × (robot, plant, scenario): the normalised score, annotated (1 = best)."""
    from matplotlib.colors import LogNorm

    from absmc.figures import pyplot, save_figure

    plt = pyplot()
    controllers, groups = stats["orders"]["controllers"], stats["scores"]
    score = np.array([[g["scores"].get(c, math.nan) for g in groups] for c in controllers],
                     dtype=float)
    finite = score[np.isfinite(score)]
    top = max(10.0, float(finite.max())) if finite.size else 10.0
    fig, ax = plt.subplots(figsize=(max(7.0, 2.5 + 0.45 * len(groups)),
                                    1.8 + 0.38 * len(controllers)))
    cmap = plt.get_cmap("RdYlGn_r").with_extremes(bad="lightgrey", over="dimgrey")
    shown = np.where(score == math.inf, 10 * top, score)  # failed: above the scale
    ax.imshow(np.ma.masked_invalid(shown), cmap=cmap, norm=LogNorm(1.0, top), aspect="auto")
    for (i, j), s in np.ndenumerate(score):
        text = "fail" if s == math.inf else "—" if math.isnan(s) else f"{s:.2g}"
        ax.text(j, i, text, ha="center", va="center", fontsize=6,
                color="white" if s == math.inf else "black")
    ax.set_yticks(range(len(controllers)), [controller_label(c) for c in controllers],
                  fontsize=7)
    ax.set_xticks(range(len(groups)), [f"{g['scenario']} · {g['robot']} · {g['plant']}"
                                       for g in groups], rotation=90, fontsize=7)
    ax.set_title("Median cost J over the seeds / the best controller's (1 = best)\n"
                 "fail: the median trial failed; —: all failed there, or not run", fontsize=8)
    return save_figure(fig, path)


def pareto_front(points: list[tuple[float, float, str]]) -> list[tuple[float, float, str]]:
    """The non-dominated points (x, y, name), sorted by x; smaller is better in both.

    A point is dominated when another is at least as good in both and better in one.
    """
    front = [p for p in points
             if not any(q[0] <= p[0] and q[1] <= p[1] and (q[0] < p[0] or q[1] < p[1])
                        for q in points)]
    return sorted(front)


def _error_bar(iv: Interval) -> np.ndarray:
    """[[below], [above]] the median, matplotlib's error bar of one point; 0 without one."""
    if not (math.isfinite(iv.low) and math.isfinite(iv.high)):
        return np.zeros((2, 1))
    return np.array([[max(0.0, iv.median - iv.low)], [max(0.0, iv.high - iv.median)]])


def pareto_figure(stats: dict, path: Path) -> Path:
    """Per scenario: median RMS error against median TV of τ, 95 % intervals, the front."""
    from absmc.figures import colour, pyplot

    plt = pyplot()
    scenarios = stats["orders"]["scenarios"]
    fig, axes = panel_grid(plt, len(scenarios), 5.0, 4.2)
    for ax, name in zip(axes, scenarios, strict=True):
        points = []
        for e in stats["scenarios"][name]["entries"]:
            tv, rms = e["metrics"]["torque_variation_Nm_per_s"], e["metrics"]["rms_error_rad"]
            if not (tv.median > 0 and rms.median > 0):  # nothing completed, or off a log axis
                continue
            c = e["controller"]
            ax.errorbar([tv.median], [rms.median], xerr=_error_bar(tv),
                        yerr=_error_bar(rms), fmt="o", color=colour(c), ms=5,
                        capsize=2, lw=0.8, label=controller_label(c))
            points.append((tv.median, rms.median, c))
        front = pareto_front(points)
        if front:
            ax.step([p[0] for p in front], [p[1] for p in front], "k--", lw=0.8,
                    where="post", zorder=0)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"{name} (dashed: the Pareto front, {len(front)} controllers)", fontsize=9)
        ax.set_xlabel("median TV of τ [N·m/s]")
        ax.set_ylabel("median steady RMS error [rad]")
    handles = {}
    for ax in axes:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, h)
    if handles:
        fig.legend(handles.values(), handles.keys(), loc="lower center", fontsize=7,
                   ncol=min(5, len(handles)), bbox_to_anchor=(0.5, 0.0))
    fig.suptitle("Error against chattering, pooled over robots, plants and seeds "
                 "(medians of completed trials, 95 % bootstrap intervals; lower left is better)",
                 fontsize=9)
    return save_with_legend_below(fig, path, len(handles))


def save_with_legend_below(fig, path: Path, entries: int) -> Path:
    """Lay out, write as PNG and close a figure, leaving room for its legend below.

    ``entries`` legend entries, 5 a row. absmc.figures.save_figure would lay the panels
    out over the whole figure, under the legend.
    """
    import matplotlib.pyplot as plt

    bottom = 0.03 + 0.03 * -(-entries // 5) if entries else 0.0
    fig.tight_layout(rect=(0, bottom, 1, 0.96))
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
    return path


def boxplot_figure(rows: list[dict], stats: dict, path: Path) -> Path:
    """Per scenario: box plots of each controller's completed cost J (log), failures below."""
    from absmc.bench.stats import failed
    from absmc.figures import colour, pyplot, save_figure

    plt = pyplot()
    controllers, scenarios = stats["orders"]["controllers"], stats["orders"]["scenarios"]
    fig, axes = panel_grid(plt, len(scenarios), 0.4 * len(controllers) + 1.5, 4.0,
                           columns=2 if len(controllers) > 6 else PANEL_COLUMNS)
    for ax, name in zip(axes, scenarios, strict=True):
        mine = [r for r in rows if r["scenario"] == name]
        ticks = []
        for i, c in enumerate(controllers, start=1):
            trials = [r for r in mine if r["controller"] == c]
            costs = [r["cost_J"] for r in trials if not failed(r) and r["cost_J"] > 0]
            if costs:
                box = ax.boxplot([costs], positions=[i], widths=0.6, patch_artist=True,
                                 medianprops={"color": "black"})
                box["boxes"][0].set_facecolor(colour(c))
                box["boxes"][0].set_alpha(0.65)  # the black median shows on a dark colour
            lost = sum(failed(r) for r in trials)
            ticks.append(f"{c}\n({lost} failed)" if lost else c)
        ax.set_xticks(range(1, len(controllers) + 1), ticks, rotation=90, fontsize=7)
        ax.set_xlim(0.4, len(controllers) + 0.6)
        ax.set_yscale("log")
        ax.set_ylabel("cost J (completed trials)")
        ax.set_title(name, fontsize=9)
    fig.suptitle("Per-trial cost J per controller and scenario (robots, plants, seeds pooled)",
                 fontsize=9)
    return save_figure(fig, path)
