"""Entity paths, timelines and colours of a usvfleet recording.

One place defines the layout so that the logger, the blueprint and the reader
(and other people's tests) agree on it.

Layout
------
``map``                              origin of the 2-D map view
``map/earth``                        earth frame (x east, y north, metres);
                                     a static scale (1, -1, 1) makes y point up
``map/earth/leader``                 leader position (point)
``map/earth/leader_path``            the planned leader path (static strip)
``map/earth/vessels``                vessel positions (one point per vessel)
``map/earth/headings``               heading arrows
``map/earth/slots``                  desired slots, leader + offset
``map/earth/links``                  radio links, coloured by state
``map/earth/trails/<k>``             trajectories, in pieces of
                                     :data:`TRAIL_PIECE_POINTS` points
``errors/norm``                      ‖eta_i − eta_id − eta_0‖ per vessel
``errors/body/surge``, ``.../sway``  body-frame components per vessel
``distances/actual``                 neighbour distances, one series per edge
``distances/desired``                desired neighbour distances
``triggers/<id>``                    one row per trigger (value = id)
``inter_event/<id>``                 inter-event time at each trigger (s)
``indices/<id>``                     transmitted quantizer indices (s_x, s_y)
``network/...``                      per-link rates, drops, queue, latency
``events``                           text log

Every temporal row carries the timelines :data:`SIM_TIME` (duration, seconds
of simulation time) and :data:`STEP` (sequence).
"""

from __future__ import annotations

import re

SIM_TIME = "sim_time"
"""Duration timeline: simulation seconds from the plant."""
STEP = "step"
"""Sequence timeline: plant step number."""

MAP = "map"
EARTH = "map/earth"
LEADER = f"{EARTH}/leader"
LEADER_PATH = f"{EARTH}/leader_path"
VESSELS = f"{EARTH}/vessels"
HEADINGS = f"{EARTH}/headings"
SLOTS = f"{EARTH}/slots"
LINKS = f"{EARTH}/links"
TRAILS = f"{EARTH}/trails"
TRAIL_PIECE_POINTS = 50
"""Points per trail piece; bounds the cost of re-logging a growing strip."""

ERRORS = "errors"
ERROR_NORM = f"{ERRORS}/norm"
ERROR_BODY = f"{ERRORS}/body"
ERROR_SURGE = f"{ERROR_BODY}/surge"
ERROR_SWAY = f"{ERROR_BODY}/sway"

DISTANCES = "distances"
DISTANCE_ACTUAL = f"{DISTANCES}/actual"
DISTANCE_DESIRED = f"{DISTANCES}/desired"

TRIGGERS = "triggers"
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


# --- colours ---------------------------------------------------------------

_PALETTE: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
    (23, 190, 207),
    (127, 127, 127),
)
LEADER_COLOR: tuple[int, int, int] = (235, 235, 235)
LINK_COLORS: dict[str, tuple[int, int, int]] = {
    "delivering": (40, 200, 60),
    "lossy": (255, 150, 0),
    "down": (230, 30, 30),
    "unknown": (140, 140, 140),
}
"""Colour of a radio link by state."""


def vessel_color(vessel_id: int) -> tuple[int, int, int]:
    """Stable colour of a vessel (tab10 palette, cycled)."""
    return _PALETTE[(vessel_id - 1) % len(_PALETTE)]


def link_color(state: str | None) -> tuple[int, int, int]:
    """Colour of a link state; unknown states are grey."""
    return LINK_COLORS.get((state or "unknown").lower(), LINK_COLORS["unknown"])
