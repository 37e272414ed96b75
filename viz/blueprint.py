"""The viewer layout a fleet recording opens with.

Left: the map (fixed bounds covering the whole run, grid, scale, legend,
simulation time) above a short event log. Right, top to bottom: formation
errors (‖e‖ on a fixed 0-1 m range with the 0.5 m bound | log10 ‖e‖ | body
frame, as tabs), neighbour distances against the desired value, triggers
(trigger instants | inter-event times | transmitted indices) and the network
(totals | sent by node | delivered | bits/s | drops | queue | latency), as
tabs. The time panel follows ``sim_time``.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

from usvfleet.viz import entities as E

ERROR_RANGE_M = (0.0, 1.0)
"""Fixed y range of the formation-error plot (m): the 0.1-0.5 m steady state stays readable."""


def _series(origin: str, name: str, *, y_range: tuple[float, float] | None = None,
            contents: list[str] | None = None, window_s: float | None = None) -> rrb.TimeSeriesView:
    kwargs: dict = {"contents": contents} if contents is not None else {}
    if window_s is not None:
        # the last window_s seconds only: a frame draws a bounded number of points however long the run
        kwargs["time_ranges"] = rrb.VisibleTimeRange(
            E.SIM_TIME, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-float(window_s)),
            end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0))
    return rrb.TimeSeriesView(
        origin=origin,
        name=name,
        axis_y=rrb.ScalarAxis(range=y_range, zoom_lock=False) if y_range is not None else None,
        plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop, visible=True),
        **kwargs,
    )


def map_view(map_bounds: tuple[float, float, float, float] | None = None) -> rrb.Spatial2DView:
    """The map view alone.

    Parameters
    ----------
    map_bounds : tuple of float, optional
        ``(x_min, x_max, y_min, y_max)`` in the earth frame (metres); the
        viewer fits the content when omitted.

    Returns
    -------
    rerun.blueprint.Spatial2DView
        The view, origin ``map``.
    """
    bounds = None
    if map_bounds is not None:
        x0, x1, y0, y1 = map_bounds
        # The earth frame is mirrored (y up) under the view origin.
        bounds = rrb.VisualBounds2D(x_range=(x0, x1), y_range=(-y1, -y0))
    return rrb.Spatial2DView(origin=E.MAP, name="Map", visual_bounds=bounds)


def fleet_blueprint(
    vessel_ids: Sequence[int],
    *,
    map_bounds: tuple[float, float, float, float] | None = None,
) -> rrb.Blueprint:
    """Build the blueprint of a fleet recording.

    Parameters
    ----------
    vessel_ids : Sequence[int]
        Ids of the vessels; they fix the rows of the trigger raster (vessel
        ``i``'s triggers are drawn at height ``i``).
    map_bounds : tuple of float, optional
        ``(x_min, x_max, y_min, y_max)`` in the earth frame (metres) for the
        map's view; the viewer fits the content when omitted.

    Returns
    -------
    rerun.blueprint.Blueprint
        Layout with the map, event log, errors, distances, triggers, indices
        and network panels, the time panel on ``sim_time`` and the side panels
        collapsed.
    """
    ids = sorted(int(i) for i in vessel_ids)
    raster = (min(ids) - 0.5, max(ids) + 0.5) if ids else None
    errors = rrb.Tabs(
        _series(E.ERRORS, "Formation error ‖e‖ (m), 0.5 m bound", y_range=ERROR_RANGE_M,
                contents=[E.ERROR_NORM, E.ERROR_REFERENCE]),
        _series(E.ERROR_LOG, "log10 ‖e‖ (−1 = 0.1 m)"),
        _series(E.ERROR_BODY, "Body-frame error (m)"),
        name="Errors",
    )
    distances = _series(E.DISTANCES, "Neighbour distances (m)")
    triggers = rrb.Tabs(
        _series(E.TRIGGERS, "Trigger instants (row = vessel)", y_range=raster),
        _series(E.INTER_EVENT, "Inter-event times (s)"),
        _series(E.INDICES, "Transmitted indices"),
        name="Triggers",
    )
    network = rrb.Tabs(
        _series(E.NET_TOTAL, "Network totals (messages/s, dropped)",
                contents=[f"{E.NET_TOTAL}/sent_per_s", f"{E.NET_TOTAL}/delivered_per_s", f"{E.NET_TOTAL}/dropped"]),
        _series(E.NET_SENT, "Messages/s sent, by sender"),
        _series(E.NET_DELIVERED, "Messages/s delivered, by sender"),
        _series(f"{E.NETWORK}/bits_per_s", "Bits/s by sender and in total",
                contents=[f"{E.NETWORK}/bits_per_s/**", f"{E.NET_TOTAL}/bits_offered_per_s",
                          f"{E.NET_TOTAL}/bits_delivered_per_s"]),
        _series(E.NET_DROPS, "Drops by reason (cumulative)"),
        _series(E.NET_QUEUE, "Queue depth (max) per link"),
        _series(E.NET_LATENCY, "Latency (ms) per link"),
        name="Network",
    )
    layout = rrb.Horizontal(
        rrb.Vertical(
            map_view(map_bounds),
            rrb.TextLogView(origin=E.EVENTS, name="Events"),
            row_shares=[9.0, 1.0],
        ),
        # the error plot is taller: on its fixed 0-1 m range the viewer labels the 0.1 m ticks
        # only when they are about 20 px apart (its grid is decimal)
        rrb.Vertical(errors, distances, triggers, network, row_shares=[1.6, 1.0, 1.0, 1.0]),
        column_shares=[3.0, 2.0],
    )
    return rrb.Blueprint(
        layout,
        rrb.TimePanel(timeline=E.SIM_TIME, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
        auto_layout=False,
    )


def live_blueprint(
    vessel_ids: Sequence[int],
    *,
    map_bounds: tuple[float, float, float, float] | None = None,
    window_s: float = 30.0,
) -> rrb.Blueprint:
    """The lighter layout of a live stream (:class:`viz.logger.FleetLogger` with ``packed=True``).

    The map and the event log as in :func:`fleet_blueprint`; on the right the
    formation error (fixed 0-1 m range, 0.5 m bound), the neighbour distances,
    the trigger raster and the network totals, each over the last
    ``window_s`` seconds of simulation time. No tabs of detail plots: the live
    stream does not carry them (the recording file does).

    Parameters
    ----------
    vessel_ids : Sequence[int]
        Ids of the vessels (rows of the trigger raster).
    map_bounds : tuple of float, optional
        As for :func:`fleet_blueprint`.
    window_s : float
        Time window of the plots (s of simulation time).

    Returns
    -------
    rerun.blueprint.Blueprint
        The live layout, time panel on ``sim_time``, side panels collapsed.
    """
    ids = sorted(int(i) for i in vessel_ids)
    raster = (min(ids) - 0.5, max(ids) + 0.5) if ids else None
    right = rrb.Vertical(
        _series(E.ERRORS, "Formation error ‖e‖ (m), 0.5 m bound", y_range=ERROR_RANGE_M,
                contents=[E.ERROR_NORM, E.ERROR_REFERENCE], window_s=window_s),
        _series(E.DISTANCES, "Neighbour distances (m)", window_s=window_s),
        _series(E.TRIGGERS, "Trigger instants (row = vessel)", y_range=raster, window_s=window_s),
        _series(E.NET_TOTAL, "Network totals (messages/s, dropped)", window_s=window_s),
        row_shares=[1.6, 1.0, 1.0, 1.0],
    )
    layout = rrb.Horizontal(
        rrb.Vertical(map_view(map_bounds), rrb.TextLogView(origin=E.EVENTS, name="Events"), row_shares=[9.0, 1.0]),
        right,
        column_shares=[3.0, 2.0],
    )
    return rrb.Blueprint(
        layout,
        rrb.TimePanel(timeline=E.SIM_TIME, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
        auto_layout=False,
    )
