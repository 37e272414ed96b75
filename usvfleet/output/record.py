"""Recording of a run and the ``summary.json`` schema shared by every runtime.

``summary.json`` (all lengths in m, times in s)::

    scenario, runtime ("inproc" | "fleet"), duration_s, dt_s, seed, wall_s, steps,
    clock, realtime_factor, vessel_ids,
    "1" .. "N": {triggers, trigger_times_s, min_inter_event_s, tau_min_s,
                 final_error_m, max_error_after_20s_m, messages_sent, bits_sent,
                 malformed_rx},
    leader: {messages_sent, bits_sent},
    neighbor_distance_final_m: {"1-2": d, ...},
    neighbor_distance_band_after_20s_m: [min, max],
    network: {...}   (link-emulator counters; {} for ideal links without accounting)

Fleet runs add ``transport``, ``late_steps``, and ``processes`` (see
:func:`process_figures`): per process ``cpu_s`` (its whole life),
``cpu_clock_s`` (the clock phase only: from its first step to the stop
marker), ``cpu_startup_shutdown_s`` (the rest: imports, session, set-up,
shutdown), ``deliveries_clock`` (messages it received during the clock phase),
``max_rss_mb`` and ``declared_keys``; the router is measured by the launcher
that started it; ``processes["fleet"]`` sums them: ``cpu_clock_per_step_ms``,
``deliveries_per_step``, ``cpu_clock_s``, ``cpu_startup_shutdown_s``.

``timeseries.npz``: ``t`` (K,), ``positions`` (K,N,2), ``headings`` (K,N),
``leader`` (K,2), ``commands`` (K,N,2) (u_r, r_r applied over [t_k, t_k+1)),
``errors`` (K,N,2) = eta_i - eta_id - eta0, ``neighbor_distances`` (K,E),
``edges`` (E,2), ``vessel_ids`` (N,), ``offsets`` (N,2), ``trigger_times_<id>`` per vessel.

``timeseries.rows`` (the fleet plant's checkpoint during a run, replaced by
``timeseries.npz`` at the end): a header (:data:`ROWS_MAGIC`, N, E, the
offsets and edges) followed by one float64 record per step, ``t``,
``positions``, ``headings``, ``leader``, ``commands``, appended as steps are
recorded; a record cut short by a kill is ignored (:meth:`RunRecorder.load_rows`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

SETTLE_S = 20.0  # "after 20 s" metrics of the paper scenario
#: First bytes of a ``timeseries.rows`` checkpoint.
ROWS_MAGIC = b"USVROWS1"
ROWS_FILE = "timeseries.rows"


class RunRecorder:
    """Collects truth and events of one run; writes ``summary.json`` and ``timeseries.npz``."""

    def __init__(self, n_vessels: int, n_steps: int, offsets_m: np.ndarray, edges: list[tuple[int, int]]) -> None:
        k = n_steps + 1
        self.n = n_vessels
        self.t = np.zeros(k)
        self.positions = np.zeros((k, n_vessels, 2))
        self.headings = np.zeros((k, n_vessels))
        self.leader = np.zeros((k, 2))
        self.commands = np.zeros((k, n_vessels, 2))
        self.offsets = np.asarray(offsets_m, dtype=float)
        self.edges = list(edges)
        self.rows = 0
        self.rows_appended = 0  # rows already in the timeseries.rows checkpoint
        self.trigger_times: dict[int, list[float]] = {i: [] for i in range(1, n_vessels + 1)}

    def record(self, k: int, t_s: float, positions: np.ndarray, headings: np.ndarray, leader_xy, commands: np.ndarray) -> None:
        self.t[k] = t_s
        self.positions[k] = positions
        self.headings[k] = headings
        self.leader[k] = leader_xy
        self.commands[k] = commands
        self.rows = max(self.rows, k + 1)

    def trigger(self, vid: int, t_s: float) -> None:
        self.trigger_times[vid].append(t_s)

    # ------------------------------------------------------------- derived
    def errors(self) -> np.ndarray:
        k = self.rows
        return self.positions[:k] - self.offsets[None, :, :] - self.leader[:k, None, :]

    def neighbor_distances(self) -> np.ndarray:
        k = self.rows
        if not self.edges:
            return np.zeros((k, 0))
        ii = np.array([i - 1 for i, _ in self.edges])
        jj = np.array([j - 1 for _, j in self.edges])
        return np.linalg.norm(self.positions[:k, ii] - self.positions[:k, jj], axis=-1)

    def summary(self, **header: Any) -> dict[str, Any]:
        """The shared summary schema (see module docstring); ``header`` fields come first."""
        k = self.rows
        t = self.t[:k]
        err = np.linalg.norm(self.errors(), axis=-1)
        late = t >= SETTLE_S - 1e-9
        dist = self.neighbor_distances()
        out: dict[str, Any] = dict(header)
        out["vessel_ids"] = list(range(1, self.n + 1))
        for i in range(1, self.n + 1):
            tt = self.trigger_times[i]
            iet = np.diff(tt) if len(tt) > 1 else np.array([])
            out[str(i)] = {
                "triggers": len(tt),
                "trigger_times_s": [float(x) for x in tt],
                "min_inter_event_s": float(iet.min()) if iet.size else None,
                "final_error_m": float(err[-1, i - 1]) if k else None,  # k = 0: stopped before the first step
                "max_error_after_20s_m": float(err[late, i - 1].max()) if late.any() else None,
            }
        out["neighbor_distance_final_m"] = (
            {f"{i}-{j}": float(dist[-1, e]) for e, (i, j) in enumerate(self.edges)} if k else {}
        )
        out["neighbor_distance_band_after_20s_m"] = (
            [float(dist[late].min()), float(dist[late].max())] if late.any() and dist.size else None
        )
        return out

    def save(self, out_dir: Path, summary: dict[str, Any]) -> None:
        """Write ``timeseries.npz`` and ``summary.json``."""
        self.save_timeseries(out_dir)
        write_summary(Path(out_dir) / "summary.json", summary)

    def save_timeseries(self, out_dir: Path, *, compress: bool = True) -> None:
        """Write the rows recorded so far to ``out_dir/timeseries.npz`` (atomically).

        ``compress=False`` is for checkpoints during a run (several times faster to write).
        """
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        k = self.rows
        arrays = {
            "t": self.t[:k], "positions": self.positions[:k], "headings": self.headings[:k], "leader": self.leader[:k],
            "commands": self.commands[:k], "errors": self.errors(), "neighbor_distances": self.neighbor_distances(),
            "edges": np.array(self.edges, dtype=int).reshape(-1, 2), "vessel_ids": np.arange(1, self.n + 1),
            "offsets": self.offsets,
        }
        for i, tt in self.trigger_times.items():
            arrays[f"trigger_times_{i}"] = np.array(tt)
        tmp = out_dir / "timeseries.tmp.npz"
        (np.savez_compressed if compress else np.savez)(tmp, **arrays)
        tmp.replace(out_dir / "timeseries.npz")

    @staticmethod
    def _row_layout(n: int) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """The fields of one ``timeseries.rows`` record of ``n`` vessels, in order, with their shape per step."""
        return (("t", ()), ("positions", (n, 2)), ("headings", (n,)), ("leader", (2,)), ("commands", (n, 2)))

    def _row_records(self, start: int, stop: int) -> np.ndarray:
        """Rows ``start:stop`` as float64 records (:meth:`_row_layout`)."""
        m = stop - start
        return np.hstack([getattr(self, name)[start:stop].reshape(m, math.prod(shape))
                          for name, shape in self._row_layout(self.n)])

    def append_rows(self, out_dir: Path) -> None:
        """Append the rows recorded since the last call to ``out_dir/timeseries.rows`` (a checkpoint).

        Costs in proportion to the new rows only (rewriting the whole time series
        every checkpoint grew with the run: 3-18 ms of CPU per write at 20-50
        vessels, taken from the vessels in the middle of a paced step;
        ``bench/bench_checkpoint.py``). The file
        is written through the page cache without fsync: a killed process loses
        nothing it wrote, a crashed machine may.
        """
        path = Path(out_dir) / ROWS_FILE
        start, stop = self.rows_appended, self.rows
        if stop <= start and path.exists():
            return
        with open(path, "ab") as f:
            if f.tell() == 0:
                edges = np.array(self.edges, dtype=np.int64).reshape(-1, 2)
                f.write(ROWS_MAGIC + np.array([self.n, len(edges)], dtype=np.int64).tobytes()
                        + self.offsets.astype(np.float64).tobytes() + edges.tobytes())
            f.write(np.ascontiguousarray(self._row_records(start, stop), dtype=np.float64).tobytes())
        self.rows_appended = stop

    @classmethod
    def load_rows(cls, path: Path) -> "RunRecorder":
        """Rebuild a recorder from a ``timeseries.rows`` checkpoint (complete records only).

        Raises
        ------
        ValueError
            When the file does not start with a valid header.
        """
        raw = Path(path).read_bytes()
        head = len(ROWS_MAGIC) + 16
        if len(raw) < head or not raw.startswith(ROWS_MAGIC):
            raise ValueError(f"{path}: not a time-series checkpoint")
        n, n_edges = (int(v) for v in np.frombuffer(raw, dtype=np.int64, count=2, offset=len(ROWS_MAGIC)))
        if not (0 < n < 1_000_000 and 0 <= n_edges < 10_000_000):
            raise ValueError(f"{path}: implausible header (N = {n}, E = {n_edges})")
        offsets = np.frombuffer(raw, dtype=np.float64, count=2 * n, offset=head).reshape(n, 2)
        pos = head + 16 * n
        edges = np.frombuffer(raw, dtype=np.int64, count=2 * n_edges, offset=pos).reshape(-1, 2)
        pos += 16 * n_edges
        layout = cls._row_layout(n)
        width = sum(math.prod(shape) for _, shape in layout)
        k = (len(raw) - pos) // (8 * width)
        records = np.frombuffer(raw, dtype=np.float64, count=k * width, offset=pos).reshape(k, width)
        rec = cls(n, max(k - 1, 0), offsets, [tuple(int(v) for v in e) for e in edges])
        col = 0
        for name, shape in layout:
            w = math.prod(shape)
            getattr(rec, name)[:k] = records[:, col:col + w].reshape((k, *shape))
            col += w
        rec.rows = rec.rows_appended = k
        return rec

    @classmethod
    def load(cls, path: Path) -> "RunRecorder":
        """Rebuild a recorder from a ``timeseries.npz`` (the fleet launcher uses it)."""
        with np.load(path) as z:
            pos = z["positions"]
            k, n = pos.shape[0], pos.shape[1]
            rec = cls(n, max(k - 1, 0), z["offsets"], [tuple(int(v) for v in e) for e in z["edges"]])
            rec.t[:k] = z["t"]
            rec.positions[:k] = pos
            rec.headings[:k] = z["headings"]
            rec.leader[:k] = z["leader"]
            rec.commands[:k] = z["commands"]
            rec.rows = k
            for i in range(1, n + 1):
                rec.trigger_times[i] = [float(x) for x in z[f"trigger_times_{i}"]]
        return rec


def process_figures(finals: dict[str, dict[str, Any]], steps: int) -> dict[str, Any]:
    """The ``processes`` section of a fleet run's summary.

    Parameters
    ----------
    finals : dict
        Final figures by process name, each with ``cpu_s``, ``cpu_clock_s``,
        ``deliveries_clock`` (None where unknown), ``max_rss_mb`` and
        ``declared_keys``.
    steps : int
        Steps of the clock phase.

    Returns
    -------
    dict
        Per process its figures with ``cpu_startup_shutdown_s``; under
        ``"fleet"`` the totals and the per-step figures (ms of CPU, deliveries)
        of the processes that reported them (``"complete"`` says whether all did).
    """
    out: dict[str, Any] = {}
    cpu_clock = cpu_rest = 0.0
    deliveries = 0
    complete = True
    for name, f in sorted(finals.items()):
        cpu, clock = f.get("cpu_s"), f.get("cpu_clock_s")
        rest = cpu - clock if cpu is not None and clock is not None else None
        out[name] = {"cpu_s": cpu, "cpu_clock_s": clock, "cpu_startup_shutdown_s": rest,
                     "deliveries_clock": f.get("deliveries_clock"), "max_rss_mb": f.get("max_rss_mb"),
                     "declared_keys": f.get("declared_keys", [])}
        if clock is None or rest is None:
            complete = False
            continue
        cpu_clock += clock
        cpu_rest += rest
        deliveries += f.get("deliveries_clock") or 0
    out["fleet"] = {
        "steps": steps, "complete": complete, "cpu_clock_s": cpu_clock, "cpu_startup_shutdown_s": cpu_rest,
        "cpu_clock_per_step_ms": 1e3 * cpu_clock / steps if steps else None,
        "deliveries_clock": deliveries, "deliveries_per_step": deliveries / steps if steps else None,
    }
    return out


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2, allow_nan=False, default=_json_default) + "\n")
    tmp.replace(path)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
