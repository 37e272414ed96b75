"""Communication strategies (usvfleet.agents.strategy): one object each, read by scenario and report."""

from __future__ import annotations

import pytest

from usvfleet.agents.quantizer import IndexCodec, RawCodec
from usvfleet.agents.strategy import STRATEGIES, STRATEGY_NAMES, Strategy, make_strategy, register
from usvfleet.agents.vessel import LeaderBeacon
from usvfleet.config import scenario as S
from usvfleet.experiments import report


def test_registry_lists_the_strategies_in_report_order() -> None:
    assert STRATEGY_NAMES == ("self-triggered", "self-triggered-lt", "event-triggered", "event-triggered-predict",
                              "periodic-index", "periodic-raw")
    assert all(STRATEGIES[name].name == name for name in STRATEGY_NAMES)


def test_scenario_accepts_exactly_the_registered_names() -> None:
    base = S.load("paper")
    for name in STRATEGY_NAMES:
        data = base.model_dump(mode="json")
        data["communication"]["strategy"] = name
        assert S.validate_data(data).communication.strategy == name
    data = base.model_dump(mode="json")
    data["communication"]["strategy"] = "telepathy"
    with pytest.raises(S.ScenarioError, match="communication.strategy"):
        S.validate_data(data)
    enum = S.json_schema()["$defs"]["CommunicationConfig"]["properties"]["strategy"]["enum"]
    assert tuple(enum) == STRATEGY_NAMES


def test_report_styles_come_from_the_strategies() -> None:
    assert report.STRATEGIES == STRATEGY_NAMES
    assert report.STRATEGY_COLOURS == {n: STRATEGIES[n].colour for n in STRATEGY_NAMES}
    assert len(set(report.STRATEGY_COLOURS.values())) == len(STRATEGY_NAMES)


def test_codec_follows_the_strategy() -> None:
    assert isinstance(make_strategy("periodic-raw").codec(31), RawCodec)
    for name in ("self-triggered", "event-triggered", "periodic-index"):
        codec = make_strategy(name).codec(31)
        assert isinstance(codec, IndexCodec) and codec.info_bits == 10


def test_unknown_strategy_names_the_known_ones() -> None:
    with pytest.raises(KeyError, match="self-triggered"):
        make_strategy("telepathy")


def test_registering_a_name_twice_is_refused() -> None:
    class Duplicate(Strategy):
        name = "self-triggered"
        label = "again"

    with pytest.raises(ValueError, match="twice"):
        register(Duplicate)
    assert STRATEGIES["self-triggered"] is not Duplicate


def test_leader_sends_on_change_or_at_the_period() -> None:
    on_change = LeaderBeacon(3.0, 31, "self-triggered")
    sent = [on_change.step(0.01 * k, 1.0, 0.0 if k < 5 else 0.5) is not None for k in range(10)]
    assert sent == [True, False, False, False, False, True, False, False, False, False]
    periodic = LeaderBeacon(3.0, 31, "periodic-index", period_s=0.03)
    sent = [periodic.step(0.01 * k, 1.0, 0.0) is not None for k in range(7)]
    assert sent == [True, False, False, True, False, False, True]


def _paper(strategy: str, duration_s: float = 20.0, loss: float = 0.0, model: str = "bernoulli", seed: int = 0):
    data = S.load("paper").model_dump(mode="python")
    data.update(duration_s=duration_s, seed=seed)
    data["communication"] = {"strategy": strategy}
    if loss:
        data["network"] = {"default": {"loss_model": model, "loss": loss, **({"burst_length": 5.0} if model == "gilbert" else {})}}
    from usvfleet.inproc import simulate

    return simulate(S.validate_data(data))


def _late_max_error(res, from_s: float = 12.0) -> float:
    import numpy as np

    rec = res.recorder
    late = rec.t[: rec.rows] >= from_s
    return float(np.linalg.norm(rec.errors()[late], axis=-1).max())


def test_loss_tolerant_costs_little_on_an_ideal_link_and_holds_under_loss() -> None:
    orig = _paper("self-triggered")
    lt = _paper("self-triggered-lt")
    bits = lambda r: sum(r.summary[str(i)]["bits_sent"] for i in range(1, 6))  # noqa: E731
    assert bits(lt) <= 1.5 * bits(orig)
    assert lt.summary["leader"]["messages_sent"] > orig.summary["leader"]["messages_sent"]  # the leader repeats
    lossy_orig = _paper("self-triggered", loss=0.4)
    lossy_lt = _paper("self-triggered-lt", loss=0.4)
    assert _late_max_error(lossy_lt) < 0.5 < _late_max_error(lossy_orig)


def test_silence_makes_a_loss_tolerant_vessel_sample() -> None:
    # every message lost: the original vessels sample only at their own schedule, the loss-tolerant
    # ones also when a sender has been silent beyond its tau_max (+ delay + a step)
    orig = _paper("self-triggered", duration_s=10.0, loss=1.0)
    lt = _paper("self-triggered-lt", duration_s=10.0, loss=1.0)
    assert sum(lt.summary[str(i)]["triggers"] for i in range(1, 6)) > sum(orig.summary[str(i)]["triggers"] for i in range(1, 6))


def test_fair_event_triggered_settles_where_the_literal_one_does_not() -> None:
    literal = _paper("event-triggered")
    fair = _paper("event-triggered-predict")
    assert _late_max_error(fair) < 0.5
    assert sum(fair.summary[str(i)]["triggers"] for i in range(1, 6)) < sum(literal.summary[str(i)]["triggers"] for i in range(1, 6))


@pytest.mark.parametrize("stale", ["own", "track"])
def test_a_silent_neighbours_held_index_is_replaced(stale: str) -> None:
    import dataclasses

    from usvfleet.agents.vessel import VesselAgent
    from usvfleet.config.builder import vessel_config
    from usvfleet.plant.sensors import RelativeMeasurement

    sc = S.load("paper").with_overrides(communication={"strategy": "self-triggered-lt"})
    cfg = dataclasses.replace(vessel_config(sc, S.resolve(sc), 1), lt_stale=stale)
    agent = VesselAgent(cfg)  # vessel 1: neighbours 2 and 3, sees the leader
    assert cfg.neighbours == (2, 3)
    agent.own_x, agent.own_y = 4, -1
    agent.nbr_x[2], agent.nbr_y[2] = 9, 9  # an old index of neighbour 2
    agent.sum_x, agent.sum_y = 9, 9
    at0 = RelativeMeasurement(neighbours=((-5.0, 5.0), (5.0, -5.0)), leader=(0.0, 0.0))
    agent.record_fixes(0.0, at0, 0.0)
    if stale == "own":
        agent.replace_held(2)
        assert (agent.nbr_x[2], agent.nbr_y[2]) == (4, -1)
    else:  # neighbour 2 moved 2 m along +x in 1 s while the vessel stood still: index round(2 / (6/31)) = 10
        assert agent.odometry == [0.0, 0.0]
        at1 = RelativeMeasurement(neighbours=((-3.0, 5.0), (5.0, -5.0)), leader=(0.0, 0.0))
        value = agent.tracked_velocity(2, 1.0, at1, 0.0)
        assert value == (10, 0)
        agent.replace_held(2, value)
        assert (agent.nbr_x[2], agent.nbr_y[2]) == (10, 0)
    assert (agent.sum_x, agent.sum_y) == (agent.nbr_x[2], agent.nbr_y[2])  # the sums follow


def _lt_agent(vessel: int = 1, strategy: str = "self-triggered-lt"):
    from usvfleet.agents.vessel import VesselAgent
    from usvfleet.config.builder import vessel_config

    sc = S.load("paper").with_overrides(communication={"strategy": strategy})
    return VesselAgent(vessel_config(sc, S.resolve(sc), vessel))


def _still(agent, t_s: float, inbox=()):
    from usvfleet.plant.sensors import RelativeMeasurement

    m = RelativeMeasurement(neighbours=tuple((-5.0, 5.0) for _ in agent.cfg.neighbours), leader=(0.0, 0.0))
    return agent.step(t_s, 0.0, 0.0, 0.0, 0.0, list(inbox), lambda: m)


def test_a_request_makes_the_addressed_vessel_sample_and_nobody_else() -> None:
    asked, other, paper = _lt_agent(), _lt_agent(), _lt_agent(strategy="self-triggered")
    t = 0.0
    for a in (asked, other, paper):
        assert _still(a, t).triggered  # the first step samples
    t = asked.cfg.trigger.tau_min_s + 0.01
    to_1, to_3 = asked.codec.encode_request(1), asked.codec.encode_request(3)
    assert _still(asked, t, [(2, to_1)]).triggered
    assert not _still(other, t, [(2, to_3)]).triggered  # addressed to vessel 3
    assert not _still(paper, t, [(2, to_1)]).triggered and paper.malformed == 1  # the paper's scheme: malformed
    assert asked.requests_received == 1 and other.requests_received == 0 and asked.malformed == 0


def test_a_suspected_neighbour_is_asked_again_at_doubling_intervals_until_heard() -> None:
    a = _lt_agent()  # vessel 1: neighbours 2, 3 and the leader
    dt = a.cfg.dt_s
    index_msg = a.codec.encode(0, 0)
    asked_at = []
    for k in range(0, 400):
        t = round(k * dt, 10)
        inbox = [(3, index_msg), (0, index_msg)] if k % 10 == 0 else []  # 3 and the leader: every 0.1 s
        if k in (0, 10):
            inbox.append((2, index_msg))  # neighbour 2: twice 0.1 s apart, then silent ...
        if k == 300:
            inbox.append((2, index_msg))  # ... until t = 3 s
        res = _still(a, t, inbox)
        for payload in res.requests:
            assert a.codec.decode_request(payload) == 2
            asked_at.append(t)
    slack = dict(a.cfg.sender_slack_s)[2]
    first = 0.1 + max(a.cfg.lt_suspect_factor * 0.1, a.cfg.lt_suspect_floor_s) + slack
    assert asked_at and first < asked_at[0] <= first + dt + 1e-9
    gaps = [round(b - c, 6) for b, c in zip(asked_at[1:], asked_at)]
    assert gaps[:3] == [0.2, 0.4, 0.8]  # lt_request_retry_s, then doubling ...
    assert max(asked_at) < 3.0  # ... and no request once it was heard again
    assert a.requests_sent == len(asked_at) and a.bits_sent >= 10 * len(asked_at)


def test_requests_hold_the_formation_through_bursts_where_silence_alone_does_not() -> None:
    from usvfleet.config import defaults as D

    try:  # rules 1-4 as they were before rules 5-6 (without the drift cap of rule 3, which holds seed 1 alone)
        D.set_defaults(communication__lt_request=False, communication__lt_blind_sample_s=0.0,
                       communication__lt_drift_cap=False)
        without = _paper("self-triggered-lt", duration_s=40.0, loss=0.4, model="gilbert", seed=1)
    finally:
        D.reset_defaults()
    with_requests = _paper("self-triggered-lt", duration_s=40.0, loss=0.4, model="gilbert", seed=1)
    assert _late_max_error(with_requests, 20.0) < 0.5 < _late_max_error(without, 20.0)
    assert sum(with_requests.summary[str(i)]["requests_sent"] for i in range(1, 6)) > 0
    assert sum(without.summary[str(i)]["requests_sent"] for i in range(1, 6)) == 0
def _max_error_second_half(res) -> float:
    return _late_max_error(res, res.recorder.t[res.recorder.rows - 1] / 2)


@pytest.mark.parametrize(("model", "seed"), [("bernoulli", 14), ("gilbert", 29)])
def test_the_drift_cap_holds_former_misses_within_half_a_metre(model: str, seed: int) -> None:
    """Bernoulli seed 14: vessel 2 held a neighbour's index 9 levels off its velocity for 0.44 s after a burst
    (measured 0.52 m); GE seed 29: vessel 4 drifted for seconds on quantization alone (0.54 m). The drift cap
    samples again after band x interval / innovation and holds both."""
    from usvfleet.config import defaults as D

    try:
        D.set_defaults(communication__lt_drift_cap=False)
        before = _paper("self-triggered-lt", duration_s=40.0, loss=0.4, model=model, seed=seed)
    finally:
        D.reset_defaults()
    after = _paper("self-triggered-lt", duration_s=40.0, loss=0.4, model=model, seed=seed)
    assert _max_error_second_half(after) <= 0.5 < _max_error_second_half(before)


def test_the_next_interval_is_capped_at_the_time_the_measured_drift_takes_to_reach_the_band() -> None:
    from usvfleet.plant.sensors import RelativeMeasurement

    a = _lt_agent()  # vessel 1, standing still: its prediction never moves
    assert _still(a, 0.0).triggered
    t, shift_m = 1.0, 0.1
    # neighbour 2 measured 0.1 m further along x than at the last sample: the prediction was 0.1 m off after 1 s
    m = RelativeMeasurement(neighbours=((-5.0 + shift_m, 5.0), (-5.0, 5.0)), leader=(0.0, 0.0))
    res = a.step(t, 0.0, 0.0, 0.0, 0.0, [(2, a.codec.encode_request(1))], lambda: m)  # asked: samples now
    assert res.triggered
    band = a.cfg.trigger.band(t)
    assert shift_m < a.cfg.lt_innovation_gain * band  # not a large innovation: the halving does not fire
    assert a.strategy.cap_s == pytest.approx(band * t / shift_m)  # ... but the drift does, below tau_max
    assert a.strategy.cap_s < a.cfg.trigger.tau_max_s


# ---------------------------------------------------------------- message coding
def _coded(strategy: str, coding: str, **comm):
    base = S.load("paper")
    data = base.model_dump(mode="json")
    data["communication"].update(strategy=strategy, coding=coding, **comm)
    return S.validate_data(data)


def test_coding_applies_to_every_index_strategy_and_is_validated() -> None:
    from usvfleet.agents.quantizer import ChangeCodec

    for name in STRATEGY_NAMES:
        if STRATEGIES[name].raw:
            with pytest.raises(S.ScenarioError, match="communication.coding"):
                _coded(name, "change")
            continue
        sc = _coded(name, "change")
        assert isinstance(make_strategy(name).codec(31, sc.communication.coding), ChangeCodec)
    with pytest.raises(S.ScenarioError, match="communication.coding"):
        _coded("self-triggered", "delta")
    assert S.load("paper").communication.coding == "index"


def test_vessel_resynchronises_after_a_scripted_loss() -> None:
    """periodic-index, change code: a lost message shows as a gap; changes wait for the next full pair."""
    from usvfleet.agents.quantizer import ChangeCodec, ChangeEncoder
    from usvfleet.config.builder import build_agent
    from usvfleet.plant.sensors import RelativeMeasurement

    sc = _coded("periodic-index", "change", period_s=0.4)
    agent = build_agent(sc, 1)
    j = agent.cfg.neighbours[0]
    m = RelativeMeasurement(tuple((1.0, 0.0) for _ in agent.cfg.neighbours),
                            (0.0, 0.0) if agent.cfg.sees_leader else None)
    enc = ChangeEncoder(ChangeCodec(31), float("inf"))
    script = [(0.01, (2, 3), True), (0.41, (3, 3), False), (0.81, (4, 3), True), (1.21, (4, 4), True),
              (1.61, (4, 4), "full")]  # (arrival, sender's pair, delivered)
    seen, sent_bits = [], []
    for step in range(0, 170):
        t = round(step * 0.01, 2)
        inbox = []
        for at, pair, fate in script:
            if abs(at - t) < 1e-9:
                payload = enc.encode(pair, at, full=fate == "full")
                if fate:
                    inbox.append((j, payload))
        if step == 121:
            inbox.append((j, b"\x00"))  # no end bit: malformed, counted and dropped
        res = agent.step(t, 1.0, 0.0, 0.0, 0.0, inbox, lambda: m)
        if res.payload is not None:
            sent_bits.append(agent.codec.info_bits_of(res.payload))
        if inbox:
            seen.append((t, (agent.nbr_x[j], agent.nbr_y[j])))
    # 0.81 s: silence of 0.8 s > period + one step reveals the lost change; its change and the next are
    # ignored (the held pair stays (2, 3)) until the full pair at 1.61 s
    assert seen == [(0.01, (2, 3)), (0.81, (2, 3)), (1.21, (2, 3)), (1.61, (4, 4))]
    stats = agent.change_stats()
    assert stats["change_desyncs_rx"] == 1 and stats["change_ignored_rx"] == 2 and agent.malformed == 1
    # sends at 0, 0.4, ... 1.6 s; after the evidence of loss (0.81 s) all full pairs (the fallback)
    assert len(sent_bits) == 5 and sent_bits[0] == 10 and sent_bits[3:] == [10, 10]
    assert agent.bits_sent == sum(sent_bits)


def test_periodic_raw_survives_bit_corruption() -> None:
    # a flipped exponent bit makes a finite but huge float (seed 4 once crashed the receivers' sums
    # with an OverflowError, seed 3 made the positions NaN): the receiver rejects it, so the link
    # emulator reports it as corrupt-rejected
    import numpy as np

    from usvfleet.inproc import simulate

    data = S.load("paper").model_dump(mode="python")
    data.update(duration_s=10.0, seed=4)
    data["communication"] = {"strategy": "periodic-raw"}
    data["network"] = {"default": {"corrupt": 0.3, "bit_error_rate": 0.02}}
    res = simulate(S.validate_data(data))
    assert res.summary["network"]["total"]["dropped"]["corrupt-rejected"] > 0
    assert np.isfinite(res.recorder.errors()).all()


def test_change_code_resynchronises_by_request() -> None:
    """self-triggered-lt, change code: a receiver that finds a sender unsynchronised asks it; the asked vessel
    answers with a full pair and keeps sending full pairs for lt_request_fallback_s."""
    from usvfleet.agents.quantizer import ChangeCodec, ChangeEncoder
    from usvfleet.config.builder import build_agent
    from usvfleet.plant.sensors import RelativeMeasurement

    sc = _coded("self-triggered-lt", "change")
    asker, asked = build_agent(sc, 1), build_agent(sc, 2)
    assert asker.cfg.resync_by_request and asker.cfg.lt_suspect_factor == 3.0
    still = lambda a: RelativeMeasurement(tuple((-5.0, 5.0) for _ in a.cfg.neighbours), (0.0, 0.0))  # noqa: E731
    enc = ChangeEncoder(ChangeCodec(31), float("inf"))
    full = enc.encode((4, 1), 0.0, full=True)
    enc.encode((5, 1), 0.1)  # a change of one level, lost on the way to the asker
    same = enc.encode((5, 1), 0.2)  # its parity no longer matches the held (4, 1)
    assert asker.step(0.0, 0.0, 0.0, 0.0, 0.0, [(2, full)], lambda: still(asker)).requests == ()
    res = asker.step(0.2, 0.0, 0.0, 0.0, 0.0, [(2, same)], lambda: still(asker))
    assert [asker.codec.decode_request(r) for r in res.requests] == [2]
    assert not asker.decoders[2].synced

    bits = []
    heard = asked.codec.encode_full(0, 0)  # its neighbours and the leader, every 0.5 s: nobody is silent
    for k in range(0, 200):  # the asked vessel, 2 s; asked at 1 s
        t = round(k * 0.01, 2)
        inbox = [(j, heard) for j in (*asked.cfg.neighbours, 0)] if k % 50 == 0 else []
        if k == 100:
            inbox.append((1, asker.codec.encode_request(2)))
        res = asked.step(t, 0.0, 0.0, 0.0, 0.0, inbox, lambda: still(asked))
        if res.payload is not None:
            bits.append((t, asked.codec.info_bits_of(res.payload)))
    assert asked.cfg.change_fallback_s == 3.0  # communication.lt_request_fallback_s
    assert asked.loss_seen_s == 1.0  # the request started the fallback (nothing else did: nobody was silent)
    assert bits[:2] == [(0.0, 10), (1.0, 10)]  # the first message; the answer to the request, a full pair


@pytest.mark.parametrize("strategy", STRATEGY_NAMES)
def test_sensing_announced_for_the_next_step_always_happens(strategy: str, monkeypatch) -> None:
    """``senses_at`` is a promise: the fleet's plant measures in advance for a vessel that makes it, and a
    measurement taken and not used would draw the noise generator out of the in-process order. Checked
    step by step over a lossy paper run (the loss-tolerant rules fire), and the promise covers most sensing."""
    from usvfleet.agents import vessel as V

    counts = {"promised": 0, "kept": 0, "sensed": 0}
    step = V.VesselAgent.step

    def watched(self, t_s, u, v, r, psi, inbox, sense):
        promised = getattr(self, "_promised", None)
        calls = []

        def counting_sense():
            calls.append(t_s)
            return sense()

        res = step(self, t_s, u, v, r, psi, inbox, counting_sense)
        if promised is not None and abs(promised - t_s) < 1e-12:
            counts["promised"] += 1
            counts["kept"] += bool(calls)
        counts["sensed"] += bool(calls)
        t_next = round(t_s / 0.01 + 1) * 0.01  # the paper's dt, as the plant computes the next step's time
        self._promised = t_next if self.senses_at(t_next) else None
        return res

    monkeypatch.setattr(V.VesselAgent, "step", watched)
    _paper(strategy, duration_s=8.0, loss=0.3)
    assert counts["kept"] == counts["promised"]
    # every sensing but the first (step 0) is known a step ahead, except under self-triggered-lt, whose
    # silence and request rules come with the step
    floor = 0.5 if strategy == "self-triggered-lt" else 0.99
    assert counts["promised"] >= floor * (counts["sensed"] - 5)
