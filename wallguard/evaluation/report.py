"""``report.md``: the comparison table, the per-family table, the issue's claims checked,
and every failure with the scene file that reruns it alone."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from wallguard.evaluation.metrics import aggregate


def _pct(value: float, lo: float, hi: float) -> str:
    return f"{100 * value:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


def _num(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.{digits}f}"


def _mean_ci(entry: dict[str, Any], name: str, digits: int = 2) -> str:
    mean, lo, hi = entry[name], entry[f"{name}_lo"], entry[f"{name}_hi"]
    if not math.isfinite(mean):
        return "–"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return _num(mean, digits)
    return f"{mean:.{digits}f} ± {(hi - lo) / 2:.{digits}f}"


def comparison_table(rows: Sequence[dict[str, Any]], by: Sequence[str]) -> list[str]:
    """Markdown lines: one row per group of ``by``."""
    head = [
        *by,
        "n",
        "success",
        "collision (moving)",
        "hit at rest",
        "timeout",
        "min clearance m",
        "time to goal s",
        "BARN",
        "peak accel m/s²",
        "RMS jerk m/s³",
        "intervention",
        "unintended m",
        "emergencies",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in aggregate(rows, by=by):
        cells = [str(e[k]) for k in by] + [
            str(e["n"]),
            _pct(e["success"], e["success_lo"], e["success_hi"]),
            _pct(e["collision"], e["collision_lo"], e["collision_hi"]),
            str(round(e["collision_at_rest"] * e["n"])),
            str(round(e["timeout"] * e["n"])),
            _mean_ci(e, "min_clearance_m"),
            _mean_ci(e, "time_to_goal_s", 1),
            _num(e["barn_score"], 3),
            _mean_ci(e, "peak_accel_mps2", 1),
            _mean_ci(e, "rms_jerk_mps3", 1),
            _num(e["intervention"]),
            _num(e["unintended_motion_m"]),
            _num(e["emergency_events"], 1),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def claims(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The issue's acceptance figures, measured on ``rows``."""
    out = []
    wg = [r for r in rows if r["controller"] == "wallguard"]
    if wg:
        moving = [r for r in wg if r["collision"]]
        at_rest = [r for r in wg if r["collision_at_rest"]]
        out.append(
            f"- `wallguard`: {len(moving)} of {len(wg)} runs touched something while moving; "
            f"{len(at_rest)} were touched at rest by a walker (counted apart)."
        )
        for operator in ("path", "noisy", "straight"):
            base = {
                r["scenario"]
                for r in rows
                if r["controller"] == "none" and r["operator"] == operator and r["success"]
            }
            if not base:
                continue
            ours = {
                r["scenario"]
                for r in wg
                if r["operator"] == operator and r["success"] and r["scenario"] in base
            }
            out.append(
                f"- goals that `none` reaches without contact with the `{operator}` operator: "
                f"{len(base)}; `wallguard` reaches {len(ours)} of them ({100 * len(ours) / len(base):.0f} %)."
            )
    noisy_none = [r for r in rows if r["controller"] == "none" and r["operator"] == "noisy"]
    if noisy_none:
        hits = sum(bool(r["collision"]) for r in noisy_none)
        out.append(
            f"- `none` with the `noisy` operator collides in {hits} of {len(noisy_none)} runs."
        )
    return out


def failures(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Markdown lines: every run that did not succeed, with its scene file."""
    failed = [r for r in rows if not r["success"]]
    if not failed:
        return ["Every run succeeded."]
    lines = [
        "| scenario | controller | operator | what | min clearance m | rerun alone |",
        "|---|---|---|---|---|---|",
    ]
    for r in failed:
        if r["collision"]:
            what = f"contact with {r['contact_obstacle']} at {r['time_s']:.1f} s"
        elif r["collision_at_rest"]:
            what = f"hit at rest by {r['contact_obstacle']} at {r['time_s']:.1f} s"
        else:
            what = f"timeout ({r['time_s']:.0f} s)"
        lines.append(
            f"| {r['scenario']} | {r['controller']} | {r['operator']} | {what} | "
            f"{_num(r['min_clearance_m'])} | `wallguard sim {r['scene_file']} --out DIR` |"
        )
    return lines


def render_report(
    rows: Sequence[dict[str, Any]],
    *,
    suite: str,
    split: str,
    command: str,
    plots: Sequence[str] = (),
    elapsed_s: float | None = None,
) -> str:
    """The whole ``report.md``."""
    scenarios = len({r["scenario"] for r in rows})
    lines = [
        f"# Evaluation: suite `{suite}`, split `{split}`",
        "",
        f"Made by `{command}`" + (f" in {elapsed_s:.0f} s." if elapsed_s is not None else "."),
        f"{len(rows)} runs: {scenarios} scenarios x controllers x operators.",
        "Rates with 95 % Wilson intervals; means ± the half-width of their 95 % Student-t interval.",
        "Comfort peaks leave out 0.5 s either side of an emergency. `hit at rest`: a walker",
        "walked into the robot at rest (counted apart from collisions).",
        "",
        "## The issue's figures",
        "",
        *claims(rows),
        "",
        "## Controllers side by side",
        "",
        *comparison_table(rows, ("controller", "operator")),
        "",
        "## Per family",
        "",
        *comparison_table(rows, ("family", "controller", "operator")),
        "",
    ]
    if plots:
        lines += ["## Plots", ""] + [f"![{p}]({p})" for p in plots] + [""]
    lines += ["## What failed, and where", "", *failures(rows), ""]
    return "\n".join(lines)


__all__ = ["claims", "comparison_table", "failures", "render_report"]
