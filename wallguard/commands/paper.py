"""``wallguard paper exp1|exp2|be-sweep``: the paper's simulation experiments."""

from __future__ import annotations

import argparse
import json
from typing import Any

from wallguard.arguments import MAX_B_E, as_text, number, number_list, output_folder


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "paper",
        help="reproduce the paper's simulation experiments (Figs. 3 and 4)",
        description=(
            "exp1: random obstacles, start (0,0), target (5,0), 0.6 m/s. exp2: a straight line at "
            "0.2 m/s towards an obstacle on the path. Writes the simulation outputs, fig3_path.png "
            "and fig4_timeseries.png, and checks the paper's claims (exit status 1 if one fails). "
            "be-sweep: both experiments over a range of B_e values."
        ),
    )
    parser.add_argument("experiment", choices=("exp1", "exp2", "be-sweep"))
    parser.add_argument("--out", required=True, type=output_folder, help="output folder")
    parser.add_argument(
        "--be",
        type=number(0.0, MAX_B_E, low_open=True, unit="N s/m"),
        help="robot damping B_e [N s/m] (default: the preset's)",
    )
    parser.add_argument("--robot", choices=("pointmass", "diffdrive"), default="pointmass")
    parser.add_argument(
        "--values",
        default="0.5,1,1.5,2,3,4,6",
        type=as_text(number_list(0.0, MAX_B_E, low_open=True, max_items=100)),
        help="be-sweep: comma-separated B_e values, each > 0 and <= 1000 N s/m",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from wallguard.paper import claims, experiment, sweep_robot_damping
    from wallguard.plots import plot_paths, plot_time_series
    from wallguard.sim import write_outputs

    if args.experiment == "be-sweep":
        try:
            values = [float(v) for v in args.values.split(",") if v.strip()]
        except ValueError as exc:
            print(f"wallguard paper: error: --values must be numbers separated by commas: {exc}")
            return 2
        rows = sweep_robot_damping(values, args.out / "be_sweep.csv")
        keys = list(rows[0])
        print("| " + " | ".join(keys) + " |")
        print("|" + "---|" * len(keys))
        for row in rows:
            print("| " + " | ".join(str(row[k]) for k in keys) + " |")
        print(f"wrote {args.out / 'be_sweep.csv'}")
        return 0
    scene, params, result = experiment(args.experiment, args.be, args.robot)
    write_outputs(result, args.out)
    label = f"paper {args.experiment} (B_e = {params.robot.damping[0]} N s/m, {args.robot})"
    plot_paths(
        scene, params, result.trajectory, args.out / "fig3_path.png", title=f"Fig. 3 like: {label}"
    )
    plot_time_series(
        result.trajectory, args.out / "fig4_timeseries.png", title=f"Fig. 4 like: {label}"
    )
    print(json.dumps(result.summary, indent=2))
    ok = True
    for claim in claims(args.experiment, result):
        print(f"[{'holds' if claim.holds else 'FAILS'}] {claim.text}: {claim.detail}")
        ok = ok and claim.holds
    print(
        f"wrote {args.out}/{{trajectory.csv,summary.json,params.json,fig3_path.png,fig4_timeseries.png}}"
    )
    return 0 if ok else 1
