"""Where the operator page keeps the API token (issue 20's decision): an operator's token must
not outlive the tab on a shared console unless asked. Entered once, it stays for that tab's
reloads (sessionStorage) and no other tab sees it; "remember on this device" keeps it for every
tab (localStorage); "forget the token" removes it from both. A real browser (Playwright on
Debian's chromium) against a real ``corridor serve`` whose reads need the token, so a tab
without it visibly asks for it."""
from __future__ import annotations

import os

import pytest

from service.testing import ServerProcess

KEY = "corridor-token"
# every wait bounds a failure only; x3 on a machine shared by several test runs (as test_ui_operator)
WAIT_MS = int(120_000 * float(os.environ.get("CORRIDOR_UI_WAIT_FACTOR", "3")))

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]


def _stores(pg) -> tuple[str | None, str | None]:
    """(sessionStorage, localStorage) values of the token key in this tab."""
    return tuple(pg.evaluate(f"[sessionStorage.getItem('{KEY}'), localStorage.getItem('{KEY}')]"))


def _tab(ctx, base: str, state: str):
    """A new tab of the same browser profile on the page, once it says ``state`` (data-token
    'needed', or data-ready '1')."""
    pg = ctx.new_page()
    pg.goto(base + "/")
    pg.wait_for_selector("body[data-token='needed']" if state == "needed" else "body[data-ready='1']", timeout=WAIT_MS)
    return pg


def test_token_kept_for_the_tab_unless_remembered_and_forgotten_on_request(browser, tmp_path):
    # reads need the token (the default); no maps: what the page keeps of the token is under
    # test, and a page with a map draws its 3-D view on every load (~3 s of a loaded page here)
    with ServerProcess(tmp_path / "data", workers=1, env={"CORRIDOR_SCENES": "[]"}) as srv:
        ctx = browser.new_context(viewport={"width": 1400, "height": 900})
        ctx.set_default_timeout(WAIT_MS)
        ctx.set_default_navigation_timeout(WAIT_MS)
        errors: list[str] = []
        ctx.on("page", lambda p: p.on("pageerror", lambda e: errors.append(str(e))))
        try:
            first = _tab(ctx, srv.base, "needed")
            first.fill("#token", srv.token)
            first.press("#token", "Enter")
            first.wait_for_selector("body[data-ready='1']")
            assert _stores(first) == (srv.token, None)  # this tab only: nothing in localStorage
            assert not first.is_checked("#token-remember")  # not remembered unless asked

            first.reload()  # the same tab keeps it: no question after a reload
            first.wait_for_selector("body[data-ready='1']")
            assert first.input_value("#token") == srv.token

            other = _tab(ctx, srv.base, "needed")  # another tab of the same profile does not see it
            assert other.input_value("#token") == "" and _stores(other) == (None, None)
            other.close()

            first.check("#token-remember")  # asked for: kept for every tab of this device
            assert _stores(first) == (srv.token, srv.token)
            remembered = _tab(ctx, srv.base, "ready")
            assert remembered.input_value("#token") == srv.token and remembered.is_checked("#token-remember")

            remembered.click("#token-forget")  # gone from both stores and from the field
            assert _stores(remembered) == (None, None)
            assert remembered.input_value("#token") == "" and not remembered.is_checked("#token-remember")
            assert "forgotten" in (remembered.text_content("#message") or "")
            remembered.reload()
            remembered.wait_for_selector("body[data-token='needed']")
            assert _tab(ctx, srv.base, "needed").input_value("#token") == ""

            first.uncheck("#token-remember")  # unticking takes it out of localStorage again
            assert _stores(first) == (srv.token, None)
            assert errors == []
        finally:
            ctx.close()
