"""The 3D view through the real console's own port (`centrifuge serve`), in headless Chromium.

The page is refused without a token; with one, it renders the machine and follows a live run: the
picture moves as the arm turns (viser draws its labels inside the canvas, so the scene's poses
themselves are checked against the kinematics in tests/test_scene.py).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from tests.browser import chromium
from tests.service_harness import OBSERVER, ServerProcess, wait_for
from tests.test_view_proxy import middle, open_view, rendered, screenshot, screenshot_rendered


@pytest.fixture(scope="module")
def console(tmp_path_factory):
    server = ServerProcess(tmp_path_factory.mktemp("view") / "console.db", time_scale=1.0)
    yield server
    server.stop()


def test_the_view_follows_a_live_run_through_the_console_port(console):
    api = console.client("instructor")
    assert api.post("/api/run", json={"profile_id": "ror-7g", "trainee": "view"}).status_code == 202
    try:
        with chromium() as browser:
            page = open_view(browser, console.base, OBSERVER)
            wait_for(lambda: api.get("/api/run").json()["phase"] == "profile", 60.0, "the profile")
            first = screenshot_rendered(page, "view_console_live.png")
            time.sleep(1.0)
            second = screenshot(page, "view_console_live_1s_later.png")
    finally:
        api.post("/api/run/abort", json={"reason": "test over"})
    assert rendered(first), (
        "the machine is not in the picture (test-artifacts/view_console_live.png)"
    )
    moved = np.abs(middle(second) - middle(first)).max(axis=-1) > 30.0
    assert moved.mean() > 0.001, "the view did not follow the turning arm"
