"""Entity paths, timelines and colours of a usvfleet recording.

One place defines the layout so that the logger, the blueprint and the reader
(and other people's tests) agree on it.

Layout
------
``map``                              origin of the 2-D map view
``map/earth``                        earth frame (x east, y north, metres);
                                     a static scale (1, -1, 1) makes y point up
``map/earth/grid``                   static grid, scale bar and axis labels
``map/earth/legend``                 static legend (link states, marks)
``map/earth/time``                   the simulation time, as a label
``map/earth/leader``                 leader marker (diamond outline) and label
``map/earth/leader_path``            the planned leader path (static strip)
``map/earth/vessels``                vessel positions (one labelled point per vessel)
``map/earth/vessel_outlines``        a dark ring under each vessel point
``map/earth/headings``               heading arrows
``map/earth/slots``                  desired slots, leader + offset (rings)
``map/earth/links``                  neighbour links, once per undirected pair,
                                     coloured by the worse direction's state
``map/earth/leader_links``           leader -> vessel links, drawn as arcs
``map/earth/pings``                  short-lived rings at a vessel that just
                                     sampled and broadcast (a trigger)
``map/earth/drops``                  short-lived crosses on a link that just
                                     dropped a message
``map/earth/trails/<k>``             trajectories, in pieces of
                                     :data:`TRAIL_PIECE_POINTS` points
``map/earth/layers/<name>``          extra layers (:meth:`FleetLogger.log_layer`)
``map/earth/lines``                  live stream: slots, links, leader links, trigger
                                     rings, drop crosses and the leader in one entity
``map/earth/points``                 live stream: vessel outlines, vessels, then the leader,
                                     vessel and time labels
``errors/norm``                      ‖eta_i − eta_id − eta_0‖ per vessel
``errors/norm_bound``                the 0.5 m reference line
``errors/log10``                     log10 of the same (decades of the error)
``errors/body/surge``, ``.../sway``  body-frame components per vessel
``distances/actual``                 neighbour distances, one series per edge
``distances/desired``                desired neighbour distances
``triggers/<id>``                    one row per trigger (value = id)
``triggers/all``                     live stream: the same, one series per vessel
                                     (leader broadcasts stay in ``triggers/0``), NaN for the others
``inter_event/<id>``                 inter-event time at each trigger (s)
``indices/<id>``                     transmitted quantizer indices (s_x, s_y)
``network/...``                      per-link rates, drops, queue, latency
``network/total/all``                live stream: sent/s, delivered/s, dropped
``events``                           text log

Every temporal row carries the timelines :data:`SIM_TIME` (duration, seconds
of simulation time) and :data:`STEP` (sequence).
"""

from __future__ import annotations

import re

from usvfleet.viz import palette as P

SIM_TIME = "sim_time"
"""Duration timeline: simulation seconds from the plant."""
STEP = "step"
"""Sequence timeline: plant step number."""

MAP = "map"
EARTH = "map/earth"
GRID = f"{EARTH}/grid"
LEGEND = f"{EARTH}/legend"
TIME_LABEL = f"{EARTH}/time"
LEADER = f"{EARTH}/leader"
LEADER_LABEL = f"{EARTH}/leader/label"
VESSEL_OUTLINES = f"{EARTH}/vessel_outlines"
LEADER_LINKS = f"{EARTH}/leader_links"
PINGS = f"{EARTH}/pings"
DROPS = f"{EARTH}/drops"
LAYERS = f"{EARTH}/layers"
LEADER_PATH = f"{EARTH}/leader_path"
VESSELS = f"{EARTH}/vessels"
VESSEL_LABELS = f"{EARTH}/vessel_labels"
HEADINGS = f"{EARTH}/headings"
SLOTS = f"{EARTH}/slots"
LINKS = f"{EARTH}/links"
TRAILS = f"{EARTH}/trails"
MAP_LINES = f"{EARTH}/lines"
"""Live stream: the map's line layers packed in one entity (fewer chunks per flush)."""
MAP_POINTS = f"{EARTH}/points"
"""Live stream: the vessel outlines, the vessels and the map's labels packed in one entity (in that order)."""
TRAIL_PIECE_POINTS = 50
"""Points per trail piece; bounds the cost of re-logging a growing strip."""

DRAW_ORDER: dict[str, float] = {
    GRID: 0.0,
    LEADER_PATH: 1.0,
    TRAILS: 2.0,
    SLOTS: 3.0,
    LEADER_LINKS: 4.0,
    LINKS: 4.5,
    MAP_LINES: 4.5,
    LAYERS: 1.5,  # background fields (the ocean current) under trails, links and vessels
    DROPS: 6.0,
    PINGS: 6.5,
    HEADINGS: 7.0,
    VESSEL_OUTLINES: 8.0,
    VESSELS: 9.0,
    LEADER: 10.0,
    LEADER_LABEL: 10.0,
    VESSEL_LABELS: 10.5,
    MAP_POINTS: 12.0,
    LEGEND: 11.0,
    TIME_LABEL: 12.0,
}
"""Draw order of the map layers (higher is on top): vessels above slots and links."""

ERRORS = "errors"
ERROR_REFERENCE = f"{ERRORS}/norm_bound"
ERROR_NORM = f"{ERRORS}/norm"
ERROR_LOG = f"{ERRORS}/log10"
ERROR_BODY = f"{ERRORS}/body"
ERROR_SURGE = f"{ERROR_BODY}/surge"
ERROR_SWAY = f"{ERROR_BODY}/sway"

DISTANCES = "distances"
DISTANCE_ACTUAL = f"{DISTANCES}/actual"
DISTANCE_DESIRED = f"{DISTANCES}/desired"

TRIGGERS = "triggers"
TRIGGERS_ALL = f"{TRIGGERS}/all"
"""Live stream: every vessel's triggers in one entity, one series (instance) per vessel."""
INTER_EVENT = "inter_event"
INDICES = "indices"

NETWORK = "network"
NET_SENT = f"{NETWORK}/messages_per_s/sent"
NET_DELIVERED = f"{NETWORK}/messages_per_s/delivered"
NET_BITS_OFFERED = f"{NETWORK}/bits_per_s/offered"
NET_BITS_DELIVERED = f"{NETWORK}/bits_per_s/delivered"
NET_DROPS = f"{NETWORK}/drops"
NET_QUEUE = f"{NETWORK}/queue_max"
NET_LATENCY = f"{NETWORK}/latency_ms"
NET_TOTAL = f"{NETWORK}/total"
NET_TOTAL_ALL = f"{NET_TOTAL}/all"
"""Live stream: messages sent and delivered per second and cumulative drops, one entity."""

EVENTS = "events"

TRIGGER_ENTITY_RE = re.compile(r"^/?triggers/(\d+)$")
"""Matches a per-vessel trigger entity; group 1 is the vessel id."""


def trigger_path(vessel_id: int) -> str:
    """Entity of vessel ``vessel_id``'s trigger events."""
    return f"{TRIGGERS}/{vessel_id}"


def inter_event_path(vessel_id: int) -> str:
    """Entity of vessel ``vessel_id``'s inter-event times."""
    return f"{INTER_EVENT}/{vessel_id}"


def indices_path(vessel_id: int) -> str:
    """Entity of vessel ``vessel_id``'s transmitted indices."""
    return f"{INDICES}/{vessel_id}"


def trail_path(piece: int) -> str:
    """Entity of trail piece number ``piece``."""
    return f"{TRAILS}/{piece}"


def drops_path(reason: str) -> str:
    """Entity of the cumulative drops for ``reason`` (sanitised)."""
    safe = re.sub(r"[^A-Za-z0-9_]+", "_", reason).strip("_") or "unknown"
    return f"{NET_DROPS}/{safe}"


# --- colours (from the one palette, :mod:`usvfleet.viz.palette`) -----------

LEADER_COLOR = P.LEADER_FILL
LINK_COLORS = P.LINK_STATE_COLORS
"""Colour of a radio link by state."""
vessel_color = P.vessel_color
link_color = P.link_state_color
edge_color = P.edge_color
