"""A pre-imported spawner: the fleet's processes are forked from one process that imported everything once.

``python -m usvfleet.fleet.forkserver [--run-dir DIR]`` (started by
:meth:`usvfleet.fleet.supervisor.ProcessGroup.start_spawner`; ``--run-dir`` is only a label that
its children's command line shares)

Every fleet process needs numpy, scipy, zenoh and pydantic (several seconds of
imports each on a loaded 2-core machine, paid once per process when each one
is started by ``exec``). The spawner imports them once, then forks one child
per request: the child starts its own session and process group, sends its
output to its log, takes its environment additions and calls its module's ``main(argv)``. Zenoh is only imported before the fork, never opened (its
runtime threads start with the first session, in the child); BLAS runs one
thread (``OPENBLAS_NUM_THREADS=1``), so the spawner has no other thread when it
forks.

Protocol (JSON lines): requests on stdin ``{"name", "module", "argv", "log",
"env"}``; on stdout ``{"spawned": name, "pid": pid}`` (or ``{"spawned": name,
"error": text}``) and, when a child ends, ``{"exited": pid, "returncode": rc}``
(negative: killed by that signal, as ``subprocess``). It exits when stdin
closes, after its children, or on SIGTERM (leaving the children to their
supervisor, which signals their process groups).
"""

from __future__ import annotations

import gc
import importlib
import json
import os
import selectors
import signal
import sys
import time
import traceback

#: Modules imported before any fork (what every fleet process needs).
PRELOAD = (
    "numpy", "scipy.special", "scipy.linalg", "zenoh", "pydantic",
    "usvfleet.config.builder", "usvfleet.fleet.node", "usvfleet.fleet.nodes.plant",
    "usvfleet.fleet.nodes.link", "usvfleet.fleet.nodes.vessel", "usvfleet.output.record",
    "usvfleet.output.fatelog",
)


def _run_child(req: dict) -> None:
    """In the forked child: become a session leader, redirect output, run the module; never returns."""
    code = 1
    try:
        os.setsid()
        fd = os.open(req["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        os.close(null)
        for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGCHLD, signal.SIGPIPE):
            signal.signal(sig, signal.SIG_DFL)
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)  # as the interpreter sets it at start-up
        os.environ.update(req.get("env") or {})
        sys.argv = [req["module"], *req["argv"]]
        try:
            # every fleet module has main(argv) -> exit code (its __main__ block runs run_main(main))
            code = importlib.import_module(req["module"]).main(req["argv"])
            code = 0 if code is None else int(code)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except KeyboardInterrupt:
            code = 128 + signal.SIGINT
        except BaseException:  # noqa: BLE001 - report any crash in the log, exit 1
            traceback.print_exc()
            code = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _returncode(status: int) -> int:
    return -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)


def main() -> int:
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    if os.environ.get("USVFLEET_PARENT_PID"):
        from usvfleet.fleet.supervisor import exit_with_parent

        exit_with_parent(signal.SIGTERM)
    for name in PRELOAD:
        __import__(name)
    # the imports' objects out of the collector's view (fleet.gc_freeze): no child's collection walks them
    # (nor writes to their pages, which each child would then copy)
    from usvfleet.config import defaults

    if defaults.get("fleet.gc_freeze"):
        gc.freeze()
    out = sys.stdout
    children: set[int] = set()
    sel = selectors.DefaultSelector()
    sel.register(sys.stdin, selectors.EVENT_READ)
    stdin_open = True

    def report(msg: dict) -> None:
        out.write(json.dumps(msg) + "\n")
        out.flush()

    stop_deadline = None
    pending = b""
    while stdin_open or children:
        if stop:
            if stop_deadline is None:  # our supervisor is gone or asks us to stop: the children too
                stop_deadline = time.monotonic() + 2.0  # below the supervisor's grace
                for pid in children:
                    try:
                        os.killpg(pid, signal.SIGTERM)
                    except OSError:
                        pass
            elif time.monotonic() > stop_deadline:
                break
            if stdin_open:
                sel.unregister(sys.stdin)
                stdin_open = False
        if not stdin_open:
            time.sleep(0.02)
        requests = []
        if stdin_open and sel.select(timeout=0.02):
            data = os.read(0, 1 << 16)  # raw reads: a buffered readline would hide queued lines from select
            if not data:
                stdin_open = False
                sel.unregister(sys.stdin)
            pending += data
            *lines, pending = pending.split(b"\n")
            requests = [json.loads(line) for line in lines if line.strip()]
        for req in requests:
            out.flush()
            sys.stderr.flush()
            try:
                pid = os.fork()
            except OSError as err:
                report({"spawned": req["name"], "error": str(err)})
                continue
            if pid == 0:
                _run_child(req)
            children.add(pid)
            report({"spawned": req["name"], "pid": pid})
        while children:  # reap what ended (no SIGCHLD handler: a single-threaded loop, no races)
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                children.clear()
                break
            if pid == 0:
                break
            children.discard(pid)
            report({"exited": pid, "returncode": _returncode(status)})
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # skip the interpreter's teardown of everything preloaded (shutdown time)
