"""The `centrifuge` command line (also `python -m app`). Subcommands follow DESIGN.md's contract.

Exit codes: 0 success, 2 invalid input (a bad machine or profile file, an infeasible profile); the
message on stderr names the field or segment, the value and the limit.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from app.simulate import frames_csv, simulate, summarize
from core.errors import InvalidInput
from core.library import builtin_summaries, load_profile
from core.machine import Machine, load_machine
from core.planner import plan
from core.profile import Profile
from core.report import preflight
from core.trajectory import trajectory_csv

EXIT_INVALID = 2


def _machine(args: argparse.Namespace) -> int:
    machine = load_machine(args.spec)
    if args.json:
        print(json.dumps(machine.to_contract(), indent=2))
    else:
        print(machine)
    return 0


def _profiles(args: argparse.Namespace) -> int:
    summaries = builtin_summaries()
    if args.json:
        print(json.dumps([s.model_dump(mode="json") for s in summaries], indent=2))
        return 0
    print(f"{'id':20s} {'machine':7s} {'peak G':>6s} {'duration':>9s}  name")
    for s in summaries:
        print(f"{s.id:20s} {s.machine or 'any':7s} {s.peak_g:6.1f} {s.duration_s:7.1f} s  {s.name}")
    return 0


def _profile_and_machine(args: argparse.Namespace) -> tuple[Profile, Machine]:
    """The PROFILE argument (built-in id or file) and the machine it runs on: --machine, else the
    profile's own machine kind, else the CFS."""
    profile = load_profile(args.profile)
    return profile, load_machine(args.machine or profile.machine or "cfs")


def write_atomically(path: Path, text: str) -> None:
    """Write a file completely or not at all (a temporary file renamed over the target)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def _plan(args: argparse.Namespace) -> int:
    profile, machine = _profile_and_machine(args)
    planned = plan(profile, machine)
    report = preflight(planned)
    print(report.model_dump_json(indent=2) if args.json else report.text())
    if not report.feasible:
        print(
            f"centrifuge plan: {profile.name!r} cannot be flown on {machine.name} "
            f"({len(report.violations)} violation(s)); nothing written",
            file=sys.stderr,
        )
        return EXIT_INVALID
    if args.out:
        write_atomically(Path(args.out), trajectory_csv(planned.trajectory))
    return 0


def _simulate(args: argparse.Namespace) -> int:
    profile, machine = _profile_and_machine(args)
    planned = plan(profile, machine)
    if not planned.feasible:
        report = preflight(planned)
        print(report.model_dump_json(indent=2) if args.json else report.text())
        print(
            f"centrifuge simulate: {profile.name!r} cannot be flown on {machine.name}",
            file=sys.stderr,
        )
        return EXIT_INVALID
    run = simulate(planned, abort_at=args.abort_at, estop_at=args.estop_at)
    summary = summarize(planned, run)
    if args.json:
        print(summary.model_dump_json(indent=2))
    else:
        print(
            f"{summary.profile} on {summary.machine}: {summary.outcome} "
            f"(state {summary.final_state}) after {summary.duration_s:.2f} s; peak G "
            f"{summary.peak_g:.3f}, max |G - G_cmd| in the profile "
            f"{summary.max_g_error_in_profile:.4f} G, max |Gy| {summary.max_abs_gy:.3f} G, "
            f"max |Gx| {summary.max_abs_gx:.3f} G; {summary.cpu_us_per_tick:.0f} us per tick"
        )
        for line in summary.events:
            print(f"  {line}")
        for fault in summary.faults:
            print(f"  ALARM {fault}")
    if args.out:
        write_atomically(Path(args.out), frames_csv(planned, run.frames))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="centrifuge", description="Instructor console for human centrifuges (CFS, SDT)."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    machine = sub.add_parser("machine", help="print a machine description")
    machine.add_argument("spec", nargs="?", default="cfs", help="cfs, sdt or a machine JSON file")
    machine.add_argument("--json", action="store_true", help="the machine JSON of the contract")
    machine.set_defaults(run=_machine)

    profiles = sub.add_parser("profiles", help="list the built-in profile library")
    profiles.add_argument("--json", action="store_true", help="the summaries as a JSON list")
    profiles.set_defaults(run=_profiles)

    planning = sub.add_parser("plan", help="plan a profile and print its pre-flight report")
    planning.add_argument("profile", help="a built-in profile id or a JSON/CSV profile file")
    planning.add_argument("--machine", help="cfs, sdt or a machine JSON file")
    planning.add_argument("--out", help="write the planned trajectory CSV here (only if feasible)")
    planning.add_argument("--json", action="store_true", help="the report as JSON")
    planning.set_defaults(run=_plan)

    sim = sub.add_parser(
        "simulate", help="fly a profile through the runner and the simulated drives"
    )
    sim.add_argument("profile", help="a built-in profile id or a JSON/CSV profile file")
    sim.add_argument("--machine", help="cfs, sdt or a machine JSON file")
    sim.add_argument("--out", help="write what the drives did as the trajectory CSV")
    sim.add_argument("--abort-at", type=float, metavar="S", help="abort at this run time, s")
    sim.add_argument("--estop-at", type=float, metavar="S", help="E-stop at this run time, s")
    sim.add_argument("--json", action="store_true", help="the summary as JSON")
    sim.set_defaults(run=_simulate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    # Piped into `head`, the command ends quietly like any Unix tool.
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    args = build_parser().parse_args(argv)
    run: Callable[[argparse.Namespace], int] = args.run
    try:
        return run(args)
    except InvalidInput as exc:
        print(f"centrifuge {args.command}: {exc}", file=sys.stderr)
        return EXIT_INVALID
