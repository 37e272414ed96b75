"""What every fleet process shares: arguments, scenario, session, wire formats, stop flag.

A fleet process is started by the launcher as::

    python -m <module> --run-dir DIR --router tcp/127.0.0.1:PORT --run-id ID [--clock lockstep|paced] [--speed X] [--name N]

It reads the run's scenario from ``DIR/scenario.toml`` (written and validated by
the launcher), opens one client session, declares a liveliness token
``alive/<name>`` once its subscriptions exist, and stops cleanly on SIGTERM or
SIGINT (session closed, results written).

The wire formats are in :mod:`usvfleet.fleet.wire`.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from usvfleet.config import defaults as D
from usvfleet.config import scenario as S
from usvfleet.errors import EXIT_INVALID, InvalidInputError
from usvfleet.fleet.access import credentials_from_env, router_auth
from usvfleet.fleet.supervisor import watch_parent
from usvfleet.fleet.trace import StepTrace
from usvfleet.fleet.transport import Inbox, Keys, client_config, data_config, publisher, wait_matching
from usvfleet.fleet.wire import final_parts


def add_process_args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--run-dir", type=Path, required=True)
    ap.add_argument("--router", required=True)
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--clock", choices=["lockstep", "paced"], default="lockstep")
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--allow-remote", action="store_true")
    # the direct data path (fleet.data_path): the plant and the link emulator listen on one loopback
    # endpoint each (and enforce the run's ACL from --access); vessels and the leader connect to both
    ap.add_argument("--data-listen", default=None, help="endpoint of this process's data-path session")
    ap.add_argument("--data-connect", action="append", default=[], help="data-path endpoint to connect to")
    ap.add_argument("--data-upstream", default=None,
                    help="the link emulator: the plant's data endpoint, for its tick (a session of its own)")
    ap.add_argument("--access", type=Path, default=None, help="access folder (the listening side's ACL)")


@dataclass
class Counters:
    """Messages a process received that it could not use (counted, then dropped)."""

    malformed: int = 0


class FleetProcess:
    """A fleet participant: session, keys, inbox and stop flag.

    Samples come out of :attr:`inbox` (a :class:`usvfleet.fleet.transport.Inbox`)
    as ``(kind, key, payload, attachment)`` tuples; all logic runs on the main
    thread, in arrival order. ``subscriptions`` is the number of subscriptions
    the process declares (one lets the inbox read a FIFO channel directly);
    ``receive`` overrides ``fleet.receive``.

    The process marks its clock phase (:meth:`mark_clock`), so that its final
    figures split CPU time and deliveries between the clock phase and
    start-up/shutdown.

    With ``--data-listen`` or ``--data-connect`` (``fleet.data_path = "direct"``)
    the process opens a second session, :attr:`data`, a Zenoh peer on the
    direct data path; :meth:`subscribe` and
    :meth:`publisher` put the data-path keys (:meth:`Keys.on_data_path`) on it
    and everything else on the router's session. The link emulator also opens
    :attr:`upstream` (``--data-upstream``), connected to the plant's data
    session, for the tick. Without them both are the router's session.
    """

    def __init__(self, name: str, args: argparse.Namespace, subscriptions: int = 1,
                 receive: str | None = None) -> None:
        self.name = name
        self.args = args
        self.run_dir: Path = args.run_dir
        self.scenario = S.load(self.run_dir / "scenario.toml")
        self.params = S.resolve(self.scenario)
        self.keys = Keys(args.run_id)
        self.lockstep = args.clock == "lockstep"
        self.speed = args.speed
        self.stop = threading.Event()
        self.counters = Counters()
        self.declared_keys: list[str] = []  # every key this process subscribed to or queried
        self._subs: list[Any] = []
        self._token = None
        # deliveries outside the inbox (query replies received, queries served)
        self.other_deliveries = 0
        self._clock: dict[str, tuple[float, int]] = {}
        self.trace = StepTrace(name)  # fleet.trace_steps: wall time of this process's part of each step
        # credentials come from the file named in the environment, never from the command line
        credentials = credentials_from_env()
        if args.data_listen and args.access is None:  # a data listener is never open to anyone
            raise InvalidInputError("--data-listen needs --access (the listener enforces the run's ACL)")
        self.session = zenoh.open(client_config(args.router, allow_remote=args.allow_remote,
                                                credentials=credentials))
        self.data = self.session
        self.upstream = self.session
        try:
            if args.data_listen or args.data_connect:
                self.data = zenoh.open(data_config(
                    listen=args.data_listen, connect=args.data_connect, credentials=credentials,
                    access=router_auth(args.access) if args.data_listen else None))
            if args.data_upstream:
                # its own session: the link emulator's data session enforces the ACL on the vessels that
                # connect to it, and a face it opened itself carries no user name it could match
                self.upstream = zenoh.open(data_config(connect=[args.data_upstream], credentials=credentials))
        except BaseException:
            self._close_sessions()
            raise
        self.inbox = Inbox(self.session, receive, expected_subscriptions=subscriptions)
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._on_signal)
        watch_parent()  # a launcher killed by any signal leaves no orphan behind

    def _on_signal(self, signum: int, _frame: Any) -> None:
        self.stop.set()
        self.inbox.wake_from_signal()

    def session_for(self, key: str) -> zenoh.Session:
        """The session that carries ``key``: :attr:`data` for the data path (:attr:`upstream` for the
        link emulator's tick), the router's otherwise."""
        if key == self.keys.truth("tick") and self.upstream is not self.session:
            return self.upstream
        return self.data if self.keys.on_data_path(key) else self.session

    @property
    def direct(self) -> bool:
        """Whether this process has its own session on the direct data path."""
        return self.data is not self.session

    def wait_data_path(self, endpoints: list[Any]) -> bool:
        """Wait (up to ``fleet.start_timeout_s``) until the data path reaches every publisher's subscriber.

        Immediate on the router path; on the direct path the peers connect in the
        background, and this process must not announce itself before its
        commands and transmissions have somewhere to go. False (after one line
        on stdout, unless stopped by a signal) when they never do.
        """
        if not self.direct:
            return True
        timeout_s = D.get("fleet.start_timeout_s")
        if wait_matching(endpoints, timeout_s, self.stop):
            return True
        if not self.stop.is_set():
            print(f"{self.name}: the plant or the link emulator cannot be reached on the data path "
                  f"({', '.join(self.args.data_connect)}) after {timeout_s:g} s", flush=True)
        return False

    def subscribe(self, key: str, kind: str, polled: bool = False) -> None:
        """Subscribe ``key``; samples come out of the inbox tagged ``kind`` (``polled``: out of
        :meth:`Inbox.poll <usvfleet.fleet.transport.Inbox.poll>` only, and not counted in ``subscriptions``)."""
        subscribe = self.inbox.subscribe_polled if polled else self.inbox.subscribe
        self._subs.append(subscribe(key, kind, self.session_for(key)))
        self.declared_keys.append(key)

    def watch(self, name: str, on_change: Any) -> None:
        """Call ``on_change(alive: bool)`` (on Zenoh's thread) when participant ``name``'s token comes or goes."""
        key = self.keys.alive(name)
        self._subs.append(self.session.liveliness().declare_subscriber(
            key, lambda sample: on_change(sample.kind == zenoh.SampleKind.PUT), history=True))
        self.declared_keys.append(key)

    def deliveries(self) -> int:
        """Messages this process has received so far (samples, query replies, queries served)."""
        return self.inbox.received + self.other_deliveries

    def mark_clock(self, phase: str) -> None:
        """Note CPU time and deliveries at the ``"start"`` or ``"stop"`` of the clock phase (first call counts)."""
        if phase not in self._clock:  # called every step: read the CPU clock (a system call) once per phase
            self._clock[phase] = (time.process_time(), self.deliveries())

    def clock_figures(self) -> dict[str, Any]:
        """CPU time (s) of the whole life and of the clock phase, deliveries of the clock phase."""
        total = time.process_time()
        start = self._clock.get("start")
        stop = self._clock.get("stop", (total, self.deliveries()))
        if start is None:
            return {"cpu_s": total, "cpu_clock_s": None, "deliveries_clock": None}
        return {"cpu_s": total, "cpu_clock_s": stop[0] - start[0], "deliveries_clock": stop[1] - start[1]}

    def publisher(self, key: str) -> zenoh.Publisher:
        pub = publisher(self.session_for(key), key)
        self._subs.append(pub)
        return pub

    def announce(self) -> None:
        """Declare the liveliness token (after every subscription is in place).

        Everything built until now (modules, scenario, agents, sessions) lives
        until the end of the run, so it leaves the garbage collector's view
        first (``gc.freeze``, ``fleet.gc_freeze``): a collection of the older
        generations walked it, 3-5 ms of CPU, and processes that do the same
        work reach it at the same step. In a 50-vessel paced line every vessel
        collected within 10 steps of step 300, 170 ms of CPU in 0.2 s of run:
        seven late steps in a row, in every run.
        """
        if D.get("fleet.gc_freeze"):
            gc.freeze()
        self._token = self.session.liveliness().declare_token(self.keys.alive(self.name))

    def publish_final(self, stats: dict[str, Any]) -> None:
        """Publish this process's final figures (plus its CPU time and peak resident memory)."""
        stats = {**stats, **self.clock_figures(), "max_rss_mb": peak_rss_mb()}
        key = self.keys.stats(f"final/{self.name}")
        for payload, part in final_parts(json.dumps(stats).encode()):  # a long one in parts (see wire)
            self.session.put(key, payload, attachment=part, congestion_control=zenoh.CongestionControl.BLOCK)
        # let the final statistics leave before the session closes (a loaded router lost the link's)
        time.sleep(D.get("fleet.final_linger_s"))

    def close(self) -> None:
        self.trace.write(self.run_dir)
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:  # noqa: BLE001 - closing anyway
                pass
        if self._token is not None:
            try:
                self._token.undeclare()
            except Exception:  # noqa: BLE001
                pass
        self._close_sessions()

    def _close_sessions(self) -> None:
        for extra in {id(self.upstream): self.upstream, id(self.data): self.data}.values():
            if extra is not self.session:
                extra.close()
        self.session.close()


#: Where Linux shows (and takes) the nice value of a process's scheduling autogroup.
AUTOGROUP = Path("/proc/self/autogroup")


def lower_cpu_priority(increment: int, autogroup: Path = AUTOGROUP) -> int | None:
    """Lower this process's CPU priority by ``increment`` nice levels; the nice value in effect, or None.

    Where the kernel groups processes by session (``CONFIG_SCHED_AUTOGROUP``,
    on by default in most distributions' kernels), the scheduler first shares
    the CPU between session groups with the weight of the *group's* nice value,
    and a process's own nice value only orders it against the other processes
    of its session. Every fleet process leads a session of its own (its own
    process group, signalled as one), so ``os.nice`` alone changes nothing
    against the other fleet processes: the group's nice is raised as well.
    Raising it needs no privilege (lowering does); the kernel refuses a change
    within 100 ms of the last one by any process without ``CAP_SYS_ADMIN``
    (``EAGAIN``), so it is tried a few times.
    """
    try:
        nice = os.nice(increment)
    except OSError:
        return None
    if not autogroup.exists() or increment <= 0 or os.getsid(0) != os.getpid():
        return nice  # no autogroups, or a session shared with others (it would lower them too)
    for attempt in range(4):
        try:
            autogroup.write_text(f"{nice}\n")
            return nice
        except BlockingIOError:
            time.sleep(0.11 * (attempt + 1))
        except OSError:
            return nice
    return nice


def peak_rss_mb() -> float | None:
    """Peak resident memory of this process (VmHWM; ``ru_maxrss`` would carry the parent's over exec)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def run_main(main, argv: list[str] | None = None) -> None:
    """Run a process main; a crash prints its traceback and exits 1, invalid input exits 2."""
    try:
        D.check_environment()
        code = main(argv)
    except InvalidInputError as err:
        print(f"{Path(sys.argv[0]).stem}: {err}", file=sys.stderr, flush=True)
        code = EXIT_INVALID
    except KeyboardInterrupt:
        code = 130
    sys.exit(code)


__all__ = ["FleetProcess", "add_process_args", "peak_rss_mb", "run_main"]
