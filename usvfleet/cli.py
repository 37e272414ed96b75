"""Command line: ``usvfleet scenario|simulate|run|view|sweep|net``.

Exit codes: 0 success, 1 run failure (e.g. a crashed process), 2 invalid input
(scenario, grid or arguments; reported before any process starts), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path

# an invalid USVFLEET_DEFAULTS is reported once, by main (exit code 2), not also as an import warning
warnings.filterwarnings("ignore", message="^USVFLEET_DEFAULTS")
from usvfleet.config import defaults as D  # noqa: E402
from usvfleet.config import scenario as S
from usvfleet.errors import EXIT_INTERRUPTED, EXIT_INVALID, InvalidInputError
from usvfleet.output.console import default_out, print_summary
from usvfleet.output.figures import write_run_figures


def _add_run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="paper", help="built-in name or TOML file (default: paper)")
    p.add_argument("--duration", type=float, help="simulated duration (s)")
    p.add_argument("--dt", type=float, help="control/integration step (s)")
    p.add_argument("--seed", type=int, help="seed of every random draw")
    p.add_argument("--out", type=Path, help="output folder (default runs/<scenario>-<runtime>-<time>)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


def _add_viewer_args(p: argparse.ArgumentParser) -> None:
    try:
        from usvfleet.viz.cli import add_viewer_args
    except ImportError:  # viewer library not installed: the runs still work headless
        return
    add_viewer_args(p)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="usvfleet", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)

    sp = sub.add_parser("scenario", help="show, validate or describe scenarios")
    ssub = sp.add_subparsers(dest="action", required=True)
    p = ssub.add_parser("show", help="print a scenario as TOML")
    p.add_argument("name", nargs="?", default="paper")
    p = ssub.add_parser("validate", help="check a scenario file (exit 2 if invalid)")
    p.add_argument("file")
    ssub.add_parser("schema", help="print the JSON Schema of scenario files")
    ssub.add_parser("list", help="list built-in scenarios")
    p = ssub.add_parser("generate", help="print a generated formation of N vessels as TOML")
    p.add_argument("--kind", choices=["line", "grid"], default="line")
    p.add_argument("--n", type=int, required=True, help="number of vessels")
    p.add_argument("--seed", type=int, default=0)

    p = sub.add_parser("simulate", help="whole fleet in one process, ideal or emulated links")
    _add_run_args(p)
    _add_viewer_args(p)

    p = sub.add_parser("run", help="fleet runtime: every vessel its own OS process over Zenoh")
    _add_run_args(p)
    p.add_argument("--clock", choices=["lockstep", "paced"], default="lockstep")
    p.add_argument("--speed", type=float, default=1.0, help="paced mode: sim seconds per wall second")
    p.add_argument("--router", help="join an existing Zenoh router (tcp/HOST:PORT) instead of starting one")
    p.add_argument("--allow-remote", action="store_true", help="allow a --router that is not on loopback (multi-host)")
    p.add_argument("--quiet", action="store_true", help="no live progress line")
    p.add_argument("--only", help="comma-separated roles to start here: plant,link,leader,vessels,viz or vessel-I "
                                  "(several hosts; default: all)")
    p.add_argument("--run-id", help="run identifier shared by the launchers of one run on several hosts")
    p.add_argument("--fetch-scenario", action="store_true",
                   help="take the scenario from the launcher that runs the plant of --run-id (several hosts)")
    p.add_argument("--access", type=Path, help="with --router: the run's access folder (usvfleet access init); "
                                               "without --router every run makes its own in DIR/access")
    p.add_argument("--no-access-control", action="store_true",
                   help="with --router: the router is open (peering routers on a trusted network), no --access")
    p.add_argument("--force", action="store_true", help="--out holds a run: move it aside to OUT.old-<time> first")
    p.add_argument("--on-vessel-loss", choices=["fail", "continue"],
                   help="a vessel killed by [faults] fails the run (default) or the run goes on without it")
    _add_viewer_args(p)

    p = sub.add_parser("access", help="access control of fleet runs on several hosts")
    asub = p.add_subparsers(dest="access_cmd", required=True)
    q = asub.add_parser("init", help="generate a run's credentials and ACL (owner-only files) for a shared router")
    q.add_argument("--scenario", default="paper", help="built-in name or TOML file (its number of vessels)")
    q.add_argument("--run-id", required=True, help="the run identifier every launcher of the run is given")
    q.add_argument("--out", type=Path, required=True, help="access folder to create (mode 0700)")

    p = sub.add_parser("view", help="open a finished run's recording in the viewer")
    p.add_argument("run_dir", type=Path)

    p = sub.add_parser("sweep", help="network-stress experiments over a grid")
    p.add_argument("grid", nargs="?", type=Path, help="grid TOML file")
    p.add_argument("--builtin", help="built-in experiment (paper-stress, scale)")
    p.add_argument("--runtime", choices=["inproc", "fleet"], default="inproc")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", type=Path)
    p.add_argument("--resume", action="store_true", help="skip runs already finished in --out")
    p.add_argument("--cluster", help="run on Dask: tcp://HOST:PORT of a scheduler, or local:N local workers "
                                     "(default: a local process pool of --jobs)")

    p = sub.add_parser("net", help="change the links of a running fleet (effective at the next step)")
    nsub = p.add_subparsers(dest="action", required=True)
    for action, text in (("set", "set link parameters, e.g. --link 1-2 loss=0.3 delay_s=0.1"),
                         ("down", "cut links"), ("up", "restore links")):
        q = nsub.add_parser(action, help=text)
        q.add_argument("--run", type=Path, required=True, help="output folder of the running fleet")
        q.add_argument("--link", default="all", help="SRC-DST (0 is the leader) or 'all'")
        q.add_argument("--symmetric", action="store_true", help="also the reverse direction")
        if action == "set":
            q.add_argument("params", nargs="+", help="KEY=VALUE (values as JSON; fields of netem.LinkParams)")
    q = nsub.add_parser("partition", help="partition the fleet into groups, e.g. 0,1,2 3,4,5")
    q.add_argument("--run", type=Path, required=True)
    q.add_argument("groups", nargs="+")
    q = nsub.add_parser("heal", help="remove a partition")
    q.add_argument("--run", type=Path, required=True)
    return ap


def main(argv: list[str] | None = None) -> int:
    try:
        D.check_environment()  # a bad USVFLEET_DEFAULTS: exit 2 before anything starts
    except InvalidInputError as err:
        print(f"usvfleet: {err}", file=sys.stderr)
        return EXIT_INVALID
    args = build_parser().parse_args(argv)
    try:
        check_number_args(args)
        if args.cmd == "scenario":
            return _cmd_scenario(args)
        if args.cmd == "simulate":
            return _cmd_simulate(args)
        if args.cmd == "run":
            from usvfleet.fleet.launcher import cmd_run

            return cmd_run(args)
        if args.cmd == "access":
            from usvfleet.fleet.access import generate_access
            from usvfleet.fleet.transport import Keys

            try:
                Keys(args.run_id)
            except ValueError as err:
                print(f"usvfleet: --run-id: {err}", file=sys.stderr)
                return EXIT_INVALID
            sc = S.load(args.scenario)
            generate_access(args.out, args.run_id, S.resolve(sc).n)
            print(f"access folder written to {args.out} (copy it with its modes, e.g. scp -p -r, to every host)")
            return 0
        if args.cmd == "view":
            from usvfleet.viz.view import view_run

            return view_run(args.run_dir)
        if args.cmd == "sweep":
            from usvfleet.experiments.sweep import cmd_sweep

            return cmd_sweep(args)
        if args.cmd == "net":
            from usvfleet.fleet.netctl import cmd_net

            return cmd_net(args)
    except S.ScenarioError as err:
        for line in str(err).splitlines():  # one line per problem, each naming its field
            print(f"usvfleet: invalid scenario: {line}", file=sys.stderr)
        return EXIT_INVALID
    except InvalidInputError as err:
        for line in str(err).splitlines():
            print(f"usvfleet: {line}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        print("usvfleet: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_INVALID


def check_number_args(args: argparse.Namespace) -> None:
    """Refuse NaN, inf and out-of-range numbers given on the command line (before anything starts).

    ``--duration`` and ``--dt`` are checked again with the scenario (bounds and
    ``dt <= duration``); this catches what argparse's ``float`` lets through.
    """
    finite = {"duration": "--duration (duration_s)", "dt": "--dt (dt_s)", "speed": "--speed"}
    for attr, flag in finite.items():
        value = getattr(args, attr, None)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise InvalidInputError(f"{flag}: must be a finite number > 0, got {value!r}")
    seed = getattr(args, "seed", None)
    if seed is not None and seed < 0:
        raise InvalidInputError(f"--seed: must be >= 0, got {seed}")
    if args.cmd == "sweep" and args.jobs is not None and args.jobs < 1:
        raise InvalidInputError(f"--jobs: must be >= 1, got {args.jobs}")
    if args.cmd == "scenario" and args.action == "generate":
        limit = D.get("limits.max_vessels")
        if not 1 <= args.n <= limit:
            raise InvalidInputError(f"--n: must be in 1..{limit} (limits.max_vessels), got {args.n}")


def _cmd_scenario(args: argparse.Namespace) -> int:
    if args.action == "show":
        sys.stdout.write(S.load(args.name).to_toml())
    elif args.action == "validate":
        sc = S.load(args.file)
        fp = S.resolve(sc)
        print(f"{args.file}: valid scenario {sc.name!r}: {fp.n} vessels, gamma={fp.gamma:.6g}, "
              f"Gamma_inf={fp.gamma_inf:.6g}, G0={fp.g0_m:.6g} m, M={fp.m_bound:g}")
    elif args.action == "schema":
        print(json.dumps(S.json_schema(), indent=2))
    elif args.action == "list":
        print("\n".join(S.builtin_names()))
    elif args.action == "generate":
        from usvfleet.config.formations import generate

        sys.stdout.write(generate(args.kind, args.n, seed=args.seed).to_toml())
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from usvfleet.inproc import simulate

    sc = S.load_with_overrides(args.scenario, duration_s=args.duration, dt_s=args.dt, seed=args.seed)
    out = args.out or default_out("inproc", sc.name)
    rec = _open_viewer(args, sc, out)
    try:
        result = simulate(sc, out, on_step=rec.on_step if rec else None, on_trigger=rec.on_trigger if rec else None,
                          on_event=rec.on_event if rec else None)
    finally:
        if rec is not None:
            rec.close()
    if not args.no_figures:
        write_run_figures(out, sc)
    print_summary(result.summary, out)
    return 0


def _open_viewer(args: argparse.Namespace, sc: S.Scenario, out: Path):
    """An in-process Rerun logger for ``simulate`` if the viewer library is present."""
    try:
        from usvfleet.output.inproc_viz import InprocViz
    except ImportError:
        return None
    return InprocViz.from_args(args, sc, out)


if __name__ == "__main__":
    sys.exit(main())
