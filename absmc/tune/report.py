"""A tune's files: the gains file, study.png, summary.md and tune.json (docs/design.md §13.4)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from absmc.output import write_atomically, write_json, write_text
from absmc.tune.objective import PENALTY, PERCENTILE, W_CHATTER, TrialCost, score

#: The gains file's name in the output folder.
GAINS_FILE = "gains.toml"


def held_out_summary(costs: list[TrialCost]) -> dict:
    """The numbers summary.md and tune.json give of one gain set's held-out trials.

    The percentiles are over the trials that ran to their end (an infeasible one over a
    torque limit included: its J says how it tracked); ``infeasible`` counts the others too.
    """
    ok = [c for c in costs if math.isfinite(c.cost)]

    def pct(values, q):
        return float(np.percentile(values, q)) if values else None

    def top(values):
        return float(np.max(values)) if values else None

    return {"trials": len(costs), "infeasible": sum(not c.feasible for c in costs),
            "score": score(costs),
            "cost_p50": pct([c.cost for c in ok], 50),
            "cost_p90": pct([c.cost for c in ok], PERCENTILE),
            "error_p90": pct([c.error for c in ok], PERCENTILE),
            "chatter_p90": pct([c.chatter for c in ok], PERCENTILE),
            "rms_error_rad_max": top([c.rms_error_rad for c in ok]),
            "torque_variation_Nm_per_s_max": top([c.torque_variation_Nm_per_s for c in ok]),
            "max_abs_torque_Nm": top([c.max_abs_torque_Nm for c in ok]),
            "reasons": sorted({c.reason for c in costs if not c.feasible})}


def header_line(config) -> str:
    """The command that finds the gains, for the gains file's first line."""
    robot = Path(config.robot).name if "/" in config.robot else config.robot
    return (f"written by `absmc tune {robot} --controller {config.controller} --budget "
            f"{config.budget} --trials {config.trials} --seed {config.seed} --sampler "
            f"{config.sampler}`")


def _g(x) -> str:
    """A number of a table: 4 significant digits, or a dash."""
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.4g}"


def summary_markdown(result) -> str:
    """summary.md: the study, the tuned factors and the held-out comparison."""
    c, held = result.config, result.held_out
    rows = [("score (§13.2)", "score"), (f"J, {PERCENTILE:g}th percentile", "cost_p90"),
            ("J, median", "cost_p50"), (f"error term e, {PERCENTILE:g}th", "error_p90"),
            (f"chattering term c, {PERCENTILE:g}th", "chatter_p90"),
            ("steady RMS z1, worst [rad]", "rms_error_rad_max"),
            ("torque variation, worst [N·m/s]", "torque_variation_Nm_per_s_max"),
            ("max abs τ [N·m]", "max_abs_torque_Nm"), ("infeasible trials", "infeasible")]
    lines = [f"# absmc tune {c.robot} --controller {c.controller}", "",
             f"{c.budget} candidates × {c.trials} trials ({c.sampler}, seed {c.seed}, batches "
             f"of {c.batch}), {c.duration:g} s each: mass error ±{100 * c.mass_error:g} %, "
             f"payload 0–{c.payload_kg:g} kg, noise {c.q_noise_std:g} rad / {c.v_noise_std:g} "
             f"rad/s, delay {c.delay_steps} periods, the scaled paper disturbance.",
             f"Objective (docs/design.md §13.2): J = e + {W_CHATTER:g} c; score = the "
             f"{PERCENTILE:g}th percentile of J over the trials, ≥ {PENALTY:g} if infeasible.",
             "", f"Best candidate {result.best_candidate}: score {_g(result.best_score)} on "
             f"the tuning trials, default rule {_g(result.default_score)}.", "",
             "| gain | factor on the default rule | tuned value |", "|---|---|---|"]
    tuned = result.best_gains.to_dict()
    for name, factor in result.best_factors.items():
        value = tuned[name]
        shown = ", ".join(_g(v) for v in value) if isinstance(value, list) else _g(value)
        lines.append(f"| {name} | {factor:.4g} | {shown} |")
    lines += ["", f"## Held-out trials ({held['default']['trials']}, seeds {c.seed} + 10000 + i)",
              "", "| metric | default rule | tuned |", "|---|---|---|"]
    for label, key in rows:
        lines.append(f"| {label} | {_g(held['default'][key])} | {_g(held['tuned'][key])} |")
    for which in ("default", "tuned"):
        for reason in held[which]["reasons"]:
            lines.append(f"\n{which}: infeasible trial: {reason}")
    return "\n".join(lines) + "\n"


def study_figure(result, path: Path) -> Path:
    """study.png: best score against candidate number; tuned factors against the rule."""
    from absmc.figures import pyplot, save_figure

    plt = pyplot()
    scores = [result.candidates[k]["score"] for k in sorted(result.candidates)]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    ax1.plot(range(len(scores)), scores, ".", color="0.6", label="candidate")
    ax1.step(range(len(scores)), np.minimum.accumulate(scores), where="post", color="C0",
             label="best so far")
    ax1.axhline(result.default_score, color="C3", ls="--", lw=1, label="default rule")
    ax1.set_yscale("log")
    ax1.set_xlabel("candidate")
    ax1.set_ylabel("score (tuning trials)")
    ax1.legend(fontsize=8)
    names, factors = list(result.best_factors), np.array(list(result.best_factors.values()))
    # each bar from the rule (1) to the factor, on a log axis symmetric about 1
    ax2.bar(range(len(names)), factors - 1.0, bottom=1.0, color="C0")
    ax2.axhline(1.0, color="C3", ls="--", lw=1, label="default rule")
    ax2.set_yscale("log")
    reach = max(2.0, float(np.max(np.maximum(factors, 1.0 / factors))) * 1.2)
    ax2.set_ylim(1.0 / reach, reach)
    ax2.set_xticks(range(len(names)), names)
    ax2.set_ylabel("tuned gain / default rule's")
    ax2.legend(fontsize=8)
    fig.suptitle(f"absmc tune {result.config.controller}: {len(scores)} candidates × "
                 f"{result.config.trials} trials")
    return save_figure(fig, path)


def write_files(out: Path, robot, result) -> dict[str, Path]:
    """The gains file, study.png, summary.md and tune.json in folder ``out``."""
    from absmc.gains_file import write_gains_file

    paths = {GAINS_FILE: write_gains_file(out / GAINS_FILE, robot,
                                          {result.config.controller: result.best_gains},
                                          header=header_line(result.config))}
    paths["study.png"] = write_atomically(out / "study.png",
                                          lambda p: study_figure(result, p))
    paths["summary.md"] = write_text(out / "summary.md", summary_markdown(result))
    paths["tune.json"] = write_json(out / "tune.json", result.to_dict())
    return paths
