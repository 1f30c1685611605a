"""The console service: `create_app(config)` builds the FastAPI app; its lifespan opens the store
(marking runs a dead server left open as interrupted), starts the real-time loop, the recording,
the watchdog and the 3D view, and stops them all on shut-down.

Routes: the REST API under /api (`app.api`), the telemetry WebSocket /ws/telemetry (`app.ws`),
the 3D view under /view/ (`app.view_proxy`), the dashboard's files at / and /static/ (no token:
the page asks for one). Every HTTP answer carries `X-Content-Type-Options: nosniff`, may only be
framed by the console's own pages (`X-Frame-Options: SAMEORIGIN`, CSP `frame-ancestors 'self'`:
the dashboard frames /view/) and sends no Referer (a login URL holds a token). No CORS: other
origins cannot call the API from a browser.
"""

from __future__ import annotations

import gc
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles
from starlette.datastructures import MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app import api, ws
from app.auth import TELEMETRY_SUBPROTOCOL, install_log_redaction
from app.config import ServiceConfig
from app.console import Console
from app.view_proxy import mount_view
from app.webroot import INDEX, static_folder

log = logging.getLogger(__name__)

VERSION = "1"

DESCRIPTION = f"""
The instructor console of a human centrifuge (CFS) or spatial disorientation trainer (SDT).

**Tokens.** `Authorization: Bearer <token>`. The instructor token may do everything; the observer
token may read, watch, abort and E-stop (403 otherwise). No token: 401, except `/api/health`.

**Errors.** `{{"detail", "issues": [{{"field", "value", "rule"}}], "violations": [...]}}`.

**Telemetry WebSocket** `/ws/telemetry?token=<token>` (or subprotocols
`["{TELEMETRY_SUBPROTOCOL}", "token.<token>"]`, which keeps the token out of the URL). First a
`hello` message `{{"type": "hello", "seq": 0, "protocol": 1, "role", "machine", "state", "run",
"period_s", "time_scale", "batch_interval_s", "queue_frames"}}`, then every 20 ms
`{{"type": "frames", "seq", "dropped", "sent_at", "events", "frames"}}` with every 5 ms frame
since the previous message (the `Frame` schema, whose `wall` is the Unix time the loop made it; at
most 500 frames a message, so a client catching up gets several at once).
`dropped` counts frames this client lost by reading too slowly (frame `seq` numbers skip exactly
that many). Send `{{"type": "heartbeat", "console_id"}}` (instructor) to keep a watched run alive.
"""

SECURITY_HEADERS = (
    ("x-content-type-options", "nosniff"),
    ("x-frame-options", "SAMEORIGIN"),
    ("content-security-policy", "frame-ancestors 'self'"),
    ("referrer-policy", "no-referrer"),
)


class SecurityHeaders:
    """Pure ASGI middleware (streams and WebSockets pass untouched) adding SECURITY_HEADERS to
    every HTTP answer, and `Cache-Control: no-store` to the API's."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        api_path = scope["path"].startswith("/api/")

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                for name, value in SECURITY_HEADERS:
                    headers.setdefault(name, value)
                if api_path:
                    headers["cache-control"] = "no-store"
            await send(message)

        await self.app(scope, receive, with_headers)


def create_app(config: ServiceConfig) -> FastAPI:
    """The console as an ASGI app; serve it with uvicorn (`centrifuge serve` does)."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        install_log_redaction(config.tokens)
        console = await run_in_threadpool(Console, config)
        # Everything made so far (libraries, the machine, the scene) lives as long as the
        # process: out of the collector's sight, a full collection no longer walks ~100k objects
        # while holding the interpreter lock (32 ms measured, 6 missed ticks of the 5 ms loop).
        gc.collect()
        gc.freeze()
        console.open()
        app.state.console = console
        log.info(
            "console for %s: database %s%s",
            config.machine.name,
            config.db_path,
            f"; runs {console.interrupted} marked interrupted" if console.interrupted else "",
        )
        try:
            yield
        finally:
            await run_in_threadpool(console.close)

    app = FastAPI(
        title="Centrifuge instructor console",
        version=VERSION,
        description=DESCRIPTION,
        lifespan=lifespan,
    )
    app.state.tokens = config.tokens
    app.add_middleware(SecurityHeaders)
    api.install_error_handlers(app)
    app.include_router(api.router)
    app.include_router(ws.router)

    def view_port() -> int | None:
        console: Console | None = getattr(app.state, "console", None)
        return console.view.port if console is not None and console.view is not None else None

    mount_view(app, upstream_port=view_port, authorize=config.tokens.role_of)
    _mount_dashboard(app)
    return app


def _mount_dashboard(app: FastAPI) -> None:
    folder = static_folder()
    if folder is None:
        log.warning("the dashboard files (static/) were not found; serving the API only")
        return
    index = folder / INDEX

    @app.get("/", include_in_schema=False)
    def dashboard() -> FileResponse:
        """The dashboard (no token: it asks for one, or takes ?token= once)."""
        return FileResponse(index, headers={"cache-control": "no-store"})

    app.mount("/static", StaticFiles(directory=folder), name="static")
