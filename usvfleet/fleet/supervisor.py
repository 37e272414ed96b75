"""Process supervision for the fleet runtime.

:class:`ProcessGroup` starts every process of a run (router, plant, link
emulator, leader, agents, viz) in its own session and process group, sends
its output to ``<log_dir>/<name>.log``, notices which children exited and
stops everything on the way out: SIGTERM to each child's process group, a
grace period, then SIGKILL to the groups still alive, so that grandchildren
(e.g. the real ``rerun`` binary behind its Python wrapper) go too.

It only ever signals process groups it created itself, by number; nothing is
ever looked up or killed by name.

Children can call :func:`exit_with_parent` (Linux) so that they are told to
stop even if the supervisor itself is SIGKILLed, and
:func:`sigterm_as_interrupt` so that SIGTERM unwinds their ``with`` blocks
(closing Zenoh sessions) like Ctrl-C does.

Measured on this machine: PID 1 does not reap orphans, so a grandchild whose
parent died stays a zombie forever; liveness checks here treat zombies as
dead (``/proc/<pid>/stat`` state ``Z``).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import json
import logging
import os
import select
import signal
import subprocess
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any

from usvfleet.config import defaults as D

__all__ = [
    "Child",
    "ChildFailure",
    "ProcessGroup",
    "exit_with_parent",
    "watch_parent",
    "live_process_groups",
    "pid_alive",
    "proc_cpu_s",
    "sigterm_as_interrupt",
]

log = logging.getLogger(__name__)

#: Exit codes of a child that stopped because it was asked to (shutdown).
_STOP_CODES = frozenset({0, -signal.SIGTERM, -signal.SIGINT, 128 + signal.SIGTERM, 128 + signal.SIGINT})
ENV_PARENT_PID = "USVFLEET_PARENT_PID"
ENV_CHILD_NAME = "USVFLEET_CHILD_NAME"


# --------------------------------------------------------------------------- /proc helpers


def _proc_stat(pid: int) -> tuple[str, int, int] | None:
    """(state, ppid, pgrp) of a process from /proc, None if it does not exist."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    except OSError:
        return None
    rest = text[text.rfind(")") + 2 :].split()
    return rest[0], int(rest[1]), int(rest[2])


def pid_alive(pid: int) -> bool:
    """Whether a process exists and is not a zombie.

    Parameters
    ----------
    pid : int
        Process id.

    Returns
    -------
    bool
        False if no such process exists or it is a zombie (dead, not reaped).
    """
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    stat = _proc_stat(pid)
    if stat is None:
        return not Path("/proc").is_dir()
    return stat[0] not in ("Z", "X")


def proc_cpu_s(pid: int) -> float | None:
    """User + system CPU time (s) of every thread of a running process, from ``/proc`` (None if gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def live_process_groups() -> set[int] | None:
    """Process-group ids that have at least one non-zombie member.

    Returns
    -------
    set[int] or None
        None where ``/proc`` is not available.
    """
    proc = Path("/proc")
    if not proc.is_dir():
        return None
    groups: set[int] = set()
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        stat = _proc_stat(int(entry.name))
        if stat is not None and stat[0] not in ("Z", "X"):
            groups.add(stat[2])
    return groups


def _group_exists(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# --------------------------------------------------------------------------- children


@dataclass
class Child:
    """One supervised process (leader of its own session and process group)."""

    name: str
    argv: list[str]
    popen: subprocess.Popen[bytes]
    log_path: Path
    started_at_s: float
    #: True once the supervisor sent SIGTERM to the group.
    terminated: bool = False
    #: True if the group had to be SIGKILLed after the grace period.
    killed: bool = False
    #: Set when the group is known to have no live member: never signalled again.
    group_gone: bool = False
    #: Whether the exit was noticed while the group was shutting down.
    exited_during_shutdown: bool = False
    #: CPU time (s) of the child just before it was told to stop (None: it had ended by itself).
    cpu_before_stop_s: float | None = None
    _reported: bool = field(default=False, repr=False)

    @property
    def pid(self) -> int:
        """Process id (also the process-group and session id)."""
        return self.popen.pid

    @property
    def pgid(self) -> int:
        """Process-group id (equal to :attr:`pid`)."""
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        """Exit code (negative: killed by that signal), None while running."""
        return self.popen.returncode

    def log_tail(self, lines: int = 20, max_bytes: int = 16384) -> str:
        """Return the last ``lines`` lines of the child's log.

        Parameters
        ----------
        lines : int, optional
            Number of lines.
        max_bytes : int, optional
            Largest number of bytes read from the end of the file.

        Returns
        -------
        str
            The lines joined with newlines ('' if the log is empty or missing).
        """
        try:
            with open(self.log_path, "rb") as fh:
                fh.seek(0, os.SEEK_END)
                size = fh.tell()
                fh.seek(max(0, size - max_bytes))
                data = fh.read()
        except OSError:
            return ""
        text = data.decode("utf-8", errors="replace")
        return "\n".join(text.splitlines()[-lines:])


@dataclass(frozen=True)
class ChildFailure:
    """A child that exited on its own with a non-zero code, or failed to stop."""

    name: str
    returncode: int
    log_path: Path
    log_tail: str

    def describe(self) -> str:
        """One human-readable report: name, exit code or signal, log tail."""
        if self.returncode < 0:
            try:
                how = f"was killed by {signal.Signals(-self.returncode).name}"
            except ValueError:
                how = f"was killed by signal {-self.returncode}"
        else:
            how = f"exited with code {self.returncode}"
        tail = self.log_tail or "(empty log)"
        indented = "\n".join("    " + line for line in tail.splitlines())
        return f"process '{self.name}' {how}; last lines of {self.log_path}:\n{indented}"

    def __str__(self) -> str:
        return self.describe()


class _ForkedProcess:
    """The ``subprocess.Popen`` surface the group uses, for a child forked by the spawner.

    Its exit code comes from the spawner's report (the spawner is its parent);
    if the spawner is gone and the process too, it counts as killed.
    """

    def __init__(self, pid: int, spawner: "_Spawner") -> None:
        self.pid = pid
        self.returncode: int | None = None
        self._spawner = spawner

    def poll(self, read_reports: bool = True) -> int | None:
        """The exit code, or None while running; ``read_reports=False`` when the caller has just read them."""
        if self.returncode is None:
            if read_reports:
                self._spawner.read_reports(0.0)
            if self.returncode is None and self._spawner.popen.poll() is not None and not pid_alive(self.pid):
                self.returncode = -signal.SIGKILL
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() >= deadline:
                raise subprocess.TimeoutExpired([str(self.pid)], timeout or 0.0)
            self._spawner.read_reports(0.02)
        return self.returncode


class _Spawner:
    """The launcher's end of :mod:`usvfleet.fleet.forkserver` (a child of the group, like any other)."""

    def __init__(self, popen: subprocess.Popen[bytes]) -> None:
        self.popen = popen
        self.forked: dict[int, _ForkedProcess] = {}
        self._buf = b""
        self._lock = threading.Lock()
        os.set_blocking(popen.stdout.fileno(), False)

    def read_reports(self, timeout_s: float) -> list[dict]:
        """Read what the spawner reported (waiting up to ``timeout_s`` for something)."""
        with self._lock:
            fd = self.popen.stdout.fileno()
            try:
                ready, _, _ = select.select([fd], [], [], timeout_s)
                data = os.read(fd, 1 << 16) if ready else b""
            except (OSError, ValueError):
                data = b""
            self._buf += data
            *lines, self._buf = self._buf.split(b"\n")
        msgs = []
        for line in lines:
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            if "exited" in msg and msg["exited"] in self.forked:
                self.forked[msg["exited"]].returncode = int(msg["returncode"])
            msgs.append(msg)
        return msgs

    def spawn(self, name: str, module: str, argv: Sequence[str], log_path: Path, env: Mapping[str, str],
              timeout_s: float) -> _ForkedProcess:
        req = {"name": name, "module": module, "argv": list(argv), "log": str(log_path), "env": dict(env)}
        self.popen.stdin.write((json.dumps(req) + "\n").encode())
        self.popen.stdin.flush()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for msg in self.read_reports(0.05):
                if msg.get("spawned") == name:
                    if "error" in msg:
                        raise OSError(f"spawner could not fork {name!r}: {msg['error']}")
                    proc = _ForkedProcess(int(msg["pid"]), self)
                    self.forked[proc.pid] = proc
                    return proc
            if self.popen.poll() is not None:
                raise OSError(f"the spawner exited with {self.popen.returncode} before forking {name!r}")
        raise OSError(f"the spawner did not fork {name!r} within {timeout_s:g} s")


class ProcessGroup:
    """Start, watch and stop the processes of one run.

    Parameters
    ----------
    log_dir : Path
        Folder of the ``<name>.log`` files (created).
    grace_s : float, optional
        Time a child gets between SIGTERM and SIGKILL at shutdown.

    Examples
    --------
    >>> with ProcessGroup(out / "logs", grace_s=3.0) as group:  # doctest: +SKIP
    ...     group.install_signal_handlers()
    ...     group.spawn("router", [sys.executable, "-m", "usvfleet.fleet.router", "--listen", ep])
    ...     while not group.stop_requested and group.first_failure() is None:
    ...         group.wait(timeout_s=0.5)
    """

    def __init__(self, log_dir: Path, grace_s: float = float(D.get("fleet.grace_s"))) -> None:
        if grace_s < 0:
            raise ValueError(f"grace_s must be >= 0, got {grace_s}")
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.grace_s = float(grace_s)
        self._children: dict[str, Child] = {}
        self._exit_order: list[str] = []
        self._lock = threading.Lock()
        self._shutdown_owner: int | None = None
        self._shutting_down = False
        self._shut_down = False
        self._stop_event = threading.Event()
        self._stop_signal: int | None = None
        self._previous_handlers: dict[int, Any] = {}
        self._raise_interrupt = False
        self._spawner: _Spawner | None = None

    # ---------------------------------------------------------------- spawning
    def spawn(
        self,
        name: str,
        argv: Sequence[str],
        env: Mapping[str, str] | None = None,
        cwd: Path | None = None,
        pipes: bool = False,
    ) -> Child:
        """Start a child in its own session and process group.

        Parameters
        ----------
        name : str
            Unique name in the group; the log is ``<log_dir>/<name>.log``.
        argv : sequence of str
            Program and arguments (no shell).
        env : mapping, optional
            Variables added to (or overriding) this process's environment;
            ``PYTHONUNBUFFERED=1``, ``USVFLEET_PARENT_PID`` and
            ``USVFLEET_CHILD_NAME`` are always set.
        cwd : Path, optional
            Working directory.

        Returns
        -------
        Child
            The started child.

        Raises
        ------
        ValueError
            Duplicate or invalid name, empty argv.
        RuntimeError
            The group is shutting down.
        OSError
            The program could not be started.
        """
        if not name or "/" in name or name.startswith("."):
            raise ValueError(f"invalid child name {name!r}")
        if not argv:
            raise ValueError("argv must not be empty")
        if self._shutting_down or self._shut_down:
            raise RuntimeError(f"cannot spawn {name!r}: the process group is shutting down")
        if name in self._children:
            raise ValueError(f"a child named {name!r} already exists")
        full_env = dict(os.environ)
        if env:
            full_env.update(env)
        full_env["PYTHONUNBUFFERED"] = "1"
        full_env[ENV_PARENT_PID] = str(os.getpid())
        full_env[ENV_CHILD_NAME] = name
        log_path = self.log_dir / f"{name}.log"
        with open(log_path, "wb") as log_fh:
            popen = subprocess.Popen(
                list(argv),
                stdin=subprocess.PIPE if pipes else subprocess.DEVNULL,
                stdout=subprocess.PIPE if pipes else log_fh,
                stderr=log_fh,
                env=full_env,
                cwd=cwd,
                start_new_session=True,
                close_fds=True,
            )
        child = Child(name=name, argv=list(argv), popen=popen, log_path=log_path, started_at_s=time.monotonic())
        self._children[name] = child
        log.debug("started %s (pid %d): %s", name, popen.pid, " ".join(argv))
        return child

    def start_spawner(self, env: Mapping[str, str] | None = None, label: str | None = None) -> Child:
        """Start the pre-imported spawner (:mod:`usvfleet.fleet.forkserver`) as the child ``spawner``.

        It begins its imports at once; :meth:`spawn_forked` requests wait
        until they are done. It is stopped after every child it forked.
        ``label`` (e.g. the run's folder) goes on its command line, which its
        forked children share: ``ps`` shows whose processes they are.
        """
        import sys

        child = self.spawn("spawner", [sys.executable, "-m", "usvfleet.fleet.forkserver",
                                       *(["--run-dir", label] if label else [])],
                           env={"OPENBLAS_NUM_THREADS": "1", **(env or {})}, pipes=True)
        self._spawner = _Spawner(child.popen)
        return child

    def spawn_forked(self, name: str, module: str, argv: Sequence[str], env: Mapping[str, str] | None = None,
                     timeout_s: float = 60.0) -> Child:
        """Start ``python -m module argv`` as a fork of the spawner (see :meth:`start_spawner`).

        Same contract as :meth:`spawn` (own session and process group, log in
        ``<log_dir>/<name>.log``, the same environment additions); ``argv`` is
        the module's arguments only.
        """
        if self._spawner is None:
            raise RuntimeError("no spawner: call start_spawner() first")
        if self._shutting_down or self._shut_down:
            raise RuntimeError(f"cannot spawn {name!r}: the process group is shutting down")
        if name in self._children:
            raise ValueError(f"a child named {name!r} already exists")
        full_env = dict(env or {})
        full_env["PYTHONUNBUFFERED"] = "1"
        full_env[ENV_PARENT_PID] = str(os.getpid())
        full_env[ENV_CHILD_NAME] = name
        log_path = self.log_dir / f"{name}.log"
        proc = self._spawner.spawn(name, module, argv, log_path, full_env, timeout_s)
        child = Child(name=name, argv=[module, *argv], popen=proc, log_path=log_path,  # type: ignore[arg-type]
                      started_at_s=time.monotonic())
        self._children[name] = child
        return child

    # ---------------------------------------------------------------- watching
    @property
    def children(self) -> dict[str, Child]:
        """Every child ever spawned, by name."""
        return dict(self._children)

    def __getitem__(self, name: str) -> Child:
        return self._children[name]

    def pids(self) -> list[int]:
        """Process ids of every child ever spawned."""
        return [c.pid for c in self._children.values()]

    def _collect(self) -> list[Child]:
        """Reap exited leaders; return those not reported yet, in exit order."""
        fresh: list[Child] = []
        if self._spawner is not None:
            # the spawner's reports once for all its children, not a select() per child (50 vessels polled
            # every 50 ms made a thousand a second)
            self._spawner.read_reports(0.0)
        for child in self._children.values():
            popen = child.popen
            if popen.returncode is None:
                # a forked child exists only with a spawner, whose reports were just read
                code = popen.poll(read_reports=False) if isinstance(popen, _ForkedProcess) else popen.poll()
                if code is None:
                    continue
            if child.name not in self._exit_order:
                self._exit_order.append(child.name)
                child.exited_during_shutdown = self._shutting_down or self._shut_down
                if child.popen.returncode not in _STOP_CODES or not child.exited_during_shutdown:
                    level = logging.INFO if child.popen.returncode == 0 else logging.WARNING
                    log.log(level, "%s (pid %d) exited with %s", child.name, child.pid, child.popen.returncode)
            if not child._reported:
                child._reported = True
                fresh.append(child)
        return fresh

    def poll(self) -> list[tuple[str, int]]:
        """Children that exited since the previous call.

        Returns
        -------
        list[tuple[str, int]]
            ``(name, returncode)`` in the order the exits were noticed; each
            child is reported once. See :meth:`returncodes` for all of them.
        """
        return [(c.name, int(c.popen.returncode)) for c in self._collect() if c.popen.returncode is not None]

    def returncodes(self) -> dict[str, int | None]:
        """Exit code of every child (None while running)."""
        self._collect()
        return {name: c.popen.returncode for name, c in self._children.items()}

    def running(self) -> list[str]:
        """Names of the children whose leader process has not exited."""
        self._collect()
        return [name for name, c in self._children.items() if c.popen.returncode is None]

    def first_failure(self, ignore: Iterable[str] = ()) -> ChildFailure | None:
        """The first child that failed, in the order exits were noticed.

        A child fails when it exits with a non-zero code before shutdown
        began, or during shutdown with a code other than 0 / SIGTERM / SIGINT
        (a SIGKILL after the grace period counts as a failure to stop).

        Parameters
        ----------
        ignore : iterable of str, optional
            Children whose failure the caller has already dealt with (e.g. a
            viewer that died while the run goes on).

        Returns
        -------
        ChildFailure or None
            Name, exit code and log tail of that child.
        """
        self._collect()
        skip = set(ignore)
        for name in self._exit_order:
            if name in skip:
                continue
            child = self._children[name]
            rc = child.popen.returncode
            assert rc is not None
            if rc == 0:
                continue
            if child.exited_during_shutdown and rc in _STOP_CODES:
                continue
            return ChildFailure(name=name, returncode=rc, log_path=child.log_path, log_tail=child.log_tail())
        return None

    def wait(self, timeout_s: float) -> list[tuple[str, int]]:
        """Wait until a child exits, a stop is requested or ``timeout_s`` passes.

        Parameters
        ----------
        timeout_s : float
            Largest wait, in seconds.

        Returns
        -------
        list[tuple[str, int]]
            What :meth:`poll` reported (possibly empty).
        """
        deadline = time.monotonic() + timeout_s
        while True:
            exited = self.poll()
            if exited or self._stop_event.is_set():
                return exited
            remaining_s = deadline - time.monotonic()
            if remaining_s <= 0:
                return exited
            self._stop_event.wait(min(remaining_s, 0.05))

    # ---------------------------------------------------------------- signals
    @property
    def stop_requested(self) -> bool:
        """True once SIGINT/SIGTERM arrived (see :meth:`install_signal_handlers`)."""
        return self._stop_event.is_set()

    @property
    def stop_signal(self) -> int | None:
        """The signal that requested the stop, if any."""
        return self._stop_signal

    def request_stop(self, signum: int | None = None) -> None:
        """Ask the owner's loop to stop (what the signal handlers do)."""
        if self._stop_signal is None:
            self._stop_signal = signum
        self._stop_event.set()

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        first = not self._stop_event.is_set()
        self.request_stop(signum)
        if self._raise_interrupt and first and not self._shutting_down:
            raise KeyboardInterrupt(f"received {signal.Signals(signum).name}")

    def install_signal_handlers(self, *, raise_interrupt: bool = False) -> None:
        """Turn SIGINT and SIGTERM into a clean stop request.

        The handler sets :attr:`stop_requested` (and wakes :meth:`wait`); with
        ``raise_interrupt`` the first signal also raises KeyboardInterrupt so
        that any loop unwinds into the ``with`` block, whose exit shuts the
        group down. Later signals only set the flag: shutdown is never
        interrupted. The previous handlers come back after :meth:`shutdown`.

        Parameters
        ----------
        raise_interrupt : bool, optional
            Also raise KeyboardInterrupt on the first signal.

        Raises
        ------
        ValueError
            When not called from the main thread.
        """
        self._raise_interrupt = raise_interrupt
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous = signal.signal(signum, self._on_signal)
            self._previous_handlers.setdefault(signum, previous)

    def _restore_signal_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for signum, previous in self._previous_handlers.items():
            with contextlib.suppress(Exception):
                signal.signal(signum, previous if previous is not None else signal.SIG_DFL)
        self._previous_handlers.clear()

    # ---------------------------------------------------------------- stopping
    def _signal_group(self, child: Child, signum: int) -> None:
        if child.group_gone:
            return
        try:
            os.killpg(child.pgid, signum)
        except ProcessLookupError:
            child.group_gone = True
        except PermissionError:  # not ours any more: never touch it
            child.group_gone = True

    def _update_groups(self, children: list[Child]) -> list[Child]:
        """Reap leaders, mark empty groups; return children whose group lives."""
        for child in children:
            child.popen.poll()
        live = live_process_groups()
        alive: list[Child] = []
        for child in children:
            if child.group_gone:
                continue
            exists = _group_exists(child.pgid)
            if exists and live is not None:
                exists = child.pgid in live or child.popen.returncode is None
            if exists:
                alive.append(child)
            else:
                child.group_gone = True
        return alive

    def shutdown(self, keep_last: Iterable[str] = ("spawner", "router")) -> dict[str, int | None]:
        """Stop every child: SIGTERM to its group, grace, SIGKILL, reap.

        Children named in ``keep_last`` are stopped in a second phase, once
        the others are gone (the router stays up while the others publish
        their final figures on the way out).

        Idempotent and safe to call from a ``finally`` block, another thread
        or a signal handler that interrupted a shutdown in progress (the
        nested call returns at once; a concurrent one waits for the first).

        Returns
        -------
        dict[str, int | None]
            Exit code of every child (None only if a leader could not be
            reaped, which needs an unkillable process).
        """
        me = threading.get_ident()
        if self._shutdown_owner == me:
            return {name: c.popen.returncode for name, c in self._children.items()}
        with self._lock:
            if self._shut_down:
                return {name: c.popen.returncode for name, c in self._children.items()}
            self._shutdown_owner = me
            try:
                self._collect()
                self._shutting_down = True
                self._stop_event.set()
                last = list(keep_last)
                self._terminate_all([c for c in self._children.values() if c.name not in last])
                for name in last:  # in order: the spawner reports its children's exits before it goes
                    self._terminate_all([c for c in self._children.values() if c.name == name])
            finally:
                self._shut_down = True
                self._shutting_down = False
                self._shutdown_owner = None
                self._restore_signal_handlers()
        return {name: c.popen.returncode for name, c in self._children.items()}

    def _terminate_all(self, children: list[Child]) -> None:
        pending = self._update_groups(children)
        for child in pending:
            child.cpu_before_stop_s = proc_cpu_s(child.pid)
            child.terminated = True
            self._signal_group(child, signal.SIGTERM)
        deadline = time.monotonic() + self.grace_s
        while pending and time.monotonic() < deadline:
            time.sleep(D.get("fleet.poll_s"))
            pending = self._update_groups(pending)
        for child in pending:
            log.warning("%s (pid %d) did not stop within %.1f s: SIGKILL", child.name, child.pid, self.grace_s)
            child.killed = True
            self._signal_group(child, signal.SIGKILL)
        deadline = time.monotonic() + D.get("fleet.kill_wait_s")
        while pending and time.monotonic() < deadline:
            time.sleep(D.get("fleet.poll_s"))
            pending = self._update_groups(pending)
        for child in children:
            if child.popen.returncode is None:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    child.popen.wait(timeout=max(0.0, deadline - time.monotonic()))
        for child in pending:
            log.error("%s (pid %d): process group still alive after SIGKILL", child.name, child.pid)
        self._collect()

    # ---------------------------------------------------------------- context
    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.shutdown()


# --------------------------------------------------------------------------- child side


def sigterm_as_interrupt() -> None:
    """Make SIGTERM raise KeyboardInterrupt in the main thread.

    A child that calls this at start-up unwinds its ``with`` blocks on SIGTERM
    exactly as on Ctrl-C, so :func:`usvfleet.fleet.transport.open_session` closes the
    Zenoh session and the interpreter exits (an unclosed session with a
    callback subscriber would hang it). Must be called from the main thread.
    """

    def _raise(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt(f"received {signal.Signals(signum).name}")

    signal.signal(signal.SIGTERM, _raise)


def exit_with_parent(signum: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send ``signum`` to this process when its parent dies.

    Linux only (``prctl(PR_SET_PDEATHSIG)``). It protects against a supervisor
    that is SIGKILLed and never runs its shutdown. The signal fires when the
    *thread* that spawned this process exits, so spawn from a long-lived
    thread (the main one). If the supervisor recorded in
    ``USVFLEET_PARENT_PID`` is already gone, the signal is sent at once.

    Parameters
    ----------
    signum : int, optional
        Signal to receive (SIGTERM by default).

    Returns
    -------
    bool
        False where the call is not available.
    """
    libc_name = ctypes.util.find_library("c")
    if libc_name is None:
        return False
    try:
        libc = ctypes.CDLL(libc_name, use_errno=True)
        pr_set_pdeathsig = 1
        if libc.prctl(pr_set_pdeathsig, int(signum), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    # The parent may have died before prctl: then it is gone and we were reparented.
    # (A grandchild inherits the variable; its grandparent is alive, so it is spared.)
    expected = os.environ.get(ENV_PARENT_PID)
    if expected is not None and expected.isdigit():
        if os.getppid() != int(expected) and not pid_alive(int(expected)):
            os.kill(os.getpid(), signum)
    return True


def _wait_for_exit(pid: int, poll_s: float) -> None:
    """Block until process ``pid`` has exited (or is a zombie).

    A pidfd becomes readable when the process terminates, so the waiting thread
    sleeps in the kernel instead of polling ``/proc`` (every fleet process runs
    one such thread: polling cost CPU and GIL hand-offs on the clock's path).
    Where pidfds are missing (old kernels, other systems) it polls every ``poll_s``.
    """
    try:
        fd = os.pidfd_open(pid)
    except (AttributeError, OSError):
        fd = None
    if fd is not None:
        try:
            while pid_alive(pid):
                select.select([fd], [], [], None)
            return
        except OSError:
            pass
        finally:
            os.close(fd)
    while pid_alive(pid):
        time.sleep(poll_s)


def watch_parent(signum: int = signal.SIGTERM, *, exit_after_s: float | None = None,
                 poll_s: float | None = None) -> bool:
    """Make this process stop by itself when the supervisor that started it dies, by any signal.

    Two independent mechanisms, because each has a gap: ``prctl(PR_SET_PDEATHSIG)``
    (:func:`exit_with_parent`; fires when the spawning *thread* exits) and a
    daemon thread that watches the parent pid recorded in ``USVFLEET_PARENT_PID``
    (catches a reparenting the kernel did not signal). When the parent is gone
    the thread sends ``signum`` to this process (its handler runs the normal,
    data-saving shutdown) and, if the process is still there ``exit_after_s``
    later, ends it with ``os._exit(1)`` so that no orphan outlives its launcher
    by more than about two seconds.

    Parameters
    ----------
    signum : int, optional
        Signal sent to this process when the parent dies (SIGTERM).
    exit_after_s : float, optional
        Grace between that signal and the hard exit, in seconds; default ``fleet.orphan_exit_s``.
    poll_s : float, optional
        Parent-pid polling period, in seconds; default ``fleet.parent_poll_s``.

    Returns
    -------
    bool
        False when no parent pid was recorded (a process started by hand): nothing is watched.
    """
    expected = os.environ.get(ENV_PARENT_PID)
    if expected is None or not expected.isdigit():
        return False
    parent = int(expected)
    exit_with_parent(signum)
    grace_s = D.get("fleet.orphan_exit_s") if exit_after_s is None else exit_after_s
    period_s = D.get("fleet.parent_poll_s") if poll_s is None else poll_s

    def _watch() -> None:
        # the launcher's pid, not getppid(): a child forked from the spawner has the spawner as parent
        _wait_for_exit(parent, period_s)
        with contextlib.suppress(OSError):
            os.kill(os.getpid(), signum)
        time.sleep(grace_s)
        with contextlib.suppress(Exception):
            os.write(2, f"parent {parent} gone: no clean stop within {grace_s:g} s, exiting\n".encode())
        os._exit(1)

    threading.Thread(target=_watch, name="parent-watch", daemon=True).start()
    return True
