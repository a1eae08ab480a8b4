"""The operator page as a new operator meets it (issue 20's fourteen defects), in a real browser
(Playwright driving Debian's chromium) against a real ``corridor serve`` process and its
built-in vehicle. Every wait is on the page's state (a selector, a text, plotly's data), never
a fixed sleep, so the tests hold on a loaded 2-core machine.

One server for the module with a 20x vehicle, and one with a 2x vehicle for the flights a test
stops midway (01, 03: ``slow_server``); test 14 starts a token-only server of its own. Plans and
flights the tests need are made through the API (the page is what is under test) except where
the page's own handling is the point. Screenshots of
the fixed page (1400x900 and 390x844) go to docs/ when CORRIDOR_UPDATE_SCREENSHOT=1."""
from __future__ import annotations

import json
import os
import re
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from _browser import keep_to_loopback

from service.testing import ServerProcess

DOCS = Path(__file__).resolve().parent.parent / "docs"
# a flight that is still running when the test stops it: 600 s (vehicle time) at the start and
# at each of scene1's inspection points, 300 s of wall time each on ``slow_server``'s 2x vehicle
LONG_HOLD = {"takeoff_hold_s": 600.0, "hold_s": 600.0}

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1500)]  # a server and a browser: out of the inner loop
# Every wait bounds a failure only (a passing test waits as long as the page takes): x3 for a
# machine shared by several test runs; CORRIDOR_UI_WAIT_FACTOR=1 makes a failing run fail fast.
WAIT_FACTOR = float(os.environ.get("CORRIDOR_UI_WAIT_FACTOR", "3"))
LOAD_MS = int(130_000 * WAIT_FACTOR)  # loading the page with plotly: ~130 s when 8 test runs share 2 cores


# ---------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with ServerProcess(tmp_path_factory.mktemp("serve-ui-op"), workers=2,
                       env={"CORRIDOR_SIM_SPEEDUP": "20", "CORRIDOR_PUBLIC_READS": "1",
                            "CORRIDOR_FLIGHT_TIME_LIMIT_S": "20000"}) as s:
        yield s


@pytest.fixture(scope="module")
def slow_server(tmp_path_factory):
    """The server of the flights that tests 01 and 03 stop midway. A flying vehicle costs CPU in
    proportion to its speed-up (its telemetry is timed in vehicle time: the vehicle, the tlog
    relay and MAVSDK handle 20x the messages at 20x): held at the module server's 20x for the
    minute the page's loads and waits take, such a flight kept about one core busy (31 CPU-s in
    30 s, against 14 at 5x), which the other worker's tests then lacked. At 2x the long holds
    still outlast any page load."""
    with ServerProcess(tmp_path_factory.mktemp("serve-ui-op-slow"), workers=1,
                       env={"CORRIDOR_SIM_SPEEDUP": "2", "CORRIDOR_PUBLIC_READS": "1",
                            "CORRIDOR_FLIGHT_TIME_LIMIT_S": "20000"}) as s:
        yield s


def _open(browser, server, width=1400, height=900, token=True):
    ctx = browser.new_context(viewport={"width": width, "height": height})
    ctx.set_default_timeout(int(100_000 * WAIT_FACTOR))  # any action (plotly's load: 30+ s on a shared machine)
    ctx.set_default_navigation_timeout(LOAD_MS)
    pg = ctx.new_page()
    pg.foreign, pg.errors, pg.console, pg.responses = [], [], [], []
    keep_to_loopback(pg, pg.foreign)
    pg.on("pageerror", lambda e: pg.errors.append(str(e)))
    pg.on("console", lambda m: pg.console.append(f"{m.type}: {m.text}"))
    pg.on("response", lambda r: pg.responses.append(r))
    if token:  # as an operator who entered it before in this tab (the page keeps it in sessionStorage;
        # localStorage too, where a page before the token-per-tab change looks: docs/ui-fails-before-fix.md)
        tok = json.dumps(server.token)
        pg.add_init_script(f"sessionStorage.setItem('corridor-token', {tok}); localStorage.setItem('corridor-token', {tok})")
    pg.goto(server.base + "/")
    pg.wait_for_selector("body[data-ready='1']", timeout=LOAD_MS)
    return ctx, pg


@contextmanager
def _fresh_page(browser, server):
    """A new operator's page (its own browser context) on the loaded page; on the way out, the
    page raised no error and asked no other host for anything."""
    ctx, pg = _open(browser, server)
    try:
        yield pg
        assert pg.errors == [], pg.errors
        assert pg.foreign == [], pg.foreign
    finally:
        ctx.close()


@pytest.fixture()
def page(browser, server):
    with _fresh_page(browser, server) as pg:
        yield pg


@pytest.fixture(scope="module")
def plan1_page(browser, server, plan1):
    """One page with plan1 opened, for the tests that only read it (04, 05 and the plotly/favicon
    responses of 14): each page load costs plotly's parse and a first WebGL draw (~7 s here)."""
    with _fresh_page(browser, server) as pg:
        _open_plan(pg, plan1["id"])
        yield pg


def _wait(pg, js: str, what: str, timeout_s: float = 100, arg=None) -> None:
    """Wait for the page's state ``js``; the limit (x3 for a machine shared by several test runs;
    CORRIDOR_UI_WAIT_FACTOR sets it) only bounds a failure: a passing test waits as long as the
    page takes."""
    timeout_s *= WAIT_FACTOR
    try:
        pg.wait_for_function(js, arg=arg, timeout=timeout_s * 1000)
    except Exception as exc:
        raise AssertionError(f"{what} not within {timeout_s} s; plan: {_text(pg, '#plan-status')!r}, flight: "
                             f"{_text(pg, '#flight-status')!r}, message: {_text(pg, '#message')!r}") from exc


def _text(pg, sel: str) -> str:
    return pg.text_content(sel) or ""


def _wait_text(pg, sel: str, needle: str, timeout_s: float = 180) -> None:
    _wait(pg, "([s, n]) => (document.querySelector(s).textContent || '').includes(n)", f"{sel} showing {needle!r}",
          timeout_s, [sel, needle])


def _traces(pg, div: str = "scene3d") -> list[dict]:
    return pg.evaluate(f"(document.getElementById('{div}').data || []).map(t => ({{name: t.name, n: (t.x || []).length}}))")


def _wait_until_done(client, kind: str, id_: str, timeout_s: float = 400) -> dict:
    t0 = time.time()
    while time.time() - t0 < timeout_s:
        d = client.get(f"/{kind}/{id_}").json()
        if d["status"] not in ("queued", "running"):
            return d
        time.sleep(0.5)
    raise AssertionError(f"{kind} {id_} still {d['status']} after {timeout_s} s")


def _map(server, map_id: str) -> dict:
    """GET /maps's entry (GET /maps/{id} computes octree statistics first: slow on a busy machine)."""
    return next(m for m in server.client(timeout=120).get("/maps").json()["maps"] if m["id"] == map_id)


def _plan(server, **req) -> dict:
    with server.client(timeout=120) as c:
        r = c.post("/plans", json={"map_id": "scene1", "population": 12, "iterations": 8, "waypoints": 5, **req})
        assert r.status_code == 202, r.text
        d = _wait_until_done(c, "plans", r.json()["id"])
    assert d["status"] == "done", d
    return d


def _free_vehicle(server) -> None:
    """No flight left running by an earlier test (one that failed midway): stopped and ended."""
    with server.client(timeout=120) as c:
        for f in c.get("/flights?status=running").json()["flights"] + c.get("/flights?status=queued").json()["flights"]:
            c.delete(f"/flights/{f['id']}")
            _wait_until_done(c, "flights", f["id"])


@pytest.fixture(scope="module")
def plan1(server) -> dict:
    """scene1 with its first inspection point only: not the scene's default mission."""
    sc = _map(server, "scene1")["scene"]
    return _plan(server, start=sc["start"], inspection_points=sc["inspection_points"][:1], end=sc["end"])


@pytest.fixture(scope="module")
def mission_plan(slow_server) -> dict:
    """scene1's own mission (several inspection points to hold at) on ``slow_server``: with
    LONG_HOLD its flight holds >= 4 x 600 s of vehicle time, 20 minutes at 2x (tests 01, 03)."""
    plan = _plan(slow_server)
    assert len(plan["request"]["fixed_points"]) >= 4
    return plan


def _open_plan(pg, plan_id: str) -> None:
    """Open a plan from the list and wait until the page says it is done and has drawn its 3-D
    view. Only that: a test of one defect must not stop at another's fix (the obstacle trace is
    test_04's, ``_wait_obstacles``), so each test fails at its own assertion on a page without it."""
    _wait(pg, "id => [...document.querySelectorAll('#plan-select option')].some(o => o.value === id)",
          "the plan in the list", 60, plan_id)
    pg.select_option("#plan-select", plan_id)
    _wait_text(pg, "#plan-status", f"plan {plan_id}: done", 120)
    _wait(pg, "(document.getElementById('scene3d').data || []).some(t => /path/i.test(t.name || ''))",
          "the planned path drawn in 3-D", 120)


def _wait_obstacles(pg) -> None:
    """The obstacles near the path drawn as their own trace (defect 4), after the rest of the view."""
    _wait(pg, "document.getElementById('scene3d').data.some(t => (t.name || '').startsWith('obstacles within'))",
          "the obstacles near the path drawn", 120)


def _table_points(pg) -> list[list[float]]:
    return pg.evaluate("[...document.querySelectorAll('#points-table tbody tr')].map(r => "
                       "[...r.querySelectorAll('input')].map(i => parseFloat(i.value)))")


# ---------------------------------------------------------------------------------- 1
@pytest.mark.slow
def test_01_reload_mid_flight_reattaches_and_stop_works(browser, slow_server, mission_plan):
    """A flight running on the server is shown (and can be stopped) after a reload; the vehicle
    list says busy while it flies and not after. Also 3: the stopped flight's partial report
    and downloads, the Stop said as information, not as a red error."""
    plan1 = mission_plan
    _free_vehicle(slow_server)
    with slow_server.client(timeout=120) as c:
        r = c.post("/flights", json={"plan_id": plan1["id"], "vehicle": "sim", "profile": LONG_HOLD})
        assert r.status_code == 202, r.text
        fid = r.json()["id"]
    assert [f["id"] for f in slow_server.client(timeout=120).get("/flights?status=running").json()["flights"]
            + slow_server.client(timeout=120).get("/flights?status=queued").json()["flights"]] == [fid]
    ctx, pg = _open(browser, slow_server)
    try:
        for reload in (False, True):  # the first load, then a reload mid-flight
            if reload:
                pg.reload()
                pg.wait_for_selector("body[data-ready='1']", timeout=LOAD_MS)
            _wait_text(pg, "#flight-status", f"flight {fid}", 60)
            assert pg.is_enabled("#stop-btn") and not pg.is_enabled("#fly-btn")
            assert _text(pg, "#plan-status").startswith(f"plan {plan1['id']}: done")
            assert "busy" in _text(pg, "#vehicle-select")
        _wait(pg, "document.getElementById('scene3d').data.some(t => (t.name || '').startsWith('flown track'))",
              "the live track", 120)
        # 5: the XTE plot is live while the vehicle flies (the distance to the planned path)
        _wait(pg, "(document.getElementById('xte').data || []).length > 0 && document.getElementById('xte').data[0].y.length > 0",
              "the live XTE plot", 120)
        assert pg.is_enabled("#stop-btn") and "live" in pg.evaluate("document.getElementById('xte').layout.title.text")
        pg.click("#stop-btn")
        _wait_text(pg, "#flight-status", "stopped", 180)
        assert slow_server.client(timeout=120).get(f"/flights/{fid}").json()["status"] == "cancelled"
        # 1: the vehicle is free again, and the page says so without a reload
        _wait(pg, "!document.getElementById('vehicle-select').textContent.includes('busy')", "busy cleared", 30)
        assert pg.is_enabled("#fly-btn") and not pg.is_enabled("#stop-btn")
        _assert_stopped_flights_report(pg, fid)      # 3, for a flight the page re-attached to
        assert pg.errors == []
    finally:
        ctx.close()
        _free_vehicle(slow_server)


def _assert_stopped_flights_report(pg, fid: str) -> None:
    """Defect 3: a stopped flight's partial report and its downloads on the page; the Stop is
    said as information (blue), not as an error (red)."""
    _wait_text(pg, "#report-summary", "cross-track", 120)
    assert "partial report" in _text(pg, "#report-note")
    assert pg.is_visible("#report-links")
    assert pg.get_attribute("#message", "class") == "info" and "stopped by request" in _text(pg, "#message")
    with pg.expect_download(timeout=60_000) as dl:
        pg.click("#track-csv")
    assert dl.value.suggested_filename == f"{fid}-track.csv"
    assert Path(dl.value.path()).read_text().count("\n") > 5


# ---------------------------------------------------------------------------------- 2
@pytest.mark.slow
def test_02_opening_a_plan_shows_its_points_flights_and_replans_them(page, server, plan1, page_flight):
    """``page_flight`` (plan1 flown from another page, tests 06, 08, 09) gives plan1 the flight
    this page must list: no flight of its own."""
    fixed = plan1["request"]["fixed_points"]
    assert len(fixed) == 3  # start, one inspection point, end: not scene1's default mission
    _open_plan(page, plan1["id"])
    assert np.allclose(_table_points(page), fixed, atol=0.006), (_table_points(page), fixed)
    labels = page.eval_on_selector_all("#points-table tbody th", "hs => hs.map(h => h.textContent)")
    assert labels == ["start", "P1", "end"]
    # the plan's flights are listed
    flights = server.client(timeout=120).get(f"/flights?plan_id={plan1['id']}").json()["flights"]
    assert flights
    listed = page.eval_on_selector_all("#plan-flights-list button", "bs => bs.map(b => b.dataset.flight)")
    assert listed == [f["id"] for f in flights]
    # Plan re-plans the same mission with the same parameters
    page.click("#plan-btn")
    _wait(page, "id => !document.getElementById('plan-status').textContent.startsWith('plan ' + id)", "a new plan", 60,
          plan1["id"])
    new_id = _text(page, "#plan-status").split()[1].rstrip(":")
    d = _wait_until_done(server.client(timeout=120), "plans", new_id)
    assert np.allclose(d["request"]["fixed_points"], fixed, atol=0.006), (d["request"]["fixed_points"], fixed)
    for k in ("population", "iterations", "waypoints", "seed", "algorithm"):
        assert d["request"][k] == plan1["request"][k], k
    _wait_text(page, "#plan-status", f"plan {new_id}: done", 120)


# ---------------------------------------------------------------------------------- 4
def _polyline_distance(points, line):
    best = np.full(len(points), np.inf)
    for a, b in zip(line[:-1], line[1:], strict=False):
        ab = b - a
        u = np.clip(((points - a) @ ab) / (ab @ ab), 0, 1)
        best = np.minimum(best, np.linalg.norm(points - (a + u[:, None] * ab), axis=1))
    return best


def test_04_obstacles_near_the_path_at_full_density_and_scaling_stated(plan1_page, server, plan1):
    from mapping.scenes import load_scene

    page = plan1_page
    _wait_obstacles(page)
    g = load_scene("scene1").map.grid
    centres = g.index_to_world(g.occupied_indices())
    near = int((_polyline_distance(centres, np.asarray(plan1["result"]["waypoints"])) <= 1.0).sum())
    assert near > 50  # scene1's path passes trays, supports and the column within a metre
    tr = {t["name"]: t["n"] for t in _traces(page)}
    name = next(n for n in tr if n.startswith("obstacles within 1.0 m"))
    assert tr[name] == near, (tr[name], near)
    walls = next(n for n in tr if n.startswith("walls"))
    colours = page.evaluate("(() => { const d = document.getElementById('scene3d').data; return ["
                            f"d.find(t => t.name === {json.dumps(walls)}).marker.color, "
                            f"d.find(t => t.name === {json.dumps(name)}).marker.colorscale]; }})()")
    assert colours[0] == "#9aa0a6" and colours[1] == "YlOrRd"  # walls grey, obstacles a warm scale
    # scene1 is 75 m x 3 m x 6.5 m: not to scale, and the title says by how much
    lay = page.evaluate("(() => { const l = document.getElementById('scene3d').layout; return "
                        "{mode: l.scene.aspectmode, r: l.scene.aspectratio, title: l.title.text}; })()")
    b = np.asarray(_map(server, "scene1")["bounds"])
    ext = b[1] - b[0]
    if lay["mode"] != "data":
        r = np.asarray([lay["r"]["x"], lay["r"]["y"], lay["r"]["z"]])
        stretch = (r / r[0]) / (ext / ext[0])
        for axis, s in zip("yz", stretch[1:], strict=True):
            if s > 1.01:
                assert f"{axis} stretched x{s:.1f}" in lay["title"], lay["title"]


# ---------------------------------------------------------------------------------- 3
@pytest.mark.slow
def test_03_a_stopped_flight_shows_its_partial_report_and_downloads(browser, slow_server, mission_plan):
    """A flight flown from the page and stopped there shows its partial report and downloads, and
    the Stop is said as information (blue), not as a red error. The flight must still be flying
    when Stop is pressed, on any machine: the page's own request gets the long holds on its way
    to the server (the page sends no profile; everything else it sends is unchanged), so
    ``slow_server``'s 2x vehicle holds at each of the mission's points for longer than any
    machine takes to show the track."""
    _free_vehicle(slow_server)
    sent = []

    def long_hold(route):
        body = json.loads(route.request.post_data or "{}")
        sent.append(dict(body))
        return route.continue_(post_data=json.dumps({**body, "profile": LONG_HOLD}))

    try:
        with _fresh_page(browser, slow_server) as pg:
            pg.route("**/flights", lambda r: long_hold(r) if r.request.method == "POST" else r.continue_())
            _open_plan(pg, mission_plan["id"])
            pg.click("#fly-btn")
            _wait(pg, "(document.getElementById('scene3d').data || []).some(t => (t.name || '').startsWith('flown track'))",
                  "the live track", 120)
            assert len(sent) == 1 and sent[0]["plan_id"] == mission_plan["id"] and "profile" not in sent[0], sent
            fid = _text(pg, "#flight-status").split()[1].rstrip(":")
            pg.click("#stop-btn")
            _wait_text(pg, "#report-summary", "cross-track", 120)
            assert slow_server.client(timeout=120).get(f"/flights/{fid}").json()["status"] == "cancelled"
            _assert_stopped_flights_report(pg, fid)
    finally:
        _free_vehicle(slow_server)


# ---------------------------------------------------------------------------------- 5
@pytest.mark.slow
def test_05_status_fly_and_stop_stay_in_view_with_the_3d_view(plan1_page):
    """The control bar keeps status, Fly and Stop in view with the 3-D view at 1400x900, at the
    top and scrolled down (sticky). The live XTE plot: test 01, whose flight lasts long enough."""
    page = plan1_page
    vh = 900
    for scroll in (0, 2000):
        page.evaluate(f"window.scrollTo(0, {scroll})")
        for sel in ("#fly-btn", "#stop-btn", "#flight-status", "#plan-status"):
            box = page.locator(sel).bounding_box()
            assert box and 0 <= box["y"] and box["y"] + box["height"] <= vh, (sel, scroll, box)
    page.evaluate("window.scrollTo(0, 0)")
    s3 = page.locator("#scene3d").bounding_box()
    assert s3["y"] + 0.8 * s3["height"] <= vh  # most of the 3-D view is on screen with the buttons


@pytest.fixture(scope="module")
def page_flight(browser, server, plan1):
    """plan1 flown from the page to its report, with every text the flight status showed on the
    way (a MutationObserver): the page and those texts, for tests 06, 08 and 09."""
    _free_vehicle(server)
    ctx, pg = _open(browser, server)
    _open_plan(pg, plan1["id"])
    pg.evaluate("""window.seen = []; new MutationObserver(() => {
        const t = document.getElementById('flight-status').textContent; if (window.seen.at(-1) !== t) window.seen.push(t);
      }).observe(document.getElementById('flight-status'), {childList: true, characterData: true, subtree: true});""")
    pg.click("#fly-btn")
    _wait(pg, "(document.getElementById('report-summary').textContent || '').includes('cross-track')",
          "the report", 400)
    yield pg, pg.evaluate("window.seen")
    assert pg.errors == [], pg.errors
    assert pg.foreign == [], pg.foreign
    ctx.close()


# ---------------------------------------------------------------------------------- 6
@pytest.mark.slow
def test_06_axis_titles_with_units_modebar_clear_of_titles_and_a_coloured_track(page_flight, tmp_path):
    page, _ = page_flight
    titles = page.evaluate("""(() => { const g = id => document.getElementById(id).layout; return {
        cx: g('convergence').xaxis.title.text, cy: g('convergence').yaxis.title.text,
        ex: g('xte').xaxis.title.text, ey: g('xte').yaxis.title.text,
        s: ['xaxis', 'yaxis', 'zaxis'].map(a => g('scene3d').scene[a].title.text)}; })()""")
    assert titles["s"] == ["x east (m)", "y north (m)", "z up (m)"]
    for k in ("cx", "cy", "ex", "ey"):
        assert re.search(r"\(.+\)", titles[k]), titles
    # the rendered axis titles (plotly draws them only from {text: ...})
    assert page.locator("#xte .xtitle").text_content() == "t since arming (s)"
    assert page.locator("#convergence .ytitle").text_content().startswith("cost F")
    # the modebar does not cover a plot's title
    for div in ("scene3d", "convergence", "xte"):
        page.hover(f"#{div}")
        t = page.locator(f"#{div} .gtitle").bounding_box()
        mb = page.locator(f"#{div} .modebar").bounding_box()
        assert t and mb and (t["x"] + t["width"] <= mb["x"] or mb["y"] + mb["height"] <= t["y"]), (div, t, mb)
    # the flown track's legend swatch is coloured, and plotly logged no colour error
    swatch = page.evaluate("""(() => { const items = [...document.querySelectorAll('#scene3d .legend .traces')];
        const it = items.find(e => e.textContent.startsWith('flown track'));
        return it ? getComputedStyle(it.querySelector('path')).stroke : null; })()""")
    assert swatch and swatch not in ("rgb(0, 0, 0)", "none"), swatch
    assert not [m for m in page.console if "Invalid color" in m], page.console
    # the fixed page at 1400x900 (docs/) with the flown track, report and plots
    shot = DOCS / "operator-page.png" if os.environ.get("CORRIDOR_UPDATE_SCREENSHOT") == "1" else tmp_path / "op.png"
    page.evaluate("window.scrollTo(0, 0)")
    page.screenshot(path=str(shot))


# ---------------------------------------------------------------------------------- 8
@pytest.mark.slow
def test_08_the_flight_status_never_says_item_22_of_21_or_done_done(page_flight):
    page, seen = page_flight
    for s in seen:
        m = re.search(r"item (\d+) of (\d+)", s)
        assert not m or int(m.group(1)) <= int(m.group(2)), s
        assert "done, done" not in s, s
    assert _text(page, "#flight-status").endswith(": done"), seen


# ---------------------------------------------------------------------------------- 9
@pytest.mark.slow
def test_09_report_legs_are_named_by_the_pages_points(page_flight):
    page, _ = page_flight
    legs = page.eval_on_selector_all("#legs-table tbody td:first-child", "ts => ts.map(t => t.textContent)")
    assert legs[1:] == ["start -> P1", "P1 -> end"], legs
    assert not any("point" in n for n in legs[1:]), legs


# ---------------------------------------------------------------------------------- 7
def test_07_input_errors_at_the_field_and_the_plan_kept(page, server, plan1):
    _open_plan(page, plan1["id"])
    assert page.is_enabled("#fly-btn")
    page.fill("#population", "4")  # gspsode needs 8: the server says so (422, body.population)
    page.click("#plan-btn")
    _wait(page, "!document.getElementById('population-error').hidden", "the population's error", 30)
    assert "at least 8" in _text(page, "#population-error")
    assert page.get_attribute("#population", "aria-invalid") == "true"
    assert page.is_hidden("#message")                       # not the top banner
    assert page.is_enabled("#fly-btn")                      # the previous plan can still be flown
    assert "not planned" in _text(page, "#plan-status") and plan1["id"] in _text(page, "#plan-status")
    # a point outside the map: said at the point (the server's 400 names point 0)
    page.fill("#population", "12")
    page.fill("#points-table input[data-i='0'][data-j='2']", "-50")
    page.dispatch_event("#points-table input[data-i='0'][data-j='2']", "change")
    page.click("#plan-btn")
    _wait(page, "!document.getElementById('points-error').hidden", "the point's error", 30)
    assert _text(page, "#points-error").startswith("start:"), _text(page, "#points-error")
    assert page.get_attribute("#points-table input[data-i='0'][data-j='2']", "aria-invalid") == "true"
    assert page.is_hidden("#population-error") and page.is_hidden("#message")
    # a field the browser can check itself (not a number): said there, nothing sent
    page.fill("#iterations", "")
    page.click("#plan-btn")
    _wait(page, "!document.getElementById('iterations-error').hidden", "the iterations' error", 10)


# ---------------------------------------------------------------------------------- 10
def test_10_clearance_below_the_safety_distance_is_a_warning(browser, server):
    """The page loads after the plan exists (it lists plans when it loads): one load, no reload."""
    # a 6 m x 2 m x 2 m box room; the start 0.35 m from its wall: any path keeps < 0.5 m there
    with server.client(timeout=120) as c:
        m = c.post("/maps", json={"name": "narrow room", "resolution": 0.05, "bounds": [[0, 0, 0], [6, 2, 2]],
                                  "boxes": [{"min": [0, 0, 0], "max": [6, 0.2, 2]}, {"min": [0, 1.8, 0], "max": [6, 2, 2]}]})
        assert m.status_code == 201, m.text
    plan = _plan(server, map_id=m.json()["id"], start=[0.5, 0.55, 1.0], end=[5.5, 1.0, 1.0], safety_distance=0.5,
                 uav_radius=0.25)
    r = plan["result"]
    assert r["uav_radius"] <= r["min_clearance"] < r["safety_distance"], r  # the case under test
    with _fresh_page(browser, server) as page:
        page.select_option("#plan-select", plan["id"])
        _wait_text(page, "#plan-status", f"plan {plan['id']}: done", 120)
        row = page.locator("#cost-table tr[data-row='clearance'] td").nth(1)
        assert row.get_attribute("class") == "warn"
        assert "below the safety distance" in row.text_content()
        # 14: the plan list names the map
        assert "narrow room" in page.locator(f"#plan-select option[value='{plan['id']}']").text_content()


# ---------------------------------------------------------------------------------- 11
def _diagonal_tunnel(path: Path) -> np.ndarray:
    """A 3 m x 3 m tunnel rising 8 m sideways over 20 m: its bounding box's mid-line runs outside it."""
    rng = np.random.default_rng(3)
    s = rng.uniform(0, 20, 60_000)
    side = rng.integers(0, 4, s.size)
    u = rng.uniform(0, 3, s.size)
    y0 = 0.4 * s
    y = np.select([side == 0, side == 1], [y0, y0 + 3.0], y0 + u)
    z = np.select([side == 2, side == 3], [np.zeros_like(u), np.full_like(u, 3.0)], u)
    pts = np.c_[s, y, z]
    path.write_text("\n".join(f"{a:.3f} {b:.3f} {c:.3f}" for a, b, c in pts))
    return pts


def test_11_uploaded_map_points_inside_the_tunnel_and_camera_reset(page, server, tmp_path):
    f = tmp_path / "diagonal.xyz"
    _diagonal_tunnel(f)
    page.evaluate("Plotly.relayout('scene3d', {'scene.camera.eye': {x: 2.5, y: 0.3, z: 2.5}})")
    page.click("#map-section summary")
    page.set_input_files("#upload-file", str(f))
    page.fill("#upload-res", "0.2")
    page.click("#upload-btn")
    # the upload's end: "created", or an error (the banner turns red): a refusal fails at once
    _wait(page, "(m => !m.hidden && (m.textContent.includes('created') || m.className !== 'info'))"
                "(document.getElementById('message'))", "the upload's answer", 240)
    assert "created" in _text(page, "#message"), (_text(page, "#message"), page.console)
    _wait(page, "(document.getElementById('points-table').tBodies[0].rows.length === 2 && "
                "document.getElementById('scene3d').layout.scene.xaxis.range[1] > 19) || "
                "(m => !m.hidden && m.className !== 'info')(document.getElementById('message'))",
          "the new map drawn", 120)
    assert page.get_attribute("#message", "class") == "info" or page.is_hidden("#message"), _text(page, "#message")
    map_id = page.input_value("#map-select")
    assert map_id.startswith("map-")
    pts = _table_points(page)
    for x, y, z in pts:  # inside the tunnel's cross-section at x
        assert 0.4 * x + 0.3 < y < 0.4 * x + 2.7 and 0.3 < z < 2.7, pts
    # the camera frames the new map afresh (the operator had turned it on the previous map)
    _wait(page, "(e => Math.abs(e.x + 0.6) < 1e-6 && Math.abs(e.y + 1.6) < 1e-6 && Math.abs(e.z - 1) < 1e-6)"
                "(document.getElementById('scene3d')._fullLayout.scene.camera.eye)", "the camera reset", 60)
    b = _map(server, map_id)["bounds"]
    assert page.evaluate("document.getElementById('scene3d').layout.scene.yaxis.range") == pytest.approx([b[0][1], b[1][1]])
    # and the page's points plan (the server accepts them as free space)
    page.fill("#population", "8")
    page.fill("#iterations", "2")
    page.fill("#waypoints", "3")
    page.click("#plan-btn")
    # the plan's end, or its refusal or failure (said in the status): either ends the wait
    _wait(page, "(t => /: (done|failed|cancelled)|not planned/.test(t))"
                "(document.getElementById('plan-status').textContent)",
          "the plan's end", 240)
    assert ": done" in _text(page, "#plan-status"), (_text(page, "#plan-status"), _text(page, "#points-error"),
                                                     _text(page, "#message"))


# ---------------------------------------------------------------------------------- 12
def test_12_phone_layout_without_sideways_scrolling(browser, server, plan1):
    ctx, pg = _open(browser, server, 390, 844)
    try:
        _open_plan(pg, plan1["id"])
        assert pg.evaluate("document.scrollingElement.scrollWidth") <= 390
        box = pg.locator("#scene3d").bounding_box()
        assert box["x"] >= 0 and box["x"] + box["width"] <= 390 and box["width"] > 300
        assert box["y"] < 844  # the 3-D view starts on the first screen
        for sel in ("#fly-btn", "#stop-btn"):
            b = pg.locator(sel).bounding_box()
            assert b["x"] + b["width"] <= 390 and b["y"] + b["height"] <= 844, (sel, b)
        if os.environ.get("CORRIDOR_UPDATE_SCREENSHOT") == "1":
            pg.screenshot(path=str(DOCS / "operator-page-phone.png"))
        assert pg.errors == []
    finally:
        ctx.close()


# ---------------------------------------------------------------------------------- 13
def test_13_labels_tab_stops_focus_and_enter(page, server, plan1):
    _open_plan(page, plan1["id"])
    unnamed = page.evaluate("""[...document.querySelectorAll('input, select, button, textarea')].filter(e =>
        !(e.labels && e.labels.length) && !e.getAttribute('aria-label') && !e.getAttribute('aria-labelledby')
        && !(e.tagName === 'BUTTON' && e.textContent.trim().length > 1)).map(e => e.outerHTML.slice(0, 80))""")
    assert unnamed == []
    removes = page.eval_on_selector_all("#points-table button", "bs => bs.map(b => b.getAttribute('aria-label'))")
    assert removes == ["remove P1"]
    tabbable_in_plots = page.evaluate("""[...document.querySelectorAll('#plots a[href], #plots button, #plots [tabindex]')]
        .filter(e => e.tabIndex >= 0).length""")
    assert tabbable_in_plots == 0
    # Enter in a field plans; focus is not lost while it plans nor when it ends
    page.focus("#iterations")
    page.keyboard.press("Enter")
    _wait(page, "id => !document.getElementById('plan-status').textContent.startsWith('plan ' + id)", "a new plan", 60,
          plan1["id"])
    new_id = _text(page, "#plan-status").split()[1].rstrip(":")
    assert page.evaluate("document.activeElement.id") in ("cancel-plan-btn", "fly-btn")  # running, or done already
    _wait_text(page, "#plan-status", f"plan {new_id}: done", 240)
    assert page.evaluate("document.activeElement.id") == "fly-btn"


# ---------------------------------------------------------------------------------- 14
def test_14_plotly_gzip_and_favicon(plan1_page, server):
    page = plan1_page
    js = [r for r in page.responses if r.url.endswith("/ui/vendor/plotly.min.js")]
    assert js and js[0].status == 200 and js[0].headers.get("content-encoding") == "gzip"
    assert int(js[0].headers["content-length"]) < 2_000_000  # 4.8 MB uncompressed
    assert [r.url for r in page.responses if r.status >= 400] == []  # no favicon 404, nothing else either
    assert server.client(timeout=120).get("/favicon.ico").status_code == 200


@pytest.mark.slow
def test_14_no_401_before_the_token(browser, tmp_path):
    """A server whose reads need the token: the page asks for it without sending requests that
    are refused, then lists what it may read."""
    with ServerProcess(tmp_path / "data", workers=1) as srv:
        ctx = browser.new_context(viewport={"width": 1400, "height": 900})
        ctx.set_default_timeout(int(100_000 * WAIT_FACTOR))
        ctx.set_default_navigation_timeout(LOAD_MS)
        pg = ctx.new_page()
        statuses = []
        pg.on("response", lambda r: statuses.append((r.status, r.url)))
        try:
            pg.goto(srv.base + "/")
            pg.wait_for_selector("body[data-token='needed']", timeout=120_000)
            assert [s for s in statuses if s[0] == 401] == []
            pg.fill("#token", srv.token)
            pg.press("#token", "Enter")
            pg.wait_for_selector("body[data-ready='1']", timeout=120_000)
            assert [s for s in statuses if s[0] >= 400] == []
        finally:
            ctx.close()


# ---------------------------------------------------------------------------------- narrow places (409)
@pytest.mark.slow
def test_fly_refused_with_narrow_places_lists_them_and_flies_the_accepted(page, server, plan1):
    """POST /flights answering 409 with ``places`` (the clearance check of the scans work): the
    page lists them, draws them, and flies only once the operator has checked them. The 409 is
    stubbed in the browser (that server side is not merged here); the accepted request then
    goes to the real server without the field it does not know yet."""
    _free_vehicle(server)
    _open_plan(page, plan1["id"])
    wp = plan1["result"]["waypoints"]
    places = [{"segment": 2, "start": wp[2], "end": wp[3], "clearance_m": 0.31, "required_m": 0.4, "narrow": False},
              {"segment": 4, "start": wp[4], "end": wp[5], "clearance_m": 0.28, "required_m": 0.4, "narrow": True}]
    sent = []

    def flights(route):
        body = json.loads(route.request.post_data or "{}")
        sent.append(dict(body))
        if "accept_places" not in body:
            return route.fulfill(status=409, content_type="application/problem+json", body=json.dumps(
                {"type": "about:blank", "title": "Conflict", "status": 409, "places": places,
                 "detail": "the plan keeps less clearance than the UAV radius + tracking margin at 2 places"}))
        body.pop("accept_places")
        return route.continue_(post_data=json.dumps(body))

    page.route("**/flights", lambda r: flights(r) if r.request.method == "POST" else r.continue_())
    page.click("#fly-btn")
    page.wait_for_selector("#places-section:not([hidden])", timeout=30_000)
    assert page.locator("#places-list li").count() == 2
    assert "2 places" in _text(page, "#places-why")
    assert "narrow places" in [t["name"] for t in _traces(page)]
    page.click("#accept-places-btn")  # nothing checked: nothing flown
    assert len(sent) == 1 and "check each place" in _text(page, "#places-why")
    page.check("#place-0")
    page.check("#place-1")
    page.click("#accept-places-btn")
    _wait_text(page, "#flight-status", "flight ", 60)
    assert sent[-1]["accept_places"] == [2, 4]
    assert page.is_hidden("#places-section")
    # the real server runs it: the page follows the flight the server made (the vehicle busy),
    # then it is stopped (flying the mission to its end proves nothing more here)
    fid = _text(page, "#flight-status").split()[1].rstrip(":")
    assert server.client(timeout=120).get(f"/flights/{fid}").json()["plan_id"] == plan1["id"]
    _free_vehicle(server)
    _wait(page, "document.getElementById('stop-btn').disabled", "the flight's end", 400)
