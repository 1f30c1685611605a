"""The real browser of the browser tests: Debian's Chromium, headless, driven by Playwright."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    # WebGL without a GPU: SwiftShader, which Chromium only falls back to on its own for now.
    "--enable-unsafe-swiftshader",
]
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"
"""Screenshots the browser tests save."""


@contextlib.contextmanager
def chromium() -> Iterator:
    """A headless Chromium (a Playwright Browser). Missing, the test fails rather than skips: the
    README's test command installs it (tests/ensure-chromium.sh)."""
    if not CHROMIUM.exists():
        pytest.fail(
            f"{CHROMIUM} is missing: sh tests/ensure-chromium.sh installs Debian's Chromium"
        )
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()
