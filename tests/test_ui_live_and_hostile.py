"""The operator page's script (issue 21 item 7) in a real browser (Playwright on Debian's
chromium) against a real ``corridor serve`` whose reads need the token:

- server strings reach the page as text only: a hostile map name, plan id and error text
  (``<img src=x onerror=...>``) show literally and create no element, run no script;
- the page follows a plan and a flight through their event streams (``GET /plans/{id}/events``,
  ``GET /flights/{id}/events``), not by polling: while the plan runs and the vehicle flies the
  page asks for the plan's and the flight's document once each, at the end (the old page asked
  every second), and still draws the live track.

Every wait is on the page's state, never a fixed sleep."""
from __future__ import annotations

import json
import os
from urllib.parse import urlparse

import pytest
from _browser import keep_to_loopback

from service.testing import ServerProcess

WAIT_MS = int(120_000 * float(os.environ.get("CORRIDOR_UI_WAIT_FACTOR", "3")))
HOSTILE = '<img src=x onerror="window.__pwned=1">'

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1200)]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with ServerProcess(tmp_path_factory.mktemp("serve-ui-live"), workers=1,
                       env={"CORRIDOR_SIM_SPEEDUP": "20"}) as s:  # reads need the token (the default)
        yield s


def _open(browser, server, hostile_maps: bool = False):
    ctx = browser.new_context(viewport={"width": 1400, "height": 900})
    ctx.set_default_timeout(WAIT_MS)
    ctx.set_default_navigation_timeout(WAIT_MS)
    pg = ctx.new_page()
    pg.foreign, pg.errors, pg.requests = [], [], []
    keep_to_loopback(pg, pg.foreign)
    if hostile_maps:  # a map list whose scene1 carries a hostile name (the server's own names are checked)
        def hostile(route):
            r = route.fetch()
            doc = r.json()
            for m in doc["maps"]:
                if m["id"] == "scene1":
                    m["name"] = HOSTILE
            route.fulfill(response=r, body=json.dumps(doc))
        pg.route(f"{server.base}/maps", hostile)
    pg.on("pageerror", lambda e: pg.errors.append(str(e)))
    pg.on("request", lambda r: pg.requests.append((r.method, urlparse(r.url).path)))
    pg.add_init_script(f"sessionStorage.setItem('corridor-token', {json.dumps(server.token)})")
    pg.goto(server.base + "/")
    pg.wait_for_selector("body[data-ready='1']", timeout=WAIT_MS)
    return ctx, pg


def _no_injected_elements(pg) -> None:
    assert pg.evaluate("document.querySelectorAll('img').length") == 0
    assert pg.evaluate("window.__pwned") is None


def test_hostile_map_name_plan_id_and_error_text_show_as_text(browser, server):
    ctx, pg = _open(browser, server, hostile_maps=True)
    try:
        # the map's name in the map list and (after a plan on it) in the plan list: as text
        pg.wait_for_function("n => document.getElementById('map-select').textContent.includes(n)", arg=HOSTILE)
        pg.wait_for_selector("body[data-ready='1']")
        # a hostile plan id: the server's 404 says it back, the page shows the sentence as text
        pg.evaluate("""id => { const o = document.createElement('option'); o.value = id; o.textContent = 'x';
            document.getElementById('plan-select').append(o); }""", HOSTILE)
        pg.select_option("#plan-select", HOSTILE)
        pg.wait_for_function("n => document.getElementById('message').textContent.includes(n)", arg=HOSTILE)
        msg = pg.text_content("#message") or ""
        assert "404" in msg and HOSTILE in msg, msg
        _no_injected_elements(pg)
        # a plan on the hostile-named map: its entry in the plan list names the map as text
        assert pg.input_value("#map-select") == "scene1"
        for field, value in (("population", "12"), ("iterations", "8"), ("waypoints", "5")):
            pg.fill(f"#{field}", value)
        pg.click("#plan-btn")
        pg.wait_for_function("document.getElementById('plan-status').textContent.includes(': done')",
                             timeout=WAIT_MS * 2)
        pg.wait_for_function("n => [...document.querySelectorAll('#plan-select option')].some(o => o.textContent.includes(n))",
                             arg=HOSTILE)
        _no_injected_elements(pg)
        assert pg.errors == [] and pg.foreign == [], (pg.errors, pg.foreign)
    finally:
        ctx.close()


def test_plan_and_flight_followed_by_their_event_streams_not_polled(browser, server):
    ctx, pg = _open(browser, server)
    try:
        pg.fill("#population", "12")
        pg.fill("#iterations", "8")
        pg.fill("#waypoints", "5")
        pg.click("#plan-btn")
        pg.wait_for_function("/plan plan-\\w+: done/.test(document.getElementById('plan-status').textContent)",
                             timeout=WAIT_MS * 2)
        pid = (pg.text_content("#plan-status") or "").split(":")[0].split()[1]
        # the plan's document read once, when its stream said it had ended (a 1 s poll: one a second)
        assert pg.requests.count(("GET", f"/plans/{pid}")) == 1, [r for r in pg.requests if pid in r[1]]
        assert ("GET", f"/plans/{pid}/events") in pg.requests, pg.requests
        pg.wait_for_selector("#fly-btn:not([disabled])")
        pg.click("#fly-btn")
        pg.wait_for_function("document.getElementById('report-summary').textContent.includes('cross-track')",
                             timeout=WAIT_MS * 3)
        fid = next(p.split("/")[2] for m, p in pg.requests if m == "GET" and p.startswith("/flights/flight-"))
        # the flight's document read once, when its stream said it had ended (a 1 s poll: one a second)
        assert pg.requests.count(("GET", f"/flights/{fid}")) == 1, [r for r in pg.requests if fid in r[1]]
        assert ("GET", f"/flights/{fid}/events") in pg.requests, pg.requests
        assert (pg.text_content("#flight-status") or "").endswith(": done")
        # the live track was drawn while it flew (the stream's track events cue the series reads)
        assert int(pg.evaluate("document.body.dataset.liveTrack") or 0) >= 1
        series = [r for r in pg.requests if r == ("GET", f"/flights/{fid}/series")]
        assert len(series) >= 2, pg.requests
        assert pg.errors == [] and pg.foreign == [], (pg.errors, pg.foreign)
    finally:
        ctx.close()
