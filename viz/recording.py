"""Opening and closing a Rerun recording with the sinks the user asked for.

A recording is an explicit :class:`rerun.RecordingStream` (never the SDK's
global or thread-local default), so one process can hold several cleanly and a
library never changes where someone else's ``rr.log`` calls go.

Several processes form one recording when they use the same application id and
recording id (see :func:`recording_id_for`); each then writes its own file (join
them with ``rerun rrd merge``) or all stream to one viewer or proxy.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import uuid
from pathlib import Path

import rerun as rr

from usvfleet.viz._env import (
    LOOPBACK,
    disable_sdk_analytics,
    free_loopback_port,
    rerun_binary,
    rerun_env,
    wait_for_port,
)
from usvfleet.viz.cli import (
    ViewerOptions,
    ViewerUnavailableError,
    check_viewer_possible,
)

_log = logging.getLogger(__name__)

_NAMESPACE = uuid.UUID("4d1c6f3a-7b5e-4a8e-9a61-0d2f3c5b7e19")
VIEWER_START_TIMEOUT_S = 15.0
"""How long to wait for a locally started viewer to accept connections."""
VIEWER_SETTLE_S = 1.5
"""How long a just-started viewer must stay alive to count as started."""


class FleetRecording(rr.RecordingStream):
    """A :class:`rerun.RecordingStream` that remembers where it sends data.

    Attributes
    ----------
    rrd_path : pathlib.Path or None
        File being written, if any.
    served_url : str or None
        ``rerun+http://127.0.0.1:PORT/proxy`` when serving gRPC, else None.
    connect_url : str or None
        URL of the viewer or proxy being streamed to, else None.
    viewer_pid : int or None
        Process id of a viewer started by :func:`open_recording`, else None.
        The viewer runs in its own session and is left open for the user.
    flush_hooks : list of callables
        Called by :func:`close_recording` before the final flush (a
        :class:`viz.logger.FleetLogger` sends its buffered columns there).
    live : bool
        True when a viewer watches (``--viewer``, ``--connect`` or ``--serve``).
    """

    rrd_path: Path | None
    served_url: str | None
    flush_hooks: list
    connect_url: str | None
    viewer_pid: int | None


def recording_id_for(name: str) -> str:
    """Derive a stable recording id from a run's name.

    Parameters
    ----------
    name : str
        Anything that identifies the run uniquely, e.g. its output folder or
        its Zenoh namespace. Every process of the run passes the same name.

    Returns
    -------
    str
        A UUID (version 5) string; the same name always gives the same id.
    """
    return str(uuid.uuid5(_NAMESPACE, name))


def _start_viewer() -> tuple[str, int]:
    """Start a native viewer on a free loopback port; return (url, pid)."""
    check_viewer_possible()
    port = free_loopback_port()
    cmd = [
        str(rerun_binary()),
        "--bind",
        LOOPBACK,
        "--port",
        str(port),
        "--expect-data-soon",
    ]
    proc = subprocess.Popen(  # noqa: S603 - fixed argv, no shell
        cmd,
        env=rerun_env(viewer=True),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    up = wait_for_port(LOOPBACK, port, VIEWER_START_TIMEOUT_S, alive=lambda: proc.poll() is None)
    if up:
        # The viewer listens before it opens its window; a broken display makes
        # it exit right after. Give it a moment so that the failure is seen here.
        try:
            proc.wait(timeout=VIEWER_SETTLE_S)
        except subprocess.TimeoutExpired:
            pass
    if not up or proc.poll() is not None:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        raise ViewerUnavailableError(
            f"the Rerun viewer did not start within {VIEWER_START_TIMEOUT_S:.0f} s "
            f"or it exited (status {proc.returncode}; is DISPLAY={os.environ.get('DISPLAY', '')!r} "
            "usable?); use --serve or --rrd instead"
        )
    return f"rerun+http://{LOOPBACK}:{port}/proxy", proc.pid


def open_recording(app_id: str, recording_id: str, options: ViewerOptions, *,
                   serve_memory_limit: str = "1GiB", serve_newest_first: bool = False) -> FleetRecording:
    """Create a recording stream connected to every sink in ``options``.

    Parameters
    ----------
    app_id : str
        Rerun application id (e.g. ``"usvfleet"``); processes that form one
        recording must use the same one.
    recording_id : str
        Recording id shared by every process of the run
        (:func:`recording_id_for`).
    options : ViewerOptions
        Sinks to use; several at once are allowed (file + viewer + server).
    serve_memory_limit : str
        With ``options.serve``: how much the server keeps for viewers that
        join later (e.g. ``"64MiB"``, ``"5%"``); beyond it the oldest temporal
        data is dropped (static data never).
    serve_newest_first : bool
        With ``options.serve``: a viewer that joins mid-run gets what is
        newest first (and the backlog after it), so it shows the present at once.

    Returns
    -------
    FleetRecording
        An explicit stream (not installed as the SDK's global recording). When
        ``options`` enables no sink it is a disabled stream: logging to it is
        a cheap no-op and nothing piles up in memory.

    Raises
    ------
    ViewerUnavailableError
        If ``options.viewer`` is set and a viewer cannot be started.
    OSError
        If the recording file cannot be created or the port cannot be bound.

    Notes
    -----
    With ``options.serve`` the URL is printed on standard error as
    ``Rerun gRPC server: URL`` and kept in ``served_url``. The server lives as
    long as the stream: :func:`close_recording` shuts it down.
    """
    disable_sdk_analytics()
    rec = FleetRecording(
        app_id,
        recording_id=recording_id,
        make_default=False,
        make_thread_default=False,
        default_enabled=options.enabled,
    )
    rec.rrd_path = None
    rec.served_url = None
    rec.connect_url = None
    rec.viewer_pid = None
    rec.flush_hooks = []
    rec.live = options.live
    if not options.enabled:
        return rec

    sinks: list[rr.FileSink | rr.GrpcSink | rr.GrpcServerSink] = []
    if options.rrd is not None:
        path = Path(options.rrd)
        path.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(path))
        rec.rrd_path = path
    if options.connect is not None:
        sinks.append(rr.GrpcSink(options.connect))
        rec.connect_url = options.connect
    if options.viewer:
        url, pid = _start_viewer()
        sinks.append(rr.GrpcSink(url))
        rec.viewer_pid = pid
    server: rr.GrpcServerSink | None = None
    if options.serve:
        port = options.serve_port if options.serve_port is not None else free_loopback_port()
        server = rr.GrpcServerSink(bind_ip=LOOPBACK, port=port, server_memory_limit=serve_memory_limit,
                                   newest_first=serve_newest_first)
        sinks.append(server)
    rec.set_sinks(*sinks)
    if server is not None:
        rec.served_url = server.uri
        print(f"Rerun gRPC server: {server.uri}", file=sys.stderr, flush=True)
        print(
            f"  open it with: rerun {server.uri}   (from another host: ssh -L {port}:127.0.0.1:{port} HOST first)",
            file=sys.stderr,
            flush=True,
        )
    return rec


def close_recording(rec: rr.RecordingStream, *, timeout_s: float = 10.0) -> None:
    """Flush a recording and close all its sinks.

    Parameters
    ----------
    rec : rerun.RecordingStream
        Stream returned by :func:`open_recording`.
    timeout_s : float
        Wait at most this long for buffered data to reach the sinks.

    Notes
    -----
    After this call the ``.rrd`` file is complete (footer written), gRPC
    connections are closed and a served endpoint is shut down (connected
    viewers keep what they received). A viewer started for ``--viewer`` stays
    open. Calling it twice is harmless.
    """
    if not rec.is_enabled():
        return
    for hook in list(getattr(rec, "flush_hooks", ())):
        try:
            hook()
        except Exception as exc:  # noqa: BLE001 - a failing hook must not lose the rest
            _log.warning("flush hook failed: %s", exc)
    try:
        rec.flush(timeout_sec=timeout_s)
    except Exception as exc:  # noqa: BLE001 - a slow sink must not break shutdown
        _log.warning("Rerun flush did not complete within %.1f s: %s", timeout_s, exc)
    rec.disconnect()
