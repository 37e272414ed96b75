"""The grid format of ``usvfleet sweep``: a TOML file that expands into validated scenarios.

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

    [report]                          # optional, see usvfleet.experiments.report
    baseline_blocks = ["ideal"]       # ideal-link runs of the headline and the trade-off plot
    headline_blocks = ["loss"]        # breaking points stated in the headline (default: loss, burst, capacity)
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
  :func:`usvfleet.config.formations.generate` (kind ``formation``, default ``line``,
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
"""

from __future__ import annotations

import copy
import hashlib
import importlib.resources
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from usvfleet.config import scenario as S

KEEP_CHOICES = ("radio", "timeseries")
SPECIAL_AXES = ("n_vessels", "formation", "delta", "partition")
PARTITION_PRESETS = ("none", "split-halves", "split-halves-permanent", "isolate-last", "leader-cut")

_TOP_KEYS = ("name", "description", "base", "formation", "seeds", "keep", "set", "axes", "zip", "blocks", "report")
_BLOCK_KEYS = ("description", "base", "formation", "seeds", "keep", "set", "axes", "zip")
_REPORT_KEYS = ("baseline_blocks", "breaking_blocks", "headline_blocks", "tolerance_m", "lost_rms_m",
                "comparable_slack")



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
    """Names of the built-in grids (``usvfleet/experiments/grids/*.toml``)."""
    root = importlib.resources.files("usvfleet.experiments") / "grids"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_grid(spec: str | Path) -> Grid:
    """Load a built-in grid by name or a grid TOML file; raise :class:`GridError` if invalid."""
    spec_s = str(spec)
    source: Path | None
    if spec_s in builtin_grid_names():
        res = importlib.resources.files("usvfleet.experiments") / "grids" / f"{spec_s}.toml"
        text = res.read_text()
        data = S.parse_toml(text.encode(), f"grid: {spec_s}", GridError)
        source = None
    else:
        source = Path(spec_s)
        if not source.is_file():
            raise GridError(f"grid: no such file {spec_s!r} (built-ins: {', '.join(builtin_grid_names())})")
        data, text = S.read_toml(source, "grid", GridError)  # binary, non-UTF-8, deep nesting: one line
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
    for key in ("baseline_blocks", "breaking_blocks", "headline_blocks"):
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
    (:func:`usvfleet.config.scenario.resolve`) and every directed link's parameters.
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
    """The validated scenario of one run of ``block`` (raises :class:`usvfleet.config.scenario.ScenarioError`)."""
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
    from usvfleet.config.formations import generate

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
    from usvfleet.config.builder import radio_links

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
    from usvfleet.agents.graph import laplacian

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
        if label in ("strategy", "coding", "partition", "formation", "queue_policy", "loss_model"):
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
    from usvfleet.netem.config import PROFILES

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
        "coding": sc.communication.coding,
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


