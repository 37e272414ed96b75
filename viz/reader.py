"""Summarise an ``.rrd`` recording with Rerun's own reader.

Used by tests (this package's and others') to check what a run recorded
without starting a viewer::

    from usvfleet.viz.reader import read_recording
    s = read_recording("runs/paper/recording.rrd")
    s.trigger_events            # == summary.json's trigger count
    s.sim_time_min_s, s.sim_time_max_s
    s.rows_per_entity["/errors/norm"]
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

from usvfleet.viz import entities as E
from usvfleet.viz._env import rerun_binary, rerun_env


@dataclass
class RecordingSummary:
    """What one recording store of an ``.rrd`` file holds.

    Attributes
    ----------
    path : pathlib.Path
        The file read.
    application_id : str
        Rerun application id of the recording.
    recording_id : str
        Rerun recording id.
    entity_paths : list[str]
        Every entity path with data (``/``-prefixed, sorted).
    rows_per_entity : dict[str, int]
        Temporal rows per entity path.
    static_rows_per_entity : dict[str, int]
        Static rows per entity path.
    trigger_events : int
        Temporal rows under ``/triggers/<id>`` for vessel ids >= 1: one per
        logged trigger (in a live stream's packed ``/triggers/all``: one per
        finite value >= 1).
    triggers_per_vessel : dict[int, int]
        The same count per vessel id.
    leader_broadcasts : int
        Rows under ``/triggers/0`` (leader broadcasts, not counted above).
    timelines : list[str]
        Timeline names found (``sim_time``, ``step``, ``log_time``...).
    sim_time_min_s, sim_time_max_s : float or None
        Range of the ``sim_time`` timeline in seconds (None if absent).
    step_min, step_max : int or None
        Range of the ``step`` timeline (None if absent).
    num_blueprints : int
        Blueprint stores in the file (1 when the logger sent its layout).
    """

    path: Path
    application_id: str
    recording_id: str
    entity_paths: list[str] = field(default_factory=list)
    rows_per_entity: dict[str, int] = field(default_factory=dict)
    static_rows_per_entity: dict[str, int] = field(default_factory=dict)
    trigger_events: int = 0
    triggers_per_vessel: dict[int, int] = field(default_factory=dict)
    leader_broadcasts: int = 0
    timelines: list[str] = field(default_factory=list)
    sim_time_min_s: float | None = None
    sim_time_max_s: float | None = None
    step_min: int | None = None
    step_max: int | None = None
    num_blueprints: int = 0

    def rows_under(self, prefix: str) -> int:
        """Temporal rows of all entities at or below ``prefix``.

        Parameters
        ----------
        prefix : str
            Entity path, with or without the leading ``/``.

        Returns
        -------
        int
            Sum of temporal rows.
        """
        p = "/" + prefix.strip("/")
        return sum(n for e, n in self.rows_per_entity.items() if e == p or e.startswith(p + "/"))


def _int_range(col: pa.Array | pa.ChunkedArray) -> tuple[int, int] | None:
    arr = col.to_numpy(zero_copy_only=False)
    arr = arr[~np.isnat(arr)] if arr.dtype.kind == "m" else arr
    if len(arr) == 0:
        return None
    return int(arr.min().astype(np.int64)), int(arr.max().astype(np.int64))


def _count_packed_triggers(batch: pa.RecordBatch, summary: RecordingSummary) -> None:
    """Count the rows of ``triggers/all`` (live stream): each finite value is one trigger of that vessel."""
    col = next((n for n in batch.schema.names if n.endswith("Scalars:scalars")), None)
    if col is None:
        return
    for row in batch.column(col).to_pylist():
        for value in row or ():
            if value is None or not np.isfinite(value):
                continue
            vid = int(round(value))
            if vid == 0:
                summary.leader_broadcasts += 1
            else:
                summary.triggers_per_vessel[vid] = summary.triggers_per_vessel.get(vid, 0) + 1


def read_recording(path: str | Path) -> RecordingSummary:
    """Read an ``.rrd`` file and summarise its first recording store.

    Parameters
    ----------
    path : str or pathlib.Path
        The recording file.

    Returns
    -------
    RecordingSummary
        Entities, row counts, trigger events, timelines and their ranges.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the file holds no recording store.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no recording at {p}")
    reader = RrdReader(p)
    stores = reader.recordings()
    if not stores:
        raise ValueError(f"{p}: the file holds no recording")
    store = stores[0]
    summary = RecordingSummary(
        path=p,
        application_id=str(store.application_id),
        recording_id=str(store.recording_id),
        num_blueprints=len(reader.blueprints()),
    )
    entities: set[str] = set()
    timelines: set[str] = set()
    t_min: int | None = None
    t_max: int | None = None
    s_min: int | None = None
    s_max: int | None = None
    for chunk in reader.stream(store=store):
        ent = chunk.entity_path
        if chunk.num_rows == 0:
            continue
        entities.add(ent)
        if chunk.is_static:
            summary.static_rows_per_entity[ent] = summary.static_rows_per_entity.get(ent, 0) + chunk.num_rows
            continue
        summary.rows_per_entity[ent] = summary.rows_per_entity.get(ent, 0) + chunk.num_rows
        m = E.TRIGGER_ENTITY_RE.match(ent)
        if m:
            vid = int(m.group(1))
            if vid == 0:
                summary.leader_broadcasts += chunk.num_rows
            else:
                summary.triggers_per_vessel[vid] = summary.triggers_per_vessel.get(vid, 0) + chunk.num_rows
        elif ent == "/" + E.TRIGGERS_ALL:
            _count_packed_triggers(chunk.to_record_batch(), summary)
        names = chunk.timeline_names
        timelines.update(names)
        if E.SIM_TIME in names or E.STEP in names:
            batch = chunk.to_record_batch()
            if E.SIM_TIME in names:
                r = _int_range(batch.column(E.SIM_TIME))
                if r is not None:
                    t_min = r[0] if t_min is None else min(t_min, r[0])
                    t_max = r[1] if t_max is None else max(t_max, r[1])
            if E.STEP in names:
                r = _int_range(batch.column(E.STEP))
                if r is not None:
                    s_min = r[0] if s_min is None else min(s_min, r[0])
                    s_max = r[1] if s_max is None else max(s_max, r[1])
    summary.entity_paths = sorted(entities)
    summary.timelines = sorted(timelines)
    summary.trigger_events = sum(summary.triggers_per_vessel.values())
    summary.sim_time_min_s = None if t_min is None else t_min / 1e9
    summary.sim_time_max_s = None if t_max is None else t_max / 1e9
    summary.step_min, summary.step_max = s_min, s_max
    return summary


def verify_recording(path: str | Path, *, timeout_s: float = 120.0) -> str:
    """Run ``rerun rrd verify`` on a file (no viewer is started).

    The native binary of the ``rerun_cli`` package is run directly (not the
    Python wrapper), with analytics off.

    Parameters
    ----------
    path : str or pathlib.Path
        Recording to check.
    timeout_s : float
        Give up after this many seconds.

    Returns
    -------
    str
        The tool's combined output.

    Raises
    ------
    RuntimeError
        If the tool rejects the file (its output is in the message).
    subprocess.TimeoutExpired
        If it does not finish in time.
    """
    res = subprocess.run(  # noqa: S603 - fixed argv, no shell
        [str(rerun_binary()), "rrd", "verify", str(path)],
        env=rerun_env(),
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
    out = (res.stdout or "") + (res.stderr or "")
    if res.returncode != 0:
        raise RuntimeError(f"rerun rrd verify {path} failed (exit {res.returncode}):\n{out}")
    return out


def merge_recordings(paths: list[Path], out: Path, *, timeout_s: float = 120.0) -> Path:
    """Join the files written by several processes of one run (``rerun rrd merge``).

    Parameters
    ----------
    paths : list[pathlib.Path]
        Input ``.rrd`` files (same application and recording id).
    out : pathlib.Path
        Output file.
    timeout_s : float
        Give up after this many seconds.

    Returns
    -------
    pathlib.Path
        ``out``.

    Raises
    ------
    RuntimeError
        If the tool fails.
    """
    res = subprocess.run(  # noqa: S603 - fixed argv, no shell
        [str(rerun_binary()), "rrd", "merge", "-o", str(out), *[str(p) for p in paths]],
        env=rerun_env(),
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
    if res.returncode != 0:
        raise RuntimeError(f"rerun rrd merge failed (exit {res.returncode}):\n{res.stdout}{res.stderr}")
    return Path(out)


def optimize_recording(path: str | Path, *, timeout_s: float = 60.0) -> bool:
    """Compact a recording's chunks in place (``rerun rrd optimize``), e.g. after many periodic flushes.

    A recording flushed often (checkpoints, a live viewer) holds one chunk per
    entity per flush, which loads slowly; the optimised file has about one per
    entity. The file is replaced only when the tool succeeded and the result
    verifies; otherwise it is kept as it was.

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.rrd`` file (closed by its writer).
    timeout_s : float
        Largest time for each Rerun tool call (s).

    Returns
    -------
    bool
        True if the file was replaced by its optimised version.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.optimize.{os.getpid()}.rrd")
    try:
        res = subprocess.run(  # noqa: S603 - fixed argv, no shell
            [str(rerun_binary()), "rrd", "optimize", str(path), "-o", str(tmp)],
            env=rerun_env(), stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=timeout_s,
            check=False,
        )
        if res.returncode != 0 or not tmp.exists():
            return False
        verify_recording(tmp, timeout_s=timeout_s)
        os.replace(tmp, path)
        return True
    except (RuntimeError, OSError, subprocess.SubprocessError):
        return False
    finally:
        tmp.unlink(missing_ok=True)
