"""Hypothesis strategies shared by the safety tests of ``avoidance`` and of the loop."""

from __future__ import annotations

import math

from hypothesis import strategies as st

from avoidance import ImpedanceParams, Layer, RobotImpedance
from avoidance.params import MAX_STIFFNESS_RATE, RANGES


def log_uniform(low: float, high: float) -> st.SearchStrategy[float]:
    """Floats in [low, high], uniform in their logarithm."""
    return st.floats(math.log(low), math.log(high)).map(lambda x: min(max(math.exp(x), low), high))


@st.composite
def any_valid_params(draw: st.DrawFn) -> ImpedanceParams:
    """Any parameter set inside the physical ranges (avoidance.params.RANGES), including the
    ones that made the model alone crash into things: soft walls, huge inertia, tiny or huge
    B_e."""
    n = draw(st.integers(1, 3))
    radii = sorted(
        draw(st.lists(st.floats(0.2, 2.0), min_size=n, max_size=n, unique=True)), reverse=True
    )
    radii = [r for k, r in enumerate(radii) if k == 0 or radii[k - 1] - r > 0.01]
    b_e = draw(log_uniform(RANGES["RobotImpedance.damping"].low, 100.0))
    layers = []
    for r in radii:
        k = draw(st.one_of(st.just(0.0), log_uniform(0.01, 1e4)))
        # damping enough for the integrator: K / (B + B_e) <= the rate the ranges allow
        b_min = max(0.0, k / MAX_STIFFNESS_RATE - b_e) * 1.001
        b = draw(st.floats(b_min, max(b_min, 1e3)))
        m = draw(st.one_of(st.just(0.0), log_uniform(0.01, 200.0)))
        layers.append(Layer(radius=r, mass=m, damping=b, stiffness=k))
    m_e = draw(st.one_of(st.just(0.0), st.floats(0.0, min(200.0, 10.0 * b_e))))
    k_e = draw(st.one_of(st.just(0.0), st.floats(0.0, 1000.0)))
    return ImpedanceParams(
        layers=tuple(layers),
        robot=RobotImpedance(mass=m_e, damping=b_e, stiffness=k_e),
        layering=draw(st.sampled_from(["exclusive", "cumulative"])),
        damping_mode=draw(st.sampled_from(["both", "approach"])),
    )
