"""What a finished study leaves behind: the Pareto front, the chosen set, its provenance.

* ``pareto.csv``: one row per feasible (collision-free) non-dominated trial: its number,
  time cost, discomfort, success rate and parameters;
* ``pareto.png``: every trial's two objectives, infeasible ones apart, the front joined, the
  chosen set marked;
* ``chosen-params.toml``: the chosen set as a parameter file (``--params``), headed by its
  provenance (suite, trials, seed, sampler, date) as comments.

The chosen set is the front's knee: among the feasible Pareto trials that reach at least
``MIN_SUCCESS_SHARE`` (90 %) of the goals the front's most successful trial reaches, the one
closest to the ideal point after scaling both objectives to [0, 1] over them (with a single
point, that point). The success floor keeps a set that is smooth because it stops in front
of every doorway from being chosen for its smoothness.
"""

from __future__ import annotations

import csv
import datetime as _dt
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w

from avoidance import ImpedanceParams
from avoidance.params import params_from_dict
from wallguard.files import write_atomic
from wallguard.tuning.study import CONSTRAINT_ATTR, completed


@dataclass(frozen=True, slots=True)
class TrialSummary:
    """One completed trial, as the results use it."""

    number: int
    time_cost_s: float
    discomfort: float
    collision_rate: float
    success_rate: float
    yield_enabled: bool
    params: Mapping[str, Any]

    @property
    def feasible(self) -> bool:
        return self.collision_rate <= 0.0


def summaries(study: Any) -> list[TrialSummary]:
    """Every completed trial of ``study``, in trial order."""
    out = []
    for t in completed(study):
        values = t.values
        out.append(
            TrialSummary(
                number=t.number,
                time_cost_s=float(values[0]),
                discomfort=float(values[1]),
                collision_rate=float(t.user_attrs.get(CONSTRAINT_ATTR, 1.0)),
                success_rate=float(t.user_attrs.get("success_rate", 0.0)),
                yield_enabled=bool(t.user_attrs.get("yield", False)),
                params=t.user_attrs.get("params", {}),
            )
        )
    return out


def pareto_front(trials: Sequence[TrialSummary]) -> list[TrialSummary]:
    """The feasible trials no other feasible trial dominates, by time cost."""
    feasible = [t for t in trials if t.feasible]
    front = []
    for t in feasible:
        dominated = any(
            (o.time_cost_s <= t.time_cost_s and o.discomfort <= t.discomfort)
            and (o.time_cost_s < t.time_cost_s or o.discomfort < t.discomfort)
            for o in feasible
        )
        if not dominated:
            front.append(t)
    return sorted(front, key=lambda t: (t.time_cost_s, t.discomfort, t.number))


#: the chosen set reaches at least this share of the goals of the front's most successful set
MIN_SUCCESS_SHARE = 0.9


def knee(
    front: Sequence[TrialSummary], min_success_share: float = MIN_SUCCESS_SHARE
) -> TrialSummary | None:
    """The front's point nearest the ideal after scaling each objective to [0, 1], among
    the points whose success rate is at least ``min_success_share`` times the front's best."""
    if not front:
        return None
    best = max(t.success_rate for t in front)
    front = [t for t in front if t.success_rate >= min_success_share * best]
    t_lo, t_hi = min(t.time_cost_s for t in front), max(t.time_cost_s for t in front)
    d_lo, d_hi = min(t.discomfort for t in front), max(t.discomfort for t in front)

    def scaled(value: float, lo: float, hi: float) -> float:
        return 0.0 if hi <= lo else (value - lo) / (hi - lo)

    return min(
        front,
        key=lambda t: (
            math.hypot(scaled(t.time_cost_s, t_lo, t_hi), scaled(t.discomfort, d_lo, d_hi)),
            t.number,
        ),
    )


PARETO_COLUMNS = (
    "trial",
    "time_cost_s",
    "discomfort_rms_jerk_mps3",
    "success_rate",
    "collision_rate",
    "yield",
    "layers",
    "params_toml",
)


def write_pareto_csv(path: Path, front: Sequence[TrialSummary]) -> None:
    text = io.StringIO(newline="")
    writer = csv.writer(text)
    writer.writerow(PARETO_COLUMNS)
    for t in front:
        writer.writerow(
            [
                t.number,
                f"{t.time_cost_s:.4f}",
                f"{t.discomfort:.4f}",
                f"{t.success_rate:.4f}",
                f"{t.collision_rate:.4f}",
                str(t.yield_enabled).lower(),
                len(t.params.get("layers", [])),
                tomli_w.dumps(dict(t.params)).replace("\n", "; "),
            ]
        )
    write_atomic(path, text.getvalue())


def write_pareto_plot(
    path: Path,
    trials: Sequence[TrialSummary],
    front: Sequence[TrialSummary],
    chosen: TrialSummary | None,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
    bad = [t for t in trials if not t.feasible]
    ok = [t for t in trials if t.feasible]
    if bad:
        ax.scatter(
            [t.time_cost_s for t in bad],
            [t.discomfort for t in bad],
            s=14,
            c="0.75",
            marker="x",
            label=f"with contact ({len(bad)})",
        )
    if ok:
        ax.scatter(
            [t.time_cost_s for t in ok],
            [t.discomfort for t in ok],
            s=16,
            c="tab:blue",
            alpha=0.6,
            label=f"no contact ({len(ok)})",
        )
    if front:
        ax.plot(
            [t.time_cost_s for t in front],
            [t.discomfort for t in front],
            "-o",
            c="tab:green",
            ms=5,
            label="Pareto front",
        )
    if chosen is not None:
        ax.scatter(
            [chosen.time_cost_s],
            [chosen.discomfort],
            s=160,
            marker="*",
            c="tab:red",
            zorder=5,
            label=f"chosen (trial {chosen.number})",
        )
    ax.set_xlabel("time cost, s (time to goal; time limit when not reached)")
    ax.set_ylabel("discomfort: RMS jerk outside emergencies, m/s³")
    ax.set_title("wallguard tune: trials on the training seeds")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    write_atomic(path, buffer.getvalue())


def provenance_header(provenance: Mapping[str, Any]) -> str:
    lines = [
        "# Chosen by `wallguard tune` (the Pareto front's knee: collision-free, time vs jerk,"
        f" among the sets reaching >= {MIN_SUCCESS_SHARE:.0%} of the best set's goals)."
    ]
    for key, value in provenance.items():
        lines.append(f"# {key}: {value}")
    return "\n".join(lines) + "\n"


def chosen_params(chosen: TrialSummary, name: str) -> ImpedanceParams:
    """The chosen trial's model, renamed (validated as a parameter file would be)."""
    data = dict(chosen.params)
    data["name"] = name
    return params_from_dict(data, where=f"trial {chosen.number}")


def write_params_file(path: Path, params: ImpedanceParams, provenance: Mapping[str, Any]) -> None:
    """A parameter file usable with ``--params``, its provenance as leading comments."""
    body = tomli_w.dumps(params.to_dict())
    write_atomic(path, provenance_header(provenance) + body)


def today() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d")


__all__ = [
    "PARETO_COLUMNS",
    "TrialSummary",
    "chosen_params",
    "knee",
    "pareto_front",
    "provenance_header",
    "summaries",
    "today",
    "write_params_file",
    "write_pareto_csv",
    "write_pareto_plot",
]
