"""Parameters of the multi-layered non-contact impedance model.

Layers i = 1..I are virtual circles of radius q_1 > q_2 > ... > q_I > 0 around the robot,
each with diagonal (per-axis x, y) inertia M_i [kg], damping B_i [N s/m] and stiffness
K_i [N/m] (eq. 4). The robot has M_e, B_e, K_e (eq. 7); eq. 8 keeps only B_e.

Parameter file (TOML)::

    name = "paper-exp2"
    layering = "exclusive"        # paper eq. 4: only the layer with q_{i+1} < |X_r| <= q_i acts
                                  # "cumulative": every layer with |X_r| <= q_i acts
    damping = "both"              # paper: B_i dX' acts approaching and receding; "approach": only approaching
    max_penetration_rate = 2.0    # |dX'| saturation, m/s

    [robot]                       # eq. 7; scalars mean the same value on both axes
    mass = 0.0                    # M_e, kg
    damping = 2.0                 # B_e, N s/m (the paper gives none; see the README)
    stiffness = 0.0               # K_e, N/m

    [[layers]]                    # outermost first
    radius = 0.6                  # q_1, m
    mass = [0.21, 0.21]           # M_1, kg
    damping = [0.8, 0.8]          # B_1, N s/m
    stiffness = [1.0, 1.0]        # K_1, N/m
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from avoidance.errors import ParameterError
from interfaces.toml_files import read_toml
from interfaces.validation import check_number

PRESETS_DIR = Path(__file__).resolve().parent / "presets"

Layering = Literal["exclusive", "cumulative"]
DampingMode = Literal["both", "approach"]
Axes = tuple[float, float]

#: The default robot damping B_e, N s/m (see the README's "Choosing B_e").
DEFAULT_ROBOT_DAMPING = 2.0


@dataclass(frozen=True, slots=True)
class Range:
    """A physical range for one parameter: [low, high] in ``unit`` (low excluded if asked)."""

    low: float
    high: float
    unit: str
    low_open: bool = False


#: The physical range of every impedance parameter (docs/safety.md gives the reasons).
#: Values outside are refused when a file is loaded or a dataclass is built: at the top end
#: they silently switch avoidance off (M, K_e, B_e huge) or cannot be integrated (K), at the
#: bottom they divide by nothing (B_e).
RANGES: dict[str, Range] = {
    "Layer.radius": Range(0.0, 10.0, "m", low_open=True),
    "Layer.mass": Range(0.0, 200.0, "kg"),
    "Layer.damping": Range(0.0, 1.0e4, "N s/m"),
    "Layer.stiffness": Range(0.0, 1.0e5, "N/m"),
    "RobotImpedance.mass": Range(0.0, 200.0, "kg"),
    "RobotImpedance.damping": Range(0.05, 100.0, "N s/m"),
    "RobotImpedance.stiffness": Range(0.0, 1000.0, "N/m"),
    "ImpedanceParams.max_penetration_rate": Range(0.0, 10.0, "m/s", low_open=True),
}

#: The stiffest band the integrator accepts, 1/s: K / (B + B_e) at most this. The spring is
#: explicit within a step of at least 0.2 ms (:func:`avoidance.stable_substep`'s floor), and
#: h K / (B + B_e) <= 1 keeps it monotone there (it diverges at 2).
MAX_STIFFNESS_RATE = 5000.0
#: The slowest the robot's correction may respond, seconds: M_e / B_e at most this.
MAX_ROBOT_TIME_CONSTANT = 10.0


def _scalar(where: str, name: str, value: Any) -> float:
    """A finite number in the physical range of ``name``."""
    r = RANGES[name]
    return check_number(
        f"{where}.{name.split('.')[1]} ({r.unit})",
        value,
        low=r.low,
        high=r.high,
        low_open=r.low_open,
        error=ParameterError,
    )


def _axes(where: str, name: str, value: Any) -> Axes:
    """Normalise a scalar or a pair to a (x, y) tuple of floats in the range of ``name``."""
    label = f"{where}.{name.split('.')[1]}"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        pair: tuple[Any, ...] = (value, value)
    elif isinstance(value, (list, tuple)):
        pair = tuple(value)
    else:
        message = f"{label} must be a number or a pair [x, y], got {value!r}"
        raise ParameterError(message)
    if len(pair) != 2:
        message = f"{label} must have 2 elements (x, y axes), got {len(pair)}: {value!r}"
        raise ParameterError(message)
    r = RANGES[name]
    out = [
        check_number(
            f"{label}[{axis}] ({r.unit})",
            v,
            low=r.low,
            high=r.high,
            low_open=r.low_open,
            error=ParameterError,
        )
        for axis, v in zip("xy", pair)
    ]
    return (out[0], out[1])


@dataclass(frozen=True, slots=True)
class Layer:
    """One virtual wall: radius q_i [m] and diagonal M_i [kg], B_i [N s/m], K_i [N/m]."""

    radius: float
    mass: Axes = (0.0, 0.0)
    damping: Axes = (0.0, 0.0)
    stiffness: Axes = (0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _scalar("Layer", "Layer.radius", self.radius))
        object.__setattr__(self, "mass", _axes("Layer", "Layer.mass", self.mass))
        object.__setattr__(self, "damping", _axes("Layer", "Layer.damping", self.damping))
        object.__setattr__(self, "stiffness", _axes("Layer", "Layer.stiffness", self.stiffness))


@dataclass(frozen=True, slots=True)
class RobotImpedance:
    """The robot's M_e [kg], B_e [N s/m] and K_e [N/m] of eq. 7 (diagonal, per axis).

    B_e must be positive: eq. 9 divides by it; M_e / B_e (the time the correction takes to
    respond) is at most :data:`MAX_ROBOT_TIME_CONSTANT`.
    """

    mass: Axes = (0.0, 0.0)
    damping: Axes = (DEFAULT_ROBOT_DAMPING, DEFAULT_ROBOT_DAMPING)
    stiffness: Axes = (0.0, 0.0)

    def __post_init__(self) -> None:
        w = "RobotImpedance"
        object.__setattr__(self, "mass", _axes(w, "RobotImpedance.mass", self.mass))
        object.__setattr__(self, "damping", _axes(w, "RobotImpedance.damping", self.damping))
        object.__setattr__(self, "stiffness", _axes(w, "RobotImpedance.stiffness", self.stiffness))
        for m, b in zip(self.mass, self.damping):
            if m / b > MAX_ROBOT_TIME_CONSTANT:
                message = (
                    f"RobotImpedance: M_e / B_e = {m!r} / {b!r} = {m / b:.3g} s; the correction "
                    f"would take longer than {MAX_ROBOT_TIME_CONSTANT:g} s to act (avoidance "
                    "effectively off): lower the mass or raise the damping"
                )
                raise ParameterError(message)


@dataclass(frozen=True, slots=True)
class ImpedanceParams:
    """The whole model: layers (outermost first), the robot's impedance, and the choices
    the paper leaves open.

    Attributes:
        layers: q_1 > q_2 > ... > q_I > 0.
        robot: M_e, B_e, K_e.
        layering: "exclusive" (paper eq. 4) or "cumulative" (outer layers keep acting).
        damping_mode: "both" (paper) or "approach" (damping only while the obstacle closes in).
        max_penetration_rate: saturation of the radial rate |dX'| used in the damping term, m/s.
        name: preset name or file stem.
    """

    layers: tuple[Layer, ...]
    robot: RobotImpedance = field(default_factory=RobotImpedance)
    layering: Layering = "exclusive"
    damping_mode: DampingMode = "both"
    max_penetration_rate: float = 2.0
    name: str = ""

    def __post_init__(self) -> None:
        layers = tuple(self.layers)
        object.__setattr__(self, "layers", layers)
        if not layers:
            message = "ImpedanceParams.layers must hold at least one Layer"
            raise ParameterError(message)
        for k, layer in enumerate(layers):
            if not isinstance(layer, Layer):
                message = f"ImpedanceParams.layers[{k}] must be a Layer, got {layer!r}"
                raise ParameterError(message)
        for k in range(1, len(layers)):
            if not layers[k].radius < layers[k - 1].radius:
                message = (
                    "ImpedanceParams.layers: radii must be strictly decreasing "
                    f"(q_1 > q_2 > ...), but q_{k} = {layers[k - 1].radius} and "
                    f"q_{k + 1} = {layers[k].radius}"
                )
                raise ParameterError(message)
        if self.layering not in ("exclusive", "cumulative"):
            message = f"ImpedanceParams.layering must be 'exclusive' or 'cumulative', got {self.layering!r}"
            raise ParameterError(message)
        if self.damping_mode not in ("both", "approach"):
            message = f"ImpedanceParams.damping_mode must be 'both' or 'approach', got {self.damping_mode!r}"
            raise ParameterError(message)
        rate = _scalar(
            "ImpedanceParams", "ImpedanceParams.max_penetration_rate", self.max_penetration_rate
        )
        object.__setattr__(self, "max_penetration_rate", rate)
        self._check_stiffness_rates()

    def _check_stiffness_rates(self) -> None:
        """Every band's K / (B + B_e) within :data:`MAX_STIFFNESS_RATE` (integrable)."""
        b_e = min(self.robot.damping)
        for i in range(len(self.layers)):
            acting = (
                self.layers[: i + 1] if self.layering == "cumulative" else self.layers[i : i + 1]
            )
            k = sum(max(layer.stiffness) for layer in acting)
            b = sum(min(layer.damping) for layer in acting)
            if k / (b + b_e) > MAX_STIFFNESS_RATE:
                message = (
                    f"ImpedanceParams.layers[{i}] (q = {self.layers[i].radius:g} m): "
                    f"K / (B + B_e) = {k:g} / {b + b_e:g} = {k / (b + b_e):.4g} 1/s exceeds "
                    f"{MAX_STIFFNESS_RATE:g} 1/s: the wall is too stiff for its damping to be "
                    "integrated (lower K or raise B or B_e)"
                )
                raise ParameterError(message)

    @property
    def radii(self) -> tuple[float, ...]:
        """(q_1, ..., q_I) metres."""
        return tuple(layer.radius for layer in self.layers)

    def with_robot_damping(self, b_e: float) -> ImpedanceParams:
        """A copy with B_e = ``b_e`` on both axes."""
        return replace(self, robot=replace(self.robot, damping=(b_e, b_e)))

    def to_dict(self) -> dict[str, Any]:
        """The parameter file's structure (round-trips through :func:`params_from_dict`)."""
        return {
            "name": self.name,
            "layering": self.layering,
            "damping": self.damping_mode,
            "max_penetration_rate": self.max_penetration_rate,
            "robot": {
                "mass": list(self.robot.mass),
                "damping": list(self.robot.damping),
                "stiffness": list(self.robot.stiffness),
            },
            "layers": [
                {
                    "radius": layer.radius,
                    "mass": list(layer.mass),
                    "damping": list(layer.damping),
                    "stiffness": list(layer.stiffness),
                }
                for layer in self.layers
            ],
        }


_TOP = {"name", "layering", "damping", "max_penetration_rate", "robot", "layers"}
_LAYER = {"radius", "mass", "damping", "stiffness"}


def params_from_dict(data: dict[str, Any], where: str = "params") -> ImpedanceParams:
    """Validate the parameter file structure; ``where`` names the source in errors."""
    unknown = set(data) - _TOP
    if unknown:
        message = (
            f"{where}: unknown field(s) {sorted(unknown)!r}; expected some of {sorted(_TOP)!r}"
        )
        raise ParameterError(message)
    raw_layers = data.get("layers")
    if not isinstance(raw_layers, list) or not raw_layers:
        message = f"{where}: 'layers' must be a non-empty array of tables ([[layers]]), got {raw_layers!r}"
        raise ParameterError(message)
    layers = []
    for k, table in enumerate(raw_layers):
        w = f"{where} layers[{k}]"
        if not isinstance(table, dict):
            message = f"{w}: must be a table, got {table!r}"
            raise ParameterError(message)
        extra = set(table) - _LAYER
        if extra:
            message = (
                f"{w}: unknown field(s) {sorted(extra)!r}; expected some of {sorted(_LAYER)!r}"
            )
            raise ParameterError(message)
        if "radius" not in table:
            message = f"{w}: missing field 'radius' (metres)"
            raise ParameterError(message)
        try:
            layers.append(
                Layer(
                    radius=table["radius"],
                    mass=table.get("mass", 0.0),
                    damping=table.get("damping", 0.0),
                    stiffness=table.get("stiffness", 0.0),
                )
            )
        except ParameterError as exc:
            message = f"{w}: {exc}"
            raise ParameterError(message) from exc
    robot_table = data.get("robot", {})
    if not isinstance(robot_table, dict):
        message = f"{where}: [robot] must be a table, got {robot_table!r}"
        raise ParameterError(message)
    extra = set(robot_table) - {"mass", "damping", "stiffness"}
    if extra:
        message = f"{where} [robot]: unknown field(s) {sorted(extra)!r}; expected mass, damping, stiffness"
        raise ParameterError(message)
    try:
        robot = RobotImpedance(
            mass=robot_table.get("mass", 0.0),
            damping=robot_table.get("damping", DEFAULT_ROBOT_DAMPING),
            stiffness=robot_table.get("stiffness", 0.0),
        )
        name = data.get("name", "")
        if not isinstance(name, str):
            message = f"field 'name' must be a string, got {name!r}"
            raise ParameterError(message)
        return ImpedanceParams(
            layers=tuple(layers),
            robot=robot,
            layering=data.get("layering", "exclusive"),
            damping_mode=data.get("damping", "both"),
            max_penetration_rate=data.get("max_penetration_rate", 2.0),
            name=name,
        )
    except ParameterError as exc:
        if str(exc).startswith(where):
            raise
        message = f"{where}: {exc}"
        raise ParameterError(message) from exc


def load_params(path: str | Path) -> ImpedanceParams:
    """Read a parameter TOML file."""
    p = Path(path)
    if not p.is_file():
        message = f"parameter file not found: {str(p)!r}"
        raise FileNotFoundError(message)
    data = read_toml(p, ParameterError)
    params = params_from_dict(data, where=str(p))
    return params if params.name else replace(params, name=p.stem)


def preset_names() -> list[str]:
    """The shipped presets (``paper-exp1``, ``paper-exp2``, ...)."""
    return sorted(p.stem for p in PRESETS_DIR.glob("*.toml"))


def preset(name: str) -> ImpedanceParams:
    """A shipped parameter preset by name."""
    path = PRESETS_DIR / f"{name}.toml"
    if not path.is_file():
        message = f"no parameter preset named {name!r}; presets: {preset_names()}"
        raise ParameterError(message)
    return load_params(path)


def resolve_params(spec: str | Path) -> ImpedanceParams:
    """A preset name or a parameter file path."""
    text = str(spec)
    if text in preset_names():
        return preset(text)
    path = Path(text)
    if path.suffix == ".toml" or path.exists():
        return load_params(path)
    message = f"{text!r} is neither a parameter preset ({preset_names()}) nor a .toml file"
    raise ParameterError(message)
