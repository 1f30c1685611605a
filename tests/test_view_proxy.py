"""The view proxy over real sockets: a uvicorn server with `mount_view` in front of a real viser.

HTTP with httpx, the WebSocket with the `websockets` client, and the page in headless Chromium
(Playwright), which proves the viser client finds its WebSocket back through the proxy.
"""

from __future__ import annotations

import asyncio
import threading
import time

import httpx
import msgspec
import numpy as np
import pytest
import uvicorn
import viser
import websockets
import zstandard
from fastapi import FastAPI

from app.scene import SceneView
from app.view_proxy import VIEW_COOKIE, mount_view
from core.machine import load_machine
from tests.browser import ARTIFACTS, chromium

TOKENS = {"instructor-token": "instructor", "observer-token": "observer"}
SUBPROTOCOL = f"viser-v{viser.__version__}"


class Console:
    """A small FastAPI app with the view mounted, served by uvicorn on a free port."""

    def __init__(self) -> None:
        self.view = SceneView(load_machine("cfs"))
        self.view.show((0.6, 1.1, -0.2), (0.4, 0.2, 5.0), "5.02 G | Gz +5.00 | profile")
        app = FastAPI()
        mount_view(app, upstream_port=self.view.port, authorize=TOKENS.get)
        mount_view(app, upstream_port=lambda: None, authorize=TOKENS.get, prefix="/down")
        self.server = uvicorn.Server(
            uvicorn.Config(app, host="127.0.0.1", port=0, log_level="warning", lifespan="off")
        )
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        end = time.monotonic() + 10.0
        while not self.server.started:
            assert time.monotonic() < end, "uvicorn did not start"
            time.sleep(0.01)
        self.port = self.server.servers[0].sockets[0].getsockname()[1]
        self.http = f"http://127.0.0.1:{self.port}"
        self.ws = f"ws://127.0.0.1:{self.port}"

    def close(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10.0)
        self.view.stop()


@pytest.fixture(scope="module")
def console():
    c = Console()
    yield c
    c.close()


def wait_for(predicate, timeout=5.0) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.01)


# HTTP.


def test_page_loads_with_the_query_token_and_sets_the_cookie(console):
    viser_page = httpx.get(f"http://127.0.0.1:{console.view.port}/")
    reply = httpx.get(f"{console.http}/view/?token=instructor-token")
    assert reply.status_code == 200
    assert reply.content == viser_page.content and b"<title>Viser</title>" in reply.content
    assert reply.headers["content-type"].startswith("text/html")
    cookie = reply.headers["set-cookie"]
    assert cookie.startswith(f"{VIEW_COOKIE}=instructor-token;")
    for attribute in ("HttpOnly", "Path=/view", "SameSite=strict"):
        assert attribute in cookie


def test_the_cookie_or_a_bearer_header_alone_is_enough(console):
    with httpx.Client(cookies={VIEW_COOKIE: "observer-token"}) as client:
        reply = client.get(f"{console.http}/view/")
        assert reply.status_code == 200 and "set-cookie" not in reply.headers
    reply = httpx.get(f"{console.http}/view", headers={"Authorization": "Bearer observer-token"})
    assert reply.status_code == 200 and b"<title>Viser</title>" in reply.content


@pytest.mark.parametrize("path", ["/view/", "/view", "/view/index.html"])
def test_http_without_a_valid_token_is_refused(console, path):
    reply = httpx.get(console.http + path)
    assert reply.status_code == 401 and reply.headers["www-authenticate"] == "Bearer"
    assert httpx.get(console.http + path + "?token=wrong").status_code == 403
    with httpx.Client(cookies={VIEW_COOKIE: "stale"}) as client:
        assert client.get(console.http + path).status_code == 403
    reply = httpx.get(console.http + path, headers={"Authorization": "Bearer wrong"})
    assert reply.status_code == 403 and "not valid" in reply.json()["detail"]


def test_a_view_that_is_not_running_answers_503(console):
    reply = httpx.get(f"{console.http}/down/?token=instructor-token")
    assert reply.status_code == 503 and "not running" in reply.json()["detail"]


def test_prefix_must_be_a_path_without_trailing_slash():
    with pytest.raises(ValueError, match="prefix"):
        mount_view(FastAPI(), upstream_port=1, authorize=TOKENS.get, prefix="/view/")


# WebSocket.


def viser_messages(raw: bytes) -> list[dict]:
    """The messages of one viser batch: 8 bytes decompressed size, 8 bytes compressed size, zstd
    msgpack {"messages": [...]}, then raw array buffers (viser's _message_producer)."""
    size = int.from_bytes(raw[:8], "little")
    compressed = int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16 : 16 + compressed], max_output_size=size)
    return list(msgspec.msgpack.decode(inner)["messages"])


async def receive_until(ws, wanted, timeout: float = 5.0) -> dict:
    """The first relayed viser message for which wanted(message) holds."""
    end = time.monotonic() + timeout
    while True:
        raw = await asyncio.wait_for(ws.recv(), max(end - time.monotonic(), 0.01))
        for message in viser_messages(raw):
            if wanted(message):
                return message


def names(node: str):
    return lambda message: message.get("name") == node


def camera_message(position) -> bytes:
    """What a browser sends when its camera moves (viser's wire format: msgpack with a type)."""
    return msgspec.msgpack.encode(
        {
            "type": "ViewerCameraMessage",
            "wxyz": (1.0, 0.0, 0.0, 0.0),
            "position": position,
            "fov": 1.3,
            "near": 0.01,
            "far": 1000.0,
            "image_height": 480,
            "image_width": 640,
            "look_at": (0.0, 0.0, 0.0),
            "up_direction": (0.0, 0.0, 1.0),
        }
    )


def test_websocket_relays_viser_messages_both_ways(console):
    view = console.view

    async def session() -> None:
        async with websockets.connect(
            f"{console.ws}/view",
            subprotocols=[SUBPROTOCOL],
            additional_headers={
                "Cookie": f"{VIEW_COOKIE}=instructor-token",
                "Origin": console.http,
            },
        ) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            # viser -> browser: the scene replay names our nodes.
            await receive_until(ws, names("/machine/arm/roll/pitch/felt_g"))
            # browser -> viser: a camera message registers the client with its camera.
            await ws.send(camera_message((11.0, -7.0, 5.0)))
            await asyncio.to_thread(
                wait_for,
                lambda: (
                    [c.camera.position.tolist() for c in view.server.get_clients().values()]
                    == [[11.0, -7.0, 5.0]]
                ),
            )
            # A pose drawn after connecting is relayed live.
            view.show((1.0, 0.2, 0.3), (0.1, 0.2, 3.0), "relay check 3.01 G")
            update = await receive_until(ws, names("/machine/arm/readout"))
            assert update["updates"] == {"text": "relay check 3.01 G"}
        # Closing the browser side closes viser's side too.
        await asyncio.to_thread(wait_for, lambda: not view.server.get_clients())

    asyncio.run(session())


def test_share_url_requests_are_not_relayed(console, monkeypatch):
    """Any viewer could otherwise make viser open a public tunnel past the token check."""
    view = console.view
    calls = []
    monkeypatch.setattr(view.server, "request_share_url", lambda *a, **k: calls.append(a))

    async def ask(url: str, headers: dict, position) -> None:
        async with websockets.connect(
            url, subprotocols=[SUBPROTOCOL], additional_headers=headers
        ) as ws:
            await ws.send(msgspec.msgpack.encode({"type": "ShareUrlRequest"}))
            # A message after it arrives, so the one before would have too.
            await ws.send(camera_message(position))
            await asyncio.to_thread(
                wait_for,
                lambda: (
                    [c.camera.position.tolist() for c in view.server.get_clients().values()]
                    == [position]
                ),
            )
        await asyncio.to_thread(wait_for, lambda: not view.server.get_clients())

    # Straight to viser the request is honoured (the spy sees it) ...
    asyncio.run(ask(f"ws://127.0.0.1:{view.port}", {}, [1.0, 2.0, 3.0]))
    wait_for(lambda: len(calls) == 1)
    # ... through the proxy it is not.
    asyncio.run(ask(f"{console.ws}/view?token=observer-token", {}, [4.0, 5.0, 6.0]))
    time.sleep(0.2)
    assert len(calls) == 1


def test_websocket_accepts_the_token_in_the_query(console):
    async def session() -> None:
        async with websockets.connect(
            f"{console.ws}/view?token=observer-token", subprotocols=[SUBPROTOCOL]
        ) as ws:
            await receive_until(ws, names("/machine/arm"))

    asyncio.run(session())


@pytest.mark.parametrize(
    ("headers", "reason"),
    [
        ({}, "missing or invalid token"),
        ({"Cookie": f"{VIEW_COOKIE}=wrong"}, "missing or invalid token"),
        ({"Authorization": "Bearer wrong"}, "missing or invalid token"),
        (
            {"Cookie": f"{VIEW_COOKIE}=instructor-token", "Origin": "http://elsewhere.example"},
            "cross-origin request",
        ),
    ],
)
def test_websocket_without_a_valid_token_is_closed_for_policy_violation(console, headers, reason):
    async def session() -> websockets.ConnectionClosed:
        async with websockets.connect(
            f"{console.ws}/view", subprotocols=[SUBPROTOCOL], additional_headers=headers
        ) as ws:
            with pytest.raises(websockets.ConnectionClosed) as closed:
                await asyncio.wait_for(ws.recv(), 5.0)
            return closed.value

    closed = asyncio.run(session())
    assert closed.rcvd.code == 1008 and closed.rcvd.reason == reason
    assert not console.view.server.get_clients()


def test_websocket_to_a_view_that_is_not_running_is_closed_try_again_later(console):
    async def session() -> websockets.ConnectionClosed:
        async with websockets.connect(
            f"{console.ws}/down?token=instructor-token", subprotocols=[SUBPROTOCOL]
        ) as ws:
            with pytest.raises(websockets.ConnectionClosed) as closed:
                await asyncio.wait_for(ws.recv(), 5.0)
            return closed.value

    assert asyncio.run(session()).rcvd.code == 1013


# A real browser.


def open_view(browser, base: str, token: str):
    """A page on the 3D view at `base`: refused without the token (401), then loaded with it."""
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    refused = page.goto(f"{base}/view/")
    assert refused is not None and refused.status == 401
    reply = page.goto(f"{base}/view/?token={token}")
    assert reply is not None and reply.status == 200
    page.wait_for_selector("canvas", timeout=20_000)
    return page


def screenshot(page, name: str) -> np.ndarray:
    """The page saved as test-artifacts/`name`, as RGB."""
    import imageio.v3 as iio

    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / name
    page.screenshot(path=str(path))
    return iio.imread(path).astype(float)[..., :3]


def screenshot_rendered(page, name: str, timeout_s: float = 30.0) -> np.ndarray:
    """Screenshots until the machine is in the picture or the time is up; the last one.
    Software WebGL takes seconds for the first frames, which fade in."""
    image = screenshot(page, name)
    end = time.monotonic() + timeout_s
    while not rendered(image) and time.monotonic() < end:
        time.sleep(0.25)
        image = screenshot(page, name)
    return image


def test_headless_chromium_renders_the_view_through_the_proxy(console):
    with chromium() as browser:
        page = open_view(browser, console.http, "observer-token")
        # The client's WebSocket went through the proxy: viser sees one camera.
        wait_for(lambda: len(console.view.server.get_clients()) == 1, timeout=20.0)
        image = screenshot_rendered(page, "view_cfs.png")
    shot = ARTIFACTS / "view_cfs.png"
    assert middle(image).std() > 5.0, f"the 3D canvas is blank: {shot}"
    assert ring_pixels(image) > 50, f"no orange roll ring in {shot}"


def middle(image: np.ndarray) -> np.ndarray:
    """The centre of the page, clear of viser's panel and notifications: the machine is there."""
    h, w, _ = image.shape
    return image[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4]


def rendered(image: np.ndarray) -> bool:
    return middle(image).std() > 5.0 and ring_pixels(image) > 50


def ring_pixels(image: np.ndarray) -> int:
    """Pixels of the roll ring's orange (R high, G between, B low), however it is shaded."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return int(np.count_nonzero((r > 150) & (b < 0.4 * r) & (g > 0.4 * r) & (g < 0.75 * r)))
