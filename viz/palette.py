"""The one palette of usvfleet: map, plots and PNG figures take their colours here.

Colours are 8-bit RGB tuples, chosen to read on both of the viewer's themes
(dark and light backgrounds): mid-luminance, saturated, never near-white or
near-black except in two-tone markers (the leader: white fill, black outline).

Families never overlap, so that a colour says what kind of thing it is:

* vessels: :data:`VESSEL_COLORS` (cycled by id);
* radio-link states: :data:`LINK_STATE_COLORS` (neutral steel for a healthy
  link, amber, red and magenta for trouble), none of them a vessel colour;
* neighbour pairs (distance plots, Fig. 6): :data:`EDGE_COLORS`, hues between
  the vessel hues;
* the leader: black and white (:data:`LEADER_FILL`, :data:`LEADER_OUTLINE`).

This module is pure (no Rerun, no matplotlib): :func:`mpl` converts for
matplotlib.
"""

from __future__ import annotations

RGB = tuple[int, int, int]

VESSEL_COLORS: tuple[RGB, ...] = (
    (31, 119, 180),  # blue
    (255, 127, 14),  # orange
    (44, 160, 44),  # green
    (148, 103, 189),  # purple
    (23, 190, 207),  # cyan
    (140, 86, 75),  # brown
    (188, 189, 34),  # olive
)
"""Vessel colours (Tableau hues without red, pink and grey, which mean link trouble or neutral)."""

LEADER_FILL: RGB = (255, 255, 255)
LEADER_OUTLINE: RGB = (0, 0, 0)
LEADER_PATH: RGB = (128, 128, 128)
"""The leader is drawn two-tone so that it shows on both themes."""

LINK_STATE_COLORS: dict[str, RGB] = {
    "delivering": (120, 150, 180),  # steel: healthy links stay quiet
    "lossy": (240, 190, 0),  # amber
    "down": (220, 30, 30),  # red
    "partitioned": (220, 0, 220),  # magenta
    "unknown": (128, 128, 128),
}
"""Colour of a radio link by state (none is a vessel colour)."""

LINK_STATE_ORDER: tuple[str, ...] = ("delivering", "lossy", "down", "partitioned")
"""States from best to worst: a pair of directed links shows the worse one."""

EDGE_COLORS: tuple[RGB, ...] = (
    (154, 205, 50),  # yellow-green
    (0, 150, 136),  # teal
    (106, 90, 205),  # slate blue
    (231, 84, 128),  # rose
    (205, 133, 63),  # peru
    (70, 130, 180),  # steel blue
)
"""Neighbour pairs (edge k of the scenario's edge list), for distance plots."""

DROP_MARK: RGB = (220, 30, 30)
"""A dropped radio message (a cross on its link)."""
REFERENCE: RGB = (128, 128, 128)
"""Reference lines in plots (0.5 m bound, desired distances)."""
GRID: tuple[int, int, int, int] = (128, 128, 128, 60)
"""Map grid lines (RGBA), faint on both themes."""
CURRENT: RGB = (90, 170, 255)
"""The ocean current's arrows on the map (a light sea blue, paler than vessel 1's blue; drawn thin and
translucent as a lattice, so it never reads as a vessel)."""
TOTAL_SENT: RGB = (128, 128, 128)
TOTAL_DELIVERED: RGB = LINK_STATE_COLORS["delivering"]
TOTAL_DROPPED: RGB = DROP_MARK


def vessel_color(vessel_id: int) -> RGB:
    """Colour of vessel ``vessel_id`` (>= 1; cycled); 0 is the leader (its outline colour)."""
    if vessel_id <= 0:
        return LEADER_OUTLINE
    return VESSEL_COLORS[(vessel_id - 1) % len(VESSEL_COLORS)]


def edge_color(index: int) -> RGB:
    """Colour of the ``index``-th neighbour pair (0-based, cycled)."""
    return EDGE_COLORS[index % len(EDGE_COLORS)]


def link_state_color(state: str | None) -> RGB:
    """Colour of a link state; unknown states are grey."""
    return LINK_STATE_COLORS.get((state or "unknown").lower(), LINK_STATE_COLORS["unknown"])


def worse_state(a: str | None, b: str | None) -> str:
    """The worse of two link states (for the two directions of one pair)."""
    rank = {s: k for k, s in enumerate(LINK_STATE_ORDER)}
    a_, b_ = (a or "unknown").lower(), (b or "unknown").lower()
    return a_ if rank.get(a_, -1) >= rank.get(b_, -1) else b_


def mpl(rgb: tuple[int, ...]) -> tuple[float, ...]:
    """The same colour as matplotlib floats in [0, 1]."""
    return tuple(c / 255.0 for c in rgb)
