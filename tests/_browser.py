"""What the browser test files share: Debian's chromium driven by Playwright (its own browser
download does not work here), and the guard that keeps a page to the server under test (the
operator page must load nothing from a CDN)."""
from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import pytest

CHROMIUM = Path("/usr/bin/chromium")
#: swiftshader: WebGL (plotly's 3-D scene) without a GPU; the page itself composited in software
#: (SwiftShader compositing every frame cost ~15% of a page load: 6.65 s -> 5.7 s mean of 6 loads
#: each, alternating, /tmp script against one server); WebGL still draws (test_ui_browser's
#: screenshot check reads the 3-D region)
CHROMIUM_ARGS = ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-gpu-compositing"]


@contextmanager
def launch_browser() -> Iterator[Any]:
    """A headless chromium for one test module; a missing chromium fails (the README's setup
    installs it), a missing playwright package skips."""
    sync_api = pytest.importorskip("playwright.sync_api")
    if not CHROMIUM.exists():
        pytest.fail("Debian's chromium is missing: run scripts/setup.sh (apt-get install chromium)")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


def keep_to_loopback(pg: Any, foreign: list[str]) -> None:
    """Abort every request of ``pg`` that leaves this machine's loopback, noting its URL in
    ``foreign`` for the test to assert on."""

    def only_this_server(route: Any) -> Any:
        if urlparse(route.request.url).hostname not in ("127.0.0.1", "localhost"):
            foreign.append(route.request.url)
            return route.abort()
        return route.continue_()

    pg.route("**/*", only_this_server)
