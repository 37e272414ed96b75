"""Report of a sweep: ``DIR/report.md`` with tables and PNG plots, from ``DIR/results.csv``.

``write_report(DIR)`` reads ``results.csv``, ``grid.json`` and the runs'
``summary.json`` (and ``radio.csv`` where kept) and writes

``report.md``
    The headline, the definitions, the ideal-link comparison of the
    strategies, the breaking points, one section per block and the failed runs.
``block_<name>.png``
    Per block with a stress axis (the axes other than the strategy; the first
    is the x axis, the others give one column of panels per combination):
    steady-state RMS error (median over seeds, band = min..max), fraction of
    seeds that converge, information bits per vessel per second, per strategy.
``bits_per_strategy.png``
    Information bits per vessel per second and link-level bits per second
    (every copy on every directed link, overhead included), per strategy.
``tradeoff.png``
    Bits per vessel per second against steady-state error for every run, with
    the Pareto front of the ideal-link (baseline) runs and of all runs.
``trigger_rates.png``
    Distribution of the per-vessel transmission rates per strategy, and of the
    inter-event times of the triggered strategies.

Definitions (also written into the report)
------------------------------------------
*converges*: a run converges if it settles: every vessel stays within
``tolerance_m`` (default 0.5 m) of its slot from its convergence time to the
end, and that time lies in the first three quarters of the run (column
``converged`` of :mod:`usvfleet.experiments.metrics`). A condition (strategy, axis value)
*converges* if at least half of its seeds converge. Along an axis, in
increasing stress, a strategy *first fails* at the first value where it does
not converge, *stops converging* at the first value from which on no tested
value converges, and *loses the formation* from the first value from which on
the median steady-state RMS error stays above ``lost_rms_m`` (default 1 m).

*point*: on ideal links a strategy with its message coding
(``communication.coding``, column ``coding``) and, if periodic, its period is
one point of bits against error; the Pareto front and the self-triggered
family's distance to the cheapest periodic-index setting (either coding)
are taken over these points.

*comparable formation error*: the headline compares the self-triggered
scheme (index code) with the cheapest periodic-raw setting (over the tested periods, ideal
links) whose median steady-state RMS error is no larger than the
self-triggered one's times ``1 + comparable_slack`` (default 0). Bits are the
followers' information bits (``bits_sent`` of the summaries); the same ratio
is recomputed from the fate logs (``radio.csv``) of the runs involved when
they were kept.

Run ``python -m usvfleet.experiments.report DIR`` to rebuild the report of a sweep.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from usvfleet.agents.strategy import STRATEGIES as STRATEGY_CLASSES
from usvfleet.agents.strategy import STRATEGY_NAMES

STRATEGIES = STRATEGY_NAMES
STRATEGY_COLOURS = {name: cls.colour for name, cls in STRATEGY_CLASSES.items()}
STRATEGY_MARKERS = {name: cls.marker for name, cls in STRATEGY_CLASSES.items()}
STRATEGY_AXIS = "communication.strategy"

AXIS_LABELS = {
    "network.default.loss": "loss rate",
    "network.default.delay_s": "one-way delay (s)",
    "network.default.jitter_s": "jitter (s)",
    "network.default.rate_bps": "link capacity (bit/s)",
    "network.default.burst_length": "mean burst length (messages)",
    "network.default.overhead_bits": "header (bit)",
    "network.default.queue_policy": "queue",
    "network.default.queue_limit": "queue limit (messages)",
    "network.default.range_m": "radio range (m)",
    "communication.period_s": "period (s)",
    "quantizer.levels": "quantizer levels P",
    "n_vessels": "number of vessels",
    "delta": "trigger threshold delta",
    "partition": "partition schedule",
}
DECREASING_STRESS = ("network.default.rate_bps", "network.default.range_m")
"""Axes whose stress grows as the value falls (plotted and ordered from large to small)."""


# =====================================================================
# Loading


def load_rows(out: Path) -> list[dict[str, Any]]:
    """Rows of ``DIR/results.csv`` with ``params`` decoded."""
    from usvfleet.experiments.results import read_results

    rows = read_results(Path(out) / "results.csv")
    for row in rows:
        try:
            row["params"] = json.loads(row.get("params") or "{}")
        except ValueError:
            row["params"] = {}
    return rows


def _ok(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if r.get("status") == "ok"]


def _median(values: Iterable[float]) -> float:
    vals = [v for v in values if isinstance(v, float) and not math.isnan(v)]
    return statistics.median(vals) if vals else math.nan


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def axis_label(axis: str) -> str:
    """Human label of an axis name."""
    return AXIS_LABELS.get(axis, axis)


def value_label(value: Any) -> str:
    """Human label of an axis value (``inf`` = unlimited)."""
    if _is_number(value):
        if value == math.inf:
            return "unlimited"
        return f"{value:g}"
    if isinstance(value, str):
        return value
    if isinstance(value, list) and all(_is_number(v) for v in value):
        lo, hi = min(value), max(value)
        return f"per vessel {lo:g}..{hi:g}" if lo != hi else f"{lo:g}"
    text = json.dumps(value)
    return text if len(text) < 30 else text[:27] + "..."


# =====================================================================
# Block structure


class BlockView:
    """A block's rows organised by facet, strategy and x value."""

    def __init__(self, info: dict[str, Any], rows: list[dict[str, Any]]) -> None:
        self.name = info["name"]
        self.description = info.get("description", "")
        factors = [f for f in info.get("factors", []) if f != [STRATEGY_AXIS]]
        self.x_axis: str | None = factors[0][0] if factors else None
        self.facet_axes: list[str] = [a for f in factors[1:] for a in f]
        self.rows = [r for r in rows if r.get("block") == self.name]
        values = info.get("axes", {}).get(self.x_axis, []) if self.x_axis else []
        self.numeric = bool(values) and all(_is_number(v) for v in values)
        self.x_values = self._ordered(values)

    def _ordered(self, values: list[Any]) -> list[Any]:
        unique: list[Any] = []
        for v in values:
            if v not in unique:
                unique.append(v)
        if self.numeric:
            unique.sort(reverse=self.x_axis in DECREASING_STRESS)
        return unique

    def facets(self) -> list[tuple[tuple[Any, ...], list[dict[str, Any]]]]:
        """``[(facet values, rows)]`` in first-seen order."""
        groups: dict[str, tuple[tuple[Any, ...], list[dict[str, Any]]]] = {}
        for r in self.rows:
            key_vals = tuple(r["params"].get(a) for a in self.facet_axes)
            key = json.dumps(key_vals, default=str)
            groups.setdefault(key, (key_vals, []))[1].append(r)
        return list(groups.values())

    def facet_title(self, key_vals: tuple[Any, ...]) -> str:
        return ", ".join(f"{axis_label(a)} {value_label(v)}" for a, v in zip(self.facet_axes, key_vals))

    def strategies(self, rows: list[dict[str, Any]]) -> list[str]:
        present = {r.get("strategy") for r in rows}
        return [s for s in STRATEGIES if s in present] + sorted(s for s in present if s not in STRATEGIES)

    def cells(self, rows: list[dict[str, Any]], strategy: str) -> list[tuple[Any, list[dict[str, Any]]]]:
        """``[(x, rows over seeds)]`` in stress order for one strategy."""
        out = []
        for x in self.x_values:
            cell = [r for r in rows if r.get("strategy") == strategy and r["params"].get(self.x_axis) == x]
            if cell:
                out.append((x, cell))
        return out


def cell_stats(cell: list[dict[str, Any]]) -> dict[str, float]:
    """Median/min/max over the seeds of one condition (failed runs count as not converged)."""
    ok = _ok(cell)
    rms = [r["rms_error_ss_m"] for r in ok]
    conv = [r["convergence_time_s"] for r in ok]
    n_conv = sum(1 for r in ok if r.get("converged") == 1.0)
    return {
        "n": float(len(cell)),
        "failed": float(len(cell) - len(ok)),
        "rms_median": _median(rms),
        "rms_min": min(rms) if rms else math.nan,
        "rms_max": max(rms) if rms else math.nan,
        "converged_fraction": n_conv / len(cell) if cell else math.nan,
        "conv_time_median": statistics.median(conv) if conv else math.nan,
        "bits_median": _median(r["info_bits_per_vessel_s"] for r in ok),
        "msgs_median": _median(r["messages_per_vessel_s"] for r in ok),
        "link_bits_median": _median(r["link_bits_per_s"] for r in ok),
        "delivered_median": _median(r["delivered_fraction"] for r in ok),
    }


# =====================================================================
# Headline


def breaking_points(view: BlockView, lost_rms_m: float) -> list[dict[str, Any]]:
    """Per facet and strategy: where it stops converging and where it loses the formation.

    ``stops_at``: the first tested value (in increasing stress) from which on the
    condition no longer converges at any tested value; ``first_fail``: the first
    value where it does not converge; ``lost_at``: the first value from which on
    the median steady-state RMS error stays above ``lost_rms_m``. ``None``: not
    within the tested range.
    """
    out = []
    for key_vals, rows in view.facets():
        for strategy in view.strategies(rows):
            cells = view.cells(rows, strategy)
            stats = [(x, cell_stats(cell)) for x, cell in cells]
            fails = [not st["converged_fraction"] >= 0.5 for _, st in stats]
            lost = [not st["rms_median"] <= lost_rms_m for _, st in stats]
            out.append({"facet": key_vals, "facet_title": view.facet_title(key_vals), "strategy": strategy,
                        "stops_at": _from_on(stats, fails), "first_fail": next((x for (x, _), f in zip(stats, fails)
                                                                                 if f), None),
                        "lost_at": _from_on(stats, lost), "tested": [x for x, _ in cells]})
    return out


def _from_on(stats: list[tuple[Any, dict[str, float]]], flags: list[bool]) -> Any:
    """First x from which every later flag is set (None if the last one is not)."""
    start = None
    for (x, _), flag in zip(stats, flags):
        if flag and start is None:
            start = x
        elif not flag:
            start = None
    return start


def _x_text(view: BlockView, value: Any) -> str:
    """An x value with its unit (loss rates in %)."""
    if view.x_axis == "network.default.loss" and _is_number(value):
        return f"{100 * value:g} %"
    if view.x_axis == "network.default.rate_bps" and value == math.inf:
        return "unlimited capacity"
    unit = ""
    if _is_number(value) and math.isfinite(value):
        unit = " bit/s" if view.x_axis == "network.default.rate_bps" else (" s" if view.x_axis.endswith("_s") else "")
    return value_label(value) + unit


def _stress_text(view: BlockView, value: Any, tested: list[Any]) -> str:
    if value is None:
        return f"never (tested up to {_x_text(view, tested[-1]) if tested else '?'})"
    text = _x_text(view, value)
    if tested and value == tested[0]:
        text += " (the least stress tested)"
    return text


def bits_comparison(rows: list[dict[str, Any]], baseline_blocks: list[str], slack: float, out: Path) -> dict[str, Any]:
    """The headline's bits ratio of self-triggered against periodic-raw at comparable error (see module doc)."""
    base = [r for r in _ok(rows) if r.get("block") in baseline_blocks]
    groups: dict[tuple[str, str, float], list[dict[str, Any]]] = defaultdict(list)
    for r in base:  # a point: strategy, message coding and (periodic strategies) period
        groups[(r["strategy"], coding_of(r), r["period_s"] if r["strategy"].startswith("periodic") else math.nan)
               ].append(r)
    table = []
    for (strategy, coding, period), cell in groups.items():
        table.append({"strategy": strategy, "coding": coding, "period_s": period, "runs": cell,
                      "rms": _median(r["rms_error_ss_m"] for r in cell),
                      "bits": _median(r["info_bits_total"] for r in cell),
                      "messages": _median(r["messages_total"] for r in cell),
                      "bits_per_message": _median(r["info_bits_per_message"] for r in cell),
                      "bits_per_vessel_s": _median(r["info_bits_per_vessel_s"] for r in cell),
                      "msgs_per_vessel_s": _median(r["messages_per_vessel_s"] for r in cell),
                      "link_bits_per_s": _median(r["link_bits_per_s"] for r in cell),
                      "conv": statistics.median([r["convergence_time_s"] for r in cell]),
                      "converged": sum(r["converged"] == 1.0 for r in cell) / len(cell)})
    table.sort(key=lambda e: (STRATEGIES.index(e["strategy"]) if e["strategy"] in STRATEGIES else 9,
                              e["coding"] != "index", e["period_s"] if not math.isnan(e["period_s"]) else 0.0))
    result: dict[str, Any] = {"table": table, "st": None, "raw_comparable": None, "raw_fastest": None}
    if table:
        pareto_distances(table, slack)
    result["front"] = [e for e in table if e.get("on_front")]
    st = [e for e in table if e["strategy"] == "self-triggered" and e["coding"] == "index"]
    raw = [e for e in table if e["strategy"] == "periodic-raw"]
    if not st or not raw:
        return result
    st_e = st[0]
    result["st"] = st_e
    fastest = min(raw, key=lambda e: e["period_s"])
    result["raw_fastest"] = fastest
    comparable = [e for e in raw if e["rms"] <= st_e["rms"] * (1.0 + slack)]
    if comparable:
        result["raw_comparable"] = min(comparable, key=lambda e: e["bits"])
    for e in table:
        e["ratio_to_st"] = e["bits"] / st_e["bits"] if st_e["bits"] else math.nan
    # the same from the fate logs
    fate = {}
    for key, entry in (("st", st_e), ("raw_comparable", result["raw_comparable"]), ("raw_fastest", fastest)):
        if entry is None:
            continue
        bits = [_fate_info_bits(out, r) for r in entry["runs"]]
        if all(b is not None for b in bits):
            fate[key] = statistics.median(bits)
    result["fate"] = fate
    return result


SELF_TRIGGERED_FAMILY = ("self-triggered", "self-triggered-lt")
"""Strategies judged against the best periodic-index setting in the headline."""


def pareto_distances(table: list[dict[str, Any]], slack: float = 0.0) -> None:
    """Mark the Pareto front of bits against error over all strategies and each cell's distance to it.

    Adds to every entry of ``table`` (median information bit/s per vessel ``bits_per_vessel_s``
    against median steady-state RMS error ``rms``, ideal links): ``on_front`` (no other entry
    has both no more bits and no larger error, one of them strictly), ``front_ratio`` (its bits
    over the fewest bits of any entry with an error no larger than its own times ``1 + slack``:
    1.0 on the front), ``front_by`` (that entry's strategy and period) and, against
    periodic-index alone, ``pi_ratio`` and ``pi_by`` (inf when no periodic-index setting is that
    accurate).
    """
    for e in table:
        e["on_front"] = not any(
            o is not e and o["bits_per_vessel_s"] <= e["bits_per_vessel_s"] and o["rms"] <= e["rms"]
            and (o["bits_per_vessel_s"] < e["bits_per_vessel_s"] or o["rms"] < e["rms"]) for o in table)
        limit = e["rms"] * (1.0 + slack)
        as_good = [o for o in table if o["rms"] <= limit]
        best = min(as_good, key=lambda o: o["bits_per_vessel_s"])
        e["front_ratio"] = e["bits_per_vessel_s"] / best["bits_per_vessel_s"] if best["bits_per_vessel_s"] else math.nan
        e["front_by"] = best
        pi = [o for o in as_good if o["strategy"] == "periodic-index"]
        if pi:
            best_pi = min(pi, key=lambda o: o["bits_per_vessel_s"])
            e["pi_ratio"] = best_pi["bits_per_vessel_s"] / e["bits_per_vessel_s"] if e["bits_per_vessel_s"] else math.nan
            e["pi_by"] = best_pi
        else:
            e["pi_ratio"] = math.inf
            e["pi_by"] = None


def coding_of(row: dict[str, Any]) -> str:
    """The message coding of a results row (``index`` for rows written before the column existed)."""
    return row.get("coding") or "index"


def _point(e: dict[str, Any]) -> str:
    return e["strategy"] + (" (change code)" if e.get("coding", "index") != "index" else "")


def _setting(e: dict[str, Any]) -> str:
    return _point(e) + ("" if math.isnan(e["period_s"]) else f" at {e['period_s']:g} s")


def pareto_text(comp: dict[str, Any]) -> str:
    """The headline's Pareto paragraph: the self-triggered family against the front and periodic-index."""
    table = comp.get("table") or []
    if not table:
        return ""
    front = sorted((e for e in table if e.get("on_front")), key=lambda e: e["bits_per_vessel_s"])
    text = ("**Against the Pareto front** of information bit/s per vessel against steady-state RMS error over all "
            "strategies on ideal links (front: " + ", ".join(
                f"{_setting(e)} ({e['bits_per_vessel_s']:.1f} bit/s, {e['rms']:.3f} m)" for e in front) + ")")
    items = []
    for e in table:
        if e["strategy"] not in SELF_TRIGGERED_FAMILY:
            continue
        item = f"{_point(e)} ({e['bits_per_vessel_s']:.1f} bit/s, {e['rms']:.3f} m) "
        if e["on_front"]:
            item += "is on the front"
        else:
            fb = e["front_by"]
            item += (f"sends {e['front_ratio']:.2f} times the bits of {_setting(fb)} "
                     f"({fb['bits_per_vessel_s']:.1f} bit/s, {fb['rms']:.3f} m)")
        pb = e.get("pi_by")
        if pb is None:
            item += "; no periodic-index setting reaches its error"
        else:
            item += (f"; the cheapest periodic-index setting (either coding) with no larger error is {_setting(pb)} "
                     f"({pb['bits_per_vessel_s']:.1f} bit/s, {pb['rms']:.3f} m): "
                     f"**{e['pi_ratio']:.2f} times** its bits")
        items.append(item)
    if items:
        text += ": " + "; ".join(items)
    return text + "."


def _fate_info_bits(out: Path, row: dict[str, Any]) -> float | None:
    from usvfleet.experiments.metrics import fate_log_totals

    path = Path(out) / "runs" / row["run_id"] / "radio.csv"
    if not path.is_file():
        return None
    totals = fate_log_totals(path, overhead_bits=int(row.get("overhead_bits") or 0))
    return float(sum(v["info_bits"] for src, v in totals.items() if src >= 1))


def headline_text(comp: dict[str, Any], points: dict[str, tuple[BlockView, list[dict[str, Any]]]],
                  tolerance_m: float, lost_rms_m: float) -> str:
    """The headline paragraph (markdown)."""
    parts = []
    st, rawc, rawf = comp.get("st"), comp.get("raw_comparable"), comp.get("raw_fastest")
    if st is not None and rawf is not None:
        text = (f"On ideal links the self-triggered index-only scheme sends {st['bits_per_vessel_s']:.1f} information "
                f"bit/s per vessel ({st['bits']:.0f} bits from the whole fleet, steady-state RMS formation error "
                f"{st['rms']:.3f} m). ")
        if rawc is not None:
            enc = rawc["bits_per_message"] / st["bits_per_message"]
            msg = rawc["messages"] / st["messages"]
            text += (f"The cheapest periodic-raw setting with no larger error is a period of {rawc['period_s']:g} s "
                     f"({rawc['rms']:.3f} m, {rawc['bits_per_vessel_s']:.0f} bit/s per vessel): the self-triggered "
                     f"scheme sends **{rawc['bits'] / st['bits']:.1f} times fewer bits at comparable formation "
                     f"error** ({enc:.1f} times from the encoding, {rawc['bits_per_message']:.0f} against "
                     f"{st['bits_per_message']:.0f} bits per message, and {msg:.2f} times from sending fewer "
                     f"messages)")
        else:
            best = min(e["rms"] for e in comp["table"] if e["strategy"] == "periodic-raw")
            text += (f"No tested periodic-raw period reaches the self-triggered error (the best periodic-raw error is "
                     f"{best:.3f} m)")
        text += (f"; against periodic-raw at {1.0 / rawf['period_s']:g} Hz ({rawf['rms']:.3f} m) the factor is "
                 f"{rawf['bits'] / st['bits']:.1f}.")
        fate = comp.get("fate", {})
        if "st" in fate and rawc is not None and "raw_comparable" in fate and "raw_fastest" in fate:
            text += (f" Recomputed from the fate logs (`radio.csv`): {fate['raw_comparable'] / fate['st']:.1f} and "
                     f"{fate['raw_fastest'] / fate['st']:.1f} times.")
        parts.append(text)
    clauses = []
    for name, (view, bps) in points.items():
        by_facet: dict[str, list[dict[str, Any]]] = defaultdict(list)
        for p in bps:
            by_facet[p["facet_title"]].append(p)
        for facet, entries in by_facet.items():
            where = axis_label(view.x_axis) + (f" ({facet})" if facet else "") + f" [block {name}]"
            items = []
            for p in entries:
                if p["stops_at"] is not None and p["tested"] and p["stops_at"] == p["tested"][0]:
                    item = f"{p['strategy']} does not converge even at {_x_text(view, p['tested'][0])}"
                elif p["stops_at"] is None and p["first_fail"] is not None:
                    item = (f"{p['strategy']} converges at the most stress tested but not at every value "
                            f"(first fails at {_x_text(view, p['first_fail'])})")
                else:
                    item = f"{p['strategy']} {_stress_text(view, p['stops_at'], p['tested'])}"
                    if p["first_fail"] is not None and p["first_fail"] != p["stops_at"]:
                        item += f" (first fails at {_x_text(view, p['first_fail'])})"
                if p["lost_at"] is not None:
                    item += f", formation lost from {_stress_text(view, p['lost_at'], p['tested'])}"
                items.append(item)
            clauses.append(f"{where}: " + "; ".join(items))
    if clauses:
        parts.append("**Stops converging** (from this value on, fewer than half of the seeds settle within "
                     f"{tolerance_m:g} m of the slots over the final quarter of the run; \"formation lost\": median "
                     f"steady-state RMS error above {lost_rms_m:g} m) under " + ". Under ".join(clauses) + ".")
    return " ".join(parts)


# =====================================================================
# Plots


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _x_positions(view: BlockView) -> tuple[dict[Any, float], list[float], list[str], bool]:
    """Plot positions of the x values, ticks, labels and whether the axis is logarithmic."""
    if not view.numeric:
        pos = {json.dumps(v, default=str): float(k) for k, v in enumerate(view.x_values)}
        return pos, list(pos.values()), [value_label(v) for v in view.x_values], False
    finite = [v for v in view.x_values if math.isfinite(v)]
    positive = [v for v in finite if v > 0]
    log = bool(positive) and len(positive) == len(finite) and max(positive) / min(positive) >= 10.0
    pos = {}
    for v in view.x_values:
        if math.isfinite(v):
            pos[json.dumps(v)] = float(v)
        else:
            big = max(finite) if finite else 1.0
            pos[json.dumps(v)] = big * (3.0 if log else 1.25)
    labels = [value_label(v).replace("unlimited", "∞") for v in view.x_values]
    return pos, list(pos.values()), labels, log


def plot_block(view: BlockView, path: Path, tolerance_m: float, lost_rms_m: float) -> None:
    """``block_<name>.png``: error, converged share, bits and delivered share against the block's x axis."""
    import textwrap

    plt = _plt()
    facets = view.facets()
    ncols = max(len(facets), 1)
    fig, axes = plt.subplots(4, ncols, figsize=(max(4.0 * ncols + 0.8, 7.0), 10.5), squeeze=False, sharex="col",
                             sharey="row")
    pos, ticks, labels, log = _x_positions(view)
    handles: dict[str, Any] = {}
    for c, (key_vals, rows) in enumerate(facets):
        strategies = view.strategies(rows)
        for k, strategy in enumerate(strategies):
            cells = view.cells(rows, strategy)
            if not cells:
                continue
            colour = STRATEGY_COLOURS.get(strategy, "grey")
            marker = STRATEGY_MARKERS.get(strategy, "x")
            xs = [pos[json.dumps(x, default=str)] for x, _ in cells]
            if not view.numeric:  # dodge the strategies within a category
                xs = [x + (k - (len(strategies) - 1) / 2) * 0.16 for x in xs]
            stats = [cell_stats(cell) for _, cell in cells]
            ls = "-" if view.numeric else "none"
            ax = axes[0, c]
            (line,) = ax.plot(xs, [s["rms_median"] for s in stats], ls=ls, marker=marker, color=colour, ms=5)
            handles[strategy] = line
            lo = [s["rms_min"] for s in stats]
            hi = [s["rms_max"] for s in stats]
            if view.numeric:
                ax.fill_between(xs, lo, hi, color=colour, alpha=0.15, lw=0)
            else:
                ax.vlines(xs, lo, hi, color=colour, alpha=0.6)
            axes[1, c].plot(xs, [s["converged_fraction"] for s in stats], ls=ls, marker=marker, color=colour, ms=5)
            axes[2, c].plot(xs, [s["bits_median"] for s in stats], ls=ls, marker=marker, color=colour, ms=5)
            axes[3, c].plot(xs, [s["delivered_median"] for s in stats], ls=ls, marker=marker, color=colour, ms=5)
        ax = axes[0, c]
        ax.set_yscale("log")
        handles[f"tolerance {tolerance_m:g} m"] = ax.axhline(tolerance_m, color="k", lw=0.8, ls=":")
        handles[f"formation lost {lost_rms_m:g} m"] = ax.axhline(lost_rms_m, color="k", lw=0.8, ls="--")
        if len(facets) > 1:
            ax.set_title(view.facet_title(key_vals), fontsize=9)
        axes[1, c].set_ylim(-0.05, 1.05)
        axes[2, c].set_yscale("log")
        axes[3, c].set_ylim(-0.05, 1.05)
        for r in range(4):
            axes[r, c].grid(True, which="both", alpha=0.3)
            if log:
                axes[r, c].set_xscale("log")
                axes[r, c].minorticks_off()
            axes[r, c].set_xticks(ticks)
            axes[r, c].set_xticklabels(labels, rotation=0 if view.numeric else 25, fontsize=8)
        if view.x_axis in DECREASING_STRESS:
            axes[0, c].invert_xaxis()  # shared x: inverts the column; stress grows to the right
        axes[3, c].set_xlabel(axis_label(view.x_axis or "") + ("  (stress grows to the right)"
                                                                 if view.x_axis in DECREASING_STRESS else ""))
    axes[0, 0].set_ylabel("steady-state RMS error (m)\nmedian, band min..max")
    axes[1, 0].set_ylabel("share of seeds\nthat converge")
    axes[2, 0].set_ylabel("information bit/s\nper vessel (median)")
    axes[3, 0].set_ylabel("delivered share of\nmessage copies (median)")
    fig.legend(list(handles.values()), list(handles), loc="upper center", ncol=min(len(handles), 3 * ncols), fontsize=8,
               bbox_to_anchor=(0.5, 0.955), frameon=False)
    title = textwrap.fill(f"block {view.name}" + (f": {view.description}" if view.description else ""), width=int(24 * max(4.0 * ncols + 0.8, 7.0) / 2))
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_bits_per_strategy(rows: list[dict[str, Any]], baseline_blocks: list[str], path: Path) -> None:
    """``bits_per_strategy.png``: information and link-level bit rates per strategy."""
    plt = _plt()
    ok = _ok(rows)
    strategies = [s for s in STRATEGIES if any(r["strategy"] == s for r in ok)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, col, title in ((axes[0], "info_bits_per_vessel_s", "information bit/s per vessel"),
                           (axes[1], "link_bits_per_s", "link-level bit/s, all links (copies + headers)")):
        data = [[r[col] for r in ok if r["strategy"] == s and r[col] > 0] or [math.nan] for s in strategies]
        ax.boxplot(data, whis=(0, 100), widths=0.5)
        ax.set_xticks(range(1, len(strategies) + 1), strategies, fontsize=8)
        for k, s in enumerate(strategies, start=1):
            base = [r[col] for r in ok if r["strategy"] == s and r["block"] in baseline_blocks
                    and (not s.startswith("periodic") or r["period_s"] == min(
                        (q["period_s"] for q in ok if q["strategy"] == s and q["block"] in baseline_blocks),
                        default=math.nan))]
            if base:
                m = statistics.median(base)
                ax.plot([k], [m], marker="*", color=STRATEGY_COLOURS.get(s, "k"), ms=14, ls="none")
                ax.annotate(f"{m:.3g}", (k, m), textcoords="offset points", xytext=(9, -3), fontsize=8)
        ax.set_yscale("log")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("bit/s (box: all runs, min..max; star: ideal links, default period)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def pareto_front(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Non-dominated points (lower x and lower y are better), sorted by x."""
    pts = sorted(p for p in points if all(math.isfinite(v) for v in p))
    front: list[tuple[float, float]] = []
    best = math.inf
    for x, y in pts:
        if y < best:
            front.append((x, y))
            best = y
    return front


def plot_tradeoff(rows: list[dict[str, Any]], baseline_blocks: list[str], path: Path, tolerance_m: float) -> None:
    """``tradeoff.png``: bits against error, every run, with Pareto fronts."""
    plt = _plt()
    ok = [r for r in _ok(rows) if r["info_bits_per_vessel_s"] > 0]
    fig, ax = plt.subplots(figsize=(8.5, 6))
    for s, coding in [(s, c) for s in STRATEGIES for c in ("index", "change")]:
        pts = [r for r in ok if r["strategy"] == s and coding_of(r) == coding]
        if not pts:
            continue
        colour = STRATEGY_COLOURS[s]
        face = colour if coding == "index" else "none"  # change-coded points are hollow
        ax.scatter([r["info_bits_per_vessel_s"] for r in pts], [r["rms_error_ss_m"] for r in pts], s=8, alpha=0.18,
                   color=colour, marker=STRATEGY_MARKERS[s])
        base = [r for r in pts if r["block"] in baseline_blocks]
        ax.scatter([r["info_bits_per_vessel_s"] for r in base], [r["rms_error_ss_m"] for r in base], s=46,
                   facecolors=face, marker=STRATEGY_MARKERS[s], edgecolors="k" if coding == "index" else colour,
                   lw=0.6 if coding == "index" else 1.2,
                   label=f"{s}{' (change code)' if coding != 'index' else ''} (ideal links)")
        if s.startswith("periodic"):
            seen = set()
            for r in base:
                if r["period_s"] in seen:
                    continue
                seen.add(r["period_s"])
                ax.annotate(f"{r['period_s']:g} s", (r["info_bits_per_vessel_s"], r["rms_error_ss_m"]),
                            textcoords="offset points", xytext=(4, 4) if coding == "index" else (-6, -11),
                            fontsize=7, color=STRATEGY_COLOURS[s], ha="left" if coding == "index" else "right")
    front_all = pareto_front([(r["info_bits_per_vessel_s"], r["rms_error_ss_m"]) for r in ok])
    front_base = pareto_front([(r["info_bits_per_vessel_s"], r["rms_error_ss_m"]) for r in ok
                               if r["block"] in baseline_blocks])
    if front_all:
        ax.step(*zip(*front_all), where="post", color="grey", lw=1, ls="--", label="Pareto front, all runs")
    if front_base:
        ax.step(*zip(*front_base), where="post", color="k", lw=1.5, label="Pareto front, ideal links")
    ax.axhline(tolerance_m, color="k", lw=0.6, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("information bit/s per vessel")
    ax.set_ylabel("steady-state RMS formation error (m)")
    ax.set_title("bits against formation error (faint: every run under stress)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_trigger_rates(out: Path, rows: list[dict[str, Any]], baseline_blocks: list[str], path: Path) -> None:
    """``trigger_rates.png``: per-vessel transmission rates and inter-event times from the summaries."""
    plt = _plt()
    rates: dict[str, list[float]] = defaultdict(list)
    iets: dict[str, list[float]] = defaultdict(list)
    for r in _ok(rows):
        try:
            summary = json.loads((Path(out) / "runs" / r["run_id"] / "summary.json").read_text())
        except (OSError, ValueError):
            continue
        duration = float(summary.get("duration_s") or 0.0)
        for vid in summary.get("vessel_ids", []):
            v = summary[str(vid)]
            if duration > 0:
                rates[r["strategy"]].append(v["triggers"] / duration)
            if r["block"] in baseline_blocks and r["strategy"] in ("self-triggered", "event-triggered"):
                tt = v.get("trigger_times_s") or []
                iets[r["strategy"]].extend(b - a for a, b in zip(tt, tt[1:]))
    strategies = [s for s in STRATEGIES if rates.get(s)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    if strategies:
        parts = axes[0].violinplot([rates[s] for s in strategies], showmedians=True)
        for body, s in zip(parts["bodies"], strategies):
            body.set_facecolor(STRATEGY_COLOURS[s])
            body.set_alpha(0.5)
        axes[0].set_xticks(range(1, len(strategies) + 1), strategies, fontsize=8)
    axes[0].set_ylabel("transmissions per second, per vessel")
    axes[0].set_title("per-vessel transmission rate, all runs", fontsize=10)
    axes[0].grid(True, alpha=0.3)
    finite = [x for s in iets for x in iets[s] if x > 0]
    if finite:
        import numpy as np

        bins = np.logspace(math.log10(min(finite)), math.log10(max(finite)), 40)
        for s, vals in iets.items():
            axes[1].hist([x for x in vals if x > 0], bins=bins, histtype="step", lw=1.5, color=STRATEGY_COLOURS[s],
                         label=f"{s} ({len(vals)} intervals)")
        axes[1].set_xscale("log")
        axes[1].legend(fontsize=8)
    axes[1].set_xlabel("inter-event time (s)")
    axes[1].set_ylabel("count")
    axes[1].set_title("inter-event times on ideal links (no Zeno: bounded away from 0)", fontsize=10)
    axes[1].grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# =====================================================================
# Markdown


def _fmt(value: float, digits: int = 3) -> str:
    if not isinstance(value, float):
        return str(value)
    if math.isnan(value):
        return "–"
    if math.isinf(value):
        return "never" if value > 0 else "-inf"
    return f"{value:.{digits}g}"


def _block_table(view: BlockView) -> list[str]:
    lines = []
    for key_vals, rows in view.facets():
        strategies = view.strategies(rows)
        title = view.facet_title(key_vals)
        if title:
            lines.append(f"*{title}*\n")
        lines.append("| " + axis_label(view.x_axis or "") + " | " + " | ".join(strategies) + " |")
        lines.append("|---" * (len(strategies) + 1) + "|")
        for x in view.x_values:
            cells = []
            for s in strategies:
                cell = [r for r in rows if r["strategy"] == s and r["params"].get(view.x_axis) == x]
                if not cell:
                    cells.append("")
                    continue
                st = cell_stats(cell)
                cells.append(f"{_fmt(st['rms_median'])} m, {st['converged_fraction'] * 100:.0f} %, "
                             f"{_fmt(st['bits_median'])} b/s")
            lines.append(f"| {value_label(x)} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def write_report(out: Path, rows: list[dict[str, Any]] | None = None, grid_info: dict[str, Any] | None = None,
                 sweep_info: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``DIR/report.md`` and the PNGs; return ``{"path", "headline", "comparison", "breaking"}``.

    ``rows`` and ``grid_info`` are read from ``DIR/results.csv`` and
    ``DIR/grid.json`` (the arguments are accepted for symmetry with the sweep,
    but the files are the source so that the report can be rebuilt alone).
    """
    out = Path(out)
    rows = load_rows(out)
    grid_info = json.loads((out / "grid.json").read_text())
    sweep_info = sweep_info or {}
    opts = grid_info.get("report", {})
    tolerance_m = float(opts.get("tolerance_m", 0.5))
    lost_rms_m = float(opts.get("lost_rms_m", 1.0))
    slack = float(opts.get("comparable_slack", 0.0))
    block_names = [b["name"] for b in grid_info["blocks"]]
    baseline = list(opts.get("baseline_blocks", block_names[:1]))
    views = {b["name"]: BlockView(b, rows) for b in grid_info["blocks"]}
    stress_views = {n: v for n, v in views.items() if v.x_axis is not None and v.rows}
    breaking_names = list(opts.get("breaking_blocks", [n for n, v in stress_views.items() if v.numeric]))
    breaking = {n: (stress_views[n], breaking_points(stress_views[n], lost_rms_m)) for n in breaking_names
                if n in stress_views}
    # the blocks whose breaking points the headline states: [report] headline_blocks, else the loss, burst and
    # capacity blocks of paper-stress, else the first two
    headline_names = ([n for n in opts.get("headline_blocks", []) if n in breaking]
                      or [n for n in ("loss", "burst", "capacity") if n in breaking] or list(breaking)[:2])
    comp = bits_comparison(rows, baseline, slack, out)
    headline = headline_text(comp, {n: breaking[n] for n in headline_names}, tolerance_m, lost_rms_m)
    pareto = pareto_text(comp)
    if pareto:
        headline += " " + pareto

    figures: dict[str, str] = {}
    for name, view in stress_views.items():
        fname = f"block_{name}.png"
        plot_block(view, out / fname, tolerance_m, lost_rms_m)
        figures[name] = fname
    if _ok(rows):
        plot_bits_per_strategy(rows, baseline, out / "bits_per_strategy.png")
        plot_tradeoff(rows, baseline, out / "tradeoff.png", tolerance_m)
        plot_trigger_rates(out, rows, baseline, out / "trigger_rates.png")

    failed = [r for r in rows if r.get("status") != "ok"]
    L: list[str] = []
    L.append(f"# Sweep `{grid_info['name']}`\n")
    if grid_info.get("description"):
        L.append(grid_info["description"] + "\n")
    wall = sweep_info.get("wall_s")
    L.append(f"{len(rows)} runs in the `{grid_info.get('runtime', 'inproc')}` runtime, {len(failed)} failed"
             + (f"; {sweep_info.get('ran', len(rows))} run in this invocation in {wall:.0f} s with "
                f"{sweep_info.get('jobs', '?')} jobs" if wall is not None else "") + ". Results: `results.csv` "
             "(one row per run, columns documented in `usvfleet/experiments/grid.py` and `usvfleet/experiments/metrics.py`).\n")
    L.append("## Headline\n")
    L.append(headline + "\n")
    L.append("## Definitions\n")
    L.append(f"- *Formation error* of a vessel: distance from its slot, |eta_i - eta_id - eta0| (m). "
             f"*Steady-state RMS error*: RMS over the second half of the run and over all vessels.\n"
             f"- *Convergence time*: first time from which every vessel stays within {tolerance_m:g} m of its slot "
             f"until the end (\"never\" if the run ends outside). A run *converges* if its convergence time lies in "
             f"the first three quarters of the run (it then held the formation at least over the final quarter). A "
             f"condition (strategy, value) converges if at least half of its seeds do. Along a stress axis a "
             f"strategy *first fails* at the first value where it does not converge, *stops converging* at the "
             f"first value from which on no tested value converges, and *loses the formation* from the first value "
             f"from which on the median steady-state RMS error stays above {lost_rms_m:g} m.\n"
             f"- *Bits*: information bits of the followers' messages (10 per message for the index strategies with "
             f"P = 31 and the index code, 1, 3 or 10 with the change code, 128 for periodic-raw); the leader's beacon is counted apart. *Link-level bits*: every copy on "
             f"every directed link, headers included. *Comparable error*: the cheapest periodic-raw period (ideal "
             f"links, blocks {', '.join(baseline)}) whose median steady-state RMS error is at most the "
             f"self-triggered one" + (f" times {1 + slack:g}" if slack else "") + ".\n"
             "- Medians and bands are over seeds; the paper scenario's initial state is fixed, seeds change the "
             "random draws of the links.\n")
    if comp["table"]:
        L.append("## Strategies on ideal links\n")
        L.append("| strategy | coding | period (s) | RMS error (m) | conv. time (s) | msg/s per vessel "
                 "| info bit/s per vessel | link bit/s | bits / self-triggered | on Pareto front "
                 "| bits / front at equal error | fate-log bits |")
        L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for e in comp["table"]:
            fate = [_fate_info_bits(out, r) for r in e["runs"]]
            fate_txt = _fmt(statistics.median(fate), 6) if fate and all(f is not None for f in fate) else "not kept"
            period = "" if math.isnan(e["period_s"]) else f"{e['period_s']:g}"
            L.append(f"| {e['strategy']} | {e['coding']} | {period} "
                     f"| {_fmt(e['rms'])} | {_fmt(e['conv'])} | {_fmt(e['msgs_per_vessel_s'])} "
                     f"| {_fmt(e['bits_per_vessel_s'])} | {_fmt(e['link_bits_per_s'])} "
                     f"| {_fmt(e.get('ratio_to_st', math.nan))} | {'yes' if e.get('on_front') else 'no'} "
                     f"| {_fmt(e.get('front_ratio', math.nan))} | {fate_txt} |")
        L.append("")
    if breaking:
        L.append("## Breaking points\n")
        L.append("Stress values, in increasing stress: the first where fewer than half of the seeds converge, the "
                 "first from which on no tested value converges, and the first from which on the median "
                 "steady-state RMS error stays above the lost threshold (\"never\": not within the tested range).\n")
        L.append("| block | condition | strategy | first fails at | stops converging from | formation lost from |")
        L.append("|---|---|---|---|---|---|")
        for name, (view, pts) in breaking.items():
            for p in pts:
                L.append(f"| {name} | {axis_label(view.x_axis)}{', ' + p['facet_title'] if p['facet_title'] else ''} "
                         f"| {p['strategy']} | {_stress_text(view, p['first_fail'], p['tested'])} "
                         f"| {_stress_text(view, p['stops_at'], p['tested'])} "
                         f"| {_stress_text(view, p['lost_at'], p['tested'])} |")
        L.append("")
    L.append("## Blocks\n")
    for name, view in views.items():
        L.append(f"### {name}\n")
        L.append((view.description or "") + f" ({len(view.rows)} runs)\n")
        if name in figures:
            L.append(f"![{name}]({figures[name]})\n")
            L.append("Cells: median steady-state RMS error, share of seeds that converge, median information bit/s "
                     "per vessel.\n")
            L.extend(_block_table(view))
    if _ok(rows):
        L.append("## Bits per strategy\n")
        L.append("![bits per strategy](bits_per_strategy.png)\n")
        L.append("## Bits against formation error\n")
        L.append("Every run (faint) and the ideal-link runs (outlined); the Pareto fronts are the runs no other run "
                 "beats on both bits and error.\n")
        L.append("![trade-off](tradeoff.png)\n")
        L.append("## Trigger rates\n")
        L.append("![trigger rates](trigger_rates.png)\n")
    if failed:
        L.append("## Failed runs\n")
        L.append("| run | error |")
        L.append("|---|---|")
        for r in failed:
            L.append(f"| `{r['run_id']}` | {str(r.get('error', '')).replace('|', '/')} |")
        L.append("")
    L.append("## Reproducing a row\n")
    L.append("Every run keeps its scenario: `usvfleet simulate --scenario runs/<run_id>/scenario.toml` reruns it alone "
             "(in-process runs are deterministic). The ideal-link runs keep their fate log `runs/<run_id>/radio.csv` "
             "(one row per message copy; a follower's messages are the distinct `seq` of one of its links, "
             "its information bits their `bits` minus the header).\n")
    path = out / "report.md"
    path.write_text("\n".join(L))
    return {"path": path, "headline": headline, "comparison": comp, "breaking": breaking}


def main(argv: list[str] | None = None) -> int:
    """``python -m usvfleet.experiments.report DIR``: rebuild a sweep's report."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m usvfleet.experiments.report SWEEP_DIR", file=sys.stderr)
        return 2
    result = write_report(Path(args[0]))
    print(f"report: {result['path']}")
    print(result["headline"])
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
