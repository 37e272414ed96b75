"""Communication strategies: when a vessel samples and broadcasts, and what it sends.

A strategy is one object, defined once here: its name in the scenario
(``[communication] strategy``), its label and style in the sweep report, the
codec of its messages, the rule that decides when a vessel samples and
broadcasts (and what it does after a broadcast), and when the virtual leader
broadcasts. :class:`~usvfleet.agents.vessel.VesselAgent` and
:class:`~usvfleet.agents.vessel.LeaderBeacon` hold one instance each and ask
it; scenario validation and the report read :data:`STRATEGIES`.

Adding a strategy: subclass :class:`Strategy`, implement :meth:`Strategy.sample_due`
(and, if needed, :meth:`Strategy.after_broadcast`), decorate it with
:func:`register`. Nothing else in the project changes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, ClassVar, Protocol

from usvfleet.agents.quantizer import ChangeCodec, IndexCodec, RawCodec
from usvfleet.plant.sensors import RelativeMeasurement

# Trigger instants are on the step grid; a candidate within this of a step is due there.
DUE_EPS_S = 1e-9

Sense = Callable[[], RelativeMeasurement]


class VesselAgent(Protocol):
    """What a strategy may read and drive of a vessel (:class:`usvfleet.agents.vessel.VesselAgent`)."""

    cfg: Any  # AgentConfig: trigger parameters, period_s
    scheduler: Any  # SelfTriggerScheduler
    last_trigger_s: float | None
    s_sampled: list[float]
    se: list[float]  # predicted sampled error s_i^e(t), earth frame (m)
    last_rx_s: dict[int, float]  # per sender: time of the last decoded message (s)
    gap_limit_s: dict[int, float]  # per sender: its silence limit, cfg.sender_silence_s (s)
    asks: bool  # sends and answers requests (self-triggered-lt rule 5)
    requested: bool  # a neighbour asked this vessel for a sample
    decoders: dict[int, Any]  # change code: per sender its ChangeDecoder (empty under the index code)

    def due(self, t: float) -> bool: ...
    def replace_held(self, sender: int, value: tuple[float, float] | None = None) -> None: ...
    def slopes(self) -> tuple[float, float]: ...
    def error_from(self, m: RelativeMeasurement, psi: float) -> tuple[float, float]: ...


class Strategy:
    """One communication strategy (subclass it and :func:`register` the subclass).

    Class attributes
    ----------------
    name : str
        The value of ``[communication] strategy``.
    label : str
        One line for the report's legend.
    colour, marker : str
        Matplotlib colour and marker of the strategy in the report's plots.
    raw : bool
        Sends float64 velocities (:class:`RawCodec`, 128 bits) instead of the
        two quantizer indices (:class:`IndexCodec`).
    periodic : bool
        Broadcasts every ``[communication] period_s``; the virtual leader then
        broadcasts at the same period, otherwise whenever its index changes.

    Attributes
    ----------
    full_requested : bool
        Set by :meth:`sample_due` when the broadcast of this step should carry
        the full index pair under ``[communication] coding = "change"`` (a
        resynchronisation the strategy knows is due).
    loss_found : bool
        Set by :meth:`sample_due` when the strategy found evidence of a lost
        message at this step (a silent sender); the change code's fallback
        then sends full pairs.
    """

    name: ClassVar[str]
    label: ClassVar[str]
    colour: ClassVar[str] = "#7f7f7f"
    marker: ClassVar[str] = "x"
    raw: ClassVar[bool] = False
    periodic: ClassVar[bool] = False
    asks: ClassVar[bool] = False  # may send requests (:meth:`requests`) and answers those it receives
    full_requested: bool = False
    loss_found: bool = False

    @classmethod
    def codec(cls, levels: int, coding: str = "index") -> IndexCodec | ChangeCodec | RawCodec:
        """The message codec: raw floats, or the index pair for ``levels`` levels coded as ``coding``."""
        if cls.raw:
            return RawCodec()
        return ChangeCodec(levels) if coding == "change" else IndexCodec(levels)

    def on_unsynced(self, agent: VesselAgent, sender: int) -> None:
        """Called when ``agent`` finds ``sender``'s change code unsynchronised (its held index is stale)."""

    def leader_full(self, value: tuple, last: tuple | None) -> bool:
        """Whether the leader's broadcast of ``value`` is a resynchronisation (the full pair, change code)."""
        return False

    def sample_due(self, agent: VesselAgent, t_s: float, psi_rad: float, changed: bool,
                   sense: Sense) -> tuple[bool, RelativeMeasurement | None]:
        """Whether ``agent`` samples and broadcasts at ``t_s``.

        Parameters
        ----------
        agent : VesselAgent
            The vessel, with its state after dead reckoning and decoding this step's radio.
        t_s : float
            Simulation time of the step (s).
        psi_rad : float
            The vessel's heading (rad).
        changed : bool
            Whether a neighbour's value changed at this step.
        sense : callable
            Relative measurement; call it only if the rule needs it (it is a sensing action).

        Returns
        -------
        (due, measurement) : (bool, RelativeMeasurement or None)
            The measurement if ``sense`` was called (it is reused for the sample).
        """
        raise NotImplementedError

    def after_broadcast(self, agent: VesselAgent, t_s: float) -> None:
        """Called after ``agent`` broadcast at ``t_s`` (own value and sums updated)."""

    def senses_at(self, agent: VesselAgent, t_s: float) -> bool:
        """Whether ``agent``, in its state after this step, calls ``sense`` at ``t_s`` (its next step) for certain.

        True only where :meth:`sample_due` at ``t_s`` will sense whatever the step brings (radio,
        requests): the fleet's plant then takes the measurement in advance and sends it with the step
        message, saving the vessel a query and its wait. A measurement taken and not used would draw
        the plant's noise generator out of the in-process runtime's order, so where in doubt: False
        (the default: the vessel queries when it senses). A fleet run counts broken promises per
        vessel as ``sensed_unused`` in ``summary.json``, and a lockstep vessel says so in its log.

        Parameters
        ----------
        agent : VesselAgent
            The vessel, after the step it has just computed.
        t_s : float
            Simulation time of the next step (s), computed as the step message will carry it.
        """
        return False

    def requests(self, agent: VesselAgent, t_s: float) -> list[int]:
        """Neighbours that ``agent`` asks at ``t_s`` to sample and broadcast at once (none by default)."""
        return []

    def leader_interval_s(self, period_s: float, repeat_s: float) -> float:
        """The interval handed to :meth:`leader_sends` (s): the period, or the repeat interval."""
        return period_s

    def leader_guaranteed_s(self, period_s: float, repeat_s: float) -> float:
        """The longest interval between two leader broadcasts (s): the period, or inf (on a change only)."""
        return period_s if self.periodic else float("inf")

    def leader_sends(self, last_sent_s: float | None, t_s: float, value: tuple, last: tuple | None,
                     period_s: float) -> bool:
        """Whether the virtual leader broadcasts ``value`` at ``t_s``."""
        if self.periodic:
            return last_sent_s is None or t_s - last_sent_s >= period_s - DUE_EPS_S
        return value != last


STRATEGIES: dict[str, type[Strategy]] = {}
"""Every strategy by its scenario name, in the order the report lists them."""


def register(cls: type[Strategy]) -> type[Strategy]:
    """Class decorator: add a strategy to :data:`STRATEGIES` under its ``name``."""
    if cls.name in STRATEGIES:
        raise ValueError(f"strategy {cls.name!r} is registered twice")
    STRATEGIES[cls.name] = cls
    return cls


def make_strategy(name: str) -> Strategy:
    """A fresh instance of the strategy called ``name`` (KeyError lists the known ones)."""
    try:
        return STRATEGIES[name]()
    except KeyError:
        raise KeyError(f"unknown strategy {name!r}; known: {', '.join(STRATEGIES)}") from None


@register
class SelfTriggered(Strategy):
    """The paper's self-triggered scheme (Steps 1-4, Lambert-W crossing times)."""

    name = "self-triggered"
    label = "self-triggered (paper, index only)"
    colour = "#1f77b4"
    marker = "o"

    def sample_due(self, agent, t_s, psi_rad, changed, sense):
        due = agent.due(t_s)
        if not due and changed:  # Step 3: a neighbour's new value can bring the crossing forward
            sx, sy = agent.slopes()
            agent.scheduler.on_message(t_s, sx, sy)
            due = agent.due(t_s)
        return due, None

    def after_broadcast(self, agent, t_s):
        sx, sy = agent.slopes()
        agent.scheduler.on_own_trigger(t_s, sx, sy)

    def senses_at(self, agent, t_s):
        # sample_due tests the scheduled crossing first, before anything the step brings can move it
        # (a neighbour's message only moves it when it has not come); the loss-tolerant rules only add
        # samples to it
        return agent.due(t_s)


@register
class LossTolerantSelfTriggered(SelfTriggered):
    """The self-triggered scheme made loss-tolerant with knowledge every vessel already has.

    Six additions to Steps 1-4, all without a bit more per message (every
    payload is the index pair's width):

    1. **The leader repeats an unchanged index** every ``[communication]
       repeat_s`` (the paper's leader sends only on a change, so one lost
       change leaves every follower with a wrong feed-forward until the next
       change, seconds later; a repeat bounds that to about ``repeat_s`` at a
       known cost of ``info_bits / repeat_s`` bit/s, counted apart as the
       leader's).
    2. **Silence reveals a loss.** Neighbour j transmits at least once per
       ``tau_max_j`` and the leader once per ``repeat_s``; no message from a
       sender for longer than that plus the link's configured delay, jitter
       and one step means at least one was lost. The vessel then samples at
       once (its sensing is local and fresh; its broadcast refreshes its own
       neighbours) -- at most once per such interval per silent sender, so a
       partitioned neighbour cannot make it sample every step.
    3. **The innovation of a sample** (measured error minus the error the
       vessel had predicted for that instant, per axis) measures how wrong the
       prediction was -- what a stale index (a lost message) does. When it
       exceeds ``innovation_gain`` x the band ``delta_i G(t)``, the vessel
       halves its own cap on the next interval (down to ``tau_floor_s``); each
       sample with a smaller innovation lets the cap grow by ``cap_growth``
       back towards ``tau_max``. On an ideal link innovations come only from
       quantization and stay mostly small, so the scheme sends about what the
       original does. **The drift cap** (``communication.lt_drift_cap``): the
       innovation divided by the interval since the previous sample is the
       rate at which the prediction drifted from the truth, so the next
       interval is also capped at ``band x interval / innovation`` (at least
       ``tau_floor_s``), the time the prediction error takes to reach the band
       again at that rate. The halving alone misses both failures seen at the
       edge of 0.5 m: a neighbour's index held 9 levels off its velocity after
       a burst (an innovation of 0.19 m within 0.07 s, under 2 x the band, then
       0.44 s without a sample: 0.52 m), and a vessel with tau_max = 5 s
       drifting 0.1-0.2 m/s on quantization alone for 4-5 s (0.53 m). The
       Step 1 crossing bounds the *predicted* error by the band; this bounds
       the prediction's error by it, as far as the last drift tells.
    4. **A silent neighbour's held index** is replaced (``communication.lt_stale``):
       by the vessel's own last broadcast index (``"own"``, the default: in a
       settled formation every vessel moves with the leader, so the own velocity
       is a better prior than a value from before the loss), kept (``"keep"``),
       or by the neighbour's mean velocity between two relative fixes and the
       own odometry (``"track"``). The leader's index is never replaced (the
       leader repeats it, rule 1). Figures in the README.
    5. **A neighbour suspected lost is sensed around and asked to re-send**
       (``communication.lt_request``). Rules 2-4 wait for tau_max_j, but a
       neighbour that is moving sends every few tenths of a second, and a
       burst of a few of its messages then leaves the receiver predicting with
       a wrong velocity for seconds (measured: a vessel 0.9 m off its slot
       after 2.9 s of a neighbour's lost messages, just under the 3 s limit).
       So a neighbour silent for longer than ``lt_suspect_factor`` times its
       latest interval between two received messages (at least
       ``lt_suspect_floor_s``), plus the link's known delay, is *suspected*:
       the vessel samples (as rule 2) and sends it a **request**, a spare word
       of the index pair's width addressed to j
       (:meth:`~usvfleet.agents.quantizer.IndexCodec.encode_request`; the
       message size stays the index width). It repeats the request while j
       stays silent, after ``lt_request_retry_s`` and then at doubling
       intervals up to j's silence limit, so a partitioned neighbour costs a
       few requests per silence interval, not one per step; a neighbour found
       silent by rule 2 is asked the same way. A vessel that receives a
       request addressed to it samples and broadcasts as soon as tau_min
       allows. The sender cannot know that its messages are lost; the
       receiver can, and its request also moves a bursty link's loss chain on.
       The leader is never asked (it only transmits; it repeats, rule 1).
    6. **While the leader is silent, sense often** (``lt_blind_sample_s``):
       a vessel that sees the leader and has heard nothing from it for longer
       than its silence limit samples at least every ``lt_blind_sample_s``, so
       its law runs on measured rather than predicted error until the leader
       is heard again (its index is a reference nobody else can supply).
       Rules 5 and 6 cost nothing on an ideal link apart from the suspicions
       raised by a neighbour lengthening its own interval (README: 21.6
       against 17.2 bit/s per vessel).

    Under ``[communication] coding = "change"`` the code is resynchronised **by
    request** (``communication.lt_change_full = "request"``, the default): the
    receiver, not the sender, knows that a message was lost, so a receiver
    that finds a sender unsynchronised (the parity of an unchanged message, a
    change out of range, a gap) asks it as in rule 5, and asks again while the
    sender stays unsynchronised; only the answer to a request carries the full
    pair (:attr:`Strategy.full_requested`) besides the code's own full pairs
    (first message, a change of more than one level, every ``change_full_s``)
    and the leader's repeat. A request received starts the asked vessel's
    fallback of ``lt_request_fallback_s`` (its other receivers may have lost
    the same message), as do its own findings (a desynchronisation, rule 2's
    silence). Rule 5's suspicion factor is then ``lt_request_suspect_factor``
    (3, as under the index code). At 3x a neighbour that lengthens its
    interval on an ideal link looks lost (each false suspicion is a request,
    an answer and a fallback of full pairs: 14.0 bit/s per vessel on the ideal
    paper fleet); the parity bit and the requests on a desynchronisation
    already catch the losses of a neighbour that keeps sending, so 10 fires no
    false suspicion there and sends fewer bits than the paper's scheme (10.6),
    but holds fewer burst seeds (README, "Message coding"). ``"evidence"`` is the earlier rule: the
    leader's repeat, a sample made early by silence or by the cap, a sample
    with a large innovation and the answer to a request carry the full pair,
    and only a silence starts the fallback (``change_fallback_s``). In both,
    a suspicion (rule 5) is no proof of loss, so the suspecting vessel's own
    sample, and rule 6's, stay in the change code.
    """

    name = "self-triggered-lt"
    label = "self-triggered, loss-tolerant (index only)"
    colour = "#9467bd"
    marker = "*"
    asks = True

    def __init__(self) -> None:
        self.cap_s: float | None = None  # current cap on the interval to the next sample (s)
        self.silence_mark_s: dict[int, float] = {}  # per sender: when silence was last acted on (s)
        self.silent: list[int] = []  # senders found silent at this step
        # rule 5, per silent neighbour: (time of the last request, next request due, retry interval) in s
        self.asking: dict[int, tuple[float, float, float]] = {}
        self.suspected: list[int] = []  # neighbours suspected at this step
        self.rx_seen: dict[int, float] = {}  # per neighbour: its latest reception seen by rule 5 (s)
        self.rx_gap: dict[int, float] = {}  # per neighbour: interval between its latest two receptions (s)
        self.suspect_mark: dict[int, float] = {}  # per neighbour: when it was last suspected (s)
        self.unsynced: list[int] = []  # neighbours found unsynchronised since the last requests (change code)

    def _silent_sender(self, agent, t_s: float) -> bool:
        cfg = agent.cfg
        found = False
        for j, limit in cfg.sender_silence_s:
            since = max(agent.last_rx_s.get(j, 0.0), self.silence_mark_s.get(j, 0.0))
            if t_s - since > limit:
                self.silence_mark_s[j] = t_s
                found = True
                self.silent.append(j)
        return found

    def _suspect_sender(self, agent, t_s: float) -> bool:
        """Rule 5: a neighbour silent for much longer than its latest interval is suspected lost."""
        cfg = agent.cfg
        found = False
        for j, slack in cfg.sender_slack_s:
            if j == 0:
                continue
            rx = agent.last_rx_s.get(j)
            if rx is None:
                continue
            seen = self.rx_seen.get(j)
            if seen != rx:
                if seen is not None:
                    self.rx_gap[j] = rx - seen
                self.rx_seen[j] = rx
            gap = self.rx_gap.get(j)
            if gap is None or self.suspect_mark.get(j, -math.inf) >= rx:
                continue
            if t_s - rx > max(cfg.lt_suspect_factor * gap, cfg.lt_suspect_floor_s) + slack:
                self.suspect_mark[j] = t_s
                self.suspected.append(j)
                found = True
        return found

    def sample_due(self, agent, t_s, psi_rad, changed, sense):
        cfg = agent.cfg
        if self.cap_s is None:
            self.cap_s = cfg.trigger.tau_max_s
        due, _ = super().sample_due(agent, t_s, psi_rad, changed, sense)
        self.silent.clear()
        self.suspected.clear()
        suspect = agent.asks and self._suspect_sender(agent, t_s)
        self.full_requested = False
        by_request = cfg.resync_by_request
        last = agent.last_trigger_s
        if not due and last is not None:
            since = t_s - last
            if since + DUE_EPS_S >= cfg.trigger.tau_min_s:
                silent = self._silent_sender(agent, t_s)
                capped = since >= self.cap_s - DUE_EPS_S
                due = silent or agent.requested or capped or suspect
                # change code: a sample made early by silence or by the cap resynchronises (a full
                # pair), and so does the answer to a request (the asker may have lost a change). A
                # suspicion (rule 5) is no proof of loss -- it also follows a neighbour lengthening its
                # interval on an ideal link -- so its own sample and rule 6's stay in the change code.
                # lt_change_full = "request": only the answer; the receiver that lost a message asks for it
                self.full_requested = agent.requested or (not by_request and (silent or capped))
                blind = cfg.lt_blind_sample_s
                if not due and blind > 0.0 and cfg.sees_leader and since + DUE_EPS_S >= blind:
                    due = t_s - agent.last_rx_s.get(0, 0.0) > agent.gap_limit_s[0]  # rule 6
        self.loss_found = bool(self.silent)
        if not due:
            return False, None
        agent.requested = False  # any sample answers a pending request
        measurement = sense()
        for j in self.silent:  # communication.lt_stale: what a silent sender's held index becomes
            if cfg.lt_stale == "own" and j != 0:
                agent.replace_held(j)
            elif cfg.lt_stale == "track":
                value = agent.tracked_velocity(j, t_s, measurement, psi_rad)
                if value is not None:
                    agent.replace_held(j, value)
        agent.record_fixes(t_s, measurement, psi_rad)
        if last is not None:
            innovation = self._innovation(agent, measurement, psi_rad)
            band = cfg.trigger.band(t_s)
            if innovation > cfg.lt_innovation_gain * band:
                self.cap_s = max(cfg.lt_tau_floor_s, 0.5 * min(self.cap_s, t_s - last))
                self.full_requested = self.full_requested or not by_request
            else:
                self.cap_s = min(cfg.trigger.tau_max_s, self.cap_s * cfg.lt_cap_growth)
            if cfg.lt_drift_cap and innovation > 0.0:  # the time the prediction error takes to reach the band
                self.cap_s = min(self.cap_s, max(cfg.lt_tau_floor_s, band * (t_s - last) / innovation))
        return True, measurement

    @staticmethod
    def _innovation(agent, measurement: RelativeMeasurement, psi_rad: float) -> float:
        """Measured minus predicted sampled error, the larger axis (m): how wrong the prediction is."""
        ex, ey = agent.error_from(measurement, psi_rad)
        return max(abs(ex - agent.se[0]), abs(ey - agent.se[1]))

    def requests(self, agent, t_s):
        cfg = agent.cfg
        if not agent.asks:
            return []
        by_request = cfg.resync_by_request
        for j in self.silent + self.suspected + self.unsynced:
            if j != 0 and j not in self.asking:  # the leader is not asked: it repeats (rule 1)
                self.asking[j] = (t_s, t_s, cfg.lt_request_retry_s)
        self.unsynced.clear()
        out = []
        limits = agent.gap_limit_s  # per sender: its silence limit (s)
        for j, (asked_s, due_s, retry_s) in list(self.asking.items()):
            # j was heard since the last request (and, when resynchronising by request, in sync again)
            if agent.last_rx_s.get(j, -math.inf) > asked_s and not (by_request and not agent.decoders[j].synced):
                del self.asking[j]
            elif t_s + DUE_EPS_S >= due_s:
                out.append(j)
                self.asking[j] = (t_s, t_s + retry_s, min(2.0 * retry_s, limits[j]))
        return out

    def on_unsynced(self, agent, sender):
        if agent.cfg.lt_stale == "own" and sender != 0:  # rule 4 while the change code is unsynchronised
            agent.replace_held(sender)
        if agent.cfg.resync_by_request:  # ask the sender for the full pair
            self.unsynced.append(sender)

    def leader_interval_s(self, period_s, repeat_s):
        return repeat_s

    def leader_guaranteed_s(self, period_s, repeat_s):
        return repeat_s

    def leader_sends(self, last_sent_s, t_s, value, last, period_s):
        return value != last or (last_sent_s is not None and t_s - last_sent_s >= period_s - DUE_EPS_S)

    def leader_full(self, value, last):
        return value == last  # the repeat exists to resynchronise


@register
class EventTriggered(Strategy):
    """Continuous monitoring of eq. (8) taken literally: sense every step, trigger when the
    measured error leaves the band around the error *sampled at the last trigger*.

    Between samples the error moves with the formation (the leader moves, the
    neighbours move), so the held reference goes stale by construction and the
    rule fires on motion it already knows about; :class:`EventTriggeredPredicted`
    is the fair variant.
    """

    name = "event-triggered"
    label = "event-triggered (literal: held sampled error, continuous sensing)"
    colour = "#ff7f0e"
    marker = "s"

    def senses_at(self, agent, t_s):
        return True  # continuous sensing: every step

    def sample_due(self, agent, t_s, psi_rad, changed, sense):
        measurement = sense()
        ex, ey = agent.error_from(measurement, psi_rad)
        trig = agent.cfg.trigger
        since = None if agent.last_trigger_s is None else t_s - agent.last_trigger_s
        if since is None:
            return True, measurement
        if since + DUE_EPS_S < trig.tau_min_s:
            return False, measurement
        band = trig.band(t_s)
        due = (abs(ex - agent.s_sampled[0]) > band or abs(ey - agent.s_sampled[1]) > band
               or since >= trig.tau_max_s - DUE_EPS_S)
        return due, measurement


@register
class EventTriggeredPredicted(Strategy):
    """Continuous sensing with the self-triggered scheme's prediction: trigger when the
    measured error leaves the band around the *predicted* error ``s_i^e(t)``.

    ``s_i^e`` is what the vessel already dead-reckons between samples (own
    on-board velocity, received indices, ``hold = predict``), i.e. exactly what
    the self-triggered scheme's crossing time is computed for; an event then
    means "the prediction is wrong by more than ``delta_i G(t)``", not "the
    formation moved". Same tau_min/tau_max clamps as the literal rule.
    """

    name = "event-triggered-predict"
    label = "event-triggered (fair: predicted error, continuous sensing)"
    colour = "#8c564b"
    marker = "P"

    def senses_at(self, agent, t_s):
        return True  # continuous sensing: every step

    def sample_due(self, agent, t_s, psi_rad, changed, sense):
        measurement = sense()
        ex, ey = agent.error_from(measurement, psi_rad)
        trig = agent.cfg.trigger
        since = None if agent.last_trigger_s is None else t_s - agent.last_trigger_s
        if since is None:
            return True, measurement
        if since + DUE_EPS_S < trig.tau_min_s:
            return False, measurement
        band = trig.band(t_s)
        due = (abs(ex - agent.se[0]) > band or abs(ey - agent.se[1]) > band
               or since >= trig.tau_max_s - DUE_EPS_S)
        return due, measurement


class _Periodic(Strategy):
    periodic = True

    def sample_due(self, agent, t_s, psi_rad, changed, sense):
        return self.senses_at(agent, t_s), None

    def senses_at(self, agent, t_s):
        last = agent.last_trigger_s
        return last is None or t_s - last >= agent.cfg.period_s - DUE_EPS_S


@register
class PeriodicIndex(_Periodic):
    """Sample and broadcast the index pair every ``period_s``."""

    name = "periodic-index"
    label = "periodic, index pair"
    colour = "#2ca02c"
    marker = "^"


@register
class PeriodicRaw(_Periodic):
    """Sample and broadcast float64 velocities every ``period_s`` (no quantizer)."""

    name = "periodic-raw"
    label = "periodic, raw float64"
    colour = "#d62728"
    marker = "D"
    raw = True


STRATEGY_NAMES: tuple[str, ...] = tuple(STRATEGIES)
