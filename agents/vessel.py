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
2. decode received indices (malformed payloads are counted and dropped; under the
   change code, a sender found unsynchronised has its changes ignored until its
   next full pair, see :mod:`usvfleet.agents.quantizer`);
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

from usvfleet.agents.autopilot import AutopilotParams, SpeedYawAutopilot
from usvfleet.agents.guidance import FormationGuidance
from usvfleet.agents.quantizer import (
    REQUEST_ALL,
    ChangeCodec,
    ChangeDecoder,
    ChangeEncoder,
    CodecError,
    IndexCodec,
    RawCodec,
    quantize_index,
)
from usvfleet.agents.strategy import DUE_EPS_S, make_strategy
from usvfleet.agents.trigger import SelfTriggerScheduler, TriggerParams
from usvfleet.plant.kinematics import step_displacement
from usvfleet.plant.sensors import RelativeMeasurement


@dataclass(frozen=True)
class AgentConfig:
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
    strategy: str = "self-triggered"  # a name in usvfleet.agents.strategy.STRATEGIES
    period_s: float = 0.1
    # message coding of the index pair: "index" (the pair) or "change" (index changes, quantizer.py)
    coding: Literal["index", "change"] = "index"
    change_full_s: float = float("inf")  # change code: a full pair at least this often (s)
    # change code: a sender found unsynchronised has its changes ignored until its next full pair
    # ("ignore"), or they are applied anyway ("apply": no receiver-side detection)
    change_unsynced: Literal["ignore", "apply"] = "ignore"
    # change code: after any evidence of loss on its own receptions (a sender found unsynchronised, or
    # silent by the strategy's rule) the vessel sends only full pairs for this long (s): the radio it
    # hears is the radio its neighbours hear
    change_fallback_s: float = 0.0
    # per sender (id, longest silence in s that is not yet a loss: its guaranteed interval -- tau_max_j,
    # the period, the leader's repeat interval, or inf -- plus the link's configured delay, jitter and one
    # step): the silence rule of "self-triggered-lt" and the gap check of the change code; and the
    # tuning of the innovation cap
    sender_silence_s: tuple[tuple[int, float], ...] = ()
    sender_slack_s: tuple[tuple[int, float], ...] = ()  # per sender: the link's delay + jitter + one step (s)
    lt_innovation_gain: float = 2.0
    lt_tau_floor_s: float = 0.25
    lt_cap_growth: float = 1.5
    # a silent sender's held index: kept, replaced by the own, or by its velocity tracked by relative sensing
    lt_stale: Literal["keep", "own", "track"] = "own"
    # rule 5: a neighbour suspected lost is asked to re-send; first retry after lt_request_retry_s, then doubling
    lt_request: bool = False
    lt_request_retry_s: float = 0.2
    lt_suspect_factor: float = 3.0  # silence above this x the neighbour's latest interval raises a suspicion (-)
    lt_suspect_floor_s: float = 0.5  # ... and above this (s)
    # rule 3: the next interval is also capped at the time the prediction error, drifting at the rate the last
    # sample measured (innovation / interval), takes to reach the band (off: only the halving on a large innovation)
    lt_drift_cap: bool = False
    # change code, self-triggered-lt with requests: only the answer to a request carries the full pair, a
    # receiver that finds a sender unsynchronised asks it, and the request received starts the asked vessel's
    # fallback (communication.lt_change_full = "request"; resolved once by the builder). False: every sample
    # made on loss evidence carries the full pair (silence, the cap, a large innovation, an answer to a
    # request) and a silence starts the fallback
    resync_by_request: bool = False
    lt_blind_sample_s: float = 0.0  # rule 6: sample at least this often while the leader is silent (s; 0: off)
    observer: Literal["eso", "feedforward", "none"] = "eso"
    autopilot: AutopilotParams | None = None  # None: the plant takes (u_r, r_r) (kinematic model)
    # [switches] lead: "none" (the paper: the vessel settles Delta0 behind its slot) or "velocity" (the
    # reference is moved Delta0 ahead along the formation's velocity, see VesselAgent.lead_shift)
    lead: Literal["none", "velocity"] = "none"
    lead_speed_floor_mps: float = 0.5  # below this mean neighbour speed the shift fades out (m/s)


@dataclass(slots=True)
class StepResult:
    """What a vessel does at one step."""

    surge_cmd_mps: float
    yaw_cmd_radps: float
    payload: bytes | None  # broadcast to every neighbour, or None
    triggered: bool
    index: tuple[int, int] | None  # transmitted index pair (index strategies)
    actuation: tuple[float, float] | None = None  # autopilot output (surge force N, yaw moment N m)
    requests: tuple[bytes, ...] = ()  # requests to neighbours, broadcast after ``payload`` (self-triggered-lt)

    @property
    def plant_command(self) -> tuple[float, float]:
        """What the plant applies: the autopilot's (tau_X, tau_N), or the references (u_r, r_r)."""
        if self.actuation is not None:
            return self.actuation
        return self.surge_cmd_mps, self.yaw_cmd_radps


class VesselAgent:
    """A follower vessel (see module docstring)."""

    def __init__(self, cfg: AgentConfig) -> None:
        self.cfg = cfg
        self.strategy = make_strategy(cfg.strategy)
        self.raw = self.strategy.raw
        self.codec: IndexCodec | ChangeCodec | RawCodec = self.strategy.codec(cfg.levels, cfg.coding)
        self.q = 2.0 * cfg.v0_mps / cfg.levels  # quantization step (m/s)
        self.guidance = FormationGuidance(cfg.degree, cfg.delta0_m, cfg.gain, cfg.beta, cfg.eso_p1, cfg.eso_p2,
                                          cfg.dt_s, cfg.surge_max_mps, cfg.yaw_rate_max_radps, cfg.rotation,
                                          use_disturbance_estimate=cfg.observer == "eso")
        self.autopilot = SpeedYawAutopilot(cfg.autopilot) if cfg.autopilot is not None else None
        self.scheduler = SelfTriggerScheduler(cfg.trigger)
        senders = list(cfg.neighbours) + ([0] if cfg.sees_leader else [])
        self.senders = frozenset(senders)
        # change code: the own encoder, one decoder per sender, and each sender's gap limit (s)
        self.encoder: ChangeEncoder | None = None
        self.decoders: dict[int, ChangeDecoder] = {}
        if isinstance(self.codec, ChangeCodec):
            self.encoder = ChangeEncoder(self.codec, cfg.change_full_s)
            self.decoders = {j: ChangeDecoder(self.codec) for j in senders}
        self.gap_limit_s = dict(cfg.sender_silence_s)
        self.loss_seen_s: float | None = None  # change code: when a sender was last found unsynchronised (s)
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
        self.last_rx_s: dict[int, float] = {}  # per sender: time of its last decoded message (s)
        self.malformed = 0
        # requests (self-triggered-lt rule 5): sent and answered only by a strategy that asks, with
        # communication.lt_request on; for every other strategy a spare word stays a malformed payload
        self.asks = cfg.lt_request and self.strategy.asks and not self.raw
        self.requested = False  # a neighbour asked for a sample
        self.requests_received = 0
        self.requests_sent = 0
        self.unknown_sender = 0
        self.messages_sent = 0
        self.bits_sent = 0
        self.trigger_times_s: list[float] = []
        # own position by dead reckoning from the start (m, earth frame, arbitrary origin): only for the
        # relative-track velocity estimate of self-triggered-lt (communication.lt_stale = "track")
        self.odometry: list[float] | None = [0.0, 0.0] if cfg.lt_stale == "track" else None
        self.fixes: dict[int, tuple[float, float, float]] = {}  # sender: (t, x, y) of its last sensed position

    # ----------------------------------------------------------------- helpers
    def _value_scale(self) -> float:
        return 1.0 if self.raw else self.q

    def slopes(self) -> tuple[float, float]:
        """Drift rates a = d_i h_i - sum_j h_j per axis (m/s), from integers when quantized."""
        d = self.cfg.degree
        sc = self._value_scale()
        return sc * (d * self.own_x - self.sum_x), sc * (d * self.own_y - self.sum_y)

    def error_from(self, m: RelativeMeasurement, psi: float) -> tuple[float, float]:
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

    def record_fixes(self, t_s: float, m: RelativeMeasurement, psi: float) -> None:
        """Store every sensed sender's position (own odometry + measured offset, earth frame)."""
        if self.odometry is None:
            return
        c, s = math.cos(psi), math.sin(psi)
        ox, oy = self.odometry
        pairs = list(zip(self.cfg.neighbours, m.neighbours, strict=True))
        if m.leader is not None:
            pairs.append((0, m.leader))
        for j, (bx, by) in pairs:
            self.fixes[j] = (t_s, ox + c * bx - s * by, oy + s * bx + c * by)

    def tracked_velocity(self, sender: int, t_s: float, m: RelativeMeasurement, psi: float) -> tuple[int, int] | None:
        """Index pair of a sender's mean velocity between its last fix and the measurement ``m`` now, or None."""
        old = self.fixes.get(sender)
        if self.odometry is None or old is None or t_s - old[0] <= 0.0:
            return None
        if sender == 0:
            if m.leader is None:
                return None
            bx, by = m.leader
        else:
            bx, by = m.neighbours[self.cfg.neighbours.index(sender)]
        c, s = math.cos(psi), math.sin(psi)
        x = self.odometry[0] + c * bx - s * by
        y = self.odometry[1] + s * bx + c * by
        h = t_s - old[0]
        return (quantize_index((x - old[1]) / h, self.cfg.v0_mps, self.cfg.levels),
                quantize_index((y - old[2]) / h, self.cfg.v0_mps, self.cfg.levels))

    def replace_held(self, sender: int, value: tuple[float, float] | None = None) -> None:
        """Replace the held value of a silent neighbour by ``value`` (default: the own last broadcast value).

        In a settled formation every vessel moves with the leader, so the own velocity is a better
        prior for a neighbour whose messages were lost than its value from before the loss
        (``communication.lt_stale = "own"``); ``"track"`` passes :meth:`tracked_velocity` instead.
        """
        vx, vy = (self.own_x, self.own_y) if value is None else value
        self.sum_x += vx - self.nbr_x[sender]
        self.sum_y += vy - self.nbr_y[sender]
        self.nbr_x[sender], self.nbr_y[sender] = vx, vy

    def lead_shift(self, u_mps: float, v_mps: float) -> tuple[float, float]:
        """Shift (m, earth frame) subtracted from s_i^e by ``[switches] lead = "velocity"``.

        With z̄ = J^T s + [Δ0, 0] the law's equilibrium z̄ = 0 is s_i = -Δ0 (cos ψ_i, sin ψ_i): the
        hand point Δ0 ahead of the bow sits on the slot and, when every vessel sees the leader, every
        vessel trails its slot by Δ0 (algorithm.md §5). On the kinematic model Δ0 = 0.1 m makes that
        negligible; a hull with a finite yaw bandwidth needs a Δ0 of metres (README, "The dynamic
        model"), and then the offset is the error. Shifting every vessel's error by -Δ0 ê, with ê the
        direction of the formation's velocity, moves the equilibrium to s_i = Δ0 (ê - e_ψ), i.e. onto
        the slot once the vessel's course is along ê. ê must not be the vessel's own heading (the shift
        would cancel the Δ0 that makes yaw act on the lateral error); it is the direction of the sum of
        the received velocity indices Σ_j h_j (neighbours and leader, known on board), turned by the
        vessel's own crab angle atan2(v, u) so that the *course*, not the heading, aligns with it. The
        shift fades linearly to zero below a mean neighbour speed ``lead_speed_floor_mps`` (the
        direction of slow, quantized velocities is meaningless).
        """
        sc = self._value_scale()
        hx, hy = sc * self.sum_x, sc * self.sum_y
        norm = math.hypot(hx, hy)
        if norm == 0.0:
            return 0.0, 0.0
        scale = self.cfg.delta0_m / max(norm, self.cfg.degree * self.cfg.lead_speed_floor_mps)
        crab = math.atan2(v_mps, u_mps) if u_mps > 0.0 else 0.0
        c, s = math.cos(crab), math.sin(crab)
        return scale * (c * hx + s * hy), scale * (-s * hx + c * hy)

    def known_drift(self, v_mps: float, r_radps: float, psi_rad: float, z1: float, z2: float) -> tuple[float, float]:
        """The part of sigma the vessel knows without an observer (m/s, body frame).

        Between samples the predicted error obeys ``s' = d_i R(psi) [u, v] - H`` (``H`` the sum of the
        received velocities), hence ``z-bar' = [d_i u, Delta0 r] - r B z-bar + sigma`` with
        ``sigma = [0, d_i v] - R(psi)^T H`` exactly; with ``rotation`` other than ``eso`` sigma also holds
        ``-r B z-bar``. ``[switches] observer = "feedforward"`` uses this in the law instead of the ESO's
        sigma-hat: the ablation that keeps the neighbours' feed-forward and drops only what the
        observer learns from the samples (the unmeasured disturbance: e.g. a current the speed log
        cannot see). ``"none"`` drops both.
        """
        sc = self._value_scale()
        hx, hy = sc * self.sum_x, sc * self.sum_y
        c, s = math.cos(psi_rad), math.sin(psi_rad)
        k1 = -(c * hx + s * hy)
        k2 = self.cfg.degree * v_mps + s * hx - c * hy
        if self.cfg.rotation != "eso":
            k1 += r_radps * z2
            k2 -= r_radps * z1
        return k1, k2

    def accepts(self, payload: bytes) -> bool:
        """Whether a receiver of this configuration takes ``payload`` (a value, or a request it would act on).

        The link emulator classifies a corrupted message with it: accepted ones are delivered as
        ``corrupt-wrong-index``, the others dropped as ``corrupt-rejected``.
        """
        return self.codec.is_valid(payload) or (self.asks and self.codec.decode_request(payload) is not None)

    def _decode(self, sender: int, payload: bytes, t_s: float) -> tuple[float, float] | None:
        """The sender's value after ``payload`` (None: nothing to apply); raises :class:`CodecError`."""
        decoder = self.decoders.get(sender)
        if decoder is None:
            return self.codec.decode(payload)
        if self.cfg.change_unsynced == "apply":
            decoder.synced = decoder.held is not None
            return decoder.decode(payload)
        lost = decoder.desyncs
        last = self.last_rx_s.get(sender)
        if last is not None and t_s - last > self.gap_limit_s.get(sender, float("inf")):
            decoder.lose_sync()  # silent longer than its guaranteed interval: a message was lost
        try:
            value = decoder.decode(payload)
        finally:
            if decoder.desyncs > lost:
                self.loss_seen_s = t_s
                self.strategy.on_unsynced(self, sender)
        return value

    def _encode(self, own: tuple, t_s: float) -> bytes:
        if self.encoder is None:
            return self.codec.encode(*own)
        full = self.strategy.full_requested or (
            self.loss_seen_s is not None and t_s - self.loss_seen_s < self.cfg.change_fallback_s - DUE_EPS_S)
        return self.encoder.encode((int(own[0]), int(own[1])), t_s, full)

    def change_stats(self) -> dict[str, int]:
        """Change-code counters (empty under the index code): full pairs sent, desynchronisations, ignored."""
        if self.encoder is None:
            return {}
        return {"change_full_sent": self.encoder.fulls,
                "change_desyncs_rx": sum(d.desyncs for d in self.decoders.values()),
                "change_ignored_rx": sum(d.ignored for d in self.decoders.values())}

    def due(self, t: float) -> bool:
        """Whether the scheduler's candidate time has come at ``t`` (s)."""
        return t >= self.scheduler.deadline_s - DUE_EPS_S

    def senses_at(self, t_s: float) -> bool:
        """Whether this vessel senses at ``t_s`` (s; its next step) for certain, whatever that step brings
        (:meth:`usvfleet.agents.strategy.Strategy.senses_at`)."""
        return self.strategy.senses_at(self, t_s)

    # ----------------------------------------------------------------- step
    def step(self, t_s: float, u_mps: float, v_mps: float, r_radps: float, psi_rad: float,
             inbox: Sequence[tuple[int, bytes]], sense: Callable[[], RelativeMeasurement]) -> StepResult:
        cfg = self.cfg
        # 1. dead-reckoning prediction of the sampled error over the last step
        if self.odometry is not None and self.prev_psi is not None:  # own dead-reckoned track (lt_stale "track")
            ddx, ddy = step_displacement(self.prev_psi, u_mps, v_mps, r_radps, t_s - self.prev_t)
            self.odometry[0] += ddx
            self.odometry[1] += ddy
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
                value = self._decode(sender, payload, t_s)
            except CodecError:
                target = self.codec.decode_request(payload) if self.asks else None
                if target is None:
                    self.malformed += 1
                elif target in (cfg.vessel_id, REQUEST_ALL):
                    self.requested = True
                    self.requests_received += 1
                    if cfg.resync_by_request:  # the asker lost a message: resynchronise (fallback)
                        self.loss_seen_s = t_s
                continue
            if value is None:  # change code, sender unsynchronised: alive, but nothing to apply
                self.last_rx_s[sender] = t_s
                continue
            vx, vy = value
            self.sum_x += vx - self.nbr_x[sender]
            self.sum_y += vy - self.nbr_y[sender]
            self.nbr_x[sender], self.nbr_y[sender] = vx, vy
            self.last_rx_s[sender] = t_s
            changed = True
        if self.raw:  # float sums drift; recompute exactly from the stored values
            self.sum_x, self.sum_y = math.fsum(self.nbr_x.values()), math.fsum(self.nbr_y.values())
        # 3. sampling decision: the strategy's rule
        due, measurement = self.strategy.sample_due(self, t_s, psi_rad, changed, sense)
        if self.strategy.loss_found:  # e.g. a sender silent too long: evidence of loss for the fallback
            self.loss_seen_s = t_s
        own = None
        if due:
            if measurement is None:
                measurement = sense()
            ex, ey = self.error_from(measurement, psi_rad)
            self.se[0], self.se[1] = ex, ey
            self.s_sampled[0], self.s_sampled[1] = ex, ey
            if cfg.quantize == "before":
                own = self._own_value(u_mps, v_mps, psi_rad)
        # 4. guidance law
        c, s = math.cos(psi_rad), math.sin(psi_rad)
        z1 = c * self.se[0] + s * self.se[1] + cfg.delta0_m
        z2 = -s * self.se[0] + c * self.se[1]
        known = self.known_drift(v_mps, r_radps, psi_rad, z1, z2) if cfg.observer == "feedforward" else None
        if cfg.lead == "none":
            u_cmd, r_cmd = self.guidance.command(z1, z2, r_radps, known)
        else:  # [switches] lead = "velocity": the law's equilibrium moved onto the slot (lead_shift). The
            # observer keeps the unshifted z-bar: both obey the same error dynamics with the same sigma
            # (the shift is an earth-frame constant between index changes), and its jumps at index
            # changes would otherwise kick sigma-hat
            lx, ly = self.lead_shift(u_mps, v_mps)
            u_cmd, r_cmd = self.guidance.command(z1 - (c * lx + s * ly), z2 - (-s * lx + c * ly), r_radps, known)
        # 5. broadcast and schedule
        payload = None
        index = None
        if due:
            if own is None:
                own = self._own_value(u_cmd, v_mps, psi_rad)
            self.own_x, self.own_y = own
            payload = self._encode(own, t_s)
            if not self.raw:
                index = (int(own[0]), int(own[1]))
            self.messages_sent += 1
            self.bits_sent += self.codec.info_bits_of(payload)
            self.trigger_times_s.append(t_s)
            self.last_trigger_s = t_s
            self.strategy.after_broadcast(self, t_s)
        requests: tuple[bytes, ...] = ()
        asked = self.strategy.requests(self, t_s)
        if asked:  # rule 5 of self-triggered-lt: index-width messages, counted with the vessel's bits
            requests = tuple(self.codec.encode_request(j) for j in asked)
            self.requests_sent += len(requests)
            self.messages_sent += len(requests)
            self.bits_sent += sum(self.codec.info_bits_of(r) for r in requests)
        # 6. observer. On the kinematic model the commands are the velocities of the next step. On the
        # dynamic model they are only references the hull follows with a lag: fed to the ESO, that lag
        # would count as a disturbance and sigma-hat would push the references into saturation (measured:
        # 2-7 m errors); the ESO then gets the measured on-board velocities instead.
        if self.autopilot is None:
            self.guidance.observe(z1, z2, u_cmd, r_cmd)
        else:
            self.guidance.observe(z1, z2, u_mps, r_radps)
        self.prev_psi = psi_rad
        self.prev_t = t_s
        actuation = None
        if self.autopilot is not None:  # dynamic model: the on-board loops turn (u_r, r_r) into force/moment
            actuation = self.autopilot.step(u_cmd, r_cmd, u_mps, r_radps)
        return StepResult(u_cmd, r_cmd, payload, due, index, actuation, requests)


class LeaderBeacon:
    """The virtual leader as neighbour 0: broadcasts the index of Q[eta0_dot] when it changes.

    When it broadcasts and what it sends is its strategy's (:mod:`usvfleet.agents.strategy`):
    periodic strategies broadcast at the vessels' period, raw ones send float64 velocities.
    """

    def __init__(self, v0_mps: float, levels: int, strategy: str = "self-triggered", period_s: float = 0.1,
                 repeat_s: float = 1.0, coding: str = "index", change_full_s: float = float("inf")) -> None:
        self.v0 = v0_mps
        self.levels = levels
        self.strategy = make_strategy(strategy)
        self.raw = self.strategy.raw
        self.period_s = self.strategy.leader_interval_s(period_s, repeat_s)
        self.codec: IndexCodec | ChangeCodec | RawCodec = self.strategy.codec(levels, coding)
        self.encoder = ChangeEncoder(self.codec, change_full_s) if isinstance(self.codec, ChangeCodec) else None
        self.last: tuple | None = None
        self.last_sent_s: float | None = None
        self.messages_sent = 0
        self.bits_sent = 0

    def _value(self, vx_mps: float, vy_mps: float) -> tuple:
        if self.raw:
            return (vx_mps, vy_mps)
        return (quantize_index(vx_mps, self.v0, self.levels), quantize_index(vy_mps, self.v0, self.levels))

    def next_broadcast_step(self, after_step: int, dt_s: float, n_steps: int, velocity,
                            horizon_steps: int | None = None) -> int:
        """First step after ``after_step`` at which :meth:`step` will broadcast; ``n_steps`` if none.

        The beacon's state changes only when it broadcasts, and its input is the
        leader's own path, so its schedule can be known ahead: a process running
        it needs the clock only at its broadcast steps. With ``horizon_steps``
        the search stops that many steps ahead and returns the step to look
        again (a straight path changes nothing for the whole run: the search
        would otherwise cost the whole run's steps at once).

        Parameters
        ----------
        after_step : int
            The current step.
        dt_s : float
            Step length (s); step j is at ``j * dt_s``, as on the plant's clock.
        n_steps : int
            Steps of the run (the last one is ``n_steps - 1``).
        velocity : callable
            ``velocity(t_s) -> (vx_mps, vy_mps)``, the leader's path velocity.
        horizon_steps : int, optional
            Largest look-ahead (>= 1); None: up to the end of the run.
        """
        end = n_steps if horizon_steps is None else min(n_steps, after_step + 1 + max(int(horizon_steps), 1))
        for j in range(after_step + 1, end):
            t_s = j * dt_s
            if self.strategy.leader_sends(self.last_sent_s, t_s, self._value(*velocity(t_s)), self.last, self.period_s):
                return j
        return end

    def step(self, t_s: float, vx_mps: float, vy_mps: float) -> bytes | None:
        """Payload to broadcast at ``t_s`` given the leader velocity, or None."""
        value = self._value(vx_mps, vy_mps)
        if not self.strategy.leader_sends(self.last_sent_s, t_s, value, self.last, self.period_s):
            return None
        if self.encoder is None:
            payload = self.codec.encode(*value)
        else:
            payload = self.encoder.encode(value, t_s, self.strategy.leader_full(value, self.last))
        self.last = value
        self.last_sent_s = t_s
        self.messages_sent += 1
        self.bits_sent += self.codec.info_bits_of(payload)
        return payload

