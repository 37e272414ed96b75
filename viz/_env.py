"""Process environment helpers shared by the viz modules.

Everything here is about the machine, not about Rerun data: whether a display
exists, where the real ``rerun`` binary lives, which environment keeps Rerun's
usage analytics off, and how to pick a free loopback port.

Notes
-----
Rerun 0.41 has no ``RERUN_ANALYTICS`` switch. Its analytics pipeline
(``re_analytics``) is disabled when the environment variable ``CI`` is set (to
any value), unless ``FORCE_RERUN_ANALYTICS`` is truthy; the other way is the
persistent per-user ``rerun analytics disable``. The logging SDK itself does not
collect analytics (checked with 0.41.0: logging to files and serving gRPC writes
no analytics files); only the ``rerun`` binary (viewer and CLI tools) does. So
every ``rerun`` process this package starts gets :func:`rerun_env`.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path

LOOPBACK = "127.0.0.1"
"""The only address this package binds or serves on."""


def display_available(env: Mapping[str, str] | None = None) -> bool:
    """Tell whether a graphical display is available to a native viewer.

    Parameters
    ----------
    env : Mapping[str, str] or None
        Environment to inspect; ``os.environ`` when None.

    Returns
    -------
    bool
        True on macOS and Windows, and on other systems when ``DISPLAY`` or
        ``WAYLAND_DISPLAY`` is set and non-empty.
    """
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        return True
    e = os.environ if env is None else env
    return bool(e.get("DISPLAY") or e.get("WAYLAND_DISPLAY"))


def no_display_reason() -> str:
    """Explain, in one sentence, why no native viewer can be started.

    Returns
    -------
    str
        A human-readable reason, naming the variables that were checked.
    """
    return (
        "no display is available (neither DISPLAY nor WAYLAND_DISPLAY is set), "
        "so a local Rerun viewer cannot open a window"
    )


def rerun_env(base: Mapping[str, str] | None = None, *, viewer: bool = False) -> dict[str, str]:
    """Return an environment for ``rerun`` child processes with analytics off.

    Parameters
    ----------
    base : Mapping[str, str] or None
        Environment to start from; ``os.environ`` when None.
    viewer : bool
        The child is a viewer started by this package: also set
        ``RERUN_APP_ONLY=true`` (skips the first-run analytics opt-in, as the
        SDK's own spawn does). Never set it for Python children: with it,
        ``import rerun`` fails in 0.41.

    Returns
    -------
    dict[str, str]
        A copy of ``base`` with ``CI`` set (kept if already set) and
        ``FORCE_RERUN_ANALYTICS`` removed.
    """
    env = dict(os.environ if base is None else base)
    env.setdefault("CI", "true")
    env.pop("FORCE_RERUN_ANALYTICS", None)
    if viewer:
        env["RERUN_APP_ONLY"] = "true"
    else:
        env.pop("RERUN_APP_ONLY", None)
    return env


def disable_sdk_analytics() -> None:
    """Make sure the current process cannot opt in to Rerun analytics.

    Removes ``FORCE_RERUN_ANALYTICS`` from the process environment. ``CI`` is not
    set here on purpose: it changes the behaviour of unrelated tools, and the
    logging SDK collects nothing anyway (see the module notes).
    """
    os.environ.pop("FORCE_RERUN_ANALYTICS", None)


def rerun_binary() -> Path:
    """Locate the real Rerun binary shipped by the ``rerun_cli`` package.

    Returns
    -------
    pathlib.Path
        Path of the native executable (not the Python ``rerun`` wrapper, which
        runs the binary as a child and orphans it when killed).

    Raises
    ------
    FileNotFoundError
        If the binary is missing from the installation.
    """
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return Path(override)
    import rerun_cli

    base = Path(rerun_cli.__file__).resolve().parent
    candidates = [base / "rerun", base / "rerun.exe", base / "Rerun.app" / "Contents" / "MacOS" / "Rerun"]
    for c in candidates:
        if c.exists():
            return c
    raise FileNotFoundError(f"the Rerun binary was not found in {base}; reinstall rerun-sdk")


def free_loopback_port() -> int:
    """Return a TCP port that is free on the loopback interface right now.

    Returns
    -------
    int
        A port number chosen by the operating system.
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((LOOPBACK, 0))
        return int(s.getsockname()[1])


def wait_for_port(host: str, port: int, timeout_s: float, alive: Callable[[], bool] | None = None) -> bool:
    """Wait until a TCP port accepts connections.

    Parameters
    ----------
    host : str
        Host to connect to.
    port : int
        Port to connect to.
    timeout_s : float
        Give up after this many seconds.
    alive : callable, optional
        Give up as soon as this returns False (e.g. the server process died).

    Returns
    -------
    bool
        True when a connection succeeded within the timeout.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if alive is not None and not alive():
            return False
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return True
        except OSError:
            time.sleep(0.05)
    return False
