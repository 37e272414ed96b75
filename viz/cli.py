"""The one set of viewer/recording flags shared by every entry point.

Every command that logs to Rerun (``run``, ``simulate``, ``sweep`` for a chosen
run) calls :func:`add_viewer_args` on its parser and
:meth:`ViewerOptions.from_args` on the parsed namespace, then hands the options
to :func:`viz.recording.open_recording`.

Flags
-----
``--viewer``
    Start a local native viewer and stream to it. Refused at once, with a
    clear message, when no display exists (instead of stalling).
``--connect URL``
    Stream to a viewer (or ``rerun --serve-grpc`` proxy) that is already
    running, e.g. ``rerun+http://127.0.0.1:9876/proxy``.
``--serve``
    Serve the recording over gRPC on 127.0.0.1 and print the URL a viewer
    connects to (``--serve-port`` picks the port; default: a free one).
``--rrd FILE``
    Record to ``FILE`` (headless). Without it, the entry point's default file
    (``DIR/recording.rrd`` for a run) is used.
``--no-rrd``
    Do not record to a file.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from usvfleet.errors import RunError
from usvfleet.viz._env import display_available, no_display_reason

_SCHEMES = ("rerun", "rerun+http", "rerun+https")


class ViewerUnavailableError(RunError):
    """A local viewer was requested but cannot be started (e.g. no display)."""


def check_viewer_possible() -> None:
    """Raise when a local viewer cannot be started on this machine.

    Raises
    ------
    ViewerUnavailableError
        When no display is available; the message says what to use instead.
    """
    if not display_available():
        raise ViewerUnavailableError(viewer_refusal_message())


def viewer_refusal_message() -> str:
    """Return the message shown when ``--viewer`` is refused.

    Returns
    -------
    str
        The reason and the alternatives (``--serve``, ``--connect``, ``--rrd``).
    """
    return (
        f"--viewer: {no_display_reason()}. Use --serve and open the printed URL from a "
        "machine with a display (over an SSH tunnel to 127.0.0.1), --connect URL to "
        "stream to a viewer that is already running, or keep the .rrd recording and "
        "open it later with `usvfleet view DIR`."
    )


def validate_grpc_url(url: str) -> str:
    """Check that ``url`` is a Rerun gRPC proxy URL.

    Parameters
    ----------
    url : str
        Candidate URL, e.g. ``rerun+http://127.0.0.1:9876/proxy``.

    Returns
    -------
    str
        The URL, unchanged.

    Raises
    ------
    ValueError
        If the scheme is not ``rerun``, ``rerun+http`` or ``rerun+https``, the
        host is missing, or the path is not ``/proxy``.
    """
    parsed = urlparse(url)
    if parsed.scheme not in _SCHEMES:
        raise ValueError(f"{url!r}: the scheme must be one of {', '.join(s + '://' for s in _SCHEMES)}")
    if not parsed.hostname:
        raise ValueError(f"{url!r}: the host is missing")
    if parsed.path.rstrip("/") != "/proxy":
        raise ValueError(f"{url!r}: the path must be /proxy")
    return url


def _url_type(value: str) -> str:
    try:
        return validate_grpc_url(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _port_type(value: str) -> int:
    try:
        port = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a port number") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is not in 1..65535")
    return port


class _ViewerAction(argparse.Action):
    """``--viewer``: refuse at parse time, fast, when no display exists."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        kwargs.setdefault("default", False)
        super().__init__(option_strings, dest, nargs=0, **kwargs)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
        if not display_available():
            parser.error(viewer_refusal_message())
        setattr(namespace, self.dest, True)


def add_viewer_args(parser: argparse.ArgumentParser) -> None:
    """Add the standard Rerun flags to ``parser``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        Parser of an entry point (``run``, ``simulate``, ...). A group named
        "visualisation (Rerun)" is added with ``--viewer``, ``--connect``,
        ``--serve``, ``--serve-port``, ``--rrd`` and ``--no-rrd``.

    Notes
    -----
    ``--viewer`` makes parsing fail (exit status 2) with a clear message when
    no display exists, so a headless run never stalls on a viewer that cannot
    open.
    """
    group = parser.add_argument_group("visualisation (Rerun)")
    group.add_argument(
        "--viewer",
        action=_ViewerAction,
        help="start a local Rerun viewer and stream to it (needs a display; refused otherwise)",
    )
    group.add_argument(
        "--connect",
        metavar="URL",
        type=_url_type,
        default=None,
        help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy",
    )
    group.add_argument(
        "--serve",
        action="store_true",
        default=False,
        help="serve the recording over gRPC on 127.0.0.1 for a remote viewer and print its URL",
    )
    group.add_argument(
        "--serve-port",
        metavar="PORT",
        type=_port_type,
        default=None,
        help="port for --serve (default: a free port)",
    )
    files = group.add_mutually_exclusive_group()
    files.add_argument(
        "--rrd",
        metavar="FILE",
        type=Path,
        default=None,
        help="record to FILE (default for a run: DIR/recording.rrd)",
    )
    files.add_argument(
        "--no-rrd",
        action="store_true",
        default=False,
        help="do not write a recording file",
    )


@dataclass(frozen=True)
class ViewerOptions:
    """Where a recording goes: file, local viewer, remote viewer, gRPC server.

    Attributes
    ----------
    rrd : pathlib.Path or None
        File to record to, or None for no file.
    viewer : bool
        Start a local native viewer and stream to it.
    connect : str or None
        gRPC URL of a running viewer to stream to.
    serve : bool
        Serve a gRPC endpoint on 127.0.0.1 for remote viewers.
    serve_port : int or None
        Port of the served endpoint; None picks a free port.
    """

    rrd: Path | None = None
    viewer: bool = False
    connect: str | None = None
    serve: bool = False
    serve_port: int | None = None

    def __post_init__(self) -> None:
        if self.connect is not None:
            validate_grpc_url(self.connect)
        if self.serve_port is not None and not 1 <= self.serve_port <= 65535:
            raise ValueError(f"serve_port: {self.serve_port} is not in 1..65535")

    @classmethod
    def from_args(cls, args: argparse.Namespace, default_rrd: Path | None) -> ViewerOptions:
        """Build options from a namespace parsed with :func:`add_viewer_args`.

        Parameters
        ----------
        args : argparse.Namespace
            Parsed arguments. Missing attributes take their defaults, so a
            namespace built by hand works too.
        default_rrd : pathlib.Path or None
            File used when neither ``--rrd`` nor ``--no-rrd`` is given
            (``DIR/recording.rrd`` for a run); None records nothing by default.

        Returns
        -------
        ViewerOptions
            The validated options.

        Raises
        ------
        ViewerUnavailableError
            If ``--viewer`` is set and no display exists (possible only when the
            namespace did not come from the parser, which refuses earlier).
        ValueError
            If ``--rrd`` and ``--no-rrd`` are both set.
        """
        rrd_arg: Path | None = getattr(args, "rrd", None)
        no_rrd = bool(getattr(args, "no_rrd", False))
        if rrd_arg is not None and no_rrd:
            raise ValueError("--rrd and --no-rrd are mutually exclusive")
        rrd = None if no_rrd else (Path(rrd_arg) if rrd_arg is not None else default_rrd)
        viewer = bool(getattr(args, "viewer", False))
        if viewer:
            check_viewer_possible()
        return cls(
            rrd=rrd,
            viewer=viewer,
            connect=getattr(args, "connect", None),
            serve=bool(getattr(args, "serve", False)),
            serve_port=getattr(args, "serve_port", None),
        )

    @property
    def live(self) -> bool:
        """Whether a viewer watches while the run goes (``--viewer``, ``--connect`` or ``--serve``)."""
        return self.viewer or self.connect is not None or self.serve

    def file_part(self) -> ViewerOptions:
        """The same options without the live sinks (the recording file alone)."""
        return ViewerOptions(rrd=self.rrd)

    def live_part(self) -> ViewerOptions:
        """The same options without the file (the live sinks alone)."""
        return ViewerOptions(viewer=self.viewer, connect=self.connect, serve=self.serve, serve_port=self.serve_port)

    @property
    def enabled(self) -> bool:
        """Whether the options send the data anywhere at all."""
        return self.rrd is not None or self.viewer or self.connect is not None or self.serve

    def to_argv(self, *, include_viewer: bool = True) -> list[str]:
        """Render the options back into command-line flags.

        Used by a launcher to pass the user's choice on to a child process.

        Parameters
        ----------
        include_viewer : bool
            Include ``--viewer``. A launcher that starts the viewer itself and
            passes ``--connect`` to its children sets this to False.

        Returns
        -------
        list[str]
            Flags accepted by a parser set up with :func:`add_viewer_args`.
        """
        argv: list[str] = []
        if self.viewer and include_viewer:
            argv.append("--viewer")
        if self.connect is not None:
            argv += ["--connect", self.connect]
        if self.serve:
            argv.append("--serve")
            if self.serve_port is not None:
                argv += ["--serve-port", str(self.serve_port)]
        argv += ["--rrd", str(self.rrd)] if self.rrd is not None else ["--no-rrd"]
        return argv
