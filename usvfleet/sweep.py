"""``usvfleet sweep``: network-stress experiments over a grid of scenarios.

``usvfleet sweep GRID.toml [--builtin NAME] [--runtime inproc|fleet] [--jobs N] [--out DIR] [--resume]``
expands a grid into runs, validates every generated scenario before any run
starts (exit code 2 naming the block, the axis values and the scenario field),
runs them in a process pool with a progress bar on stderr (done/total, ETA,
failures), computes the metrics of :mod:`usvfleet.metrics` for every run,
writes ``DIR/results.csv`` and the report ``DIR/report.md`` with its PNG plots
(:mod:`usvfleet.report`). The exit code is 0 when the sweep went through, even
if some runs failed: failed runs are rows with ``status = failed`` and their
``error`` in ``results.csv``, are listed on stderr and in the report, and are
run again by ``--resume``. Exit code 2: invalid grid or arguments (nothing
has run); 130: interrupted (the finished runs are kept, ``--resume`` goes on).

Built-in grids live in ``usvfleet/experiments/*.toml`` (``--builtin NAME``):
``paper-stress`` (the paper scenario under loss, delay, capacity and partition
stress, all four strategies, >= 3 seeds), ``scale`` (5 to 50 vessels) and
``example`` (a small grid that uses every feature of the format).

Grid format (TOML)
------------------
.. code-block:: toml

    name = "my-grid"                  # names the default output folder
    description = "what it studies"
    base = "paper"                    # built-in scenario or TOML file (relative to the grid file)
    seeds = [0, 1, 2]                 # every combination runs once per seed (scenario ``seed``)
    keep = []                         # per-run artefacts kept besides summary.json: "radio", "timeseries"

    [set]                             # fixed overrides of every run (dotted scenario paths)
    duration_s = 40.0
    "network.default.overhead_bits" = 0

    [axes]                            # axes shared by every block (a block may redefine one)
    "communication.strategy" = ["self-triggered", "event-triggered", "periodic-index", "periodic-raw"]

    [blocks.loss]                     # a block is its own cartesian product
    description = "independent losses"
    set = { "network.default.loss_model" = "bernoulli" }
    axes = { "network.default.loss" = [0.0, 0.1, 0.3, 0.5] }

    [blocks.delay]
    axes = { "network.default.delay_s" = [0.0, 0.1, 0.5], "network.default.jitter_s" = [0.0, 0.02, 0.1] }
    zip = [["network.default.delay_s", "network.default.jitter_s"]]   # vary together

    [report]                          # optional, see usvfleet.report
    baseline_blocks = ["ideal"]       # ideal-link runs of the headline and the trade-off plot
    tolerance_m = 0.5                 # convergence tolerance (m)
    lost_rms_m = 1.0                  # steady-state RMS above which the formation counts as lost (m)

Keys of the top level and of a block: ``description``, ``base``, ``formation``,
``seeds``, ``keep``, ``set``, ``axes``, ``zip`` (a block inherits the top-level
values; ``set`` tables are merged, block entries winning; top-level ``axes``
are appended to each block's unless the block defines the same axis). Without
a ``[blocks]`` table the top level is the single block ``main``.

An **axis** maps a name to the list of its values. The runs of a block are the
cartesian product of its axes (a ``zip`` group of equally long axes counts as
one factor: its i-th values go together) times ``seeds``. Axis names are

* dotted scenario paths, e.g. ``network.default.loss``,
  ``network.default.rate_bps`` (``inf`` = unlimited), ``network.default.delay_s``,
  ``communication.strategy``, ``communication.period_s``, ``quantizer.levels``,
  ``trigger.tau_max_s``, ``vessels.3.delta`` (list segments: ``*`` = every
  element; an integer is the vessel id in ``vessels`` and a 0-based index in
  any other list, e.g. ``network.links.0.loss``). Nested TOML tables are the
  same paths (``network.default.loss = [...]`` unquoted inside ``[axes]``). A
  table value is merged into the section at the path (one axis value can
  change several fields), any other value replaces it;
* ``n_vessels``: fleet size; the fleet comes from
  :func:`usvfleet.formations.generate` (kind ``formation``, default ``line``,
  seeded by the run's seed, ``duration_s``/``dt_s`` of the base) and the base's
  ``leader``, ``actuators``, ``quantizer``, ``switches``, ``sensing``,
  ``communication`` and ``network`` sections;
* ``formation``: ``line`` or ``grid`` (implies a generated fleet);
* ``delta``: trigger threshold of every vessel (a number) or per vessel (a
  list in id order); also sets ``trigger.delta``; the vessels' explicit
  ``tau_min_s`` are dropped so that the Zeno-freedom bound is recomputed;
* ``partition``: a named schedule preset of :data:`PARTITION_PRESETS` (it
  replaces ``network.schedule``); ``T`` is the run's duration:
  ``none`` (no events), ``split-halves`` (the spectral bisection of the
  follower graph, the half with vessel 1 keeping the leader, cut from T/4 to
  T/2), ``split-halves-permanent`` (cut from T/4 on), ``isolate-last`` (the
  highest-id vessel cut from every node from T/4 to T/2), ``leader-cut`` (the
  leader's beacon cut from T/4 to T/2).

``set`` is applied first, then the axes in the order written. ``seed`` is not
an axis (use ``seeds``). A value that the scenario model rejects, an unknown
field, a zip of unequal lengths and the like are reported before any run
starts; the message names the block, the row's axis values and the field.

Output
------
``DIR/results.csv``
    One row per run, columns :data:`RESULT_COLUMNS`: identification (``run_id``,
    ``block``, ``status`` ``ok``/``failed``, ``error``, ``runtime``, ``seed``,
    ``params``: JSON of the row's axis values), the effective parameters of
    the run read from its scenario (:func:`effective_parameters`; link values
    are those of ``[network.default]`` over the profile), the metric columns
    :data:`usvfleet.metrics.METRIC_COLUMNS` (empty for a failed run; ``inf``
    convergence time = never converged) and ``wall_s``.
``DIR/runs/<run_id>/``
    ``scenario.toml`` (re-run one row alone with
    ``usvfleet simulate --scenario DIR/runs/<run_id>/scenario.toml``),
    ``summary.json`` (the run's own summary), ``row.json`` (its results row; a
    run is *finished* when ``row.json`` says ``ok`` and ``summary.json`` exists:
    ``--resume`` skips it), ``error.txt`` for a failed run, ``radio.csv`` /
    ``timeseries.npz`` if the block keeps them, ``logs/`` for fleet runs.
``DIR/grid.toml``, ``DIR/grid.json``
    The grid as given and as expanded (blocks, axes, run ids), for the report.
``DIR/report.md`` and ``DIR/*.png``
    See :mod:`usvfleet.report`.

Run ids are ``<block>-<axis values>-s<seed>-<hash>`` where the hash is taken
over the complete scenario and the runtime: the same parameters give the same
id, so ``--resume`` matches runs across invocations and a changed base scenario
does not.

Parallelism: a process pool of ``--jobs`` workers. In-process runs use forked
workers (cheap start, the parent holds no threads or sessions); fleet runs use
spawned workers, each of which starts its own router on a free loopback port,
its own run id and its own process groups (:func:`usvfleet.launcher.launch`),
so fleets of different runs never share a Zenoh namespace; every process tree
is shut down by its launcher when the run ends or fails.

Fault injection (tests): the environment variable ``USVFLEET_SWEEP_FAIL_RUNS``
(comma-separated substrings of run ids) makes the matching runs raise before
they start, so that the handling of failed runs can be exercised.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import copy
import csv
import datetime as _dt
import hashlib
import importlib.resources
import itertools
import json
import math
import multiprocessing as mp
import os
import signal
import sys
import time
import tomllib
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from . import scenario as S
from .metrics import DEFAULT_TOLERANCE_M, METRIC_COLUMNS

EXIT_INVALID = 2
EXIT_INTERRUPTED = 130

KEEP_CHOICES = ("radio", "timeseries")
SPECIAL_AXES = ("n_vessels", "formation", "delta", "partition")
PARTITION_PRESETS = ("none", "split-halves", "split-halves-permanent", "isolate-last", "leader-cut")
FAIL_RUNS_ENV = "USVFLEET_SWEEP_FAIL_RUNS"

_TOP_KEYS = ("name", "description", "base", "formation", "seeds", "keep", "set", "axes", "zip", "blocks", "report")
_BLOCK_KEYS = ("description", "base", "formation", "seeds", "keep", "set", "axes", "zip")
_REPORT_KEYS = ("baseline_blocks", "breaking_blocks", "tolerance_m", "lost_rms_m", "comparable_slack")

ID_COLUMNS = ("run_id", "block", "status", "error", "runtime", "seed", "params")
EFFECTIVE_COLUMNS = (
    "strategy", "period_s", "levels", "n_vessels", "formation", "delta_min", "delta_max", "duration_s", "dt_s",
    "profile", "loss_model", "loss", "burst_length", "delay_s", "jitter_s", "rate_bps", "overhead_bits",
    "queue_policy", "queue_limit", "range_m", "link_overrides", "partition",
)
RESULT_COLUMNS: tuple[str, ...] = ID_COLUMNS + EFFECTIVE_COLUMNS + METRIC_COLUMNS + ("wall_s",)
"""Columns of ``results.csv`` in order (see the module docstring and :mod:`usvfleet.metrics`)."""


class GridError(S.ScenarioError):
    """An invalid grid; the message names the grid field (and the run's axis values)."""


# =====================================================================
# Grid model


@dataclass(frozen=True)
class Block:
    """One named block of a grid: its own cartesian product of axes times seeds.

    Attributes
    ----------
    name : str
        Block name (``[blocks.<name>]``, ``main`` without blocks).
    base : str
        Built-in scenario name or resolved path of the base scenario.
    axes : dict
        Axis name -> list of values, in the order written.
    factors : list of list of str
        Axis names per factor of the product (one name, or a zip group).
    fixed : dict
        Dotted path -> value applied to every run before the axes.
    """

    name: str
    description: str
    base: str
    formation: str | None
    seeds: tuple[int, ...]
    keep: frozenset[str]
    fixed: dict[str, Any]
    axes: dict[str, list[Any]]
    factors: list[list[str]]

    def combinations(self) -> list[dict[str, Any]]:
        """Every assignment ``{axis: value}`` of the product, in order (seeds excluded)."""
        choices = []
        for names in self.factors:
            length = len(self.axes[names[0]])
            choices.append([{n: self.axes[n][k] for n in names} for k in range(length)])
        out = []
        for combo in itertools.product(*choices):
            merged: dict[str, Any] = {}
            for part in combo:
                merged.update(part)
            out.append({n: merged[n] for n in self.axes})  # axis order, not factor order
        return out


@dataclass(frozen=True)
class Grid:
    """A parsed grid (see the module docstring)."""

    name: str
    description: str
    blocks: tuple[Block, ...]
    report: dict[str, Any] = field(default_factory=dict)
    source: Path | None = None
    text: str = ""


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: a validated scenario and where it came from."""

    run_id: str
    block: str
    params: dict[str, Any]
    seed: int
    scenario: S.Scenario
    keep: frozenset[str]


# =====================================================================
# Loading


def builtin_grid_names() -> list[str]:
    """Names of the built-in grids (``usvfleet/experiments/*.toml``)."""
    root = importlib.resources.files("usvfleet") / "experiments"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_grid(spec: str | Path) -> Grid:
    """Load a built-in grid by name or a grid TOML file; raise :class:`GridError` if invalid."""
    spec_s = str(spec)
    source: Path | None
    if spec_s in builtin_grid_names():
        res = importlib.resources.files("usvfleet") / "experiments" / f"{spec_s}.toml"
        text = res.read_text()
        source = None
    else:
        source = Path(spec_s)
        if not source.is_file():
            raise GridError(f"grid: no such file {spec_s!r} (built-ins: {', '.join(builtin_grid_names())})")
        text = source.read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise GridError(f"grid: not valid TOML: {err}") from None
    return parse_grid(data, source=source, text=text, default_name=spec_s if source is None else source.stem)


def parse_grid(data: dict[str, Any], *, source: Path | None = None, text: str = "", default_name: str = "grid") -> Grid:
    """Build a :class:`Grid` from a parsed TOML mapping (checks keys, axes and zips, not scenarios)."""
    _check_keys(data, _TOP_KEYS, "grid")
    name = str(data.get("name", default_name))
    root = source.parent if source is not None else Path.cwd()
    defaults = {
        "description": "",
        "base": data.get("base", "paper"),
        "formation": data.get("formation"),
        "seeds": data.get("seeds", [0]),
        "keep": data.get("keep", []),
        "set": _flatten(data.get("set", {}), "set", leaf_lists=False),
        "axes": _flatten(data.get("axes", {}), "axes", leaf_lists=True),
        "zip": data.get("zip", []),
    }
    blocks_data = data.get("blocks")
    blocks: list[Block] = []
    if blocks_data is None:
        blocks.append(_parse_block("main", {}, defaults, root, "grid"))
    else:
        if not isinstance(blocks_data, dict) or not blocks_data:
            raise GridError("blocks: must be a table of named blocks ([blocks.NAME])")
        for bname, bdata in blocks_data.items():
            if not isinstance(bdata, dict):
                raise GridError(f"blocks.{bname}: must be a table")
            blocks.append(_parse_block(str(bname), bdata, defaults, root, f"blocks.{bname}"))
    report = data.get("report", {})
    if not isinstance(report, dict):
        raise GridError("report: must be a table")
    _check_keys(report, _REPORT_KEYS, "report")
    names = {b.name for b in blocks}
    for key in ("baseline_blocks", "breaking_blocks"):
        for b in report.get(key, []):
            if b not in names:
                raise GridError(f"report.{key}: no block named {b!r} (blocks: {', '.join(sorted(names))})")
    for key in ("tolerance_m", "lost_rms_m"):
        if key in report and not (isinstance(report[key], (int, float)) and report[key] > 0):
            raise GridError(f"report.{key}: must be a number > 0, got {report[key]!r}")
    return Grid(name=name, description=str(data.get("description", "")), blocks=tuple(blocks), report=dict(report),
                source=source, text=text)


def _check_keys(table: dict[str, Any], allowed: tuple[str, ...], where: str) -> None:
    for key in table:
        if key not in allowed:
            raise GridError(f"{where}.{key}: unknown key (valid: {', '.join(allowed)})")


def _flatten(table: Any, where: str, *, leaf_lists: bool) -> dict[str, Any]:
    """Nested tables -> dotted paths; ``leaf_lists``: every leaf must be a non-empty list (axes)."""
    if not isinstance(table, dict):
        raise GridError(f"{where}: must be a table")
    out: dict[str, Any] = {}

    def walk(node: dict[str, Any], prefix: str) -> None:
        for key, value in node.items():
            path = f"{prefix}.{key}" if prefix else str(key)
            if isinstance(value, dict) and not (prefix == "" and key in SPECIAL_AXES):
                walk(value, path)
            else:
                if leaf_lists and (not isinstance(value, list) or not value):
                    raise GridError(f"{where}.{path}: an axis must be a non-empty list of values, got {value!r}")
                out[path] = value

    walk(table, "")
    return out


def _parse_block(name: str, data: dict[str, Any], defaults: dict[str, Any], root: Path, where: str) -> Block:
    _check_keys(data, _BLOCK_KEYS, where)
    if not name or any(c not in "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-" for c in name):
        raise GridError(f"{where}: block names may only use letters, digits, '-' and '_'")
    base = data.get("base", defaults["base"])
    if not isinstance(base, str):
        raise GridError(f"{where}.base: must be a built-in scenario name or a file path")
    if base not in S.builtin_names():
        path = Path(base)
        if not path.is_absolute():
            path = root / path
        if not path.is_file():
            raise GridError(f"{where}.base: no built-in scenario named {base!r} and no such file "
                            f"(built-ins: {', '.join(S.builtin_names())})")
        base = str(path.resolve())
    formation = data.get("formation", defaults["formation"])
    if formation is not None and formation not in ("line", "grid"):
        raise GridError(f"{where}.formation: must be 'line' or 'grid', got {formation!r}")
    seeds = data.get("seeds", defaults["seeds"])
    if (not isinstance(seeds, list) or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)):
        raise GridError(f"{where}.seeds: must be a non-empty list of integers >= 0, got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise GridError(f"{where}.seeds: duplicate seed in {seeds!r}")
    keep = data.get("keep", defaults["keep"])
    if not isinstance(keep, list) or any(k not in KEEP_CHOICES for k in keep):
        raise GridError(f"{where}.keep: must be a list of {', '.join(map(repr, KEEP_CHOICES))}, got {keep!r}")
    fixed = dict(defaults["set"])
    fixed.update(_flatten(data.get("set", {}), f"{where}.set", leaf_lists=False))
    own_axes = _flatten(data.get("axes", {}), f"{where}.axes", leaf_lists=True)
    axes = dict(own_axes)
    for axis, values in defaults["axes"].items():
        axes.setdefault(axis, values)
    for path in list(fixed) + list(axes):
        _check_path_name(path, f"{where}.{'set' if path in fixed and path not in axes else 'axes'}.{path}")
    zips = list(data.get("zip", [])) + [z for z in defaults["zip"] if all(a not in own_axes for a in z)]
    factors = _factors(axes, zips, where)
    return Block(name=name, description=str(data.get("description", "")), base=base, formation=formation,
                 seeds=tuple(seeds), keep=frozenset(keep), fixed=fixed, axes=axes, factors=factors)


def _check_path_name(path: str, where: str) -> None:
    first = path.split(".")[0]
    if path == "seed":
        raise GridError(f"{where}: 'seed' is not an axis; list the seeds in 'seeds'")
    if first in SPECIAL_AXES:
        if "." in path:
            raise GridError(f"{where}: {first!r} is a grid axis, not a scenario section")
        return
    if first not in S.Scenario.model_fields:
        raise GridError(f"{where}: unknown scenario field {first!r} (fields: {', '.join(S.Scenario.model_fields)}; "
                        f"grid axes: {', '.join(SPECIAL_AXES)})")


def _factors(axes: dict[str, list[Any]], zips: Any, where: str) -> list[list[str]]:
    if not isinstance(zips, list) or not all(isinstance(z, list) and z for z in zips):
        raise GridError(f"{where}.zip: must be a list of lists of axis names, got {zips!r}")
    group_of: dict[str, int] = {}
    for k, group in enumerate(zips):
        lengths = set()
        for axis in group:
            if axis not in axes:
                raise GridError(f"{where}.zip[{k}]: {axis!r} is not an axis of this block (axes: {', '.join(axes)})")
            if axis in group_of:
                raise GridError(f"{where}.zip[{k}]: axis {axis!r} is in more than one zip group")
            group_of[axis] = k
            lengths.add(len(axes[axis]))
        if len(lengths) > 1:
            raise GridError(f"{where}.zip[{k}]: zipped axes must have equal lengths, got "
                            + ", ".join(f"{a}: {len(axes[a])}" for a in group))
    factors: list[list[str]] = []
    done: set[int] = set()
    for axis in axes:
        k = group_of.get(axis)
        if k is None:
            factors.append([axis])
        elif k not in done:
            done.add(k)
            factors.append(list(zips[k]))
    return factors


# =====================================================================
# Expansion into validated scenarios


def expand(grid: Grid, runtime: str = "inproc") -> list[RunSpec]:
    """Every run of ``grid``, each with a validated scenario; raise :class:`GridError` on the first bad one.

    Validation covers the scenario model, the derived parameters
    (:func:`usvfleet.scenario.resolve`) and every directed link's parameters.
    """
    specs: list[RunSpec] = []
    seen: dict[str, str] = {}
    base_cache: dict[str, Any] = {}
    for block in grid.blocks:
        for combo in block.combinations():
            for seed in block.seeds:
                try:
                    sc = build_scenario(block, combo, seed, base_cache, name=f"{grid.name}-{block.name}")
                except S.ScenarioError as err:
                    raise GridError(f"blocks.{block.name}: run {describe_params(combo)}, seed {seed}:\n{err}") from None
                run_id = make_run_id(block.name, combo, seed, sc, runtime)
                if run_id in seen:
                    raise GridError(f"blocks.{block.name}: run {describe_params(combo)}, seed {seed} is listed twice")
                seen[run_id] = block.name
                specs.append(RunSpec(run_id=run_id, block=block.name, params=combo, seed=seed, scenario=sc,
                                     keep=block.keep))
    return specs


def describe_params(params: dict[str, Any]) -> str:
    """``axis=value, ...`` of a row (for messages)."""
    return ", ".join(f"{k}={_short_repr(v)}" for k, v in params.items()) or "(no axes)"


def _short_repr(value: Any) -> str:
    text = json.dumps(value, default=str) if not isinstance(value, str) else value
    return text if len(text) <= 60 else text[:57] + "..."


def build_scenario(block: Block, params: dict[str, Any], seed: int, base_cache: dict[str, Any] | None = None,
                   name: str | None = None) -> S.Scenario:
    """The validated scenario of one run of ``block`` (raises :class:`usvfleet.scenario.ScenarioError`)."""
    cache = base_cache if base_cache is not None else {}
    base = cache.get(block.base)
    if base is None:
        base = cache[block.base] = S.load(block.base)
    n_vessels = params.get("n_vessels")
    formation = params.get("formation", block.formation)
    if n_vessels is not None or formation is not None:
        key = json.dumps(["generated", block.base, formation or "line", n_vessels, seed], default=str)
        if key not in cache:
            cache[key] = _generated_fleet(base, formation or "line", n_vessels, seed)
        data = copy.deepcopy(cache[key])
    else:
        data = base.model_dump(mode="python")
    data["seed"] = seed
    if name is not None:
        data["name"] = name
    for path, value in block.fixed.items():
        apply_value(data, path, value)
    for path, value in params.items():
        if path in ("n_vessels", "formation"):
            continue
        apply_value(data, path, value)
    sc = S.validate_data(data)
    _check_runnable(sc, cache)
    return sc


def _generated_fleet(base: S.Scenario, kind: Any, n_vessels: Any, seed: int) -> dict[str, Any]:
    from .formations import generate

    if kind not in ("line", "grid"):
        raise S.ScenarioError(f"formation: must be 'line' or 'grid', got {kind!r}")
    n = len(base.vessels) if n_vessels is None else n_vessels
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise S.ScenarioError(f"n_vessels: must be an integer >= 1, got {n!r}")
    gen = generate(kind, n, seed=seed, duration_s=base.duration_s, dt_s=base.dt_s).model_dump(mode="python")
    base_data = base.model_dump(mode="python")
    for section in ("leader", "actuators", "quantizer", "switches", "sensing", "communication", "network"):
        gen[section] = base_data[section]
    return gen


def _check_runnable(sc: S.Scenario, cache: dict[str, Any]) -> None:
    """Derived parameters and every directed link's parameters (errors a run would hit at start)."""
    from .build import radio_links

    # resolve() depends on the fleet only (its Gamma_inf costs seconds for 50 vessels): once per fleet
    key = "resolved:" + json.dumps([sc.vessels, sc.topology, sc.trigger, sc.quantizer, sc.actuators],
                                   default=lambda m: m.model_dump(mode="python"), sort_keys=True)
    fp = cache.get(key)
    if fp is None:
        fp = cache[key] = S.resolve(sc)
    for src, dst in radio_links(fp):
        try:
            sc.network.params_for(src, dst)
        except ValueError as err:
            raise S.ScenarioError(f"network: link {src}->{dst}: {err}") from None


def apply_value(data: dict[str, Any], path: str, value: Any) -> None:
    """Apply one grid assignment to a scenario mapping (dotted path or grid axis), in place."""
    if path == "delta":
        _apply_delta(data, value)
        return
    if path == "partition":
        data.setdefault("network", {})["schedule"] = partition_schedule(value, data)
        return
    parts = path.split(".")
    _apply_parts(data, parts, copy.deepcopy(value), path, parent_key="")


def _apply_parts(node: Any, parts: list[str], value: Any, path: str, parent_key: str) -> None:
    key, rest = parts[0], parts[1:]
    if isinstance(node, list):
        for child_key, child_index in _list_targets(node, key, path, parent_key):
            if rest:
                _apply_parts(node[child_index], rest, value, path, parent_key=child_key)
            else:
                node[child_index] = _merged(node[child_index], value)
        return
    if not isinstance(node, dict):
        raise S.ScenarioError(f"{path}: {'.'.join(parts)!r} goes below a value that is not a section")
    if rest:
        child = node.get(key)
        if child is None:
            child = node[key] = {}
        _apply_parts(child, rest, value, path, parent_key=key)
    else:
        node[key] = _merged(node.get(key), value)


def _list_targets(node: list[Any], key: str, path: str, parent_key: str) -> list[tuple[str, int]]:
    if key == "*":
        return [(key, k) for k in range(len(node))]
    try:
        index = int(key)
    except ValueError:
        raise S.ScenarioError(f"{path}: {key!r} is not a list index ('*' or an integer)") from None
    if parent_key == "vessels":
        for k, item in enumerate(node):
            if isinstance(item, dict) and item.get("id") == index:
                return [(key, k)]
        raise S.ScenarioError(f"{path}: no vessel with id {index}")
    if not 0 <= index < len(node):
        raise S.ScenarioError(f"{path}: index {index} outside the list of {len(node)} entries")
    return [(key, index)]


def _merged(existing: Any, value: Any) -> Any:
    if isinstance(existing, dict) and isinstance(value, dict):
        out = dict(existing)
        for k, v in value.items():
            out[k] = _merged(out.get(k), v)
        return out
    return value


def _apply_delta(data: dict[str, Any], value: Any) -> None:
    vessels = data["vessels"]
    if isinstance(value, list):
        if len(value) != len(vessels):
            raise S.ScenarioError(f"delta: a per-vessel list needs {len(vessels)} values (one per vessel), got {len(value)}")
        by_id = dict(zip(sorted(v["id"] for v in vessels), value))
    else:
        by_id = {v["id"]: value for v in vessels}
        data.setdefault("trigger", {})["delta"] = value
    for v in vessels:
        v["delta"] = by_id[v["id"]]
        v["tau_min_s"] = None  # the Zeno-freedom bound depends on delta: recompute it


def partition_schedule(preset: Any, data: dict[str, Any]) -> list[dict[str, Any]]:
    """The ``network.schedule`` events of a named partition preset for a scenario mapping.

    Parameters
    ----------
    preset : str
        One of :data:`PARTITION_PRESETS`.
    data : dict
        Scenario mapping (its vessels, topology and ``duration_s`` are used).

    Returns
    -------
    list of dict
        Schedule events (``at_s`` in s).
    """
    if preset not in PARTITION_PRESETS:
        raise S.ScenarioError(f"partition: unknown preset {preset!r} (presets: {', '.join(PARTITION_PRESETS)})")
    duration = float(data.get("duration_s", 40.0))
    t_cut, t_heal = duration / 4.0, duration / 2.0
    ids = sorted(v["id"] for v in data["vessels"])
    if preset == "none":
        return []
    if preset in ("split-halves", "split-halves-permanent"):
        side = spectral_half(len(ids), [tuple(e) for e in data["topology"]["edges"]])
        events: list[dict[str, Any]] = [{"at_s": t_cut, "action": "partition", "groups": [[0, *side]]}]
        if preset == "split-halves":
            events.append({"at_s": t_heal, "action": "heal"})
        return events
    if preset == "isolate-last":
        return [{"at_s": t_cut, "action": "partition", "groups": [[ids[-1]]]},
                {"at_s": t_heal, "action": "heal"}]
    # leader-cut
    return [{"at_s": t_cut, "action": "partition", "groups": [[0]]}, {"at_s": t_heal, "action": "heal"}]


def spectral_half(n: int, edges: list[tuple[int, int]]) -> list[int]:
    """Vessel ids on vessel 1's side of the spectral bisection (Fiedler vector sign) of the graph."""
    from agents.graph import laplacian

    if n < 2:
        return [1]
    _w, vecs = np.linalg.eigh(laplacian(n, edges))
    fiedler = vecs[:, 1]
    fiedler = np.where(np.abs(fiedler) < 1e-9, 0.0, fiedler)
    sign = 1.0 if fiedler[0] >= 0 else -1.0
    side = [i + 1 for i in range(n) if sign * fiedler[i] >= 0.0]
    if len(side) == n:  # degenerate split: keep vessel 1 alone with the leader
        side = [1]
    return side


def make_run_id(block: str, params: dict[str, Any], seed: int, sc: S.Scenario, runtime: str) -> str:
    """``<block>-<axis values>-s<seed>-<hash>``: deterministic from the parameters (see module docstring)."""
    parts = [block]
    for path, value in params.items():
        label = path.split(".")[-1]
        for suffix in ("_s", "_bps", "_mps", "_m", "_hz"):
            if label.endswith(suffix):
                label = label[: -len(suffix)]
        if label in ("strategy", "partition", "formation", "queue_policy", "loss_model"):
            label = ""
        parts.append(label + _value_label(value))
    parts.append(f"s{seed}")
    slug = "-".join(p for p in parts if p)
    slug = "".join(c if c.isalnum() or c in "._-+" else "_" for c in slug)[:90]
    return f"{slug}-{scenario_hash(sc, runtime)}"


def _value_label(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (int, float)):
        return "inf" if value == math.inf else f"{value:g}"
    if isinstance(value, str):
        return value
    return "h" + hashlib.sha1(json.dumps(value, sort_keys=True, default=str).encode()).hexdigest()[:6]


def scenario_hash(sc: S.Scenario, runtime: str) -> str:
    """10 hex digits of SHA-1 over the complete scenario and the runtime."""
    text = json.dumps({"scenario": sc.model_dump(mode="python"), "runtime": runtime}, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:10]


def effective_parameters(sc: S.Scenario, params: dict[str, Any] | None = None) -> dict[str, Any]:
    """The :data:`EFFECTIVE_COLUMNS` of a run, read from its scenario.

    Link values are those of ``[network.default]`` over the profile (per-link
    overrides are counted in ``link_overrides``, not resolved). ``partition``
    is the preset name if the row set one, else ``none`` (no schedule) or
    ``custom``.
    """
    from netem.config import PROFILES

    params = params or {}
    link = dict(PROFILES[sc.network.profile]) | sc.network.default.explicit()
    deltas = [v.delta if v.delta is not None else sc.trigger.delta for v in sc.vessels]
    if "partition" in params:
        partition = str(params["partition"])
    else:
        partition = "none" if not sc.network.schedule else "custom"
    formation = params.get("formation", "line" if "n_vessels" in params else "")
    return {
        "strategy": sc.communication.strategy,
        "period_s": sc.communication.period_s,
        "levels": sc.quantizer.levels,
        "n_vessels": len(sc.vessels),
        "formation": formation,
        "delta_min": min(deltas),
        "delta_max": max(deltas),
        "duration_s": sc.duration_s,
        "dt_s": sc.dt_s,
        "profile": sc.network.profile,
        "loss_model": link["loss_model"],
        "loss": link["loss"],
        "burst_length": link["burst_length"],
        "delay_s": link["delay_s"],
        "jitter_s": link["jitter_s"],
        "rate_bps": link["rate_bps"],
        "overhead_bits": link["overhead_bits"],
        "queue_policy": link["queue_policy"],
        "queue_limit": link["queue_limit"],
        "range_m": link["range_m"],
        "link_overrides": len(sc.network.links),
        "partition": partition,
    }


# =====================================================================
# Running one run (in a worker process)


class InjectedFailure(RuntimeError):
    """Raised for runs selected by ``USVFLEET_SWEEP_FAIL_RUNS`` (tests of failure handling)."""


def run_task(spec: RunSpec, runs_dir: Path, runtime: str, tolerance_m: float) -> dict[str, Any]:
    """The picklable task of one run for :func:`execute_run`."""
    return {"run_id": spec.run_id, "block": spec.block, "params": spec.params, "seed": spec.seed,
            "scenario": spec.scenario, "keep": sorted(spec.keep), "run_dir": str(runs_dir / spec.run_id),
            "runtime": runtime, "tolerance_m": tolerance_m}


def base_row(task: dict[str, Any]) -> dict[str, Any]:
    """Identification and effective-parameter columns of a run's row."""
    sc: S.Scenario = task["scenario"]
    row: dict[str, Any] = {"run_id": task["run_id"], "block": task["block"], "status": "", "error": "",
                           "runtime": task["runtime"], "seed": task["seed"],
                           "params": json.dumps(task["params"], default=str)}
    row.update(effective_parameters(sc, task["params"]))
    return row


def execute_run(task: dict[str, Any]) -> dict[str, Any]:
    """Run one task, write ``summary.json``, ``row.json`` (and ``error.txt``); return its row.

    Never raises for a failing run: the error goes into the row (``status`` =
    ``failed``, ``error`` = the exception's type and message).
    """
    run_dir = Path(task["run_dir"])
    row = base_row(task)
    wall0 = time.perf_counter()
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        for stale in ("row.json", "error.txt", "summary.json", "timeseries.npz", "radio.csv"):
            (run_dir / stale).unlink(missing_ok=True)
        sc: S.Scenario = task["scenario"]
        (run_dir / "scenario.toml").write_text(sc.to_toml())
        selectors = [s for s in os.environ.get(FAIL_RUNS_ENV, "").split(",") if s]
        if any(s in task["run_id"] for s in selectors):
            raise InjectedFailure(f"failure injected by {FAIL_RUNS_ENV}")
        keep = set(task["keep"])
        if task["runtime"] == "fleet":
            metrics = _run_fleet(sc, run_dir, keep, task["tolerance_m"])
        else:
            metrics = _run_inproc(sc, run_dir, keep, task["tolerance_m"])
        row.update(metrics)
        row["status"] = "ok"
    except Exception as err:  # noqa: BLE001 - a failed run is a result, not a crash of the sweep
        row["status"] = "failed"
        message = " ".join(f"{type(err).__name__}: {err}".split())
        row["error"] = message[:500]
        try:
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / "error.txt").write_text(traceback.format_exc())
        except OSError:
            pass
    row["wall_s"] = time.perf_counter() - wall0
    try:
        _write_json(run_dir / "row.json", row)
    except OSError:
        pass
    return row


def _run_inproc(sc: S.Scenario, run_dir: Path, keep: set[str], tolerance_m: float) -> dict[str, Any]:
    from .inproc import simulate
    from .metrics import run_metrics_from_recorder
    from .record import write_summary

    if keep:
        result = simulate(sc, run_dir)  # writes summary.json, timeseries.npz and radio.csv
        if "timeseries" not in keep:
            (run_dir / "timeseries.npz").unlink(missing_ok=True)
        if "radio" not in keep:
            (run_dir / "radio.csv").unlink(missing_ok=True)
    else:
        result = simulate(sc)
        write_summary(run_dir / "summary.json", result.summary)
    return run_metrics_from_recorder(result.recorder, result.summary, tolerance_m)


def _run_fleet(sc: S.Scenario, run_dir: Path, keep: set[str], tolerance_m: float) -> dict[str, Any]:
    from .launcher import launch
    from .metrics import run_metrics_from_recorder
    from .record import RunRecorder

    result = launch(sc, run_dir, clock="lockstep", progress=False, viewer_args=argparse.Namespace(no_rrd=True))
    summary = result["summary"]
    if result["code"] != 0 or summary is None or summary.get("status") != "completed":
        status = summary.get("status") if summary else "no summary"
        raise RuntimeError(f"fleet run {status} (exit code {result['code']}): {result['error'] or 'no error message'}")
    rec = RunRecorder.load(run_dir / "timeseries.npz")
    metrics = run_metrics_from_recorder(rec, summary, tolerance_m)
    if "timeseries" not in keep:
        (run_dir / "timeseries.npz").unlink(missing_ok=True)
    if "radio" not in keep:
        (run_dir / "radio.csv").unlink(missing_ok=True)
    return metrics


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=str) + "\n")
    tmp.replace(path)


def finished_row(run_dir: Path) -> dict[str, Any] | None:
    """The row of a finished run (``row.json`` with status ``ok`` and a ``summary.json``), else None."""
    try:
        row = json.loads((run_dir / "row.json").read_text())
    except (OSError, ValueError):
        return None
    if row.get("status") != "ok" or not (run_dir / "summary.json").is_file():
        return None
    return row


def _worker_init() -> None:
    # the parent handles Ctrl-C and SIGTERM; a worker finishes its run (fleet launchers install their own handlers)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


# =====================================================================
# Progress


class ProgressBar:
    """``done/total``, percentage, elapsed, ETA and failures on one stderr line.

    On a terminal the line is redrawn in place (at most 10 times a second);
    otherwise a line is printed every ``every_s`` seconds and at the end.
    """

    def __init__(self, total: int, skipped: int = 0, label: str = "sweep", stream: TextIO | None = None,
                 every_s: float = 10.0, enabled: bool = True) -> None:
        self.total = total
        self.skipped = skipped
        self.done = skipped
        self.failed = 0
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every_s = every_s if not self.tty else 0.1
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.last = -math.inf
        self.drawn: tuple[int, int] | None = None  # (done, failed) of the last line drawn

    def update(self, ok: bool) -> None:
        """Count one finished run."""
        self.done += 1
        if not ok:
            self.failed += 1
        self.draw()

    def line(self) -> str:
        elapsed = time.perf_counter() - self.t0
        ran = self.done - self.skipped
        remaining = self.total - self.done
        eta = elapsed / ran * remaining if ran > 0 else math.nan
        width = 24
        filled = int(width * self.done / self.total) if self.total else width
        bar = "#" * filled + "-" * (width - filled)
        pct = 100.0 * self.done / self.total if self.total else 100.0
        skipped = f", {self.skipped} resumed" if self.skipped else ""
        return (f"{self.label} [{bar}] {self.done}/{self.total} {pct:3.0f}%  {_fmt_s(elapsed)} elapsed, "
                f"ETA {_fmt_s(eta)}  failed {self.failed}{skipped}")

    def draw(self, final: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not final and now - self.last < self.every_s and self.done < self.total:
            return
        if final and self.drawn == (self.done, self.failed) and not self.tty:
            return
        self.last = now
        self.drawn = (self.done, self.failed)
        if self.tty:
            end = "\n" if final else ""
            print("\r" + self.line(), end=end, file=self.stream, flush=True)
        else:
            print(self.line(), file=self.stream, flush=True)

    def close(self) -> None:
        """Draw the final line (and end it on a terminal)."""
        if self.tty and self.drawn == (self.done, self.failed):
            print(file=self.stream, flush=True)
            return
        self.draw(final=True)


def _fmt_s(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--"
    seconds = int(round(seconds))
    if seconds >= 3600:
        return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"
    if seconds >= 60:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds}s"


# =====================================================================
# The sweep


def run_sweep(grid: Grid, out: Path, *, runtime: str = "inproc", jobs: int = 2, resume: bool = False,
              progress: bool = True, report: bool = True, stream: TextIO | None = None,
              only: Callable[[RunSpec], bool] | None = None) -> dict[str, Any]:
    """Expand, validate, run and report a grid into ``out``.

    Parameters
    ----------
    grid : Grid
        The parsed grid.
    out : pathlib.Path
        Output folder (created).
    runtime : {"inproc", "fleet"}
        Runtime of every run.
    jobs : int
        Worker processes.
    resume : bool
        Skip the runs already finished in ``out``.
    progress : bool
        Show the progress bar on ``stream`` (stderr).
    report : bool
        Write ``report.md`` and the plots.
    only : callable, optional
        Keep only the runs for which it returns True (benchmarks run subsets).

    Returns
    -------
    dict
        ``{"rows": [...], "ran": n, "skipped": n, "failed": [run ids], "results": path, "report": path|None,
        "headline": str}``.

    Raises
    ------
    GridError
        Invalid grid or scenario (before any run starts).
    KeyboardInterrupt
        Interrupted; the finished runs and a partial ``results.csv`` are kept.
    """
    if runtime not in ("inproc", "fleet"):
        raise GridError(f"--runtime: must be 'inproc' or 'fleet', got {runtime!r}")
    if jobs < 1:
        raise GridError(f"--jobs: must be >= 1, got {jobs}")
    specs = expand(grid, runtime)  # every scenario validated before anything runs
    if only is not None:
        specs = [s for s in specs if only(s)]
    tolerance_m = float(grid.report.get("tolerance_m", DEFAULT_TOLERANCE_M))
    out = Path(out)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    (out / "grid.toml").write_text(grid.text or "")
    _write_json(out / "grid.json", grid_description(grid, specs, runtime))
    rows: dict[str, dict[str, Any]] = {}
    todo: list[RunSpec] = []
    for spec in specs:
        row = finished_row(runs_dir / spec.run_id) if resume else None
        if row is not None:
            rows[spec.run_id] = row
        else:
            todo.append(spec)
    bar = ProgressBar(len(specs), skipped=len(specs) - len(todo), label=f"sweep {grid.name}", stream=stream,
                      enabled=progress)
    bar.draw(final=False)
    wall0 = time.perf_counter()
    try:
        _run_pool(todo, runs_dir, runtime, jobs, tolerance_m, rows, bar)
    finally:
        bar.close()
        ordered = [rows[s.run_id] for s in specs if s.run_id in rows]
        write_results(out / "results.csv", ordered)
    wall = time.perf_counter() - wall0
    failed = [r["run_id"] for r in ordered if r.get("status") != "ok"]
    result: dict[str, Any] = {"rows": ordered, "ran": len(todo), "skipped": len(specs) - len(todo), "failed": failed,
                              "results": out / "results.csv", "report": None, "headline": "", "wall_s": wall}
    if report:
        from .report import write_report

        rep = write_report(out, rows=ordered, grid_info=grid_description(grid, specs, runtime),
                           sweep_info={"wall_s": wall, "ran": len(todo), "jobs": jobs})
        result["report"] = rep["path"]
        result["headline"] = rep["headline"]
    return result


def _run_pool(todo: list[RunSpec], runs_dir: Path, runtime: str, jobs: int, tolerance_m: float,
              rows: dict[str, dict[str, Any]], bar: ProgressBar) -> None:
    """Run ``todo`` in a process pool; a worker that dies is retried once in a fresh pool."""
    if not todo:
        return
    methods = mp.get_all_start_methods()
    ctx = mp.get_context("fork" if runtime == "inproc" and "fork" in methods else "spawn")
    attempts: dict[str, int] = {}
    pending = list(todo)
    while pending:
        broken: list[RunSpec] = []
        ex = cf.ProcessPoolExecutor(max_workers=min(jobs, len(pending)), mp_context=ctx, initializer=_worker_init)
        try:
            futures = {ex.submit(execute_run, run_task(s, runs_dir, runtime, tolerance_m)): s for s in pending}
            for fut in cf.as_completed(futures):
                spec = futures[fut]
                try:
                    row = fut.result()
                except cf.process.BrokenProcessPool:
                    broken.append(spec)
                    continue
                except Exception as err:  # noqa: BLE001 - e.g. a task that cannot be pickled
                    row = _failed_row(spec, runs_dir, runtime, tolerance_m, f"{type(err).__name__}: {err}")
                rows[spec.run_id] = row
                bar.update(row.get("status") == "ok")
        except BaseException:
            ex.shutdown(wait=True, cancel_futures=True)
            raise
        ex.shutdown(wait=True)
        pending = []
        for spec in broken:
            attempts[spec.run_id] = attempts.get(spec.run_id, 0) + 1
            if attempts[spec.run_id] >= 2:
                row = _failed_row(spec, runs_dir, runtime, tolerance_m, "worker process died during the run")
                rows[spec.run_id] = row
                bar.update(False)
            else:
                pending.append(spec)


def _failed_row(spec: RunSpec, runs_dir: Path, runtime: str, tolerance_m: float, error: str) -> dict[str, Any]:
    row = base_row(run_task(spec, runs_dir, runtime, tolerance_m))
    row["status"] = "failed"
    row["error"] = error
    try:
        (runs_dir / spec.run_id).mkdir(parents=True, exist_ok=True)
        _write_json(runs_dir / spec.run_id / "row.json", row)
    except OSError:
        pass
    return row


def grid_description(grid: Grid, specs: list[RunSpec], runtime: str) -> dict[str, Any]:
    """JSON-friendly description of a grid and its runs (``DIR/grid.json``; the report reads it)."""
    return {
        "name": grid.name,
        "description": grid.description,
        "runtime": runtime,
        "report": grid.report,
        "blocks": [
            {"name": b.name, "description": b.description, "base": b.base, "seeds": list(b.seeds),
             "keep": sorted(b.keep), "set": b.fixed, "axes": b.axes, "factors": b.factors,
             "runs": [s.run_id for s in specs if s.block == b.name]}
            for b in grid.blocks
        ],
    }


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    return str(value)


def write_results(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write ``results.csv`` (columns :data:`RESULT_COLUMNS`, one row per run), atomically."""
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(RESULT_COLUMNS)
        for row in rows:
            w.writerow([_csv_value(row.get(c)) for c in RESULT_COLUMNS])
    tmp.replace(path)


def read_results(path: Path) -> list[dict[str, Any]]:
    """Read ``results.csv`` back; numeric columns become floats (``inf``/``nan`` included)."""
    numeric = set(METRIC_COLUMNS) | {"seed", "period_s", "levels", "n_vessels", "delta_min", "delta_max",
                                     "duration_s", "dt_s", "loss", "burst_length", "delay_s", "jitter_s", "rate_bps",
                                     "overhead_bits", "queue_limit", "range_m", "link_overrides", "wall_s"}
    out = []
    with open(path, newline="") as fh:
        for raw in csv.DictReader(fh):
            row: dict[str, Any] = {}
            for k, v in raw.items():
                if k in numeric and v != "":
                    row[k] = float(v)
                else:
                    row[k] = v
            out.append(row)
    return out


# =====================================================================
# CLI


def _default_out(name: str) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"sweep-{name}-{stamp}"


def cmd_sweep(args: argparse.Namespace) -> int:
    """``usvfleet sweep``: exit 0 when the sweep went through (failed runs are reported), 2 invalid input."""
    grid_path = getattr(args, "grid", None)
    builtin = getattr(args, "builtin", None)
    if (grid_path is None) == (builtin is None):
        print("usvfleet sweep: give either a grid file or --builtin NAME "
              f"(built-ins: {', '.join(builtin_grid_names())})", file=sys.stderr)
        return EXIT_INVALID
    out: Path | None = None
    try:
        if builtin is not None:
            if builtin not in builtin_grid_names():
                raise GridError(f"--builtin: no built-in grid {builtin!r} (built-ins: {', '.join(builtin_grid_names())})")
            grid = load_grid(builtin)
        else:
            grid = load_grid(grid_path)
        out = Path(args.out) if getattr(args, "out", None) else _default_out(grid.name)
        previous = signal.getsignal(signal.SIGTERM)
        signal.signal(signal.SIGTERM, _raise_interrupt)
        try:
            result = run_sweep(grid, out, runtime=args.runtime, jobs=args.jobs, resume=bool(args.resume))
        finally:
            signal.signal(signal.SIGTERM, previous)
    except GridError as err:
        print(f"usvfleet sweep: invalid grid:\n{err}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        where = f" --out {out}" if out is not None else ""
        print(f"usvfleet sweep: interrupted; finished runs are kept, continue with --resume{where}", file=sys.stderr)
        return EXIT_INTERRUPTED
    rows = result["rows"]
    print(f"{len(rows)} runs ({result['ran']} run now, {result['skipped']} resumed), {len(result['failed'])} failed, "
          f"{result['wall_s']:.1f} s wall")
    for row in rows:
        if row.get("status") != "ok":
            print(f"  failed: {row['run_id']}: {row.get('error', '')}", file=sys.stderr)
    print(f"results: {result['results']}")
    if result["report"] is not None:
        print(f"report:  {result['report']}")
    if result["headline"]:
        print(result["headline"])
    return 0


def _raise_interrupt(_signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt


if __name__ == "__main__":  # pragma: no cover
    from .cli import main

    sys.exit(main(["sweep", *sys.argv[1:]]))
