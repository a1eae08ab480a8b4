"""What the browser test files share: Debian's chromium driven by Playwright (its own browser
download does not work here), and the guard that keeps a page to the server under test (the
operator page must load nothing from a CDN).

One chromium profile per test module, on disk (Playwright's persistent context), not a fresh
incognito context per test: chromium keeps V8's compiled code of a script (plotly's 4.8 MB)
only in a profile on disk, and uses it from the third load of the same script on. A page load
to the page's data-ready took 6.0 s with a new incognito context each time and 3.6-4.0 s from
the third load in one profile on disk (mean of 4 loads each, interleaved, one server, through
/tmp/s12/cpu.lock). The code is used only for a page whose requests are not intercepted
(Playwright's routing turns chromium's HTTP cache off for that page), so the loopback guard
watches the page's requests instead of routing them, and chromium itself resolves no host but
loopback. Each test still gets its own tabs (``Profile.new_context``: new pages, so a fresh
sessionStorage and script state), and what the page keeps in the profile (localStorage,
cookies, IndexedDB) is cleared for every origin the tabs visited when they are closed, so no
test's state reaches another."""
from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import pytest

CHROMIUM = Path("/usr/bin/chromium")
LOOPBACK = ("127.0.0.1", "localhost")
#: swiftshader: WebGL (plotly's 3-D scene) without a GPU; the page itself composited in software
#: (SwiftShader compositing every frame cost ~15% of a page load: 6.65 s -> 5.7 s mean of 6 loads
#: each, alternating, /tmp script against one server); WebGL still draws (test_ui_browser's
#: screenshot check reads the 3-D region). No host name but loopback resolves (the pages' guard
#: below records any other request; this makes it fail without leaving the machine).
CHROMIUM_ARGS = ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-gpu-compositing",
                 "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1, EXCLUDE localhost",
                 # and an address literal (no name to resolve) goes to a proxy on a closed loopback
                 # port, which refuses it; loopback itself bypasses any proxy (chromium's own rule)
                 "--proxy-server=http://127.0.0.1:9"]
#: what a profile's tabs leave behind that another test's page could read
PROFILE_STORAGE = "local_storage,indexeddb,cookies,cache_storage,service_workers,websql"


class Tabs:
    """A test's pages in the module's chromium profile, with the small part of Playwright's
    BrowserContext interface the tests use (new_page, the default timeouts, the "page" event,
    close). ``viewport`` is set on each new page."""

    def __init__(self, ctx: Any, viewport: dict[str, int] | None) -> None:
        self._ctx, self._viewport = ctx, viewport
        self._pages: list[Any] = []
        self._timeout: float | None = None
        self._nav_timeout: float | None = None
        self._on_page: list[Callable[[Any], None]] = []

    def set_default_timeout(self, ms: float) -> None:
        self._timeout = ms
        for pg in self._open_pages():
            pg.set_default_timeout(ms)

    def set_default_navigation_timeout(self, ms: float) -> None:
        self._nav_timeout = ms
        for pg in self._open_pages():
            pg.set_default_navigation_timeout(ms)

    def on(self, event: str, handler: Callable[[Any], None]) -> None:
        if event != "page":
            raise ValueError(f"Tabs.on: only the 'page' event, not {event!r}")
        self._on_page.append(handler)

    def new_page(self) -> Any:
        pg = self._ctx.new_page()
        if self._viewport:
            pg.set_viewport_size(self._viewport)
        if self._timeout is not None:
            pg.set_default_timeout(self._timeout)
        if self._nav_timeout is not None:
            pg.set_default_navigation_timeout(self._nav_timeout)
        self._pages.append(pg)
        for handler in self._on_page:
            handler(pg)
        return pg

    def _open_pages(self) -> list[Any]:
        return [pg for pg in self._pages if not pg.is_closed()]

    def close(self) -> None:
        """Close the tabs and clear what their origins stored in the profile."""
        origins = {f"{u.scheme}://{u.netloc}" for u in (urlparse(pg.url) for pg in self._pages)
                   if u.scheme in ("http", "https")}
        pages = self._open_pages()
        helper = None if pages else self._ctx.new_page()
        cdp = self._ctx.new_cdp_session(pages[0] if pages else helper)
        try:
            for origin in sorted(origins):
                cdp.send("Storage.clearDataForOrigin", {"origin": origin, "storageTypes": PROFILE_STORAGE})
        finally:
            cdp.detach()
            for pg in [*pages, *([helper] if helper else [])]:
                pg.close()


class Profile:
    """The module's chromium profile: ``new_context`` gives a test its own tabs in it."""

    def __init__(self, ctx: Any) -> None:
        self._ctx = ctx

    def new_context(self, viewport: dict[str, int] | None = None) -> Tabs:
        return Tabs(self._ctx, viewport)


@contextmanager
def launch_browser() -> Iterator[Profile]:
    """A headless chromium with a profile on disk for one test module (downloads accepted); a
    missing chromium fails (the README's setup installs it), a missing playwright package skips."""
    sync_api = pytest.importorskip("playwright.sync_api")
    if not CHROMIUM.exists():
        pytest.fail("Debian's chromium is missing: run scripts/setup.sh (apt-get install chromium)")
    with tempfile.TemporaryDirectory(prefix="corridor-chromium-") as profile, sync_api.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(profile, executable_path=str(CHROMIUM), args=CHROMIUM_ARGS,
                                                   headless=True, accept_downloads=True,
                                                   viewport={"width": 1400, "height": 900})
        try:
            yield Profile(ctx)
        finally:
            ctx.close()


def keep_to_loopback(pg: Any, foreign: list[str]) -> None:
    """Note in ``foreign`` the URL of every request of ``pg`` to a host other than this
    machine's loopback, for the test to assert on (chromium resolves no other host name:
    CHROMIUM_ARGS). Watched, not routed: routing would turn the HTTP cache off for the page."""

    def note_foreign(request: Any) -> None:
        u = urlparse(request.url)
        if u.scheme in ("http", "https", "ws", "wss") and u.hostname not in LOOPBACK:
            foreign.append(request.url)

    pg.on("request", note_foreign)
