"""A run's output folder: never overwritten unless asked, never mixed with an older run.

A folder *holds a run* when it contains any of :data:`RUN_PRODUCTS` (what
``usvfleet run`` or ``simulate`` write). Such a folder is refused unless the
caller asks for one of two explicit policies:

* ``move``: the old run is renamed to ``<folder>.old-<UTC time>`` (nothing is
  lost) and a fresh, empty folder takes its place;
* ``clear``: every run product (files and the ``logs/`` and ``access/``
  folders) is deleted first, so nothing of the old run can be mistaken for
  the new one (used by the sweep, which owns its row folders).
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from usvfleet.errors import InvalidInputError

__all__ = ["EXISTING_POLICIES", "RUN_PRODUCTS", "RunDirError", "holds_run", "prepare_run_dir"]

#: Files and folders that make a folder a run folder.
RUN_PRODUCTS = (
    "summary.json", "run.json", "plant.json", "timeseries.npz", "timeseries.part.npz", "timeseries.rows", "radio.csv",
    "recording.rrd", "logs", "access", "checkpoints",
    "fig4_formation.png", "fig5_errors.png", "fig6_distances.png", "fig7_triggers.png",
)
#: What to do with a folder that already holds a run.
EXISTING_POLICIES = ("refuse", "move", "clear")


class RunDirError(InvalidInputError):
    """The output folder already holds a run and no policy for it was given."""


def holds_run(folder: Path) -> bool:
    """Whether ``folder`` contains anything a run writes (see :data:`RUN_PRODUCTS`)."""
    folder = Path(folder)
    return folder.is_dir() and any((folder / name).exists() for name in RUN_PRODUCTS)


def prepare_run_dir(folder: Path, existing: str = "refuse") -> Path | None:
    """Make ``folder`` an empty place for a new run.

    Parameters
    ----------
    folder : Path
        The output folder.
    existing : {"refuse", "move", "clear"}
        Policy for a folder that already holds a run.

    Returns
    -------
    Path or None
        Where the old run was moved (``move``), else None.

    Raises
    ------
    RunDirError
        ``folder`` holds a run and ``existing`` is ``refuse``; or ``folder``
        is a file.
    ValueError
        Unknown policy.
    """
    if existing not in EXISTING_POLICIES:
        raise ValueError(f"existing: expected one of {EXISTING_POLICIES}, got {existing!r}")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise RunDirError(f"--out: {folder} is a file, not a folder")
    moved: Path | None = None
    if holds_run(folder):
        if existing == "refuse":
            raise RunDirError(f"--out: {folder} already holds a run (use --force to move it aside, "
                              "or choose another folder)")
        if existing == "move":
            stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
            moved = folder.with_name(f"{folder.name}.old-{stamp}")
            n = 1
            while moved.exists():
                n += 1
                moved = folder.with_name(f"{folder.name}.old-{stamp}-{n}")
            folder.rename(moved)
        else:
            for name in RUN_PRODUCTS:
                p = folder / name
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p)
                elif p.exists() or p.is_symlink():
                    p.unlink()
    folder.mkdir(parents=True, exist_ok=True)
    return moved
