"""Live telemetry over a WebSocket: `WS /ws/telemetry`.

Authentication: `?token=<token>` (DESIGN.md), or the subprotocol `token.<token>` offered next to
`centrifuge-telemetry` (keeps the token out of URLs; the server then accepts with
`centrifuge-telemetry`). A missing or refused token: the connection is accepted and closed at once
with code 1008 and a reason.

Server -> client, JSON text messages, `seq` counting messages on this connection from 0:
- `{"type": "hello", "seq": 0, "protocol": 1, "role", "machine": <machine JSON>, "state",
  "run": <ActiveRun> | null, "period_s", "time_scale", "batch_interval_s", "queue_frames"}`
- then every `batch_interval_s` (20 ms) while there is something to say:
  `{"type": "frames", "seq", "dropped", "sent_at", "events": [...], "frames": [...]}` where
  `frames` are the 5 ms frames since the last message (`Frame.to_wire()`, `wall` the Unix
  time at which the loop made it; at most 500 a message, so a backlog comes in several),
  `dropped` how many frames this client lost since the last message because it read too slowly
  (they were the oldest; the frame `seq` numbers skip exactly that many), `events` the run events
  since the last message (`{"kind", "t", "run_id", "by", "reason", "outcome", "wall"}`),
  `sent_at` the Unix time the message was put together.
- `{"type": "error", "detail"}` for a client message it could not use.

Client -> server: `{"type": "heartbeat", "console_id": "..."}` (instructor only) keeps the run this
console started from being aborted by the watchdog.

Each client has its own bounded queue (a runner `Subscription`) and its own sending task: a client
that reads slowly fills only its own queue, loses its own oldest frames, and never delays the loop
or another client. The producer of the frames only appends to the queues (O(1)). A
browser reads its socket even while the page is busy, so its lag shows in `wall`/`sent_at`, not
in `dropped`: the page should skip frames that are too old to draw.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from dataclasses import asdict
from typing import TYPE_CHECKING, Literal

from fastapi import APIRouter, WebSocket
from pydantic import BaseModel, Field, ValidationError
from starlette.websockets import WebSocketDisconnect

from app.auth import Role, chosen_subprotocol, websocket_token
from app.config import MAX_QUEUE_FRAMES
from app.fanout import FrameSource, Subscription
from app.runner import RunEvent
from app.safety import CONSOLE_ID_PATTERN
from app.telemetry import Frame

if TYPE_CHECKING:
    from app.console import Console

PROTOCOL_VERSION = 1
POLICY_VIOLATION = 1008
RING = 2 * MAX_QUEUE_FRAMES
"""Frames whose wall time and encoding are kept (more than any client queue holds)."""
EVENTS_KEPT = 64
MAX_FRAMES_PER_MESSAGE = 500
"""About 160 kB of JSON."""
SEND_BUFFER_BYTES = 128 * 1024
"""Kernel send buffer of the server's sockets (`centrifuge serve` sets it on the listening socket;
accepted ones inherit it). Linux would let it grow to megabytes: a minute of telemetry at 200 Hz
queued for a slow client, unseen by the server, before its own queue could drop anything. At this
size the backlog outside the client's queue is about 2 s of frames."""


class Heartbeat(BaseModel):
    type: Literal["heartbeat"]
    console_id: str = Field(pattern=CONSOLE_ID_PATTERN)


class TelemetryHub:
    """What all telemetry clients share: each frame's JSON text (made once, for every client) and
    the recent run events."""

    def __init__(self, runner: FrameSource) -> None:
        self._text_seq = [-1] * RING
        self._texts = [""] * RING
        self._events: tuple[tuple[int, str], ...] = ()
        self.events_seen = 0
        """Run events so far (a client remembers this to ask for the newer ones)."""
        runner.on_event(self._on_event)

    # Producer's thread: a tuple rebind, nothing that waits.

    def _on_event(self, event: RunEvent) -> None:
        text = json.dumps(asdict(event), separators=(",", ":"))
        n = self.events_seen + 1
        self._events = (*self._events[-(EVENTS_KEPT - 1) :], (n, text))
        self.events_seen = n

    # Event-loop thread.

    def encode(self, frame: Frame) -> str:
        """The frame's JSON text, made once for every client."""
        slot = frame.seq % RING
        if self._text_seq[slot] == frame.seq:
            return self._texts[slot]
        text = json.dumps(frame.to_wire(), separators=(",", ":"))
        self._texts[slot], self._text_seq[slot] = text, frame.seq
        return text

    def events_after(self, seen: int) -> tuple[list[str], int]:
        """JSON texts of the events after the `seen`-th, and the count now."""
        events = self._events
        return [text for n, text in events if n > seen], (events[-1][0] if events else seen)


class TelemetrySession:
    """One client: hello, then batches of frames; heartbeats read on the side."""

    def __init__(self, websocket: WebSocket, console: Console, role: Role) -> None:
        self.websocket = websocket
        self.console = console
        self.role = role
        self.hub = console.hub
        self.interval = console.config.ws_batch_s

    async def run(self) -> None:
        runner = self.console.runner
        subscription = runner.subscribe(self.console.config.ws_queue_frames)
        try:
            await self.websocket.send_text(self._hello())
            sender = asyncio.create_task(self._send(subscription))
            reader = asyncio.create_task(self._read())
            try:
                await asyncio.wait((sender, reader), return_when=asyncio.FIRST_COMPLETED)
            finally:
                for task in (sender, reader):
                    task.cancel()
                await asyncio.gather(sender, reader, return_exceptions=True)
        except (WebSocketDisconnect, OSError, RuntimeError):
            pass  # the client went away before or during the hello
        finally:
            runner.unsubscribe(subscription)

    def _hello(self) -> str:
        console = self.console
        run = console.active_run()
        config = console.config
        return json.dumps(
            {
                "type": "hello",
                "seq": 0,
                "protocol": PROTOCOL_VERSION,
                "role": self.role,
                "machine": console.machine.to_contract(),
                "state": console.runner.state,
                "run": None if run is None else run.model_dump(mode="json"),
                "period_s": console.machine.interpolation_period_s,
                "time_scale": config.time_scale,
                "batch_interval_s": config.ws_batch_s,
                "queue_frames": config.ws_queue_frames,
            }
        )

    async def _send(self, subscription: Subscription) -> None:
        loop = asyncio.get_running_loop()
        seq = 0
        seen = self.hub.events_seen
        due = loop.time()
        with contextlib.suppress(WebSocketDisconnect, OSError, RuntimeError):
            while True:
                due += self.interval
                delay = due - loop.time()
                if delay > 0:
                    await asyncio.sleep(delay)
                else:
                    due = loop.time()  # late (a slow client): no burst to catch up
                frames, dropped = subscription.drain()
                events, seen = self.hub.events_after(seen)
                if not (frames or dropped or events):
                    continue
                # A client that was behind gets its backlog in several messages, none too big
                # to parse at once (and below the 1 MiB limit of common WebSocket clients).
                for start in range(0, max(len(frames), 1), MAX_FRAMES_PER_MESSAGE):
                    seq += 1
                    part = frames[start : start + MAX_FRAMES_PER_MESSAGE]
                    body = ",".join(self.hub.encode(f) for f in part)
                    await self.websocket.send_text(
                        f'{{"type":"frames","seq":{seq},"dropped":{dropped},'
                        f'"sent_at":{time.time()!r},"events":[{",".join(events)}],'
                        f'"frames":[{body}]}}'
                    )
                    dropped, events = 0, []

    async def _read(self) -> None:
        while True:
            message = await self.websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            problem = self._handle(message.get("text") or message.get("bytes") or "")
            if problem:
                await self.websocket.send_text(json.dumps({"type": "error", "detail": problem}))

    def _handle(self, data: str | bytes) -> str | None:
        """Apply a client message; the reason it was not used, or None."""
        try:
            beat = Heartbeat.model_validate_json(data)
        except ValidationError as exc:
            return f"not a heartbeat message: {exc.errors()[0]['msg']}"
        if self.role != "instructor":
            return "only the instructor's console sends heartbeats"
        self.console.watchdog.beat(beat.console_id)
        return None


router = APIRouter()


@router.websocket("/ws/telemetry")
async def telemetry(websocket: WebSocket) -> None:
    console: Console = websocket.app.state.console
    offered = list(websocket.scope.get("subprotocols", []))
    token = websocket_token(websocket.query_params.get("token"), offered)
    role = websocket.app.state.tokens.role_of(token)
    await websocket.accept(subprotocol=chosen_subprotocol(offered))
    if role is None:
        await websocket.close(code=POLICY_VIOLATION, reason="missing or invalid token")
        return
    await TelemetrySession(websocket, console, role).run()
