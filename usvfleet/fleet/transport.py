"""Zenoh transport: the one place where Zenoh configuration is built.

Every process of the fleet runtime (router, plant, link emulator, leader,
agents, launcher) opens its session through :func:`client_config` or
:func:`router_config` and names its keys through :class:`Keys`. The rules
measured on this platform (``shared/design/platform-notes.md``) are encoded
here once:

* explicit ``mode`` and explicit ``listen/endpoints`` (the defaults listen on
  every interface); clients listen nowhere;
* multicast and gossip scouting off, ``scouting/delay`` 0 (otherwise ``open``
  waits 0.5 s);
* a client retries its connection for ``connect_timeout_s`` so that it may be
  started slightly before its router;
* a short lease (``transport/link/tx/lease``, default 1000 ms) so that a frozen
  process loses its liveliness token within about a second;
* loopback endpoints only, unless the caller passes ``allow_remote=True``
  (the documented multi-host mode, ``--router`` pointing at another host);
* BLOCK congestion control and reliable delivery for everything that must
  not be lost (:func:`publisher`);
* sessions are always closed (:func:`open_session`): a callback subscriber on a
  session that is never closed makes the interpreter hang at exit.

Key layout of one run (``<run_id>`` isolates runs sharing a router)::

    usvfleet/<run_id>/step/<i>             link emulator -> vessel i (0: leader): on-board data + deliveries
    usvfleet/<run_id>/sense/<i>            plant queryable: relative measurements of i
    usvfleet/<run_id>/cmd/<i>              vessel i's command (0: the leader's transmission count)
    usvfleet/<run_id>/radio/tx/<i>         vessel i -> link emulator
    usvfleet/<run_id>/truth/tick           plant -> link emulator, viewer: truth and on-board data (never for agents)
    usvfleet/<run_id>/stats/**             statistics
    usvfleet/<run_id>/events               run events
    usvfleet/<run_id>/alive/<name>         liveliness tokens
    usvfleet/<run_id>/control/net          runtime link-control queryable
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import os
import re
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import zenoh

from usvfleet.config import defaults as D
from usvfleet.errors import InvalidInputError

__all__ = [
    "DEFAULT_CONNECT_TIMEOUT_S",
    "EndpointError",
    "Inbox",
    "Keys",
    "LivenessWatcher",
    "MalformedMessage",
    "client_config",
    "data_config",
    "endpoint_host_port",
    "free_listen_port",
    "free_loopback_port",
    "is_loopback_endpoint",
    "open_session",
    "pack_f64",
    "payload_bytes",
    "publisher",
    "router_config",
    "unpack_f64",
    "validate_endpoint",
    "wait_matching",
]

#: Lease of every link, in milliseconds: a frozen peer is declared dead after it.
#: How long a client keeps retrying to reach its router before ``open`` fails.
DEFAULT_CONNECT_TIMEOUT_S: float = 10.0
#: First and largest pause between two connection attempts of a client.
_RETRY_PERIOD_INIT_MS: int = 50
_RETRY_PERIOD_MAX_MS: int = 500

_SUPPORTED_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
_ENDPOINT_RE = re.compile(r"^(?P<proto>[a-z0-9_-]+)/(?P<addr>[^?#]+)(?P<rest>[?#].*)?$")


class EndpointError(InvalidInputError):
    """An endpoint is malformed, or not on loopback while remote ones are not allowed."""


class MalformedMessage(InvalidInputError):
    """A payload does not have the expected size or layout; count it and drop it."""


# --------------------------------------------------------------------------- endpoints


def endpoint_host_port(endpoint: str) -> tuple[str, str, int]:
    """Split a Zenoh endpoint into protocol, host and port.

    Parameters
    ----------
    endpoint : str
        A locator such as ``"tcp/127.0.0.1:7447"`` or ``"tcp/[::1]:7447"``;
        anything after ``?`` or ``#`` (endpoint metadata/config) is ignored.

    Returns
    -------
    tuple[str, str, int]
        ``(protocol, host, port)``; an IPv6 host is returned without brackets.

    Raises
    ------
    EndpointError
        If the endpoint is not ``<proto>/<host>:<port>`` with a supported
        protocol and a port in 0..65535.
    """
    m = _ENDPOINT_RE.match(endpoint.strip())
    if m is None:
        raise EndpointError(f"malformed endpoint {endpoint!r}: expected '<proto>/<host>:<port>'")
    proto, addr = m.group("proto"), m.group("addr")
    if proto not in _SUPPORTED_PROTOCOLS:
        raise EndpointError(
            f"unsupported protocol {proto!r} in endpoint {endpoint!r} (use one of {_SUPPORTED_PROTOCOLS})"
        )
    if addr.startswith("["):
        close = addr.find("]")
        if close < 0 or addr[close + 1 : close + 2] != ":":
            raise EndpointError(f"malformed IPv6 endpoint {endpoint!r}: expected '[addr]:port'")
        host, port_text = addr[1:close], addr[close + 2 :]
    else:
        host, sep, port_text = addr.rpartition(":")
        if not sep or not host:
            raise EndpointError(f"endpoint {endpoint!r} has no port: expected '<proto>/<host>:<port>'")
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise EndpointError(f"endpoint {endpoint!r} has an invalid port {port_text!r}")
    return proto, host, int(port_text)


def is_loopback_endpoint(endpoint: str) -> bool:
    """Whether an endpoint stays on this machine's loopback interface.

    Parameters
    ----------
    endpoint : str
        A Zenoh locator, e.g. ``"tcp/127.0.0.1:7447"``.

    Returns
    -------
    bool
        True for hosts in 127.0.0.0/8, ``::1`` and ``localhost``; False for
        every other host (including the wildcards ``0.0.0.0`` and ``::``) and
        for malformed endpoints.
    """
    try:
        _, host, _ = endpoint_host_port(endpoint)
    except EndpointError:
        return False
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def validate_endpoint(endpoint: str, *, allow_remote: bool = False) -> str:
    """Check an endpoint and return it stripped.

    Parameters
    ----------
    endpoint : str
        A Zenoh locator.
    allow_remote : bool, optional
        Accept a non-loopback host (multi-host runs). False by default.

    Returns
    -------
    str
        The endpoint, whitespace stripped.

    Raises
    ------
    EndpointError
        If the endpoint is malformed, or not on loopback while
        ``allow_remote`` is False.
    """
    endpoint = endpoint.strip()
    endpoint_host_port(endpoint)  # raises on malformed input
    if not allow_remote and not is_loopback_endpoint(endpoint):
        raise EndpointError(
            f"endpoint {endpoint!r} is not on loopback (127.0.0.0/8, ::1, localhost); "
            "a router on another host must be allowed explicitly (allow_remote=True)"
        )
    return endpoint


def free_loopback_port() -> int:
    """Return a TCP port that is free on 127.0.0.1 right now.

    The port is found by binding to port 0 and closing the socket, so another
    process may take it before it is used: callers retry on a bind failure.

    Returns
    -------
    int
        A port number in the ephemeral range.
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_listen_port(exclude: Iterable[int] = (), low: int = 10000) -> int:
    """Return a TCP port free on 127.0.0.1 right now, below the kernel's ephemeral range.

    For a listener whose clients start first and keep retrying: the kernel
    never hands such a port out as a client's source port, so a retrying
    client can never connect to itself (a TCP self-connection to a free
    ephemeral port would take the port from the listener). The scan starts at
    an offset derived from the process id, so that concurrent launchers seldom
    try the same ports; another process may still take the port before it is
    used.

    Parameters
    ----------
    exclude : iterable of int, optional
        Ports not to return (ones already chosen for other listeners).
    low : int, optional
        Lowest port to consider.

    Raises
    ------
    OSError
        When no port between ``low`` and the ephemeral range is free.
    """
    try:
        high = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        high = 32768  # Linux's default start of the range
    span = max(high - low, 1)
    start = (os.getpid() * 7919) % span
    skip = set(exclude)
    for i in range(span):
        port = low + (start + i) % span
        if port in skip:
            continue
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise OSError(f"no free TCP port on 127.0.0.1 between {low} and {high}")


# --------------------------------------------------------------------------- configs


def _insert(config: zenoh.Config, key: str, value: Any) -> None:
    config.insert_json5(key, json.dumps(value))


def _common(config: zenoh.Config, lease_ms: int) -> None:
    if lease_ms <= 0:
        raise ValueError(f"lease_ms must be positive, got {lease_ms}")
    _insert(config, "scouting/multicast/enabled", False)
    _insert(config, "scouting/gossip/enabled", False)
    _insert(config, "scouting/delay", 0)
    _insert(config, "transport/link/tx/lease", int(lease_ms))
    _transport_tuning(config)


def _transport_tuning(config: zenoh.Config) -> None:
    """Transport settings chosen by measurement (``bench/bench_transport.py``), from the defaults registry.

    Both ends of a link must agree on low-latency mode and QoS, so routers and
    clients read the same two defaults. Low-latency mode needs QoS off.
    """
    lowlatency = bool(D.get("fleet.zenoh_lowlatency"))
    qos = bool(D.get("fleet.zenoh_qos")) and not lowlatency
    _insert(config, "transport/unicast/lowlatency", lowlatency)
    _insert(config, "transport/unicast/qos/enabled", qos)
    _insert(config, "transport/link/tx/queue/batching/enabled", bool(D.get("fleet.zenoh_batching")))


def client_config(
    router: str,
    *,
    allow_remote: bool = False,
    connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S,
    lease_ms: int | None = None,
    credentials: Any = None,
) -> zenoh.Config:
    """Build the configuration of a client session connected to one router.

    Parameters
    ----------
    router : str
        Endpoint of the router, e.g. ``"tcp/127.0.0.1:7447"``.
    allow_remote : bool, optional
        Accept a router that is not on loopback (multi-host runs).
    connect_timeout_s : float, optional
        How long ``zenoh.open`` keeps retrying to reach the router before it
        raises; lets a client start slightly before its router. Must be > 0.
    lease_ms : int, optional
        Link lease in milliseconds (frozen-process detection time); default ``fleet.lease_ms``, or
        ``fleet.remote_lease_ms`` with ``allow_remote`` (an outage between hosts shorter than it is ridden out).
    credentials : usvfleet.fleet.access.Credentials, optional
        User name and password for the router's ``transport/auth/usrpwd``
        (anything with ``user`` and ``password`` attributes). Without them a
        router with access control refuses the session.

    Returns
    -------
    zenoh.Config
        Client mode, the router as the only connect endpoint, no listen
        endpoint, multicast and gossip scouting off, scouting delay 0.

    Raises
    ------
    EndpointError
        If ``router`` is malformed or remote while not allowed.
    ValueError
        If ``connect_timeout_s`` or ``lease_ms`` is not positive.
    """
    router = validate_endpoint(router, allow_remote=allow_remote)
    if not connect_timeout_s > 0:
        raise ValueError(f"connect_timeout_s must be positive, got {connect_timeout_s}")
    config = zenoh.Config()
    _insert(config, "mode", "client")
    _insert(config, "connect/endpoints", [router])
    _insert(config, "connect/timeout_ms", int(round(connect_timeout_s * 1000)))
    _insert(config, "connect/exit_on_failure", True)
    # "connect/retry" is null by default: its fields can only be set as a whole.
    _insert(
        config,
        "connect/retry",
        {
            "period_init_ms": _RETRY_PERIOD_INIT_MS,
            "period_max_ms": _RETRY_PERIOD_MAX_MS,
            "period_increase_factor": 2,
        },
    )
    _insert(config, "listen/endpoints", [])
    if credentials is not None:
        _insert(config, "transport/auth/usrpwd/user", credentials.user)
        _insert(config, "transport/auth/usrpwd/password", credentials.password)
    _common(config, _lease_ms(allow_remote) if lease_ms is None else lease_ms)
    return config


def data_config(
    *,
    listen: str | None = None,
    connect: Sequence[str] = (),
    credentials: Any = None,
    access: dict[str, Any] | None = None,
    lease_ms: int | None = None,
) -> zenoh.Config:
    """Build the configuration of a peer session on a run's direct data path (``fleet.data_path``).

    The plant and the link emulator each listen on one loopback endpoint; every
    vessel (and the leader) connects straight to both, so that its step
    message, command, transmissions and sensing skip the router's hop. The
    listening side authenticates the connecting one (``transport/auth/usrpwd``)
    and enforces the run's default-deny ACL itself: the same table the router
    enforces (:meth:`Keys.permissions`), so a vessel can do on this path no more
    than through the router.

    Parameters
    ----------
    listen : str, optional
        Loopback endpoint to listen on (plant, link emulator).
    connect : sequence of str
        Loopback endpoints to connect to (vessels, leader); one that is not up
        yet is retried in the background, so ``zenoh.open`` returns at once:
        wait for the publishers' matching status before relying on the path.
    credentials : usvfleet.fleet.access.Credentials, optional
        The connecting participant's user name and password.
    access : dict, optional
        The listening side's entries from :func:`usvfleet.fleet.access.router_auth`.
    lease_ms : int, optional
        Link lease in milliseconds; default ``fleet.lease_ms``.

    Returns
    -------
    zenoh.Config
        Peer mode, the given endpoints only, multicast and gossip scouting off
        (the peers never learn of each other: a vessel's session links it to
        the plant and the link emulator, never to another vessel).

    Raises
    ------
    EndpointError
        If an endpoint is malformed or not on loopback.
    """
    config = zenoh.Config()
    _insert(config, "mode", "peer")
    _insert(config, "listen/endpoints", [validate_endpoint(listen)] if listen else [])
    _insert(config, "listen/exit_on_failure", True)
    _insert(config, "connect/endpoints", [validate_endpoint(e) for e in connect])
    _insert(config, "connect/timeout_ms", -1)
    _insert(config, "connect/exit_on_failure", False)
    _insert(config, "connect/retry", {"period_init_ms": _RETRY_PERIOD_INIT_MS, "period_max_ms": _RETRY_PERIOD_MAX_MS,
                                      "period_increase_factor": 2})
    if credentials is not None:
        _insert(config, "transport/auth/usrpwd/user", credentials.user)
        _insert(config, "transport/auth/usrpwd/password", credentials.password)
    for key, value in (access or {}).items():
        _insert(config, key, value)
    _common(config, _lease_ms(False) if lease_ms is None else lease_ms)
    return config


def wait_matching(endpoints: Iterable[Any], timeout_s: float, stop: threading.Event | None = None,
                  poll_s: float = 0.005) -> bool:
    """Wait until every publisher or querier in ``endpoints`` has a matching subscriber or queryable.

    Returns False after ``timeout_s`` seconds (or when ``stop`` is set) with one still unmatched.
    """
    pending = list(endpoints)
    deadline = time.monotonic() + timeout_s
    while True:
        pending = [e for e in pending if not e.matching_status.matching]
        if not pending:
            return True
        if time.monotonic() >= deadline or (stop is not None and stop.is_set()):
            return False
        time.sleep(poll_s)


def router_config(
    listen: str,
    *,
    allow_remote: bool = False,
    lease_ms: int | None = None,
    access: dict[str, Any] | None = None,
    connect: Sequence[str] = (),
) -> zenoh.Config:
    """Build the configuration of the run's router.

    Parameters
    ----------
    listen : str
        Endpoint to listen on, e.g. ``"tcp/127.0.0.1:7447"``. Port 0 is
        accepted by Zenoh but the chosen port cannot be read back through the
        Python API; :mod:`usvfleet.fleet.router` resolves it.
    allow_remote : bool, optional
        Accept a non-loopback listen address (multi-host runs).
    lease_ms : int, optional
        Link lease in milliseconds; default ``fleet.lease_ms`` (``fleet.remote_lease_ms`` with ``allow_remote``).
    connect : sequence of str, optional
        Other routers to peer with (one router per host): this router connects
        to them and keeps retrying until they answer; the routers route the
        run's keys between their clients.
    access : dict, optional
        Entries from :func:`usvfleet.fleet.access.router_auth` (the user
        dictionary and the default-deny ACL); None opens an unauthenticated
        router (only for tests of the transport itself).

    Returns
    -------
    zenoh.Config
        Router mode, exactly one listen endpoint, the ``connect`` endpoints,
        multicast and gossip scouting off, scouting delay 0; failing to listen
        makes ``zenoh.open`` raise.

    Raises
    ------
    EndpointError
        If ``listen`` is malformed or remote while not allowed.
    """
    listen = validate_endpoint(listen, allow_remote=allow_remote)
    config = zenoh.Config()
    _insert(config, "mode", "router")
    _insert(config, "listen/endpoints", [listen])
    _insert(config, "listen/exit_on_failure", True)
    peers = [validate_endpoint(e, allow_remote=allow_remote) for e in connect]
    _insert(config, "connect/endpoints", peers)
    if peers:
        # a peer router that is not up yet (or whose host is cut off) is retried, not fatal
        _insert(config, "connect/timeout_ms", -1)
        _insert(config, "connect/exit_on_failure", False)
        _insert(config, "connect/retry", {"period_init_ms": _RETRY_PERIOD_INIT_MS,
                                          "period_max_ms": _RETRY_PERIOD_MAX_MS, "period_increase_factor": 2})
    for key, value in (access or {}).items():
        _insert(config, key, value)
    _common(config, _lease_ms(allow_remote) if lease_ms is None else lease_ms)
    return config


def _lease_ms(allow_remote: bool) -> int:
    """The session lease: longer across hosts, so that a short outage between them does not reset sessions."""
    return int(D.get("fleet.remote_lease_ms") if allow_remote else D.get("fleet.lease_ms"))


# --------------------------------------------------------------------------- sessions


@contextlib.contextmanager
def open_session(config: zenoh.Config) -> Iterator[zenoh.Session]:
    """Open a Zenoh session and guarantee that it is closed.

    Closing matters: a callback subscriber on a session that is never closed
    keeps the interpreter from exiting.

    Parameters
    ----------
    config : zenoh.Config
        From :func:`client_config` or :func:`router_config`.

    Yields
    ------
    zenoh.Session
        The open session; closed on exit of the ``with`` block, also on an
        exception or KeyboardInterrupt.
    """
    session = zenoh.open(config)
    try:
        yield session
    finally:
        with contextlib.suppress(Exception):
            session.close()


def publisher(
    session: zenoh.Session,
    key: str,
    *,
    reliable: bool = True,
    block: bool = True,
) -> zenoh.Publisher:
    """Declare a publisher with explicit reliability and congestion control.

    Parameters
    ----------
    session : zenoh.Session
        An open session.
    key : str
        A key expression without wildcards (from :class:`Keys`).
    reliable : bool, optional
        Reliable link-level delivery (default) or best effort.
    block : bool, optional
        BLOCK congestion control (default): ``put`` waits instead of dropping
        when a subscriber falls behind. DROP loses 40-50 % under load.

    Returns
    -------
    zenoh.Publisher
        Undeclared with the session, or explicitly with ``undeclare()``.
    """
    return session.declare_publisher(
        key,
        congestion_control=zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP,
        reliability=zenoh.Reliability.RELIABLE if reliable else zenoh.Reliability.BEST_EFFORT,
    )


# --------------------------------------------------------------------------- payloads


def payload_bytes(buf: bytes | bytearray | memoryview | zenoh.ZBytes) -> bytes:
    """Return the raw bytes of a payload (``zenoh.ZBytes`` or bytes-like)."""
    if isinstance(buf, zenoh.ZBytes):
        return buf.to_bytes()
    return bytes(buf)


def pack_f64(*values: float) -> bytes:
    """Pack floats as little-endian IEEE-754 float64, bit-exact.

    Parameters
    ----------
    *values : float
        The values, in order.

    Returns
    -------
    bytes
        ``8 * len(values)`` bytes.
    """
    return struct.pack(f"<{len(values)}d", *values)


def unpack_f64(buf: bytes | bytearray | memoryview | zenoh.ZBytes, n: int) -> tuple[float, ...]:
    """Unpack exactly ``n`` little-endian float64 values.

    Parameters
    ----------
    buf : bytes-like or zenoh.ZBytes
        The payload.
    n : int
        Expected number of values.

    Returns
    -------
    tuple[float, ...]
        The ``n`` values, bit-identical to those packed.

    Raises
    ------
    MalformedMessage
        If the payload is not exactly ``8 * n`` bytes long.
    """
    raw = payload_bytes(buf)
    if n < 0 or len(raw) != 8 * n:
        raise MalformedMessage(f"expected {8 * n} bytes ({n} float64), got {len(raw)}")
    return struct.unpack(f"<{n}d", raw)


# --------------------------------------------------------------------------- keys

_RUN_ID_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")
_NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")


def _check_name(name: str, what: str) -> str:
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(f"invalid {what} {name!r}: use letters, digits, '_', '-', '.'")
    return name


def _check_index(i: int, what: str = "vessel index") -> int:
    if isinstance(i, bool) or not isinstance(i, int) or i < 0:
        raise ValueError(f"invalid {what} {i!r}: expected a non-negative int")
    return i


class Keys:
    """Key expressions of one run, under ``usvfleet/<run_id>/``.

    Parameters
    ----------
    run_id : str
        Identifier of the run: letters, digits, ``_``, ``-``, ``.`` only (no
        ``/`` or wildcard), so that runs sharing a router never overlap.

    Examples
    --------
    >>> k = Keys("r1")
    >>> k.step(2)
    'usvfleet/r1/step/2'
    """

    PREFIX = "usvfleet"

    def __init__(self, run_id: str) -> None:
        if not isinstance(run_id, str) or not _RUN_ID_RE.match(run_id):
            raise ValueError(f"invalid run_id {run_id!r}: use letters, digits, '_', '-', '.'")
        self.run_id = run_id
        self.root = f"{self.PREFIX}/{run_id}"

    def __repr__(self) -> str:
        return f"Keys({self.run_id!r})"

    def _k(self, *parts: object) -> str:
        return "/".join((self.root, *(str(p) for p in parts)))

    # -- whole run
    @property
    def all(self) -> str:
        """Every key of the run: ``usvfleet/<run_id>/**``."""
        return self._k("**")

    # -- the per-step protocol (table in usvfleet.fleet.wire)
    def step(self, i: int) -> str:
        """Link emulator -> participant ``i`` (0: the leader): on-board data and radio deliveries of a step."""
        return self._k("step", _check_index(i))

    def sense(self, i: int) -> str:
        """Plant queryable: body-frame relative measurements for vessel ``i``."""
        return self._k("sense", _check_index(i))

    def cmd(self, i: int) -> str:
        """Participant ``i``'s command of a step (0: the leader, which only reports its transmissions)."""
        return self._k("cmd", _check_index(i))

    @property
    def cmd_all(self) -> str:
        """Every participant's command (the plant subscribes to it)."""
        return self._k("cmd", "*")

    #: Keys (and families of keys) that make up the per-step data path (``fleet.data_path``): the
    #: plant's tick to the link emulator, step messages, commands, radio transmissions and sensing.
    #: Everything else (the viewer's truth frames, statistics, liveliness, control) always goes through
    #: the router.
    DATA_PATH = ("truth/tick", "step", "cmd", "radio/tx", "sense")

    def on_data_path(self, key: str) -> bool:
        """Whether ``key`` (one of this run's keys, possibly with a trailing wildcard) is on the data path."""
        return any(key == f"{self.root}/{family}" or key.startswith(f"{self.root}/{family}/")
                   for family in self.DATA_PATH)

    # -- radio (only through the link emulator)
    def radio_tx(self, i: int) -> str:
        """Vessel ``i`` -> link emulator."""
        return self._k("radio", "tx", _check_index(i))

    @property
    def radio_tx_all(self) -> str:
        """Every vessel's transmissions (the link emulator subscribes to it)."""
        return self._k("radio", "tx", "*")

    # -- observers
    def truth(self, sub: str = "**") -> str:
        """Ground truth (``truth/<sub>``); never subscribed by agents."""
        return self._k("truth", sub)

    def stats(self, sub: str = "**") -> str:
        """Statistics (``stats/<sub>``)."""
        return self._k("stats", sub)

    @property
    def events(self) -> str:
        """Run events (trigger instants, warnings)."""
        return self._k("events")

    # -- supervision
    def alive(self, name: str) -> str:
        """Liveliness token of participant ``name``."""
        return self._k("alive", _check_name(name, "participant name"))

    @property
    def alive_prefix(self) -> str:
        """Prefix of every liveliness token (for :class:`LivenessWatcher`)."""
        return self._k("alive")

    @property
    def scenario(self) -> str:
        """Queryable of the launcher that runs the plant: the run's scenario as TOML (``--fetch-scenario``)."""
        return self._k("scenario")

    @property
    def control_net(self) -> str:
        """Runtime link-control queryable of the link emulator."""
        return self._k("control", "net")

    # -- access rules (the router's ACL is generated from this table: usvfleet.fleet.access)
    #: What a participant may do on a key expression. ``publish``: put; ``subscribe``: declare a
    #: subscriber and receive puts; ``query``: send queries and receive replies; ``serve``: declare
    #: a queryable, receive queries and reply; ``token``: hold a liveliness token; ``watch``:
    #: subscribe to (and query) liveliness tokens.
    CAPABILITIES = ("publish", "subscribe", "query", "serve", "token", "watch")

    def permissions(self, name: str, n_vessels: int) -> dict[str, list[str]]:
        """Key expressions participant ``name`` may use, by capability (:attr:`CAPABILITIES`).

        The single source of the run's access rules: the router enforces
        exactly this table (default deny), and :meth:`allowed` answers from it.

        Parameters
        ----------
        name : str
            ``plant``, ``link``, ``leader``, ``vessel-<i>``, ``viz``,
            ``launcher`` or ``net`` (the ``usvfleet net`` command).
        n_vessels : int
            Number of vessels of the run (vessel ids 1..N).

        Returns
        -------
        dict[str, list[str]]
            Capability -> key expressions (every capability present, possibly empty).

        Raises
        ------
        ValueError
            For an unknown participant name or a vessel id outside 1..N.

        Notes
        -----
        A vessel subscribes only to its own step message (its on-board data and
        the deliveries addressed to it), queries only its own sensing, and
        publishes only its own transmissions, commands (which carry its trigger
        events) and final statistics. Only the plant publishes truth and the trigger
        events it took from the commands, and serves sensing; only the
        link emulator publishes step messages (deliveries); every participant
        publishes only its own final statistics and holds only its own
        liveliness token.
        """
        n = _check_index(n_vessels, "number of vessels")
        own = {"token": [self.alive(_check_name(name, "participant name"))],
               "publish": [self.stats(f"final/{name}")]}
        if name == "plant":
            table = {
                "publish": [self.truth(), self.stats("progress"), self.stats("clock"), self.stats("triggers"),
                            self.events],
                "subscribe": [self.cmd_all], "serve": [self._k("sense", "*")], "watch": [self._k("alive", "**")],
            }
        elif name == "link":
            table = {
                "publish": [self._k("step", "*"), self.stats("link"), self.stats("link/total"), self.events],
                "subscribe": [self.radio_tx_all, self.truth("tick")],
                "serve": [self.control_net],
                "watch": [self.alive("viz")],  # its statistics at the viewer's rate only while one is there
            }
        elif name == "leader":
            table = {"publish": [self.radio_tx(0)], "subscribe": [self.step(0)]}
        elif name.startswith("vessel-") and name[len("vessel-"):].isdigit():
            v = int(name[len("vessel-"):])
            if not 1 <= v <= n:
                raise ValueError(f"no vessel {v} in a run of {n} vessels")
            table = {
                "publish": [self.radio_tx(v), self.cmd(v)],
                "subscribe": [self.step(v)],
                "query": [self.sense(v)],
            }
        elif name == "viz":
            table = {"subscribe": [self.truth("frame"), self.stats("triggers"), self.stats("link"), self.events]}
        elif name == "launcher":
            # serves the scenario to the launchers of other hosts (--fetch-scenario) and fetches it there
            table = {"publish": [self.events], "subscribe": [self.stats()], "watch": [self._k("alive", "**")],
                     "serve": [self.scenario], "query": [self.scenario]}
        elif name == "net":
            table = {"query": [self.control_net]}
        else:
            raise ValueError(f"unknown participant {name!r} (plant, link, leader, vessel-<i>, viz, launcher, net)")
        out: dict[str, list[str]] = {cap: [] for cap in self.CAPABILITIES}
        for part in (table, own):
            for cap, exprs in part.items():
                out[cap].extend(e for e in exprs if e not in out[cap])
        return out

    @staticmethod
    def participants(n_vessels: int) -> list[str]:
        """Every participant name of a run of ``n_vessels`` vessels (those :meth:`permissions` knows)."""
        return ["plant", "link", "leader", *(f"vessel-{i}" for i in range(1, n_vessels + 1)), "viz", "launcher", "net"]

    def allowed(self, name: str, n_vessels: int, capability: str, key: str) -> bool:
        """Whether the ACL lets participant ``name`` use ``key`` for ``capability``.

        Parameters
        ----------
        name : str
            Participant name (see :meth:`permissions`).
        n_vessels : int
            Number of vessels of the run.
        capability : str
            One of :attr:`CAPABILITIES`.
        key : str
            A key expression, possibly with wildcards.

        Returns
        -------
        bool
            True only if every key matched by ``key`` is inside one of the
            participant's expressions for that capability; False for an
            invalid key expression.
        """
        try:
            expr = zenoh.KeyExpr(key)
        except (zenoh.ZError, TypeError, ValueError):
            return False
        grants = self.permissions(name, n_vessels).get(capability, [])
        return any(zenoh.KeyExpr(g).includes(expr) for g in grants)

    def agent_keys(self, vessel: int) -> list[str]:
        """Key expressions vessel ``vessel``'s agent may subscribe to or query (from :meth:`permissions`).

        Its own step message (on-board data and radio deliveries, from the
        link emulator) and its own measurements; never ground truth,
        statistics, other vessels' data, raw radio transmissions (that would
        bypass the link emulator) or link control.
        """
        v = _check_index(vessel)
        perm = self.permissions(f"vessel-{v}", max(v, 1))
        return [*perm["subscribe"], *perm["query"]]

    def agent_allowed(self, key: str, vessel: int) -> bool:
        """Whether vessel ``vessel``'s agent may subscribe to or query ``key`` (what the router enforces).

        Parameters
        ----------
        key : str
            A key expression, possibly with wildcards.
        vessel : int
            Index of the vessel.

        Returns
        -------
        bool
            True only if every key matched by ``key`` is one of
            :meth:`agent_keys` (a wildcard that reaches ground truth, another
            vessel's data or anything outside the run is refused). False for
            an invalid key expression.
        """
        n = max(_check_index(vessel), 1)
        name = f"vessel-{vessel}"
        return self.allowed(name, n, "subscribe", key) or self.allowed(name, n, "query", key)


# --------------------------------------------------------------------------- liveliness


class LivenessWatcher:
    """Track which participants hold a liveliness token under a prefix.

    Uses a liveliness subscriber with ``history=True`` (a liveliness ``get``
    right after declaring can be incomplete). A SIGKILLed process's token
    disappears within milliseconds; a frozen one after the lease.

    Parameters
    ----------
    session : zenoh.Session
        An open session (must outlive the watcher, or call :meth:`close`).
    prefix : str
        Token prefix, e.g. ``Keys(run_id).alive_prefix``; a name is the part of
        the key after ``prefix/``.
    on_appear, on_disappear : callable, optional
        Called with the name from a Zenoh thread; exceptions are swallowed.

    Examples
    --------
    >>> with LivenessWatcher(session, keys.alive_prefix) as w:  # doctest: +SKIP
    ...     missing = w.wait_for({"plant", "netem"}, timeout_s=10.0)
    """

    def __init__(
        self,
        session: zenoh.Session,
        prefix: str,
        *,
        on_appear: Callable[[str], None] | None = None,
        on_disappear: Callable[[str], None] | None = None,
    ) -> None:
        self.prefix = prefix.rstrip("/")
        self._on_appear = on_appear
        self._on_disappear = on_disappear
        self._cond = threading.Condition()
        self._alive: set[str] = set()
        self._gone: list[str] = []
        self._sub = session.liveliness().declare_subscriber(f"{self.prefix}/**", self._handle, history=True)

    def _name(self, key: str) -> str:
        head = self.prefix + "/"
        return key[len(head) :] if key.startswith(head) else key

    def _handle(self, sample: zenoh.Sample) -> None:
        name = self._name(str(sample.key_expr))
        appeared = sample.kind == zenoh.SampleKind.PUT
        with self._cond:
            if appeared:
                self._alive.add(name)
            else:
                self._alive.discard(name)
                self._gone.append(name)
            self._cond.notify_all()
        cb = self._on_appear if appeared else self._on_disappear
        if cb is not None:
            with contextlib.suppress(Exception):
                cb(name)

    def alive(self) -> set[str]:
        """Names currently holding a token."""
        with self._cond:
            return set(self._alive)

    def disappeared(self) -> list[str]:
        """Names whose token went away, in order (repeats if a name came back)."""
        with self._cond:
            return list(self._gone)

    def wait_for(self, names: Iterable[str], timeout_s: float) -> set[str]:
        """Wait until every name is alive.

        Parameters
        ----------
        names : iterable of str
            Names expected to appear.
        timeout_s : float
            Largest wait, in seconds.

        Returns
        -------
        set[str]
            Names still missing at the deadline (empty on success).
        """
        wanted = set(names)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                missing = wanted - self._alive
                remaining_s = deadline - time.monotonic()
                if not missing or remaining_s <= 0:
                    return missing
                self._cond.wait(min(remaining_s, 0.1))

    def wait_gone(self, names: Iterable[str], timeout_s: float) -> set[str]:
        """Wait until none of the names is alive; return those still alive."""
        wanted = set(names)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                still = wanted & self._alive
                remaining_s = deadline - time.monotonic()
                if not still or remaining_s <= 0:
                    return still
                self._cond.wait(min(remaining_s, 0.1))

    def close(self) -> None:
        """Undeclare the liveliness subscriber (idempotent)."""
        with contextlib.suppress(Exception):
            self._sub.undeclare()

    def __enter__(self) -> LivenessWatcher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- receiving

#: What :meth:`Inbox.get` returns: (kind, key, payload, attachment).
Item = tuple[str, str, bytes, "bytes | None"]

RECEIVE_MODES = D.CHOICES["fleet.receive"]


class Inbox:
    """Samples of a process's subscriptions, received in its main thread, in arrival order.

    Receive modes (``fleet.receive``; ``bench/bench_transport.py`` measures them):

    * ``"fifo"``: the process's only subscription gets a Zenoh FIFO channel,
      read by ``recv()`` in the main thread: Zenoh's network thread hands the
      sample over directly, no Python thread of Zenoh's runs. With more than one
      subscription the process falls back to ``"direct"`` (one channel cannot be
      shared by two subscribers).
    * ``"direct"``: a callback runs on Zenoh's network thread
      (``Callback(indirect=False)``) and pushes to one queue.
    * ``"thread"``: the callback runs in a Python thread that zenoh-python starts
      for each subscriber, then pushes to the queue (one more wake-up per sample).

    A *polled* subscription (:meth:`subscribe_polled`) gets a FIFO channel of
    its own, read only by :meth:`poll`, never by :meth:`get`: a process that
    waits on one subscription and reads another whenever it wakes (the link
    emulator: the tick, then the transmissions that came before it) runs no
    Python on Zenoh's network thread, which would contend for the GIL with the
    main thread (and, with one runtime thread, hold up the process's I/O).

    Every sample taken out of the inbox is counted in :attr:`received`
    (deliveries to this process).

    Parameters
    ----------
    session : zenoh.Session
        An open session.
    mode : str, optional
        One of :data:`RECEIVE_MODES`; default ``fleet.receive``.
    expected_subscriptions : int, optional
        How many subscriptions the process will declare; ``"fifo"`` needs exactly one.
    """

    def __init__(self, session: zenoh.Session, mode: str | None = None, expected_subscriptions: int = 1) -> None:
        import queue

        mode = mode or D.get("fleet.receive")
        if mode not in RECEIVE_MODES:
            raise ValueError(f"fleet.receive must be one of {RECEIVE_MODES}, got {mode!r}")
        if mode == "fifo" and expected_subscriptions != 1:
            mode = "direct"
        self.mode = mode
        self.session = session
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self._empty = queue.Empty
        self._channel: Any = None
        self._kind = ""
        self.subscribers: list[Any] = []
        self._polled: list[tuple[Any, str]] = []
        self.received = 0
        self._waiting = False

    def subscribe(self, key: str, kind: str, session: zenoh.Session | None = None) -> Any:
        """Subscribe ``key`` (on ``session``, default the inbox's); its samples come out of :meth:`get` tagged ``kind``."""
        session = session or self.session
        if self.mode == "fifo":
            if self._channel is not None:
                raise RuntimeError("a 'fifo' inbox holds exactly one subscription")
            sub = session.declare_subscriber(key, zenoh.handlers.FifoChannel(D.get("fleet.fifo_capacity")))
            self._channel, self._kind = sub, kind
        else:
            put = self.queue.put

            def on_sample(sample: zenoh.Sample, kind: str = kind) -> None:
                put(_item(kind, sample))

            handler = zenoh.handlers.Callback(on_sample, indirect=self.mode == "thread")
            sub = session.declare_subscriber(key, handler)
        self.subscribers.append(sub)
        return sub

    def subscribe_polled(self, key: str, kind: str, session: zenoh.Session | None = None) -> Any:
        """Subscribe ``key`` on a FIFO channel of its own; its samples come out of :meth:`poll` tagged ``kind``."""
        sub = (session or self.session).declare_subscriber(key, zenoh.handlers.FifoChannel(D.get("fleet.fifo_capacity")))
        self._polled.append((sub, kind))
        self.subscribers.append(sub)
        return sub

    def poll(self) -> list[Item]:
        """Every sample waiting on the polled subscriptions (in arrival order per subscription); never blocks."""
        items: list[Item] = []
        for sub, kind in self._polled:
            while (sample := sub.try_recv()) is not None:
                items.append(_item(kind, sample))
        self.received += len(items)
        return items

    def put(self, item: Item) -> None:
        """Add an item of the process's own (a signal, a control request); not counted as a delivery."""
        self.queue.put(item)

    def wake_from_signal(self) -> None:
        """Called by a signal handler: end a blocking :meth:`get` with a ``("signal", ...)`` item."""
        if self._waiting:
            raise _Wake  # unwinds the recv() the main thread is blocked in
        self.queue.put(("signal", "", b"", None))

    def _count(self, item: Item) -> Item:
        if item[0] not in OWN_KINDS:
            self.received += 1
        return item

    def _from_channel(self, sample: zenoh.Sample) -> Item:
        self.received += 1
        return _item(self._kind, sample)

    def get(self, timeout: float | None = None) -> Item:
        """The next item; blocks (``timeout`` None) or raises ``queue.Empty`` after ``timeout`` seconds."""
        if self._channel is None:
            return self._count(self.queue.get(timeout=timeout) if timeout is not None else self.queue.get())
        try:  # own items first (signals, control requests)
            return self._count(self.queue.get_nowait())
        except self._empty:
            pass
        if timeout is None:
            self._waiting = True
            try:
                sample = self._channel.recv()
            except _Wake:
                return ("signal", "", b"", None)
            finally:
                self._waiting = False
            return self._from_channel(sample)
        sample = self._channel.try_recv()
        deadline = time.monotonic() + timeout
        # zenoh-python has no timed recv(): poll in short sleeps
        while sample is None and time.monotonic() < deadline:
            time.sleep(min(D.get("fleet.fifo_poll_s"), max(deadline - time.monotonic(), 0.0)))
            sample = self._channel.try_recv()
        if sample is None:
            raise self._empty
        return self._from_channel(sample)

    def get_nowait(self) -> Item:
        """The next item, or ``queue.Empty``."""
        try:
            return self._count(self.queue.get_nowait())
        except self._empty:
            if self._channel is None:
                raise
        sample = self._channel.try_recv()
        if sample is None:
            raise self._empty
        return self._from_channel(sample)


def _item(kind: str, sample: zenoh.Sample) -> Item:
    """A sample as an inbox item: ``(kind, key, payload, attachment or None)``."""
    att = sample.attachment
    return (kind, str(sample.key_expr), sample.payload.to_bytes(), att.to_bytes() if att is not None else None)


#: Kinds of items a process puts into its own inbox (not deliveries).
OWN_KINDS = frozenset({"signal", "control"})


class _Wake(Exception):
    """Raised by a signal handler to end a blocking FIFO ``recv()``."""
