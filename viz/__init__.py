"""Rerun visualisation of usvfleet runs.

Public API
----------
:func:`viz.cli.add_viewer_args`, :class:`viz.cli.ViewerOptions`
    The shared ``--viewer/--connect/--serve/--rrd/--no-rrd`` flags.
:func:`viz.recording.open_recording`, :func:`viz.recording.close_recording`
    An explicit recording stream with the chosen sinks.
:class:`viz.logger.FleetLogger`
    Throttled logging of states, triggers, link statistics and events.
:func:`viz.blueprint.fleet_blueprint`
    The layout the viewer opens with.
:func:`viz.view.view_run`
    ``usvfleet view DIR``.
:func:`viz.reader.read_recording`
    Summary of an ``.rrd`` file (entities, rows, trigger count, time range);
    :func:`viz.reader.verify_recording` and :func:`viz.reader.merge_recordings`
    run ``rerun rrd verify`` / ``rerun rrd merge`` safely.
:class:`viz.remote.RemoteCapture`
    Join a ``--serve`` run from another process as a viewer would, headless.
:mod:`viz.entities`
    Entity paths, timelines and colours of a recording.

Submodules are imported lazily so that ``import viz`` stays cheap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from viz.blueprint import fleet_blueprint
    from viz.cli import ViewerOptions, ViewerUnavailableError, add_viewer_args
    from viz.logger import FleetLogger
    from viz.reader import RecordingSummary, merge_recordings, read_recording, verify_recording
    from viz.recording import FleetRecording, close_recording, open_recording, recording_id_for
    from viz.remote import RemoteCapture
    from viz.view import view_run

_EXPORTS = {
    "add_viewer_args": "viz.cli",
    "ViewerOptions": "viz.cli",
    "ViewerUnavailableError": "viz.cli",
    "open_recording": "viz.recording",
    "close_recording": "viz.recording",
    "recording_id_for": "viz.recording",
    "FleetRecording": "viz.recording",
    "FleetLogger": "viz.logger",
    "fleet_blueprint": "viz.blueprint",
    "view_run": "viz.view",
    "read_recording": "viz.reader",
    "RecordingSummary": "viz.reader",
    "verify_recording": "viz.reader",
    "merge_recordings": "viz.reader",
    "RemoteCapture": "viz.remote",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Import the public names on first use."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'viz' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)
