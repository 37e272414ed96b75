"""Scenario configuration: pydantic v2 models read from and written to TOML.

A scenario fixes everything a run needs: the fleet (initial states and
formation offsets), the topology, the leader path, the guidance/observer gains,
the trigger and quantizer parameters, the integration step, the duration, the
seed, every algorithm switch of ``algorithm.md`` and the radio links.

Invalid input raises :class:`ScenarioError` whose message names the field and
the violated constraint, one line per problem; the CLI turns it into exit code 2
before any process starts. Every section derives from ``_Strict``: unknown keys
are refused, numbers must be numbers (no ``"0.01"``, no ``true``), floats must be
finite (no ``nan``/``inf``), and duration, number of steps and number of vessels
have upper bounds (``limits.*`` in :mod:`usvfleet.config.defaults`). Files must
be UTF-8 text (binary files are refused) and not nested deeper than TOML for a
scenario ever needs.
"""

from __future__ import annotations

import functools
import importlib.resources
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import tomli_w
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from usvfleet.agents import graph
from usvfleet.agents.strategy import STRATEGIES, STRATEGY_NAMES
from usvfleet.agents.trigger import tau_min_bound
from usvfleet.config import defaults as D
from usvfleet.config.faults import FaultsConfig
from usvfleet.errors import InvalidInputError
from usvfleet.netem.config import NetworkConfig

PositiveFloat = Annotated[float, Field(gt=0)]


def _list_as_tuple(value: Any) -> Any:
    """TOML has arrays only: accept a list where a fixed-length tuple is meant (strict mode wants a tuple)."""
    return tuple(value) if isinstance(value, list) else value


Vec2 = Annotated[tuple[float, float], BeforeValidator(_list_as_tuple)]
Edge = Annotated[tuple[int, int], BeforeValidator(_list_as_tuple)]
# finite and bounded scalars of the fields added for the dynamic model, the environment and the leader paths
FiniteCoord = Annotated[float, Field(ge=-1e6, le=1e6, allow_inf_nan=False)]
Angle = Annotated[float, Field(ge=-100.0, le=100.0, allow_inf_nan=False)]


class ScenarioError(InvalidInputError):
    """An invalid scenario; the message names the field and the constraint."""


class _Strict(BaseModel):
    """Base of every scenario section: unknown keys, strings for numbers and NaN/inf are refused.

    ``strict=True`` keeps pydantic from coercing (``"0.01"`` or ``true`` for a
    number); an integer is still a valid float. ``allow_inf_nan=False`` refuses
    NaN and +-inf in every float field. Fixed-length pairs are typed ``Vec2`` /
    ``Edge``, which take the lists TOML produces.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class VesselConfig(_Strict):
    """One follower vessel: its initial state, its slot and its trigger parameters."""

    id: Annotated[int, Field(ge=1, description="vessel id, 1..N")]
    position_m: Vec2 = Field(description="initial earth-frame position [x, y] (m)")
    heading_rad: float = Field(0.0, description="initial heading psi (rad)")
    surge_mps: float = Field(0.0, description="initial surge velocity u (m/s)")
    sway_mps: float = Field(D.get("actuators.sway_mps"), description="constant sway velocity v (m/s)")
    offset_m: Vec2 = Field(description="formation offset eta_id from the leader (m)")
    delta: PositiveFloat | None = Field(None, description="trigger threshold delta_i (default trigger.delta)")
    tau_min_s: PositiveFloat | None = Field(None, description="lower bound of inter-event times (s); default: the Zeno-freedom bound")
    tau_max_s: PositiveFloat | None = Field(None, description="upper bound of inter-event times (s); default trigger.tau_max_s")


class TopologyConfig(_Strict):
    """Undirected communication/sensing graph among followers plus leader links."""

    edges: list[Edge] = Field(description="undirected follower edges [i, j]")
    leader_links: list[int] = Field(description="vessels with a_i0 = 1 (they see the leader)")


class LeaderConfig(_Strict):
    """Virtual leader path eta0(t)."""

    path: Literal["sine", "line", "circle", "waypoints"] = "sine"
    speed_mps: PositiveFloat = D.get("leader.speed_mps")
    amplitude_m: float = D.get("leader.amplitude_m")
    rate_radps: float = D.get("leader.rate_radps")
    radius_m: PositiveFloat = D.get("leader.radius_m")
    heading_rad: float = 0.0
    start_m: Vec2 = (0.0, 0.0)
    # --- circles in both directions and waypoint paths (issue 13)
    direction: Literal["left", "right"] = Field(
        "left", description="circle: turning left (counter-clockwise, the default) or right (clockwise)")
    waypoints_m: list[Annotated[tuple[FiniteCoord, FiniteCoord], BeforeValidator(_list_as_tuple)]] = Field(
        default_factory=list, max_length=D.get("leader.waypoints_max"),
        description="waypoints: earth-frame points [x, y] (m) visited in order at speed_mps")

    @model_validator(mode="after")
    def _check_waypoints(self) -> "LeaderConfig":
        pts = self.waypoints_m
        if self.path == "waypoints":
            if len(pts) < 2:
                raise ValueError("waypoints_m: path = \"waypoints\" needs at least 2 points")
            for k in range(len(pts) - 1):
                if pts[k] == pts[k + 1]:
                    raise ValueError(f"waypoints_m[{k + 1}]: must differ from the point before it ({list(pts[k])})")
        elif pts:
            raise ValueError(f"waypoints_m: only for path = \"waypoints\" (path is {self.path!r})")
        return self


class GuidanceConfig(_Strict):
    """Guidance law (23) and extended state observer (22) gains."""

    gain: Annotated[tuple[PositiveFloat, PositiveFloat], BeforeValidator(_list_as_tuple)] = D.get("guidance.gain")
    beta: PositiveFloat = D.get("guidance.beta")
    delta0_m: PositiveFloat = D.get("guidance.delta0_m")
    eso_p1: PositiveFloat = D.get("guidance.eso_p1")
    eso_p2: PositiveFloat = D.get("guidance.eso_p2")


class ActuatorConfig(_Strict):
    surge_max_mps: PositiveFloat = D.get("actuators.surge_max_mps")
    yaw_rate_max_radps: PositiveFloat = D.get("actuators.yaw_rate_max_radps")


class TriggerConfig(_Strict):
    """Self-trigger parameters; graph constants are computed when omitted."""

    omega: PositiveFloat = D.get("trigger.omega")
    delta: PositiveFloat = D.get("trigger.delta")
    tau_max_s: PositiveFloat = D.get("trigger.tau_max_s")
    g0_m: PositiveFloat | None = Field(None, description="G0 of Assumption 3; default from the initial disagreement")
    m_bound: PositiveFloat | None = Field(None, description="M >= max{u*, v*, r*}; default the max")
    gamma: PositiveFloat | None = Field(None, description="gamma <= lambda2(L); default lambda2(L)")
    gamma_inf: PositiveFloat | None = Field(None, description="Gamma_inf; default computed from L and omega")


class QuantizerConfig(_Strict):
    v0_mps: PositiveFloat = D.get("quantizer.v0_mps")
    levels: Annotated[int, Field(ge=1, le=65535)] = D.get("quantizer.levels")

    @field_validator("levels")
    @classmethod
    def _odd(cls, p: int) -> int:
        if p % 2 != 1:
            raise ValueError(f"must be odd (P = 2*P0 + 1), got {p}")
        return p


class SwitchesConfig(_Strict):
    """Algorithm switches: the fixed variant first, the literal paper second."""

    phi: Literal["correct", "paper"] = "correct"
    hold: Literal["predict", "hold"] = "predict"
    rotation: Literal["eso", "lumped", "paper"] = "eso"
    quantize: Literal["before", "after"] = "before"
    # ablations of the ESO's estimate in the law: "feedforward" uses the known drift of the received velocities
    # instead (agents/vessel.py known_drift), "none" drops it altogether (no feed-forward either)
    observer: Literal["eso", "feedforward", "none"] = "eso"
    # "none": the paper (the vessel settles Delta0 behind its slot); "velocity": the reference moved Delta0
    # ahead along the formation's velocity (agents/vessel.py VesselAgent.lead_shift), for a large Delta0
    lead: Literal["none", "velocity"] = "none"


class SensingConfig(_Strict):
    noise_std_m: Annotated[float, Field(ge=0)] = Field(0.0, description="std of additive relative-position noise (m)")


class CommunicationConfig(_Strict):
    """Communication strategy (only the radio differs; law and observer are shared)."""

    strategy: Literal[STRATEGY_NAMES] = "self-triggered"  # type: ignore[valid-type]  # usvfleet.agents.strategy
    period_s: PositiveFloat = Field(0.1, description="transmission period of the periodic strategies (s)")
    repeat_s: Annotated[float, Field(gt=0, le=60, allow_inf_nan=False)] = Field(
        D.get("communication.repeat_s"),
        description="self-triggered-lt: the leader repeats an unchanged index after this long (s)")
    coding: Literal["index", "change"] = Field(
        "index", description="message coding of the index strategies: the index pair, or index changes "
                             "(1, 3 or 10 bits for P = 31; usvfleet/agents/quantizer.py)")


# --------------------------------------------------------------------------
# Vessel model and environment (issue 13): [plant], [environment]


class PlantConfig(_Strict):
    """The vessel model the plant integrates."""

    model: Literal["kinematic", "otter"] = Field(
        "kinematic", description="kinematic: the paper's eq. (2); otter: 3-DOF manoeuvring model of the 2 m Otter USV")
    payload_kg: Annotated[float, Field(ge=0, le=45, allow_inf_nan=False)] = Field(
        D.get("plant.otter_payload_kg"), description="otter: payload mass (kg; the Otter carries 0-45 kg)")
    substeps: Annotated[int, Field(ge=1, le=100)] = Field(
        D.get("plant.substeps"), description="otter: RK4 sub-steps per plant step")
    onboard_velocity: Literal["ground", "water"] = Field(
        "ground", description="on-board velocities over ground (Doppler log) or through the water (speed log)")


class CurrentConfig(_Strict):
    """Uniform ocean current, speed + variation sin(2 pi t / period) towards direction_rad."""

    speed_mps: Annotated[float, Field(ge=0, le=5, allow_inf_nan=False)] = 0.0
    direction_rad: Angle = Field(0.0, description="direction the current flows towards (rad from +x)")
    variation_mps: Annotated[float, Field(ge=0, le=5, allow_inf_nan=False)] = Field(
        0.0, description="amplitude of the tidal variation of the speed (m/s)")
    period_s: Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)] = Field(
        D.get("environment.current_period_s"), description="period of the variation (s)")


class WindConfig(_Strict):
    """Mean wind and first-order Gauss-Markov gusts (otter model only)."""

    mean_speed_mps: Annotated[float, Field(ge=0, le=40, allow_inf_nan=False)] = 0.0
    direction_rad: Angle = Field(0.0, description="direction the wind blows towards (rad from +x)")
    gust_std_mps: Annotated[float, Field(ge=0, le=20, allow_inf_nan=False)] = Field(
        0.0, description="stationary standard deviation of the gust (m/s)")
    gust_time_s: Annotated[float, Field(gt=0, le=1e4, allow_inf_nan=False)] = Field(
        D.get("environment.gust_time_s"), description="correlation time of the gust (s)")


class EnvironmentConfig(_Strict):
    current: CurrentConfig = CurrentConfig()
    wind: WindConfig = WindConfig()


class Scenario(_Strict):
    """A complete, validated run description."""

    name: str = "custom"
    description: str = ""
    seed: Annotated[int, Field(ge=0)] = D.get("seed")
    duration_s: Annotated[float, Field(gt=0, le=D.get("limits.max_duration_s"))] = D.get("time.duration_s")
    dt_s: Annotated[float, Field(gt=0, le=0.1)] = D.get("time.dt_s")
    leader: LeaderConfig = LeaderConfig()
    vessels: Annotated[list[VesselConfig], Field(max_length=D.get("limits.max_vessels"))]
    topology: TopologyConfig
    guidance: GuidanceConfig = GuidanceConfig()
    actuators: ActuatorConfig = ActuatorConfig()
    trigger: TriggerConfig = TriggerConfig()
    quantizer: QuantizerConfig = QuantizerConfig()
    switches: SwitchesConfig = SwitchesConfig()
    sensing: SensingConfig = SensingConfig()
    communication: CommunicationConfig = CommunicationConfig()
    network: NetworkConfig = NetworkConfig()
    plant: PlantConfig = PlantConfig()
    environment: EnvironmentConfig = EnvironmentConfig()
    faults: FaultsConfig = FaultsConfig()

    @model_validator(mode="after")
    def _check_combinations(self) -> "Scenario":
        c = self.communication
        if c.coding == "change" and STRATEGIES[c.strategy].raw:
            raise ValueError(f"communication.coding: \"change\" codes quantizer indices; strategy "
                             f"{c.strategy!r} sends raw float64 (use coding = \"index\")")
        w = self.environment.wind
        if self.plant.model == "kinematic" and (w.mean_speed_mps > 0 or w.gust_std_mps > 0):
            raise ValueError("environment.wind: acts only on plant.model = \"otter\" (the kinematic model has no forces)")
        if self.environment.current.period_s < self.dt_s:
            raise ValueError("environment.current.period_s: must be >= dt_s")
        if self.plant.model == "otter" and self.dt_s > D.get("plant.otter_dt_max_s"):
            raise ValueError(f"dt_s: must be <= {D.get('plant.otter_dt_max_s')} s with plant.model = \"otter\"")
        return self

    @model_validator(mode="after")
    def _check_fleet(self) -> "Scenario":
        ids = [v.id for v in self.vessels]
        n = len(ids)
        for k, e in enumerate(self.faults.events):
            if e.vessel not in ids:
                raise ValueError(f"faults.events[{k}].vessel: vessel {e.vessel} is not in vessels (ids 1..{n})")
        if n == 0:
            raise ValueError("vessels: at least one vessel is required")
        if sorted(ids) != list(range(1, n + 1)):
            shown = ids if n <= 20 else f"{ids[:20]}..."
            raise ValueError(f"vessels.id: ids must be exactly 1..{n} without gaps or duplicates, got {shown}")
        if self.duration_s < self.dt_s:
            raise ValueError("duration_s: must be >= dt_s")
        steps = n_steps_of(self)
        if steps > D.get("limits.max_steps"):
            raise ValueError(f"duration_s: duration_s / dt_s = {steps} steps, more than the limit of "
                             f"{D.get('limits.max_steps')} (limits.max_steps)")
        if steps * n > D.get("limits.max_vessel_steps"):
            raise ValueError(f"duration_s: {steps} steps x {n} vessels = {steps * n} vessel-steps of recorded time "
                             f"series, more than the limit of {D.get('limits.max_vessel_steps')} "
                             "(limits.max_vessel_steps)")
        id_set = set(ids)
        for k, (i, j) in enumerate(self.topology.edges):
            if i == j:
                raise ValueError(f"topology.edges[{k}]: self loop [{i}, {j}] is not allowed")
            for v in (i, j):
                if v not in id_set:
                    raise ValueError(f"topology.edges[{k}]: vessel {v} is not in vessels (ids 1..{n})")
        pairs = [tuple(sorted(e)) for e in self.topology.edges]
        if len(set(pairs)) != len(pairs):
            raise ValueError("topology.edges: duplicate edge")
        for v in self.topology.leader_links:
            if v not in id_set:
                raise ValueError(f"topology.leader_links: vessel {v} is not in vessels (ids 1..{n})")
        if not self.topology.leader_links:
            raise ValueError("topology.leader_links: at least one vessel must see the leader")
        unreachable = graph.unreachable(n, self.topology.edges)
        if n > 1 and unreachable:
            raise ValueError(
                f"topology.edges: the follower graph must be connected; vessels {sorted(unreachable)} are not reachable from vessel 1"
            )
        for v in self.vessels:
            tmin = v.tau_min_s
            tmax = v.tau_max_s if v.tau_max_s is not None else self.trigger.tau_max_s
            if tmin is not None and not tmin < tmax:
                raise ValueError(f"vessels[{v.id}].tau_min_s: must be < tau_max_s ({tmin} >= {tmax})")
        umax = self.actuators.surge_max_mps + max(abs(v.sway_mps) for v in self.vessels)
        cur = self.environment.current
        # over ground (a Doppler log) the current adds to the velocity the vessel quantizes
        if self.plant.onboard_velocity == "ground" and (cur.speed_mps or cur.variation_mps):
            umax += cur.speed_mps + cur.variation_mps
            what = "surge_max_mps + |sway_mps| + current speed + variation"
        else:
            what = "surge_max_mps + |sway_mps|"
        if self.quantizer.v0_mps < umax:
            raise ValueError(
                f"quantizer.v0_mps: must be >= {what} = {umax:g} so that velocities are not saturated "
                f"(got {self.quantizer.v0_mps:g})"
            )
        if n > 1:
            lam2 = _lambda2(n, tuple(self.topology.edges))
            if self.trigger.gamma is not None and self.trigger.gamma > lam2 + 1e-12:
                raise ValueError(f"trigger.gamma: must be <= lambda2(L) = {lam2:.6g} (got {self.trigger.gamma:g})")
            if self.trigger.gamma_inf is None and not self.trigger.omega < lam2:
                raise ValueError(
                    f"trigger.omega: must be < lambda2(L) = {lam2:.6g} for Gamma_inf to be finite (got {self.trigger.omega:g})"
                )
        return self

    # ----------------------------------------------------------------- I/O
    def to_toml(self) -> str:
        """Serialise to TOML (None values are omitted: they mean 'computed')."""
        return tomli_w.dumps(_drop_none(self.model_dump(mode="json")))

    def with_overrides(self, **changes: Any) -> "Scenario":
        """Return a validated copy with top-level fields replaced."""
        data = self.model_dump(mode="python")
        data.update(changes)
        return validate_data(data)


def _drop_none(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _drop_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list):
        return [_drop_none(v) for v in obj]
    return obj


@functools.lru_cache(maxsize=8)
def _lambda2(n: int, edges: tuple[tuple[int, int], ...]) -> float:
    """lambda2(L) of the follower graph, computed once per graph (validation and :func:`resolve` both need it)."""
    return graph.algebraic_connectivity(graph.laplacian(n, edges))


@functools.lru_cache(maxsize=8)
def _gamma_inf(n: int, edges: tuple[tuple[int, int], ...], omega: float) -> float:
    return graph.gamma_inf(graph.laplacian(n, edges), omega)


_MAX_ERRORS_SHOWN = 20  # a file with thousands of bad vessels still gets a readable answer


def format_validation_error(err: ValidationError) -> str:
    """One line per problem: ``field.path: constraint (got VALUE)``, without pydantic's footer."""
    lines = []
    errors = err.errors(include_url=False)
    for e in errors[:_MAX_ERRORS_SHOWN]:
        loc = ".".join(str(p) for p in e["loc"])
        msg = e["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        elif e["type"] not in ("missing", "extra_forbidden") and "input" in e and not isinstance(e["input"], dict | list):
            shown = repr(e["input"])
            msg += f" (got {shown if len(shown) <= 40 else shown[:37] + '...'})"
        lines.append(f"{loc}: {msg}" if loc else msg)
    if len(errors) > _MAX_ERRORS_SHOWN:
        lines.append(f"... and {len(errors) - _MAX_ERRORS_SHOWN} more problems")
    return "\n".join(lines)


def validate_data(data: dict[str, Any]) -> Scenario:
    """Validate a plain mapping into a :class:`Scenario` or raise :class:`ScenarioError`."""
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario: must be a table, got {type(data).__name__}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(format_validation_error(err)) from None
    except RecursionError:
        raise ScenarioError("scenario: nested too deeply") from None


def builtin_names() -> list[str]:
    root = importlib.resources.files("usvfleet.config") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def n_steps_of(sc: Scenario) -> int:
    """Number of control steps of a run (duration / dt, rounded)."""
    return int(round(sc.duration_s / sc.dt_s))


def read_toml(path: Path, what: str, error: type[InvalidInputError] = InvalidInputError) -> tuple[dict[str, Any], str]:
    """Read a TOML file as ``(data, text)``; anything that is not small UTF-8 TOML raises ``error`` in one line.

    Parameters
    ----------
    path : Path
        The file.
    what : str
        What the file is (``"scenario"``, ``"grid"``): the field named in messages.
    error : type
        The :class:`usvfleet.errors.InvalidInputError` subclass to raise.
    """
    max_bytes = D.get("limits.max_file_bytes")
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise error(f"{what}: {path}: {size} bytes, more than the limit of {max_bytes} (limits.max_file_bytes)")
        raw = path.read_bytes()
    except OSError as err:
        raise error(f"{what}: {path}: cannot read: {err.strerror or err}") from None
    return parse_toml(raw, f"{what}: {path}", error), raw.decode("utf-8")


def parse_toml(raw: bytes, where: str, error: type[InvalidInputError] = InvalidInputError) -> dict[str, Any]:
    """Parse TOML bytes; binary, non-UTF-8, invalid or too deeply nested input raises ``error`` in one line."""
    nul = raw.find(b"\x00")
    if nul >= 0:
        raise error(f"{where}: a binary file, not TOML text (NUL byte at offset {nul})")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(f"{where}: not UTF-8 text (invalid byte at offset {err.start})") from None
    depth, deepest = 0, 0
    for ch in text:  # brackets and braces, also inside strings: an over-estimate is harmless here
        if ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth = max(depth - 1, 0)
    if deepest > D.get("limits.max_toml_depth"):
        raise error(f"{where}: arrays or tables nested {deepest} deep, more than the limit of "
                    f"{D.get('limits.max_toml_depth')} (limits.max_toml_depth)")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise error(f"{where}: not valid TOML: {err}") from None
    except RecursionError:
        raise error(f"{where}: nested too deeply") from None


def load(spec: str | Path) -> Scenario:
    """Load a built-in scenario by name (e.g. ``"paper"``) or a TOML file path."""
    spec_s = str(spec)
    if spec_s in builtin_names():
        raw = (importlib.resources.files("usvfleet.config") / "scenarios" / f"{spec_s}.toml").read_bytes()
        data = parse_toml(raw, f"scenario: {spec_s}", ScenarioError)
    else:
        path = Path(spec_s)
        if not path.is_file():
            raise ScenarioError(f"scenario: no built-in named {spec_s!r} and no such file (built-ins: {', '.join(builtin_names())})")
        data, _ = read_toml(path, "scenario", ScenarioError)
    return validate_data(data)



def load_with_overrides(spec: str | Path, *, duration_s: float | None = None, dt_s: float | None = None,
                        seed: int | None = None) -> Scenario:
    """:func:`load` with ``duration_s``/``dt_s``/``seed`` replaced where given, and validated again."""
    sc = load(spec)
    changes = {k: v for k, v in (("duration_s", duration_s), ("dt_s", dt_s), ("seed", seed)) if v is not None}
    return sc.with_overrides(**changes) if changes else sc


def json_schema() -> dict[str, Any]:
    return Scenario.model_json_schema()


# --------------------------------------------------------------------------
# Resolved (derived) parameters: what the agents and the plant actually use.


@dataclass(frozen=True)
class VesselParams:
    """Per-vessel constants derived from a scenario (all SI units)."""

    id: int
    neighbours: tuple[int, ...]  # follower neighbours j (a_ij = 1)
    sees_leader: bool  # a_i0 = 1
    degree: int  # d_i = sum_j a_ij + a_i0 (counts the leader)
    offset_m: Vec2
    neighbour_offsets_m: tuple[Vec2, ...]
    delta: float
    tau_min_s: float
    tau_max_s: float
    tau_min_bound_s: float


@dataclass(frozen=True)
class FleetParams:
    """Fleet-wide constants derived from a scenario."""

    n: int
    omega: float
    g0_m: float
    gamma_inf: float
    gamma: float
    m_bound: float
    vessels: tuple[VesselParams, ...]

    def vessel(self, vid: int) -> VesselParams:
        return self.vessels[vid - 1]


def resolve(sc: Scenario) -> FleetParams:
    """Compute G0, Gamma_inf, gamma, M, degrees and tau bounds (algorithm.md §1, §4)."""
    n = len(sc.vessels)
    vs = sorted(sc.vessels, key=lambda v: v.id)
    edges = tuple(tuple(e) for e in sc.topology.edges)
    gamma = sc.trigger.gamma if sc.trigger.gamma is not None else (_lambda2(n, edges) if n > 1 else 1.0)
    gamma_inf = (
        sc.trigger.gamma_inf
        if sc.trigger.gamma_inf is not None
        else (_gamma_inf(n, edges, sc.trigger.omega) if n > 1 else 1.0)
    )
    xi = [(v.position_m[0] - v.offset_m[0], v.position_m[1] - v.offset_m[1]) for v in vs]
    g0 = sc.trigger.g0_m if sc.trigger.g0_m is not None else max(graph.initial_disagreement(xi), 1e-6)
    m_bound = sc.trigger.m_bound if sc.trigger.m_bound is not None else max(
        sc.actuators.surge_max_mps, sc.actuators.yaw_rate_max_radps, max(abs(v.sway_mps) for v in vs)
    )
    nbrs = graph.neighbours(n, sc.topology.edges)
    leader = set(sc.topology.leader_links)
    out = []
    for v in vs:
        d_i = len(nbrs[v.id]) + (1 if v.id in leader else 0)
        delta = v.delta if v.delta is not None else sc.trigger.delta
        bound = tau_min_bound(
            omega=sc.trigger.omega, delta=delta, m_bound=m_bound, gamma=gamma, degree=d_i,
            v0_mps=sc.quantizer.v0_mps, levels=sc.quantizer.levels,
        )
        out.append(
            VesselParams(
                id=v.id,
                neighbours=tuple(nbrs[v.id]),
                sees_leader=v.id in leader,
                degree=d_i,
                offset_m=v.offset_m,
                neighbour_offsets_m=tuple(vs[j - 1].offset_m for j in nbrs[v.id]),
                delta=delta,
                tau_min_s=v.tau_min_s if v.tau_min_s is not None else bound,
                tau_max_s=v.tau_max_s if v.tau_max_s is not None else sc.trigger.tau_max_s,
                tau_min_bound_s=bound,
            )
        )
    return FleetParams(
        n=n, omega=sc.trigger.omega, g0_m=g0, gamma_inf=gamma_inf, gamma=gamma, m_bound=m_bound, vessels=tuple(out)
    )
