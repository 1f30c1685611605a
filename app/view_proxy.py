"""The 3D view through the console's own port: a reverse proxy in front of the viser server.

viser listens on 127.0.0.1 only and has no authentication. `mount_view` adds routes under a
prefix (default `/view`) to the console's FastAPI app that relay viser's page over HTTP and its
WebSocket in both directions, after the console's own token check:

- the token comes from `Authorization: Bearer <token>`, the `token` query parameter (first load,
  e.g. the dashboard's iframe `src="/view/?token=..."`) or the cookie the proxy then sets
  (`VIEW_COOKIE`, HttpOnly, SameSite=Strict, Path=prefix), checked by `authorize(token) -> role |
  None`. HTTP without a token: 401; with a refused one: 403. A WebSocket without a valid token is
  accepted and closed at once with 1008 (policy violation) and a reason.
- viser's client opens its WebSocket at the page's own URL without the query and without the
  trailing slash (`getDefaultServerFromUrl` in viser's client, App.tsx, checked in the bundle viser
  1.1.1 ships): page `/view/` connects to `ws://host/view`. Browsers cannot put headers on a
  WebSocket, so the cookie carries the token there; a cookie-authenticated WebSocket must come
  from the page's own origin (no cross-site WebSocket hijacking).
- the browser offers the subprotocol `viser-v<version>`; it is passed on to viser, and the
  connection is accepted with the one viser chose.
- viser's share-URL requests are dropped: any viewer could otherwise have viser open a public
  tunnel (share.viser.studio) to the view, past this authentication.

Relays: HTTP with the standard library's `http.client` (in a worker thread; the page is one
request); WebSocket upstream with the `websockets` package, which viser itself depends on (and
which uvicorn uses for its WebSocket server), downstream with Starlette's WebSocket; msgspec
(viser's own codec) to recognise share requests.
"""

from __future__ import annotations

import asyncio
import contextlib
import http.client
from collections.abc import Callable
from urllib.parse import quote, urlsplit

import msgspec
import websockets
from fastapi import APIRouter, FastAPI, Request, WebSocket
from starlette.requests import HTTPConnection
from starlette.responses import JSONResponse, Response
from websockets.asyncio.client import ClientConnection, connect

VIEW_COOKIE = "centrifuge_view"
Authorize = Callable[[str], str | None]
"""The console's token check: the role of a valid token, None for anything else."""

POLICY_VIOLATION = 1008
TRY_AGAIN_LATER = 1013
INTERNAL_ERROR = 1011
_FORWARDED_HEADERS = ("content-type", "content-encoding", "last-modified", "etag")
_UNSENDABLE_CLOSE_CODES = {1005, 1006, 1015}
_SHARE_MESSAGES = (b"ShareUrlRequest", b"ShareUrlDisconnect")


def mount_view(
    app: FastAPI,
    *,
    upstream_port: int | Callable[[], int | None],
    authorize: Authorize,
    prefix: str = "/view",
    upstream_host: str = "127.0.0.1",
) -> None:
    """Serve the viser server at upstream_host:upstream_port under `prefix` (HTTP and WebSocket).

    `upstream_port` may be a callable, so the routes can be mounted before the view starts (in the
    lifespan); while it returns None the proxy answers 503 (HTTP) or closes with 1013 (WebSocket).
    """
    if not prefix.startswith("/") or prefix.endswith("/") or len(prefix) < 2:
        raise ValueError(f"prefix {prefix!r} must start with '/' and not end with '/', e.g. /view")

    def port() -> int | None:
        return upstream_port() if callable(upstream_port) else upstream_port

    async def page(request: Request, path: str = "") -> Response:
        token, from_cookie = _token(request)
        if token is None:
            return JSONResponse(
                {"detail": "the 3D view needs a token: ?token=..., or Authorization: Bearer ..."},
                status_code=401,
                headers={"WWW-Authenticate": "Bearer"},
            )
        if authorize(token) is None:
            return JSONResponse({"detail": "the token is not valid"}, status_code=403)
        upstream = port()
        if upstream is None:
            return JSONResponse({"detail": "the 3D view is not running"}, status_code=503)
        try:
            status, headers, body = await asyncio.to_thread(
                _fetch,
                upstream_host,
                upstream,
                "/" + quote(path),
                request.headers.get("accept-encoding", ""),
            )
        except OSError as exc:
            return JSONResponse({"detail": f"the 3D view is not reachable: {exc}"}, status_code=502)
        response = Response(body, status_code=status, headers=headers)
        response.headers["cache-control"] = "no-store"
        if not from_cookie:
            response.set_cookie(
                VIEW_COOKIE,
                token,
                httponly=True,
                samesite="strict",
                secure=request.url.scheme == "https",
                path=prefix,
            )
        return response

    async def relay(websocket: WebSocket) -> None:
        offered = list(websocket.scope.get("subprotocols", []))
        token, from_cookie = _token(websocket)
        if token is None or authorize(token) is None:
            await _refuse(websocket, offered, POLICY_VIOLATION, "missing or invalid token")
            return
        if from_cookie and not _same_origin(websocket):
            await _refuse(websocket, offered, POLICY_VIOLATION, "cross-origin request")
            return
        upstream = port()
        if upstream is None:
            await _refuse(websocket, offered, TRY_AGAIN_LATER, "the 3D view is not running")
            return
        try:
            viser_ws = await connect(
                f"ws://{upstream_host}:{upstream}/",
                subprotocols=offered or None,  # type: ignore[arg-type]
                compression=None,
                max_size=None,
                open_timeout=5.0,
            )
        except (OSError, TimeoutError, websockets.InvalidHandshake):
            await _refuse(websocket, offered, INTERNAL_ERROR, "the 3D view is not reachable")
            return
        async with viser_ws:
            await websocket.accept(subprotocol=viser_ws.subprotocol)
            await _pump(websocket, viser_ws)

    router = APIRouter(include_in_schema=False)
    for path in (prefix, prefix + "/{path:path}"):
        router.add_api_route(path, page, methods=["GET"])
        router.add_api_websocket_route(path, relay)
    app.include_router(router)


def _token(connection: HTTPConnection) -> tuple[str | None, bool]:
    """The presented token and whether it came from the cookie (header, then query, then cookie:
    a fresh token in the URL beats a stale cookie)."""
    scheme, _, credentials = connection.headers.get("authorization", "").partition(" ")
    if scheme.lower() == "bearer" and credentials:
        return credentials.strip(), False
    if query := connection.query_params.get("token"):
        return query, False
    if cookie := connection.cookies.get(VIEW_COOKIE):
        return cookie, True
    return None, False


def _same_origin(connection: HTTPConnection) -> bool:
    origin = connection.headers.get("origin")
    return origin is None or urlsplit(origin).netloc == connection.headers.get("host")


def _fetch(
    host: str, port: int, path: str, accept_encoding: str
) -> tuple[int, dict[str, str], bytes]:
    headers = {"Accept-Encoding": accept_encoding} if accept_encoding else {}
    conn = http.client.HTTPConnection(host, port, timeout=10.0)
    try:
        conn.request("GET", path, headers=headers)
        reply = conn.getresponse()
        body = reply.read()
        kept = {k.lower(): v for k, v in reply.getheaders() if k.lower() in _FORWARDED_HEADERS}
        return reply.status, kept, body
    finally:
        conn.close()


def _is_share_request(data: bytes) -> bool:
    """A viser client message (msgpack map with a `type`) asking for a public share tunnel."""
    if not any(name in data for name in _SHARE_MESSAGES):
        return False
    try:
        kind = msgspec.msgpack.decode(data).get("type")
    except (msgspec.DecodeError, AttributeError):
        return False
    return kind.encode() in _SHARE_MESSAGES if isinstance(kind, str) else False


async def _refuse(websocket: WebSocket, offered: list[str], code: int, reason: str) -> None:
    # Accept first so the client sees the close code and reason; a browser that offered a
    # subprotocol drops a handshake that does not name one, hence echoing its first.
    await websocket.accept(subprotocol=offered[0] if offered else None)
    await websocket.close(code=code, reason=reason)


async def _pump(browser: WebSocket, viser_ws: ClientConnection) -> None:
    """Relay messages both ways until one side closes; then close the other with its code."""

    async def up() -> None:
        while True:
            message = await browser.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("bytes")
            if data is not None and _is_share_request(data):
                continue
            await viser_ws.send(data if data is not None else message["text"])

    async def down() -> None:
        with contextlib.suppress(websockets.ConnectionClosed):
            async for data in viser_ws:
                if isinstance(data, bytes):
                    await browser.send_bytes(data)
                else:
                    await browser.send_text(data)

    to_viser, to_browser = asyncio.create_task(up()), asyncio.create_task(down())
    try:
        done, _ = await asyncio.wait((to_viser, to_browser), return_when=asyncio.FIRST_COMPLETED)
    finally:
        # A failed send only means that side is gone; gather collects it so nothing is left
        # running or unretrieved, also when the server cancels this handler on shutdown.
        for task in (to_viser, to_browser):
            task.cancel()
        await asyncio.gather(to_viser, to_browser, return_exceptions=True)
    if to_browser in done and to_viser not in done:
        code = viser_ws.close_code
        if code is None or code in _UNSENDABLE_CLOSE_CODES:
            code = INTERNAL_ERROR
        with contextlib.suppress(Exception):
            await browser.close(code=code, reason=viser_ws.close_reason or "")
