"""Live view and recording for ``usvfleet simulate`` (the in-process runtime)."""

from __future__ import annotations

import argparse
from pathlib import Path

from usvfleet.config.scenario import Scenario
from usvfleet.output.runviz import RunViz
from usvfleet.viz.cli import ViewerOptions
from usvfleet.viz.linkstats import LinkSnapshot


class InprocViz:
    """Observer hooks of :func:`usvfleet.inproc.simulate` that log to Rerun."""

    def __init__(self, viz: RunViz) -> None:
        self.viz = viz

    @classmethod
    def from_args(cls, args: argparse.Namespace, sc: Scenario, out: Path) -> "InprocViz | None":
        options = ViewerOptions.from_args(args, default_rrd=Path(out) / "recording.rrd")
        if not options.enabled:
            return None
        Path(out).mkdir(parents=True, exist_ok=True)
        return cls(RunViz(sc, options, run_name=Path(out).name))

    def on_step(self, k: int, t: float, plant, links) -> None:
        v = self.viz
        if v.state_due(t):
            v.state(k, t, plant.positions(), plant.psi, plant.leader_position(), links.link_state())
        if v.link_stats_due(t):  # the counters the plots take, as the fleet's link emulator sends them
            v.link_stats(t, LinkSnapshot.from_rows(t, links.counter_rows(), list(links.link_state().values())), step=k)

    def on_trigger(self, k: int, t: float, vid: int, index) -> None:
        self.viz.trigger(t, vid, index, step=k)

    def on_event(self, t: float, text: str) -> None:
        self.viz.event(t, text, "WARN")

    def close(self) -> None:
        self.viz.close()
