"""Buffered temporal rows sent to Rerun as columns (few, large chunks).

Every ``rr.log`` call is one row that Rerun's batcher turns into small chunks
(flushed every 200 ms, every 8 ms with a network sink): a paper run made
thousands of chunks, which is what makes the web viewer load slowly.
:class:`ColumnBuffer` keeps the rows of each entity in Python lists and sends
them with :func:`rerun.send_columns`, one chunk per entity per flush.

Each entity has one *kind* (the archetype its rows use):

``scalars``  a 1-D float array per row (:class:`rerun.Scalars`);
``points``   positions (M, 2) per row, optional labels or a :class:`Style` (:class:`rerun.Points2D`);
``arrows``   origins and vectors (M, 2) per row (:class:`rerun.Arrows2D`);
``strips``   a list of polylines per row, optional RGBA colours or a :class:`Style` (:class:`rerun.LineStrips2D`);
``text``     one text line and level per row (:class:`rerun.TextLog`).

Styles that do not change (colours, radii, draw order, series names) are
logged once, statically, by the caller; latest-at joins them with the rows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import pyarrow as pa
import rerun as rr

from usvfleet.viz import entities as E

KINDS = ("scalars", "points", "arrows", "strips", "text")

# Rerun's Arrow type of a LineStrip2D column, read from Rerun itself (not spelled out here)
_STRIPS_TYPE = rr.components.LineStrip2DBatch([np.zeros((2, 2))]).as_arrow_array().type


class Style(NamedTuple):
    """Per-instance style of one ``points`` or ``strips`` row (several layers packed in one entity).

    Attributes
    ----------
    colors : array_like, shape (M, 4)
        RGBA colour of each instance.
    radii : array_like, shape (M,), optional
        Radius of each instance (negative: UI points, constant on screen).
    labels : sequence of str, optional
        Label of each instance (``points`` only; "" for none).
    """

    colors: Any
    radii: Any = None
    labels: Any = None


@dataclass
class _Rows:
    kind: str
    t_s: list[float] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)
    data: list[Any] = field(default_factory=list)
    extra: list[Any] = field(default_factory=list)


class ColumnBuffer:
    """Temporal rows per entity, sent as one column chunk per entity on :meth:`flush`.

    Parameters
    ----------
    rec : rerun.RecordingStream
        Destination.

    Attributes
    ----------
    rows : int
        Rows buffered since the last flush.
    chunks_sent : int
        ``send_columns`` calls made so far (one chunk each).
    """

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self._by_path: dict[str, _Rows] = {}
        self.rows = 0
        self.chunks_sent = 0

    @property
    def entities_pending(self) -> int:
        """Entities with buffered rows: the chunks (messages) the next :meth:`flush` sends."""
        return sum(1 for rows in self._by_path.values() if rows.t_s)

    def add(self, path: str, kind: str, t_s: float, step: int, data: Any, extra: Any = None) -> None:
        """Buffer one row of ``path`` (see the module docstring for ``data`` and ``extra`` per kind).

        Parameters
        ----------
        path : str
            Entity path.
        kind : str
            One of :data:`KINDS`; fixed per path.
        t_s : float
            Simulation time of the row (s).
        step : int
            Plant step of the row.
        data : object
            ``scalars``: values; ``points``: positions (M, 2); ``arrows``:
            ``(origins, vectors)``; ``strips``: list of (K, 2) arrays;
            ``text``: the line.
        extra : object, optional
            ``points``: labels; ``strips``: RGBA colours (M, 4); ``text``: the level.

        Raises
        ------
        ValueError
            If ``t_s`` is not finite, or ``kind`` is unknown or not the path's kind.
        """
        if not math.isfinite(t_s):  # Rerun would refuse the entity's whole chunk at the flush, good rows too
            raise ValueError(f"{path}: a row at t = {t_s} s (a finite time is needed)")
        rows = self._rows_of(path, kind)
        rows.t_s.append(float(t_s))
        rows.steps.append(int(step))
        rows.data.append(data)
        rows.extra.append(extra)
        self.rows += 1

    def add_rows(self, path: str, kind: str, t_s: np.ndarray, steps: np.ndarray, data: Sequence[Any],
                 extra: Sequence[Any] | None = None) -> None:
        """Buffer several rows of ``path`` at once: row ``k`` is ``data[k]`` at ``t_s[k]``, step ``steps[k]``.

        Parameters
        ----------
        path : str
            Entity path.
        kind : str
            One of :data:`KINDS`; fixed per path.
        t_s : numpy.ndarray, shape (S,)
            Simulation times of the rows (s).
        steps : numpy.ndarray, shape (S,)
            Plant steps of the rows.
        data : sequence, e.g. numpy.ndarray of shape (S, ...)
            One row's data per entry (as :meth:`add` takes it; not copied: pass arrays nobody changes).
        extra : sequence, optional
            One row's ``extra`` per entry (see :meth:`add`); default: none.

        Raises
        ------
        ValueError
            If a time is not finite, the lengths differ, or ``kind`` is unknown or not the path's kind.
        """
        # called for every entity of every batch: plain lists, no array checks (a few µs per call)
        t = t_s.tolist() if isinstance(t_s, np.ndarray) else [float(x) for x in t_s]
        if not all(map(math.isfinite, t)):
            raise ValueError(f"{path}: a row at a time that is not finite")
        st = steps.tolist() if isinstance(steps, np.ndarray) else [int(x) for x in steps]
        if not len(t) == len(st) == len(data) or (extra is not None and len(extra) != len(t)):
            raise ValueError(f"{path}: {len(t)} times, {len(st)} steps and {len(data)} rows")
        rows = self._by_path.get(path)
        if rows is None or rows.kind != kind:
            rows = self._rows_of(path, kind)
        rows.t_s += t
        rows.steps += st
        rows.data.extend(data)
        rows.extra += [None] * len(t) if extra is None else list(extra)
        self.rows += len(t)

    def _rows_of(self, path: str, kind: str) -> _Rows:
        rows = self._by_path.get(path)
        if rows is None:
            if kind not in KINDS:
                raise ValueError(f"kind must be one of {KINDS}, not {kind!r}")
            rows = self._by_path[path] = _Rows(kind)
        elif rows.kind != kind:
            raise ValueError(f"{path}: rows are {rows.kind!r}, not {kind!r}")
        return rows

    def flush(self) -> None:
        """Send every buffered row, one ``send_columns`` call per entity, and forget them."""
        for path, rows in self._by_path.items():
            if rows.t_s:
                self._send(path, rows)
                self.chunks_sent += 1
        self._by_path = {p: _Rows(r.kind) for p, r in self._by_path.items()}
        self.rows = 0

    def _send(self, path: str, rows: _Rows) -> None:
        # Rows must be sorted on each timeline (Rerun splits unsorted chunks);
        # a stable sort keeps the logging order of rows at the same instant.
        t = np.asarray(rows.t_s, dtype=np.float64)
        steps = np.asarray(rows.steps, dtype=np.int64)
        data, extra = rows.data, rows.extra
        if len(t) > 1 and not (np.all(t[1:] >= t[:-1]) and np.all((t[1:] > t[:-1]) | (steps[1:] >= steps[:-1]))):
            order = np.lexsort((steps, t))  # stable: a mergesort on time, then step
            t, steps = t[order], steps[order]
            data, extra = [data[k] for k in order], [extra[k] for k in order]
        indexes = [rr.TimeColumn(E.SIM_TIME, duration=t), rr.TimeColumn(E.STEP, sequence=steps)]
        kind = rows.kind
        if kind == "scalars":
            try:  # rows of one length (the usual case): one conversion for the whole column
                values = np.array(data, dtype=np.float64)
            except ValueError:
                values = None
            if values is not None and values.ndim == 2:
                lengths = [values.shape[1]] * len(values)
                flat = values.reshape(-1)
            else:
                arrays = [np.atleast_1d(np.asarray(d, dtype=np.float64)) for d in data]
                lengths = [len(a) for a in arrays]
                flat = np.concatenate(arrays)
            cols = rr.Scalars.columns(scalars=flat).partition(lengths)
        elif kind == "points":
            flat, lengths = _points_column(data)
            if extra and all(isinstance(x, Style) for x in extra):
                cols = rr.Points2D.columns(positions=flat, **_style_columns(extra)).partition(lengths)
            elif all(x is not None for x in extra):
                labels = [str(s) for x in extra for s in x]
                cols = rr.Points2D.columns(positions=flat, labels=labels).partition(lengths)
            else:
                cols = rr.Points2D.columns(positions=flat).partition(lengths)
        elif kind == "arrows":
            origins = [np.asarray(d[0], dtype=np.float32).reshape(-1, 2) for d in data]
            vectors = [np.asarray(d[1], dtype=np.float32).reshape(-1, 2) for d in data]
            lengths = [len(o) for o in origins]
            cols = rr.Arrows2D.columns(origins=np.concatenate(origins), vectors=np.concatenate(vectors)).partition(
                lengths
            )
        elif kind == "strips":
            strips = strips_array([s for d in data for s in d])
            lengths = [len(d) for d in data]
            if extra and all(isinstance(x, Style) for x in extra):
                cols = rr.LineStrips2D.columns(strips=strips, **_style_columns(extra)).partition(lengths)
            elif all(x is not None for x in extra):
                colors = np.concatenate([np.asarray(x, dtype=np.uint8).reshape(-1, 4) for x in extra])
                cols = rr.LineStrips2D.columns(strips=strips, colors=colors).partition(lengths)
            else:
                cols = rr.LineStrips2D.columns(strips=strips).partition(lengths)
        else:  # text
            levels = [str(x or "INFO") for x in extra]
            cols = rr.TextLog.columns(text=[str(d) for d in data], level=levels)
        self.rec.send_columns(path, indexes=indexes, columns=cols)


def strips_array(strips: list[Any]) -> pa.Array:
    """Polylines as one Arrow ``LineStrip2D`` array, built in a few numpy calls.

    Rerun converts a list of strips one strip at a time in Python (about 10 us
    each, most of what a flush of the map's line layers cost); an array of its
    own type it takes as is.

    Parameters
    ----------
    strips : list of array_like, shape (K, 2)
        Points of each polyline (m); K may be 0.

    Returns
    -------
    pyarrow.Array
        One list of 2-D points per strip.
    """
    try:  # strips of one length (rings, arcs, links): one conversion
        same = np.asarray(strips, dtype=np.float32) if strips else None
    except ValueError:
        same = None
    if same is not None and same.ndim == 3 and same.shape[2] == 2:
        offsets = np.arange(len(same) + 1, dtype=np.int32) * same.shape[1]
        flat = same.reshape(-1)
    else:
        pts = [np.asarray(s, dtype=np.float32).reshape(-1, 2) for s in strips]
        offsets = np.zeros(len(pts) + 1, dtype=np.int32)
        np.cumsum([len(p) for p in pts], out=offsets[1:])
        flat = np.concatenate(pts).reshape(-1) if pts else np.zeros(0, np.float32)
    points = pa.FixedSizeListArray.from_arrays(pa.array(flat, pa.float32()), type=_STRIPS_TYPE.value_type)
    return pa.ListArray.from_arrays(pa.array(offsets), points, type=_STRIPS_TYPE)


def _points_column(data: list[Any]) -> tuple[np.ndarray, list[int]]:
    """The positions of several ``points`` rows as one (M, 2) float32 array and the rows' lengths."""
    try:  # rows of one shape (a frame's vessels): one conversion
        same = np.asarray(data, dtype=np.float32) if data else None
    except ValueError:
        same = None
    if same is not None and same.ndim == 3 and same.shape[2] == 2:
        return same.reshape(-1, 2), [same.shape[1]] * len(same)
    pos = [np.asarray(d, dtype=np.float32).reshape(-1, 2) for d in data]
    return (np.concatenate(pos) if pos else np.zeros((0, 2), np.float32)), [len(p) for p in pos]


def _style_columns(styles: list[Style]) -> dict[str, Any]:
    """Flat colour, radius and label columns of several rows' :class:`Style` (fields all rows set)."""
    out: dict[str, Any] = {
        "colors": np.concatenate([np.asarray(x.colors, dtype=np.uint8).reshape(-1, 4) for x in styles])
    }
    if all(x.radii is not None for x in styles):
        out["radii"] = np.concatenate([np.asarray(x.radii, dtype=np.float32).reshape(-1) for x in styles])
    if all(x.labels is not None for x in styles):
        out["labels"] = [str(label) for x in styles for label in x.labels]
    return out
