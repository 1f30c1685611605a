"""The `centrifuge` command line (also `python -m app`). Subcommands follow DESIGN.md's contract.

Exit codes: 0 success, 2 invalid input (a bad machine or profile file, an infeasible profile); the
message on stderr names the field or segment, the value and the limit.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence

from core.errors import InvalidInput
from core.library import builtin_summaries
from core.machine import load_machine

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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    run: Callable[[argparse.Namespace], int] = args.run
    try:
        return run(args)
    except InvalidInput as exc:
        print(f"centrifuge {args.command}: {exc}", file=sys.stderr)
        return EXIT_INVALID
