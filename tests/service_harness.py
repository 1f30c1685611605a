"""A real console for the service tests: `centrifuge serve` in a subprocess (or the app under
uvicorn in a thread), reached over real sockets with httpx and the `websockets` client."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import uvicorn
from websockets.sync.client import ClientConnection, connect

REPO = Path(__file__).resolve().parents[1]
INSTRUCTOR = "instructor-TOKEN-0123456789abcdef"
OBSERVER = "observer-TOKEN-0123456789abcdef"
TOKENS = {"instructor": INSTRUCTOR, "observer": OBSERVER}
# Up and down and up at 6 G/s: each segment is within the machine's bounds, the whole is not
# (the arm's jerk and the roll axis' acceleration at the turns).
SAW_TOOTH = {
    "name": "Saw tooth",
    "baseline_g": 1.4,
    "segments": [
        {"type": "ramp", "to_g": 9.0, "rate_g_s": 6.0},
        {"type": "ramp", "to_g": 1.4, "rate_g_s": 6.0},
        {"type": "ramp", "to_g": 9.0, "rate_g_s": 6.0},
    ],
}
_LISTENING = re.compile(r"at http://[^/]+:(\d+)/")


def wait_for(predicate: Callable[[], object], timeout: float = 10.0, what: str = "") -> None:
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, f"timed out waiting for {what or predicate}"
        time.sleep(0.01)


class Endpoint:
    """Where a console listens, and clients for it."""

    port: int

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def client(self, role: str | None = "instructor", **kwargs) -> httpx.Client:
        headers = {"Authorization": f"Bearer {TOKENS[role]}"} if role else {}
        return httpx.Client(base_url=self.base, headers=headers, timeout=20.0, **kwargs)

    def telemetry(self, role: str = "instructor", **kwargs) -> Telemetry:
        return Telemetry(f"ws://127.0.0.1:{self.port}/ws/telemetry", TOKENS[role], **kwargs)

    def wait_healthy(self, timeout: float = 30.0) -> None:
        def healthy() -> bool:
            try:
                return httpx.get(f"{self.base}/api/health", timeout=2.0).status_code == 200
            except httpx.HTTPError:
                return False

        wait_for(healthy, timeout, "the console to answer /api/health")

    def state(self) -> str:
        with self.client() as c:
            return c.get("/api/run").json()["state"]

    def wait_state(self, state: str, timeout: float = 30.0) -> None:
        wait_for(lambda: self.state() == state, timeout, f"state {state}")


def motion_pid(server_pid: int) -> int:
    """The process id of a console's motion process (its only child; Linux /proc)."""
    for task in Path(f"/proc/{server_pid}/task").iterdir():
        children = (task / "children").read_text().split()
        if children:
            return int(children[0])
    raise AssertionError(f"the console {server_pid} has no motion process")


class ServerProcess(Endpoint):
    """A console in a subprocess, its output collected; by default `python -m app serve` on a
    free port with the test tokens in the environment."""

    def __init__(
        self,
        db: Path | None = None,
        *args: str,
        time_scale: float = 20.0,
        watchdog_s: float = 3.0,
        command: list[str] | None = None,
        env: dict[str, str] | None = None,
        **popen,
    ):
        if env is None:
            env = dict(os.environ)
            env["CENTRIFUGE_INSTRUCTOR_TOKEN"] = INSTRUCTOR
            env["CENTRIFUGE_OBSERVER_TOKEN"] = OBSERVER
        env["PYTHONUNBUFFERED"] = "1"
        if command is None:
            command = [
                sys.executable, "-m", "app", "serve", "--port", "0", "--db", str(db),
                "--time-scale", str(time_scale), "--watchdog-s", str(watchdog_s), *args,
            ]  # fmt: skip
        popen.setdefault("cwd", REPO)
        self.proc = subprocess.Popen(
            command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **popen
        )
        self._lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        wait_for(lambda: _LISTENING.search(self.output) or self.proc.poll() is not None, 30.0)
        found = _LISTENING.search(self.output)
        assert found, f"serve did not start:\n{self.output}"
        self.port = int(found.group(1))
        self.wait_healthy()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._lines.append(line)

    @property
    def output(self) -> str:
        return "".join(self._lines)

    def stop(self) -> int:
        """SIGTERM (a graceful shut-down) and the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        code = self.proc.wait(30.0)
        self._reader.join(5.0)
        return code

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait(10.0)
        self._reader.join(5.0)


class ServerThread(Endpoint):
    """An app (e.g. `create_app(config)` with test settings) under uvicorn in this process."""

    def __init__(self, app) -> None:
        self.server = uvicorn.Server(
            uvicorn.Config(app, host="127.0.0.1", port=0, log_level="warning")
        )
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        wait_for(lambda: self.server.started or not self.thread.is_alive(), 30.0, "uvicorn")
        assert self.server.started, "uvicorn did not start"
        self.port = self.server.servers[0].sockets[0].getsockname()[1]

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(30.0)


class Telemetry:
    """A telemetry WebSocket client collecting every message on a thread (a browser tab).

    `paused` set: it stops reading, as a slow client would. `slow` also shrinks its socket's
    receive buffer and the library's queue, so the server soon has to hold frames back."""

    def __init__(self, url: str, token: str, *, via_subprotocol: bool = False, slow=False):
        where = urlsplit(url)
        sock = socket.socket()
        if slow:  # before connecting: the buffer sets the window the client offers
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        sock.connect((where.hostname, where.port))
        options = {"sock": sock, "max_queue": 1 if slow else 16}
        if via_subprotocol:
            self.ws: ClientConnection = connect(
                url,
                subprotocols=["centrifuge-telemetry", f"token.{token}"],  # type: ignore[list-item]
                **options,
            )
        else:
            self.ws = connect(f"{url}?token={token}", **options)
        self.messages: list[dict] = []
        self.paused = threading.Event()
        self.closed: Exception | None = None
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            while True:
                while self.paused.is_set():
                    time.sleep(0.01)
                self.messages.append(json.loads(self.ws.recv()))
        except Exception as exc:  # closed by either side: the test looks at `closed`
            self.closed = exc

    @property
    def hello(self) -> dict:
        wait_for(lambda: self.messages, 10.0, "hello")
        return self.messages[0]

    def batches(self) -> list[dict]:
        return [m for m in list(self.messages) if m["type"] == "frames"]

    def frames(self) -> list[dict]:
        return [f for m in self.batches() for f in m["frames"]]

    def events(self) -> list[dict]:
        return [e for m in self.batches() for e in m["events"]]

    def wait_event(self, kind: str, timeout: float = 30.0, after: int = 0) -> dict:
        wait_for(lambda: any(e["kind"] == kind for e in self.events()[after:]), timeout, kind)
        return next(e for e in self.events()[after:] if e["kind"] == kind)

    def send(self, message: dict) -> None:
        self.ws.send(json.dumps(message))

    def close(self) -> None:
        self.ws.close()
        self._thread.join(5.0)


def run_frames(frames: list[dict]) -> list[dict]:
    """The frames of the (one) run among received frames: the block with state running."""
    running = [f for f in frames if f["state"] == "running"]
    seqs = [f["seq"] for f in running]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "one contiguous run"
    return running


def wait_record(api: httpx.Client, run_id: int) -> dict:
    """The run's record once it has an outcome."""
    wait_for(lambda: api.get(f"/api/runs/{run_id}").json()["run"]["outcome"], 10.0, "outcome")
    return api.get(f"/api/runs/{run_id}").json()["run"]


def assert_row_is_frame(row: list[str], frame: dict) -> None:
    """A trajectory CSV row holds exactly the received frame's values."""
    assert float(row[0]) == frame["t"] and row[1] == (frame["phase"] or "")
    assert int(row[2]) == frame["segment"]
    assert (float(row[3]) if row[3] else None) == frame["g_cmd"]
    expected = [frame["g"], frame["gx"], frame["gy"], frame["gz"]]
    expected += [*frame["q"], *frame["dq"], *frame["ddq"], *frame["w"]]
    assert [float(v) for v in row[4:]] == expected
