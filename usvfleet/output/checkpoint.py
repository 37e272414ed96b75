"""Checkpoints: what a fleet process writes during a run so that a ``kill -9`` loses at most a second.

* :class:`Periodic` says when a checkpoint is due (every ``fleet.checkpoint_s`` of wall time);
  the plant then rewrites ``timeseries.npz`` atomically with the rows so far, the link
  emulator appends the decided fates to ``radio.csv`` (:class:`usvfleet.output.fatelog.FateLogWriter`)
  and the viz process flushes its recording.
* :func:`repair_recording` turns a recording cut off by a killed viz process (no footer:
  ``rerun rrd verify`` rejects it) into a valid one with the same chunks (``rerun rrd merge``).
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

from usvfleet.config import defaults as D
from usvfleet.viz._env import rerun_binary, rerun_env

__all__ = ["Periodic", "repair_recording"]


class Periodic:
    """True once per period of wall time.

    Parameters
    ----------
    period_s : float, optional
        Period in seconds of wall time; default ``fleet.checkpoint_s``.
    """

    def __init__(self, period_s: float | None = None) -> None:
        self.period_s = D.get("fleet.checkpoint_s") if period_s is None else float(period_s)
        self._next = time.monotonic() + self.period_s

    def due(self) -> bool:
        """Whether a period has passed since the last time this returned True."""
        now = time.monotonic()
        if now < self._next:
            return False
        self._next = now + self.period_s
        return True


def repair_recording(path: Path, timeout_s: float = 60.0) -> bool:
    """Make a recording that lost its writer readable by ``rerun rrd verify``.

    Parameters
    ----------
    path : Path
        The ``.rrd`` file.
    timeout_s : float, optional
        Largest time for each Rerun tool call, in seconds.

    Returns
    -------
    bool
        True if the file was rewritten (it was cut off and is valid now);
        False if it was valid already or is missing.

    Raises
    ------
    RuntimeError
        If the file cannot be repaired (the original is kept).
    """
    # imported here: the reader pulls in the Rerun SDK (0.5 s), which no fleet process but the viz needs
    from usvfleet.viz.reader import verify_recording

    path = Path(path)
    if not path.exists():
        return False
    try:
        verify_recording(path, timeout_s=timeout_s)
        return False
    except RuntimeError:
        pass
    tmp = path.with_name(f".{path.stem}.repair.{os.getpid()}.rrd")
    res = subprocess.run(  # noqa: S603 - fixed argv, no shell
        [str(rerun_binary()), "rrd", "merge", str(path), "-o", str(tmp)],
        env=rerun_env(), stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=timeout_s, check=False,
    )
    if res.returncode != 0 or not tmp.exists():
        tmp.unlink(missing_ok=True)
        raise RuntimeError(f"cannot repair {path}: {res.stderr.strip()[-500:]}")
    verify_recording(tmp, timeout_s=timeout_s)
    os.replace(tmp, path)
    return True
