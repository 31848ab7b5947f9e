"""What a finished evaluation writes: ``results.json``, ``episodes.csv``, ``results.md`` (the
measures with their 95 % intervals beside the paper's row) and top-down trajectory plots
(start, goal, path; the 360° checks marked; successes green, failures red)."""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np

from pano_dataset.atomic import atomic_write
from pano_policy.evaluation.harness import PHASE_CODES
from pano_policy.evaluation.metrics import MEASURES
from pano_policy.evaluation.paper import RESULTS as PAPER
from pano_policy.training.figures import _plt, _save

TABLE = ["success", "spl", "oor", "spl_expert", "oor_expert", "success_1m", "collision_rate",
         "timeout_rate", "steps"]
"""The measures of a results table, in its column order."""
PLOTTED = 12  # episodes drawn in the trajectory grid
NEAREST_BINS = (0.5, 1.0, 2.0)  # metres: bins of a goal's distance to the nearest training goal


def cell(entry: dict | None, digits: int = 3) -> str:
    """``0.912 [0.88, 0.94]``; a dash where nothing counts."""
    if not entry or entry.get("value") is None:
        return "—"
    v, lo, hi = entry["value"], entry["low"], entry["high"]
    d = 1 if abs(v) >= 10 else digits
    return f"{v:.{d}f} [{lo:.{d}f}, {hi:.{d}f}]"


def markdown_table(rows: list[tuple[str, dict]], env: str | None = None,
                   paper_variants: tuple[str, ...] = ()) -> str:
    """A Markdown table: a row per (label, summary), then the paper's rows for ``env`` (its
    SPL and OOR in the planner-path columns: the paper measured against its planner)."""
    head = "| | " + " | ".join(MEASURES[m].label for m in TABLE) + " |"
    lines = [head, "|---" * (len(TABLE) + 1) + "|"]
    for label, summary in rows:
        lines.append(f"| {label} | " + " | ".join(cell(summary.get(m)) for m in TABLE) + " |")
    for variant in paper_variants:
        if env in PAPER and variant in PAPER[env]:
            sr, spl, oor = PAPER[env][variant]
            paper = {"success": f"{sr:.4f}", "spl_expert": f"{spl:.4f}", "oor_expert": f"{oor:.3f}"}
            name = "LOC" if variant == "loc" else "no LOC"
            lines.append(f"| paper, Ours ({name}) | "
                         + " | ".join(paper.get(m, "") for m in TABLE) + " |")
    return "\n".join(lines) + "\n"


def by_nearest_goal(records: list) -> str:
    """Success by the goal's distance to the nearest training goal, as a Markdown table: how
    the agent does on goals near and far from those it was trained on."""
    edges = (0.0, *NEAREST_BINS, math.inf)
    lines = ["| nearest training goal | episodes | success |", "|---|---|---|"]
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        inside = [r.outcome for r in records if lo <= r.outcome.nearest_train_goal < hi]
        label = f"{lo:g}–{hi:g} m" if math.isfinite(hi) else f"≥ {lo:g} m"
        rate = f"{sum(o.success for o in inside) / len(inside):.3f}" if inside else "—"
        lines.append(f"| {label} | {len(inside)} | {rate} |")
    return "\n".join(lines) + "\n"


def final_approach(records: list) -> str:
    """The navigator's final approach (``--approach``) as a Markdown table: the episodes that
    drove, their drives, how they ended, and how far from the goal the last drive left the
    robot; empty when no episode drove."""
    code = PHASE_CODES["approach"]
    drove = [r for r in records if code in r.phases]
    if not drove:
        return ""
    drives = sum(len(re.findall(f"{code}+", r.phases)) for r in drove)
    after, crashed = [], 0
    for r in drove:
        last = r.phases.rindex(code)
        x, y = r.poses[last + 1][:2]  # the pose after the last drive's last action
        after.append(math.hypot(x - r.goal[0], y - r.goal[1]))
        crashed += r.outcome.collided and last == len(r.phases) - 1
    median, p90, worst = np.percentile(after, [50, 90, 100])
    return ("| final approach: episodes that drove | drives | of those episodes, successes | "
            "distance to the goal after the last drive (median / 90 % / max) | drives ended "
            "by a collision |\n|---|---|---|---|---|\n"
            f"| {len(drove)} of {len(records)} | {drives} | "
            f"{sum(r.outcome.success for r in drove)} | {median:.2f} / {p90:.2f} / {worst:.2f} m "
            f"| {crashed} |\n")


PHASE_TABLES = {"guard": "depth guard (--guard): episodes it turned in | turns",
                "unstick": "unstick drive (--unstick-drive): episodes it acted in | actions"}
"""The navigator's phases that a run's ``results.md`` tables, by the table's first columns."""


def phase_table(records: list, phase: str) -> str:
    """One of the navigator's own behaviours (``PHASE_TABLES``) as a Markdown table: the
    episodes where it acted, its actions, and how those episodes ended; empty when it never
    acted."""
    code = PHASE_CODES[phase]
    acted = [r for r in records if code in r.phases]
    if not acted:
        return ""
    return (f"| {PHASE_TABLES[phase]} | of those episodes, successes | collisions |\n"
            "|---|---|---|---|\n"
            f"| {len(acted)} of {len(records)} | {sum(r.phases.count(code) for r in acted)} "
            f"| {sum(r.outcome.success for r in acted)} "
            f"| {sum(r.outcome.collided for r in acted)} |\n")


def write_csv(path: Path, records: list) -> None:
    rows = [r.outcome.to_dict() for r in records]

    def write(tmp: str) -> None:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    atomic_write(path, write)


def write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: str) -> None:
        Path(tmp).write_text(text)
    atomic_write(path, write)


def _to_pixels(navmap, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map coordinates -> (column, row) of ``map_image`` (row 0 at the top)."""
    cols = (xy[:, 0] - navmap.origin[0]) / navmap.resolution
    rows = navmap.shape[0] - 1 - (xy[:, 1] - navmap.origin[1]) / navmap.resolution
    return cols, rows


def draw_episode(ax, navmap, record, background: np.ndarray) -> None:
    """One episode on the map: its path (green: success, red: failure), the start (circle),
    the goal (star, with its 0.5 m success circle), the 360° checks (blue rings)."""
    from pano_policy.evaluation.episodes import SUCCESS_RADIUS

    o = record.outcome
    poses = np.asarray(record.poses, dtype=np.float64)
    cols, rows = _to_pixels(navmap, poses[:, :2])
    ax.imshow(background, interpolation="nearest")
    colour = "#1a9850" if o.success else "#d73027"
    ax.plot(cols, rows, "-", color=colour, linewidth=1.2)
    ax.plot(cols[0], rows[0], "o", color="black", markersize=4)
    gc, gr = _to_pixels(navmap, np.array([record.goal[:2]]))
    ax.plot(gc, gr, "*", color="#fdae61", markersize=10, markeredgecolor="black")
    ax.add_patch(_plt().Circle((gc[0], gr[0]), SUCCESS_RADIUS / navmap.resolution,
                               fill=False, color="#fdae61", linewidth=0.8))
    starts = [i for i, (a, b) in enumerate(zip(" " + record.phases, record.phases, strict=False))
              if b == "c" and a != "c"]
    if starts:
        ax.plot(cols[starts], rows[starts], "o", markersize=7, markerfacecolor="none",
                markeredgecolor="#2c7bb6", markeredgewidth=1.2)
    why = "success" if o.success else ("collision" if o.collided else
                                       ("timeout" if o.timed_out else f"done {o.distance:.1f} m"))
    ax.set_title(f"ep {o.episode_id}: {why}, {o.steps} actions", fontsize=7)
    ax.set_xticks([])
    ax.set_yticks([])


def trajectory_plots(folder: Path, navmap, records: list, title: str) -> list[Path]:
    """``trajectories.png``: the first ``PLOTTED`` episodes, a panel each, cropped to the
    free space; returns the paths written."""
    from pano_dataset.read.show_env import map_image

    background = map_image(navmap)
    rows_free, cols_free = np.nonzero(navmap.free[::-1])
    pad = int(0.5 / navmap.resolution)
    box = (max(0, cols_free.min() - pad), cols_free.max() + pad,
           max(0, rows_free.min() - pad), rows_free.max() + pad)
    shown = sorted(records, key=lambda r: r.outcome.episode_id)[:PLOTTED]
    n = len(shown)
    ncols = min(4, n)
    nrows = math.ceil(n / ncols)
    plt = _plt()
    aspect = (box[3] - box[2]) / max(1, box[1] - box[0])
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 3.2 * nrows * aspect + 0.6),
                             squeeze=False)
    for ax in axes.flat[n:]:
        ax.axis("off")
    for ax, record in zip(axes.flat, shown, strict=False):
        draw_episode(ax, navmap, record, background)
        ax.set_xlim(box[0], box[1])
        ax.set_ylim(box[3], box[2])
    fig.suptitle(title + "  (green: success, red: failure; o start, * goal, blue rings: "
                 "360° checks)", fontsize=8)
    fig.tight_layout()
    return [_save(fig, folder / "trajectories.png")]


def write_report(folder: Path, result: dict, records: list, navmap) -> None:
    """Every file of a finished run; ``results.json`` last (it marks the run finished)."""
    records = sorted(records, key=lambda r: r.outcome.episode_id)
    write_csv(folder / "episodes.csv", records)
    label = f"{result['agent_tag']} ({len(records)} episodes)"
    variants = ("no-loc", "loc") if result["agent"] == "navigator" else ()
    text = (f"# {result['env']}: {result['agent_tag']}\n\n"
            f"Command: `{result['command']}`\n\n"
            f"Episodes: {result['episodes']['file']} ({result['episodes']['goals']} goals, "
            f"seed {result['episodes']['seed']}, step limit "
            f"{', '.join(map(str, result['episodes']['step_limit']))}); "
            f"95 % intervals bootstrapped by goal.\n\n"
            + markdown_table([(label, result["summary"])], result["env"], variants)
            + f"\n{result['throughput']['steps']:,} actions in "
              f"{result['throughput']['seconds']:.0f} s: "
              f"{result['throughput']['steps_per_s']:.0f} actions/s, "
              f"{result['throughput']['episodes_per_min']:.1f} episodes/min "
              f"({result['workers']} workers).\n\n"
            + by_nearest_goal(records)
            + "".join(f"\n{table}" for table in (final_approach(records),
                                                   *(phase_table(records, phase)
                                                     for phase in PHASE_TABLES))
                      if table)
            + "\n![trajectories](trajectories.png)\n")
    write_text(folder / "results.md", text)
    trajectory_plots(folder, navmap, records, f"{result['env']}: {result['agent_tag']}")
    write_text(folder / "results.json", json.dumps(result, indent=2, default=str))


def comparison_table(results: dict[str, dict[str, dict]]) -> str:
    """The paper's comparison table: per environment and navigator variant (``results``:
    env -> variant -> a ``results.json``), Success, SPL and OOR against the geodesic and the
    planner's path beside the paper's figures, then the average over the environments."""
    cols = ["success", "spl", "oor", "spl_expert", "oor_expert"]
    lines = ["| environment | model | " + " | ".join(MEASURES[m].label for m in cols)
             + " | paper Success | paper SPL | paper OOR |",
             "|---" * (len(cols) + 5) + "|"]
    means: dict[str, list[list[float]]] = {}
    for env, by_variant in results.items():
        for variant, result in by_variant.items():
            summary = result["summary"]
            paper = PAPER.get(env, {}).get(variant)
            ours = [cell(summary.get(m)) for m in cols]
            theirs = [f"{v:.4f}" if k < 2 else f"{v:.3f}" for k, v in enumerate(paper)
                      ] if paper else ["—"] * 3
            n = summary["success"]["n"]
            lines.append(f"| {env} ({n} ep.) | {variant} | " + " | ".join(ours + theirs) + " |")
            means.setdefault(variant, []).append(
                [summary[m]["value"] if summary[m]["value"] is not None else math.nan
                 for m in cols])
    if len(results) > 1:
        for variant, rows in means.items():
            avg = np.nanmean(np.array(rows), axis=0)
            paper = PAPER["average"].get(variant)
            theirs = [f"{v:.4f}" if k < 2 else f"{v:.3f}" for k, v in enumerate(paper)
                      ] if paper else ["—"] * 3
            lines.append(f"| **average** ({len(rows)} envs) | {variant} | "
                         + " | ".join(f"{v:.3f}" for v in avg) + " | " + " | ".join(theirs)
                         + " |")
    return "\n".join(lines) + "\n"


ABLATION_NOTE = ("The paper's ablation column headed \"SPL\" holds values over 1 (2.3 to 6.6), "
                 "so it is not SPL as the paper defines it (at most the success rate); the "
                 "paper does not say what it is. It is copied as printed, under its own "
                 "heading, and pano's SPL columns are SPL as defined.")


def ablation_table(results: dict[str, dict], accuracy: dict[str, float]) -> str:
    """The paper's ablation table: a row per policy variant (``results``: variant -> a
    ``results.json``) with the policy's action accuracy on its test split (``accuracy``:
    variant -> its ``metrics.json``'s), success, SPL, OOR, actions, timeouts and collisions
    beside the paper's row."""
    from pano_policy.evaluation.paper import ABLATION

    cols = ["success", "spl", "spl_expert", "oor_expert", "steps", "timeout_rate",
            "collision_rate"]
    lines = ["| model | policy accuracy (test) | " + " | ".join(MEASURES[m].label for m in cols)
             + " | paper Success | paper \"SPL\" column | paper actions | paper timeouts |",
             "|---" * (len(cols) + 6) + "|"]
    for variant, result in results.items():
        paper = ABLATION.get(variant)
        theirs = [f"{v:g}" for v in paper] if paper else ["—"] * 4
        acc = accuracy.get(variant)
        lines.append(f"| {variant} ({result['agent_tag']}) | "
                     + ("—" if acc is None else f"{acc:.3f}") + " | "
                     + " | ".join(cell(result["summary"].get(m)) for m in cols) + " | "
                     + " | ".join(theirs) + " |")
    return "\n".join(lines) + "\n\n" + ABLATION_NOTE + "\n"
