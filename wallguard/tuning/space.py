"""The search space of ``wallguard tune``: what a trial may choose, and the model it makes.

A trial picks the number of layers I (1-3), the outer wall's radius q_1 and each inner
wall as a fraction of the one outside it, every layer's M_i, B_i, K_i (log-uniform, the
same on both axes), the robot's B_e and M_e, and whether the safety layer's ``yield``
option is on. Every choice is turned into a valid :class:`avoidance.ImpedanceParams`:
a wall too stiff for its damping to be integrated (K / (B + B_e) above
``avoidance.params.MAX_STIFFNESS_RATE``) has its K lowered to the largest integrable one,
and the innermost wall never comes closer than :attr:`SearchSpace.min_inner_radius`.

Optuna's define-by-run interface (``trial.suggest_*``) is used through a small protocol so
that the space can be sampled without a study too (tests, ``--dry-run``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from avoidance import ImpedanceParams
from avoidance.params import MAX_STIFFNESS_RATE, Layer, RobotImpedance
from interfaces.validation import check_number


class Suggester(Protocol):
    """The part of ``optuna.Trial`` the space uses."""

    def suggest_int(self, name: str, low: int, high: int) -> int: ...

    def suggest_float(self, name: str, low: float, high: float, *, log: bool = False) -> float: ...

    def suggest_categorical(self, name: str, choices: Any) -> Any: ...


@dataclass(frozen=True, slots=True)
class SearchSpace:
    """Bounds of the search, SI units (radii in metres from the reference circle).

    Attributes:
        max_layers: I is chosen in 1..max_layers.
        outer_radius: (low, high) of q_1, m.
        inner_fraction: (low, high) of q_{i+1} / q_i.
        min_inner_radius: the innermost wall's smallest radius, m.
        mass, damping, stiffness: (low, high) of M_i [kg], B_i [N s/m], K_i [N/m], log-uniform.
        robot_damping: (low, high) of B_e [N s/m], log-uniform.
        robot_mass: (low, high) of M_e [kg] (uniform: 0 is the paper's).
        search_yield: whether ``yield`` is searched (else it stays off).
    """

    max_layers: int = 3
    outer_radius: tuple[float, float] = (0.4, 1.2)
    inner_fraction: tuple[float, float] = (0.45, 0.9)
    min_inner_radius: float = 0.25
    mass: tuple[float, float] = (0.05, 20.0)
    damping: tuple[float, float] = (0.1, 40.0)
    stiffness: tuple[float, float] = (0.5, 2000.0)
    robot_damping: tuple[float, float] = (0.5, 12.0)
    robot_mass: tuple[float, float] = (0.0, 2.0)
    search_yield: bool = True

    def __post_init__(self) -> None:
        if not 1 <= self.max_layers <= 5:
            message = f"SearchSpace.max_layers must be 1..5, got {self.max_layers!r}"
            raise ValueError(message)
        for name in (
            "outer_radius",
            "inner_fraction",
            "mass",
            "damping",
            "stiffness",
            "robot_damping",
            "robot_mass",
        ):
            low, high = getattr(self, name)
            check_number(f"SearchSpace.{name}[0]", low, low=0.0)
            check_number(f"SearchSpace.{name}[1]", high, low=low, low_open=True)
        check_number("SearchSpace.min_inner_radius", self.min_inner_radius, low=0.0, low_open=True)
        if self.min_inner_radius >= self.outer_radius[0]:
            message = (
                f"SearchSpace.min_inner_radius ({self.min_inner_radius} m) must be below the "
                f"smallest outer radius ({self.outer_radius[0]} m)"
            )
            raise ValueError(message)


@dataclass(frozen=True, slots=True)
class Candidate:
    """One trial's choice: the impedance model and the safety layer's yield option."""

    params: ImpedanceParams
    yield_enabled: bool


def suggest(
    trial: Suggester, space: SearchSpace | None = None, *, name: str = "tuned"
) -> Candidate:
    """Ask ``trial`` for every choice of ``space`` (default bounds when None) and build the
    :class:`Candidate`."""
    space = space if space is not None else SearchSpace()
    n_layers = trial.suggest_int("layers", 1, space.max_layers)
    b_e = trial.suggest_float("B_e", *space.robot_damping, log=True)
    m_e = trial.suggest_float("M_e", *space.robot_mass)
    radius = trial.suggest_float("q_1", *space.outer_radius)
    layers: list[Layer] = []
    for i in range(n_layers):
        if i > 0:
            fraction = trial.suggest_float(f"q_{i + 1}_fraction", *space.inner_fraction)
            radius = max(radius * fraction, space.min_inner_radius + 0.01 * (n_layers - i))
            radius = min(radius, layers[-1].radius - 0.01)
        mass = trial.suggest_float(f"M_{i + 1}", *space.mass, log=True)
        damping = trial.suggest_float(f"B_{i + 1}", *space.damping, log=True)
        stiffness = trial.suggest_float(f"K_{i + 1}", *space.stiffness, log=True)
        # the integrator's bound on K / (B + B_e): lower K rather than refuse the trial
        stiffness = min(stiffness, 0.95 * MAX_STIFFNESS_RATE * (damping + b_e))
        layers.append(
            Layer(
                radius=radius,
                mass=(mass, mass),
                damping=(damping, damping),
                stiffness=(stiffness, stiffness),
            )
        )
    if m_e / b_e > 9.0:
        m_e = 9.0 * b_e
    yield_enabled = (
        bool(trial.suggest_categorical("yield", [False, True])) if space.search_yield else False
    )
    params = ImpedanceParams(
        layers=tuple(layers),
        robot=RobotImpedance(mass=(m_e, m_e), damping=(b_e, b_e), stiffness=(0.0, 0.0)),
        name=name,
    )
    return Candidate(params=params, yield_enabled=yield_enabled)


__all__ = ["Candidate", "SearchSpace", "Suggester", "suggest"]
