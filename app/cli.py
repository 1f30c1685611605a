"""The `centrifuge` command line (also `python -m app`). Subcommands follow DESIGN.md's contract.

Exit codes: 0 success, 2 invalid input (a bad machine or profile file, an infeasible profile); the
message on stderr names the field or segment, the value and the limit.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import logging
import os
import secrets
import signal
import socket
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


INSTRUCTOR_TOKEN_ENV = "CENTRIFUGE_INSTRUCTOR_TOKEN"
OBSERVER_TOKEN_ENV = "CENTRIFUGE_OBSERVER_TOKEN"


def is_loopback(host: str) -> bool:
    """A host that only this machine can reach (a name other than localhost counts as not)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _serve(args: argparse.Namespace) -> int:
    # The web stack is imported here, so the other subcommands start without it.
    import uvicorn

    from app.auth import Tokens
    from app.config import ServiceConfig
    from app.service import create_app
    from app.store import default_db_path
    from app.ws import SEND_BUFFER_BYTES

    given = {
        "instructor": args.instructor_token or os.environ.get(INSTRUCTOR_TOKEN_ENV) or None,
        "observer": args.observer_token or os.environ.get(OBSERVER_TOKEN_ENV) or None,
    }
    missing = [role for role, token in given.items() if token is None]
    if missing and not is_loopback(args.host):
        env = {"instructor": INSTRUCTOR_TOKEN_ENV, "observer": OBSERVER_TOKEN_ENV}
        flags = ", ".join(f"--{role}-token (or ${env[role]})" for role in missing)
        print(
            f"centrifuge serve: {args.host} is reachable from other machines; give both tokens "
            f"explicitly: {flags}",
            file=sys.stderr,
        )
        return EXIT_INVALID
    tokens = Tokens(**{role: token or secrets.token_urlsafe(24) for role, token in given.items()})
    config = ServiceConfig(
        machine=load_machine(args.machine),
        db_path=Path(args.db) if args.db else default_db_path(),
        tokens=tokens,
        time_scale=args.time_scale,
        watchdog_s=args.watchdog_s,
    )
    server = uvicorn.Server(
        uvicorn.Config(
            create_app(config),
            host=args.host,
            port=args.port,
            access_log=False,
            log_level="info",
            timeout_graceful_shutdown=5,
            # Deflate compresses every telemetry message once per client in the web server's
            # thread: with 50 clients 0.72 -> 0.49 cores without it, for ~64 kB/s a client.
            ws_per_message_deflate=False,
        )
    )
    # The console's own messages (uvicorn's loggers have their handlers and do not propagate).
    logging.basicConfig(level=logging.INFO, format="%(levelname)-9s %(name)s: %(message)s")
    sock = server.config.bind_socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
    host = f"[{args.host}]" if ":" in args.host else args.host
    base = f"http://{host}:{sock.getsockname()[1]}/"
    print(f"centrifuge console for {config.machine.name} at {base}", flush=True)
    print(f"  run database: {config.db_path}", flush=True)
    for role in missing:
        # Made just now and known to nobody else: this line is how the user gets them.
        print(f"  {role} login: {base}?token={getattr(tokens, role)}", flush=True)
    if not missing:
        print("  tokens from the command line or the environment (not shown)", flush=True)
    server.run(sockets=[sock])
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

    serve = sub.add_parser("serve", help="run the console: dashboard, REST API, telemetry")
    serve.add_argument("--host", default="127.0.0.1", help="address to listen on")
    serve.add_argument("--port", type=int, default=8000, help="port (0: a free one)")
    serve.add_argument("--machine", default="cfs", help="cfs, sdt or a machine JSON file")
    serve.add_argument("--db", help="the SQLite file of profiles and runs (default: XDG data)")
    serve.add_argument(
        "--instructor-token", help=f"the instructor's token (or ${INSTRUCTOR_TOKEN_ENV})"
    )
    serve.add_argument("--observer-token", help=f"the observer's token (or ${OBSERVER_TOKEN_ENV})")
    serve.add_argument(
        "--time-scale", type=float, default=1.0, help="simulated seconds per second (tests, demos)"
    )
    serve.add_argument(
        "--watchdog-s",
        type=float,
        default=3.0,
        help="abort a run whose console sent no heartbeat for this long, s",
    )
    serve.set_defaults(run=_serve)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command != "serve":
        # Piped into `head`, the command ends quietly like any Unix tool. Never the server: with
        # SIGPIPE's default action, a client closing its socket during a write (a browser tab
        # closed while telemetry streams) kills the whole console, and its run with it.
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    run: Callable[[argparse.Namespace], int] = args.run
    try:
        return run(args)
    except InvalidInput as exc:
        print(f"centrifuge {args.command}: {exc}", file=sys.stderr)
        return EXIT_INVALID
