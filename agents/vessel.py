"""One vessel's on-board logic: sensing schedule, radio, observer and guidance law.

The same :class:`VesselAgent` runs in the in-process runtime and inside each
fleet process; only the transport around it differs. Per control step the
runtime calls :meth:`VesselAgent.step` with

* the vessel's own on-board data (u, v, r over the last step, heading psi),
* the radio messages delivered at this step, as ``(sender_id, payload)`` in
  delivery order (the sender's identity comes from the link, not the payload;
  id 0 is the virtual leader),
* a ``sense()`` callable returning body-frame relative measurements, called
  **only** when the vessel samples (GPS-denied: no absolute position ever).

Order inside a step at time t (all switches of algorithm.md honoured):

1. dead-reckon the sampled error over the last step (``hold = predict``);
2. decode received indices (malformed payloads are counted and dropped);
3. if the candidate time is due, or messages moved it to now: sample, quantize
   the own velocity (``quantize = before``: the velocity before the control reacts);
4. guidance law on the current error estimate;
5. on a sample: quantize after (switch), broadcast the index, new candidate (Step 1);
6. advance the observer over the step.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

from plant.kinematics import step_displacement
from plant.sensors import RelativeMeasurement

from .guidance import FormationGuidance
from .quantizer import CodecError, IndexCodec, RawCodec, quantize_index
from .trigger import SelfTriggerScheduler, TriggerParams

Strategy = Literal["self-triggered", "event-triggered", "periodic-index", "periodic-raw"]

# Trigger instants are on the step grid; a candidate within this of a step is due there.
_DUE_EPS_S = 1e-9


@dataclass(frozen=True)
class VesselConfig:
    """Everything one vessel knows before the run (no absolute position)."""

    vessel_id: int
    neighbours: tuple[int, ...]
    sees_leader: bool
    degree: int
    offset_m: tuple[float, float]
    neighbour_offsets_m: tuple[tuple[float, float], ...]
    trigger: TriggerParams
    dt_s: float
    v0_mps: float
    levels: int
    delta0_m: float
    gain: tuple[float, float]
    beta: float
    eso_p1: float
    eso_p2: float
    surge_max_mps: float
    yaw_rate_max_radps: float
    hold: Literal["predict", "hold"] = "predict"
    rotation: Literal["eso", "lumped", "paper"] = "eso"
    quantize: Literal["before", "after"] = "before"
    strategy: Strategy = "self-triggered"
    period_s: float = 0.1


@dataclass(slots=True)
class StepResult:
    """What a vessel does at one step."""

    surge_cmd_mps: float
    yaw_cmd_radps: float
    payload: bytes | None  # broadcast to every neighbour, or None
    triggered: bool
    index: tuple[int, int] | None  # transmitted index pair (index strategies)


class VesselAgent:
    """A follower vessel (see module docstring)."""

    def __init__(self, cfg: VesselConfig) -> None:
        self.cfg = cfg
        self.raw = cfg.strategy == "periodic-raw"
        self.codec: IndexCodec | RawCodec = RawCodec() if self.raw else IndexCodec(cfg.levels)
        self.q = 2.0 * cfg.v0_mps / cfg.levels  # quantization step (m/s)
        self.guidance = FormationGuidance(cfg.degree, cfg.delta0_m, cfg.gain, cfg.beta, cfg.eso_p1, cfg.eso_p2,
                                          cfg.dt_s, cfg.surge_max_mps, cfg.yaw_rate_max_radps, cfg.rotation)
        self.scheduler = SelfTriggerScheduler(cfg.trigger)
        senders = list(cfg.neighbours) + ([0] if cfg.sees_leader else [])
        self.senders = frozenset(senders)
        # neighbour values: integer indices (index strategies) or floats (raw), per axis
        self.nbr_x: dict[int, float] = {j: 0 for j in senders}
        self.nbr_y: dict[int, float] = {j: 0 for j in senders}
        self.sum_x = 0  # sum over neighbours (incl. leader) of their values
        self.sum_y = 0
        self.own_x: float = 0  # own transmitted value (index or m/s)
        self.own_y: float = 0
        self.se = [0.0, 0.0]  # sampled (and predicted) error s_i^e, earth frame (m)
        self.s_sampled = [0.0, 0.0]  # s_i at the last sample (event-triggered reference)
        self.prev_psi: float | None = None
        self.prev_t = 0.0
        self.last_trigger_s: float | None = None
        self.malformed = 0
        self.unknown_sender = 0
        self.messages_sent = 0
        self.bits_sent = 0
        self.trigger_times_s: list[float] = []

    # ----------------------------------------------------------------- helpers
    def _value_scale(self) -> float:
        return 1.0 if self.raw else self.q

    def slopes(self) -> tuple[float, float]:
        """Drift rates a = d_i h_i - sum_j h_j per axis (m/s), from integers when quantized."""
        d = self.cfg.degree
        sc = self._value_scale()
        return sc * (d * self.own_x - self.sum_x), sc * (d * self.own_y - self.sum_y)

    def _error_from(self, m: RelativeMeasurement, psi: float) -> tuple[float, float]:
        """s_i = sum_j (eta_ij - eta_ijd) + a_i0 (eta_i0 - eta_id), earth frame, from body-frame data."""
        c, s = math.cos(psi), math.sin(psi)
        ox, oy = self.cfg.offset_m
        ex = ey = 0.0
        for (bx, by), (jx, jy) in zip(m.neighbours, self.cfg.neighbour_offsets_m, strict=True):
            ex += -(c * bx - s * by) - (ox - jx)
            ey += -(s * bx + c * by) - (oy - jy)
        if m.leader is not None:
            bx, by = m.leader
            ex += -(c * bx - s * by) - ox
            ey += -(s * bx + c * by) - oy
        return ex, ey

    def _own_value(self, u: float, v: float, psi: float) -> tuple[float, float]:
        c, s = math.cos(psi), math.sin(psi)
        vx, vy = c * u - s * v, s * u + c * v
        if self.raw:
            return vx, vy
        return quantize_index(vx, self.cfg.v0_mps, self.cfg.levels), quantize_index(vy, self.cfg.v0_mps, self.cfg.levels)

    def _due(self, t: float) -> bool:
        return t >= self.scheduler.deadline_s - _DUE_EPS_S

    # ----------------------------------------------------------------- step
    def step(self, t_s: float, u_mps: float, v_mps: float, r_radps: float, psi_rad: float,
             inbox: Sequence[tuple[int, bytes]], sense: Callable[[], RelativeMeasurement]) -> StepResult:
        cfg = self.cfg
        # 1. dead-reckoning prediction of the sampled error over the last step
        if self.prev_psi is not None and cfg.hold == "predict":
            h = t_s - self.prev_t
            dx, dy = step_displacement(self.prev_psi, u_mps, v_mps, r_radps, h)
            sc = self._value_scale()
            self.se[0] += cfg.degree * dx - h * sc * self.sum_x
            self.se[1] += cfg.degree * dy - h * sc * self.sum_y
        # 2. radio
        changed = False
        for sender, payload in inbox:
            if sender not in self.senders:
                self.unknown_sender += 1
                continue
            try:
                vx, vy = self.codec.decode(payload)
            except CodecError:
                self.malformed += 1
                continue
            self.sum_x += vx - self.nbr_x[sender]
            self.sum_y += vy - self.nbr_y[sender]
            self.nbr_x[sender], self.nbr_y[sender] = vx, vy
            changed = True
        if self.raw:  # float sums drift; recompute exactly from the stored values
            self.sum_x, self.sum_y = math.fsum(self.nbr_x.values()), math.fsum(self.nbr_y.values())
        # 3. sampling decision
        strategy = cfg.strategy
        measurement: RelativeMeasurement | None = None
        if strategy == "self-triggered":
            due = self._due(t_s)
            if not due and changed:
                sx, sy = self.slopes()
                self.scheduler.on_message(t_s, sx, sy)
                due = self._due(t_s)
        elif strategy == "event-triggered":
            # continuous monitoring of eq. (8): sense every step, compare the drift with the band
            measurement = sense()
            ex, ey = self._error_from(measurement, psi_rad)
            since = None if self.last_trigger_s is None else t_s - self.last_trigger_s
            if since is None:
                due = True
            elif since + _DUE_EPS_S < cfg.trigger.tau_min_s:
                due = False
            else:
                band = cfg.trigger.band(t_s)
                due = (abs(ex - self.s_sampled[0]) > band or abs(ey - self.s_sampled[1]) > band
                       or since >= cfg.trigger.tau_max_s - _DUE_EPS_S)
        else:  # periodic strategies
            due = self.last_trigger_s is None or t_s - self.last_trigger_s >= cfg.period_s - _DUE_EPS_S
        own = None
        if due:
            if measurement is None:
                measurement = sense()
            ex, ey = self._error_from(measurement, psi_rad)
            self.se[0], self.se[1] = ex, ey
            self.s_sampled[0], self.s_sampled[1] = ex, ey
            if cfg.quantize == "before":
                own = self._own_value(u_mps, v_mps, psi_rad)
        # 4. guidance law
        c, s = math.cos(psi_rad), math.sin(psi_rad)
        z1 = c * self.se[0] + s * self.se[1] + cfg.delta0_m
        z2 = -s * self.se[0] + c * self.se[1]
        u_cmd, r_cmd = self.guidance.command(z1, z2, r_radps)
        # 5. broadcast and schedule
        payload = None
        index = None
        if due:
            if own is None:
                own = self._own_value(u_cmd, v_mps, psi_rad)
            self.own_x, self.own_y = own
            payload = self.codec.encode(*own)
            if not self.raw:
                index = (int(own[0]), int(own[1]))
            self.messages_sent += 1
            self.bits_sent += self.codec.info_bits
            self.trigger_times_s.append(t_s)
            self.last_trigger_s = t_s
            if strategy == "self-triggered":
                sx, sy = self.slopes()
                self.scheduler.on_own_trigger(t_s, sx, sy)
        # 6. observer
        self.guidance.observe(z1, z2, u_cmd, r_cmd)
        self.prev_psi = psi_rad
        self.prev_t = t_s
        return StepResult(u_cmd, r_cmd, payload, due, index)


class LeaderBeacon:
    """The virtual leader as neighbour 0: broadcasts the index of Q[eta0_dot] when it changes.

    For ``periodic-*`` strategies it broadcasts at the same period as the vessels;
    for ``periodic-raw`` it sends float64 velocities.
    """

    def __init__(self, v0_mps: float, levels: int, strategy: Strategy = "self-triggered", period_s: float = 0.1) -> None:
        self.v0 = v0_mps
        self.levels = levels
        self.raw = strategy == "periodic-raw"
        self.periodic = strategy.startswith("periodic")
        self.period_s = period_s
        self.codec: IndexCodec | RawCodec = RawCodec() if self.raw else IndexCodec(levels)
        self.last: tuple | None = None
        self.last_sent_s: float | None = None
        self.messages_sent = 0
        self.bits_sent = 0

    def step(self, t_s: float, vx_mps: float, vy_mps: float) -> bytes | None:
        """Payload to broadcast at ``t_s`` given the leader velocity, or None."""
        if self.raw:
            value: tuple = (vx_mps, vy_mps)
        else:
            value = (quantize_index(vx_mps, self.v0, self.levels), quantize_index(vy_mps, self.v0, self.levels))
        if self.periodic:
            send = self.last_sent_s is None or t_s - self.last_sent_s >= self.period_s - _DUE_EPS_S
        else:
            send = value != self.last
        if not send:
            return None
        self.last = value
        self.last_sent_s = t_s
        self.messages_sent += 1
        self.bits_sent += self.codec.info_bits
        return self.codec.encode(*value)

