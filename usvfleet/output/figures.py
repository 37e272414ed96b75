"""Figures in the spirit of the paper's Figs. 4-7, from a run's ``timeseries.npz``."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from usvfleet.config.scenario import Scenario, resolve  # noqa: E402
from usvfleet.viz import palette as P  # noqa: E402  (the one palette: map, plots and figures agree)


def _color(i: int) -> tuple[float, ...]:
    return P.mpl(P.vessel_color(i))


def _heading_marker(psi_rad: float):
    """A triangle marker pointing along heading ``psi_rad`` (matplotlib's "^" points up: pi/2)."""
    return (3, 0, np.degrees(psi_rad) - 90.0)


def write_figures(out_dir: Path, ts: dict[str, np.ndarray], desired_distance_m: dict[str, float] | None = None,
                  title: str = "", current: tuple[float, float, float] | None = None) -> list[Path]:
    """Write ``fig4_formation.png`` … ``fig7_triggers.png`` into ``out_dir``; return their paths.

    ``current`` = (speed m/s, direction rad, variation m/s) of the ocean current
    draws its direction as an arrow in Fig. 4 (None or a zero current: none).
    """
    out_dir = Path(out_dir)
    t = ts["t"]
    pos = ts["positions"]
    lead = ts["leader"]
    err = ts["errors"]
    ids = [int(i) for i in ts["vessel_ids"]]
    edges = [tuple(int(v) for v in e) for e in ts["edges"]]
    dist = ts["neighbor_distances"]
    paths = []

    # Fig. 4: trajectories and formation snapshots
    fig, ax = plt.subplots(figsize=(10, 5.5))
    ax.plot(lead[:, 0], lead[:, 1], "k--", lw=1, label="leader path")
    for n, i in enumerate(ids):
        ax.plot(pos[:, n, 0], pos[:, n, 1], color=_color(i), lw=1.2, label=f"USV {i}")
        ax.plot(pos[0, n, 0], pos[0, n, 1], "o", color=_color(i), ms=4)
    snaps = np.linspace(0, len(t) - 1, 6).astype(int)[1:]
    psi = ts.get("headings")
    for k in snaps:
        for i, j in edges:
            ax.plot(pos[k, [i - 1, j - 1], 0], pos[k, [i - 1, j - 1], 1], color=P.mpl(P.LINK_STATE_COLORS["delivering"]),
                    lw=0.8, zorder=2)
        # the leader first (a hollow star) so that a vessel on the leader's own slot stays visible above it
        ax.plot(lead[k, 0], lead[k, 1], "*", ms=13, mfc="none", mec="k", mew=1.0, zorder=3)
        for n, i in enumerate(ids):
            marker = _heading_marker(float(psi[k, n])) if psi is not None else "^"
            ax.plot(pos[k, n, 0], pos[k, n, 1], marker=marker, color=_color(i), ms=7, mec="k", mew=0.5,
                    ls="none", zorder=4)
        ax.annotate(f"{t[k]:.0f} s", (lead[k, 0], lead[k, 1]), textcoords="offset points", xytext=(4, 6), fontsize=8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"Formation pattern {title}".strip())
    if current is not None and (current[0] or current[2]):
        speed, direction, variation = current
        tip = (0.80, 0.93)  # top right, left of the legend: the paths run low on the right
        tail = (tip[0] - 0.07 * np.cos(direction), tip[1] - 0.07 * np.sin(direction) * 10 / 5.5)
        text = f"current {speed:g} m/s" + (f" ± {variation:g}" if variation else "")
        ax.annotate("", xy=tip, xytext=tail, xycoords="axes fraction",
                    arrowprops={"arrowstyle": "-|>", "color": P.mpl(P.CURRENT), "lw": 2.0})
        ax.text(tip[0] - 0.035, tip[1] - 0.07, text, transform=ax.transAxes, fontsize=8, ha="center",
                color="k")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out_dir / "fig4_formation.png"))

    # Fig. 5: formation tracking errors eta_i - eta_id - eta0
    fig, axs = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for n, i in enumerate(ids):
        axs[0].plot(t, err[:, n, 0], color=_color(i), lw=1, label=f"USV {i}")
        axs[1].plot(t, err[:, n, 1], color=_color(i), lw=1)
        axs[2].plot(t, np.linalg.norm(err[:, n], axis=-1), color=_color(i), lw=1)
    axs[0].set_ylabel("x error (m)")
    axs[1].set_ylabel("y error (m)")
    axs[2].set_ylabel("|error| (m)")
    axs[2].set_yscale("log")
    axs[2].axhline(0.5, color=P.mpl(P.REFERENCE), ls=":", lw=1.0, label="0.5 m bound")
    axs[2].legend(fontsize=8, loc="upper right")
    axs[2].set_xlabel("t (s)")
    axs[0].legend(fontsize=8, ncol=5)
    for a in axs:
        a.grid(alpha=0.3)
    axs[0].set_title("Formation tracking errors")
    paths.append(_save(fig, out_dir / "fig5_errors.png"))

    # Fig. 6: neighbour distances
    fig, ax = plt.subplots(figsize=(9, 4))
    labelled: set[float] = set()
    for e, (i, j) in enumerate(edges):
        ax.plot(t, dist[:, e], lw=1, color=P.mpl(P.edge_color(e)), label=f"{i}-{j}")
        d = (desired_distance_m or {}).get(f"{i}-{j}")
        if d is not None:
            key = round(d, 6)
            ax.axhline(d, color=P.mpl(P.REFERENCE), ls=":", lw=1.0,
                       label=None if key in labelled else f"desired {d:.2f} m")
            labelled.add(key)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance (m)")
    ax.set_title("Distances between neighbours")
    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(labels)), key=lambda k: labels[k].startswith("desired"))  # the reference last
    ax.legend([handles[k] for k in order], [labels[k] for k in order], fontsize=8, ncol=len(edges) + 1)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out_dir / "fig6_distances.png"))

    # Fig. 7: trigger instants and inter-event times
    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for n, i in enumerate(ids):
        tt = ts.get(f"trigger_times_{i}", np.array([]))
        axs[0].vlines(tt, i - 0.35, i + 0.35, color=_color(i), lw=0.8)
        if len(tt) > 1:
            axs[1].plot(tt[1:], np.diff(tt), ".", color=_color(i), ms=3, label=f"USV {i} ({len(tt)})")
    axs[0].set_yticks(ids)
    axs[0].set_ylabel("USV")
    axs[0].set_title("Triggering instants")
    axs[1].set_yscale("log")
    axs[1].set_ylabel("inter-event time (s)")
    axs[1].set_xlabel("t (s)")
    axs[1].legend(fontsize=8, ncol=5)
    for a in axs:
        a.grid(alpha=0.3)
    paths.append(_save(fig, out_dir / "fig7_triggers.png"))
    return paths


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def load_timeseries(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def write_run_figures(out: Path, sc: Scenario) -> None:
    """The four PNG figures of a finished run in ``out`` (from its ``timeseries.npz``)."""
    fp = resolve(sc)
    desired = {}
    for vp in fp.vessels:
        for j, oj in zip(vp.neighbours, vp.neighbour_offsets_m):
            if vp.id < j:
                desired[f"{vp.id}-{j}"] = ((vp.offset_m[0] - oj[0]) ** 2 + (vp.offset_m[1] - oj[1]) ** 2) ** 0.5
    c = sc.environment.current
    write_figures(out, load_timeseries(out / "timeseries.npz"), desired, title=f"({sc.name})",
                  current=(c.speed_mps, c.direction_rad, c.variation_mps))
