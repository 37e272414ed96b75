"""The run's Zenoh router, opened from Python (no ``zenohd`` binary needed).

Usage::

    python -m usvfleet.fleet.router --listen tcp/127.0.0.1:7447 --access DIR [--connect tcp/HOST:PORT ...] [--ready-file F]

``--access DIR`` is a run's access folder (:mod:`usvfleet.fleet.access`): the
router then admits only sessions that authenticate with a user and password of
``DIR/users`` and enforces the default-deny ACL of ``DIR/acl.json``. Without it
the router is open to anything that reaches it (``--no-access-control`` must
then be given explicitly; the fleet never does that).

The router listens on exactly one endpoint (loopback unless ``--allow-remote``),
with multicast and gossip scouting off. ``--connect`` peers it with other
routers (one router per host: each host's processes connect to their own
router, the routers carry the run between hosts); a peer that is not up yet is
retried. Once it listens it prints one line
``READY <endpoint>`` on stdout and, if asked, writes ``F`` atomically as JSON
``{"endpoint": ..., "pid": ..., "zid": ...}``. It runs until SIGTERM or SIGINT,
closes its session and exits 0; it exits 1 if it cannot listen, 2 on a bad
argument.

Port 0 is supported: Zenoh binds an ephemeral port but its Python API does not
report which one, so the router reads it back from ``/proc/self`` (Linux) and
announces the real endpoint; elsewhere it picks a free port first and retries.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path
from types import FrameType

import zenoh

from usvfleet.config import defaults as D
from usvfleet.fleet.supervisor import watch_parent
from usvfleet.fleet.transport import (
    EndpointError,
    client_config,
    endpoint_host_port,
    free_loopback_port,
    router_config,
    validate_endpoint,
)

__all__ = ["main", "open_router", "read_ready_file", "wait_router", "wait_ready_file"]

_BIND_ATTEMPTS = 5


def _listening_tcp_ports() -> set[tuple[str, int]]:
    """(host, port) of the TCP sockets this process listens on, from /proc/self."""
    inodes: set[str] = set()
    fd_dir = Path("/proc/self/fd")
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:[") : -1])
    found: set[tuple[str, int]] = set()
    for table, family in (("/proc/self/net/tcp", 4), ("/proc/self/net/tcp6", 6)):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            cols = line.split()
            if len(cols) < 10 or cols[3] != "0A" or cols[9] not in inodes:  # 0A = LISTEN
                continue
            addr_hex, port_hex = cols[1].split(":")
            if family == 4:
                host = ".".join(str(b) for b in reversed(bytes.fromhex(addr_hex)))
            else:
                host = "::" if int(addr_hex, 16) == 0 else addr_hex
            found.add((host, int(port_hex, 16)))
    return found


def _with_port(endpoint: str, port: int) -> str:
    proto, host, _ = endpoint_host_port(endpoint)
    shown = f"[{host}]" if ":" in host else host
    return f"{proto}/{shown}:{port}"


def open_router(listen: str, *, allow_remote: bool = False, connect: tuple[str, ...] = (),
                access: dict[str, object] | None = None) -> tuple[zenoh.Session, str]:
    """Open a router session and return it with the endpoint it really listens on.

    Parameters
    ----------
    listen : str
        Listen endpoint; port 0 picks a free port.
    allow_remote : bool, optional
        Accept a non-loopback listen address.
    access : dict, optional
        From :func:`usvfleet.fleet.access.router_auth`: authentication and ACL.
    connect : tuple of str, optional
        Routers to peer with.

    Returns
    -------
    tuple[zenoh.Session, str]
        The open session (the caller closes it) and the actual endpoint.

    Raises
    ------
    EndpointError
        Bad endpoint.
    zenoh.ZError
        The router could not listen (e.g. the port is taken).
    """
    listen = validate_endpoint(listen, allow_remote=allow_remote)
    proto, _, port = endpoint_host_port(listen)
    if port != 0 or proto != "tcp":
        return zenoh.open(router_config(listen, allow_remote=allow_remote, connect=connect, access=access)), listen
    if Path("/proc/self/net/tcp").exists():
        before = _listening_tcp_ports()
        session = zenoh.open(router_config(listen, allow_remote=allow_remote, connect=connect, access=access))
        new = sorted(p for _, p in _listening_tcp_ports() - before)
        if len(new) == 1:
            return session, _with_port(listen, new[0])
        session.close()
    last: Exception | None = None
    for _ in range(_BIND_ATTEMPTS):  # free_loopback_port() is racy: retry
        candidate = _with_port(listen, free_loopback_port())
        try:
            return zenoh.open(router_config(candidate, allow_remote=allow_remote, connect=connect, access=access)), candidate
        except zenoh.ZError as exc:
            last = exc
    raise zenoh.ZError(f"could not listen on a free port: {last}")


def _write_ready_file(path: Path, info: dict[str, object]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(info))
    os.replace(tmp, path)


def read_ready_file(path: Path) -> dict[str, object] | None:
    """Return the router's ready record, or None if it is not written yet."""
    try:
        return json.loads(Path(path).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def wait_ready_file(path: Path, timeout_s: float, poll_s: float = 0.02) -> dict[str, object]:
    """Wait for the router's ready file and return its record.

    Parameters
    ----------
    path : Path
        The ``--ready-file`` given to the router.
    timeout_s : float
        Largest wait, in seconds.
    poll_s : float, optional
        Polling period, in seconds.

    Returns
    -------
    dict
        ``{"endpoint": str, "pid": int, "zid": str}``.

    Raises
    ------
    TimeoutError
        If the file did not appear in time.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        info = read_ready_file(path)
        if info is not None:
            return info
        if time.monotonic() >= deadline:
            raise TimeoutError(f"router ready file {path} did not appear within {timeout_s} s")
        time.sleep(poll_s)


def wait_router(endpoint: str, timeout_s: float, *, allow_remote: bool = False, credentials=None) -> str:
    """Poll until a client session can be opened against a router.

    Parameters
    ----------
    endpoint : str
        The router's endpoint.
    timeout_s : float
        Largest total wait, in seconds.
    allow_remote : bool, optional
        Accept a non-loopback endpoint.
    credentials : usvfleet.fleet.access.Credentials, optional
        Needed by a router with access control.

    Returns
    -------
    str
        The router's Zenoh id.

    Raises
    ------
    TimeoutError
        If no session reached a router within ``timeout_s``.
    EndpointError
        Bad endpoint.
    """
    validate_endpoint(endpoint, allow_remote=allow_remote)
    deadline = time.monotonic() + timeout_s
    last: str = "no attempt"
    while True:
        remaining_s = deadline - time.monotonic()
        if remaining_s <= 0:
            raise TimeoutError(f"no router answered on {endpoint} within {timeout_s} s ({last})")
        try:
            cfg = client_config(endpoint, allow_remote=allow_remote, credentials=credentials, connect_timeout_s=max(min(remaining_s, 1.0), 0.05))
            session = zenoh.open(cfg)
            try:
                routers = list(session.info.routers_zid())
            finally:
                session.close()
            if routers:
                return str(routers[0])
            last = "connected but no router in session info"
        except zenoh.ZError as exc:
            last = str(exc).split(" at ", 1)[0]
        time.sleep(0.05)


def main(argv: list[str] | None = None) -> int:
    """Run the router until SIGTERM/SIGINT; return the exit code."""
    parser = argparse.ArgumentParser(prog="python -m usvfleet.fleet.router", description=__doc__.splitlines()[0])
    parser.add_argument("--listen", default="tcp/127.0.0.1:7447", help="listen endpoint (port 0: pick one)")
    parser.add_argument("--ready-file", type=Path, default=None, help="write a JSON ready record here")
    parser.add_argument("--allow-remote", action="store_true", help="allow a non-loopback listen address")
    parser.add_argument("--access", type=Path, default=None, help="access folder of the run (users + ACL)")
    parser.add_argument("--no-access-control", action="store_true", help="open router (transport tests only)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="peer with another router (repeatable; one router per host)")
    args = parser.parse_args(argv)
    if (args.access is None) == (not args.no_access_control):
        print("router: give --access DIR (or --no-access-control for an open router)", file=sys.stderr, flush=True)
        return 2
    if args.access is not None and args.connect:
        print("router: --connect with --access: access control does not span peering routers yet; run the peering "
              "routers with --no-access-control on a trusted network, or give every host the same router",
              file=sys.stderr, flush=True)
        return 2
    access = None
    if args.access is not None:
        from usvfleet.fleet.access import AccessError, router_auth

        try:
            access = router_auth(args.access)
        except AccessError as exc:
            print(f"router: {exc}", file=sys.stderr, flush=True)
            return 2

    # started by a ProcessGroup: die with it (PDEATHSIG and a watch of the launcher's pid that ends
    # with a hard exit: no router outlives its launcher)
    watch_parent(signal.SIGTERM)
    stop = threading.Event()

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)

    try:
        session, endpoint = open_router(args.listen, allow_remote=args.allow_remote, connect=tuple(args.connect),
                                        access=access)
    except EndpointError as exc:
        print(f"router: {exc}", file=sys.stderr, flush=True)
        return 2
    except zenoh.ZError as exc:
        print(f"router: cannot listen on {args.listen}: {exc}", file=sys.stderr, flush=True)
        return 1
    try:
        if args.ready_file is not None:
            _write_ready_file(args.ready_file, {"endpoint": endpoint, "pid": os.getpid(), "zid": str(session.zid())})
        print(f"READY {endpoint}", flush=True)
        while not stop.wait(0.2):
            pass
    finally:
        _close_bounded(session, float(D.get("fleet.grace_s")))
    print("router: stopped", flush=True)
    return 0


def _close_bounded(session: zenoh.Session, timeout_s: float) -> None:
    """Close the router's session, or exit hard if Zenoh does not let it close within ``timeout_s``.

    (An orphaned router once sat in its close for hours, ignoring SIGTERM.)
    """
    closer = threading.Thread(target=session.close, name="router-close", daemon=True)
    closer.start()
    closer.join(timeout_s)
    if closer.is_alive():
        print(f"router: session did not close within {timeout_s:g} s; exiting", file=sys.stderr, flush=True)
        os._exit(1)


if __name__ == "__main__":
    sys.exit(main())
