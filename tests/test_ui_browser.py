"""The operator page in a real browser (Playwright driving Debian's chromium) against a real
``corridor serve`` process: load the page, plan scene2, watch the path appear, fly it on the
built-in vehicle, read the report on the page, start a second flight and stop it midway.
Every request the page makes must go to this server: no CDN. (The README's screenshots come
from tests/test_ui_operator.py.)

Needs ``apt-get install chromium`` (scripts/setup.sh does it) and the ``playwright`` package;
Playwright's own browser download is not used."""
from __future__ import annotations

import time
from pathlib import Path

import pytest
from _browser import keep_to_loopback

from service.testing import ServerProcess

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]  # generous: the machine is shared; ~90 s when it is not


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    # the demo setting: reads open, writes need the token (what the page test walks through)
    with ServerProcess(tmp_path_factory.mktemp("serve-ui"), workers=2,
                       env={"CORRIDOR_SIM_SPEEDUP": "20", "CORRIDOR_PUBLIC_READS": "1"}) as s:
        yield s


@pytest.fixture()
def page(browser, server):
    ctx = browser.new_context(viewport={"width": 1500, "height": 1150})
    pg = ctx.new_page()
    foreign, errors = [], []
    keep_to_loopback(pg, foreign)
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.foreign, pg.errors = foreign, errors
    yield pg
    ctx.close()


def _text(pg, sel: str) -> str:
    return pg.text_content(sel) or ""


def _wait_text(pg, sel: str, needle: str, timeout_s: float) -> None:
    try:
        pg.wait_for_function("([s, n]) => (document.querySelector(s).textContent || '').includes(n)",
                             arg=[sel, needle], timeout=timeout_s * 1000)
    except Exception as exc:  # say what the page showed instead
        raise AssertionError(f"{sel} did not show {needle!r} within {timeout_s} s; plan: {_text(pg, '#plan-status')!r}, "
                             f"flight: {_text(pg, '#flight-status')!r}, message: {_text(pg, '#message')!r}") from exc


def _trace_names(pg, div: str) -> list[str]:
    return pg.evaluate(f"(document.getElementById('{div}').data || []).map(t => t.name)")


def test_docs_load_offline(page, server):
    """/docs and /redoc render from assets this server serves (the route handler aborts and
    records any request to another host)."""
    page.goto(server.base + "/docs")
    page.wait_for_selector(".swagger-ui .info .title", timeout=180_000)
    assert "corridor-planner" in _text(page, ".swagger-ui .info .title")
    assert page.locator(".opblock").count() > 10  # the operations are listed
    page.goto(server.base + "/redoc")
    page.wait_for_function("document.body.innerText.includes('queue a planning job')", timeout=180_000)
    # ReDoc's bundle asks for its "API docs by Redocly" badge image and removes it when that
    # fails (onError in redoc.standalone.js): nothing the docs need comes from another host
    foreign = [u for u in page.foreign if u != "https://cdn.redoc.ly/redoc/logo-mini.svg"]
    assert foreign == [], f"the docs asked other hosts for {foreign}"
    assert page.errors == []


def test_plan_fly_stop_and_report(page, server, tmp_path):
    shot = tmp_path / "operator-page.png"
    t0 = time.time()
    page.goto(server.base + "/")
    page.wait_for_selector("body[data-ready='1']", timeout=180_000)
    # reads are open, writes need the token: without it the page says so
    page.select_option("#map-select", "scene2")
    page.wait_for_function("document.getElementById('scene3d').data && "
                           "document.getElementById('scene3d').data.some(t => (t.name || '').startsWith('walls'))",
                           timeout=180_000)
    page.click("#plan-btn")
    _wait_text(page, "#message", "API token", 60)
    page.fill("#token", server.token)

    # scene2's mission shows in the editable table: start, 3 inspection points, end
    assert page.locator("#points-table tbody tr").count() == 5
    assert {"start", "inspection points", "end"} <= set(_trace_names(page, "scene3d"))
    page.select_option("#algorithm", "gspsode")
    for sel, v in (("#population", "40"), ("#iterations", "40"), ("#waypoints", "8")):
        page.fill(sel, v)
    page.click("#plan-btn")
    _wait_text(page, "#plan-status", "done", 400)
    marks = {"planned": time.time() - t0}
    plan_id = _text(page, "#plan-status").split()[1].rstrip(":")
    plan = server.client().get(f"/plans/{plan_id}").json()
    assert plan["result"]["breakdown"]["feasible"], plan["result"]["breakdown"]  # the screenshot shows a real path
    assert plan["status"] == "done" and plan["request"]["population"] == 40
    # live progress reached the convergence plot, then the final curve replaced it
    page.wait_for_function("document.getElementById('scene3d').data.some(t => t.name === 'grid reference path')",
                           timeout=180_000)
    assert {"planned path", "grid reference path"} <= set(_trace_names(page, "scene3d"))
    curve = page.evaluate("document.getElementById('convergence').data[0].y")
    assert curve == pytest.approx(plan["result"]["curve"])
    cost_text = _text(page, "#cost-table")
    assert f"{plan['result']['cost']:.2f}" in cost_text and "min clearance" in cost_text and "reference" in cost_text
    for link, fmt in (("#dl-plan", "plan"), ("#dl-wpl", "wpl")):
        href = page.get_attribute(link, "href")
        assert href == f"/plans/{plan_id}/mission?format={fmt}"
        assert server.client().get(href).status_code == 200

    # fly on the built-in vehicle and read the report on the page
    assert "sim" in page.eval_on_selector_all("#vehicle-select option", "os => os.map(o => o.value)")
    page.click("#fly-btn")
    _wait_text(page, "#report-summary", "cross-track", 400)
    summary = _text(page, "#report-summary")
    assert "inspection points reached" in summary and "min clearance" in summary
    legs = page.locator("#legs-table tbody tr")
    assert legs.count() == 1 + 4  # ground -> start, then the 4 legs between scene2's 5 fixed points
    assert "flown track" in _trace_names(page, "scene3d")
    # the track was drawn while the vehicle flew (from GET /flights/{id}/series), not only at the end
    assert int(page.get_attribute("body", "data-live-track") or 0) >= 1
    page.wait_for_function("(document.getElementById('xte').data || []).length > 0", timeout=180_000)
    xte = page.evaluate("(() => { const l = document.getElementById('xte').layout; return {"
                        "n: document.getElementById('xte').data[0].y.length, "
                        "marks: l.shapes.filter(s => s.yref === 'paper').length, "
                        "thr: l.shapes.filter(s => s.yref === 'y').map(s => s.y0), "
                        "notes: (l.annotations || []).map(a => a.text)}; })()")
    assert xte["n"] > 100 and xte["marks"] >= 5  # start, 3 inspection points, end
    # centimetres made visible: the 3-D track is coloured by the report's errors (cm) and the
    # error plot's axis is scaled to them (cm), not to metres
    flight_id = _text(page, "#flight-status").split()[1].rstrip(":")
    series = server.client().get(f"/flights/{flight_id}/series?max_points=2000").json()
    cm = [100 * e for e in series["xte"]]
    drawn = page.evaluate("document.getElementById('scene3d').data.find(t => t.name === 'flown track').line.color")
    assert drawn == pytest.approx(cm)
    y_top = page.evaluate("document.getElementById('xte').layout.yaxis.range[1]")
    thr_cm = 100 * series["threshold_m"]
    assert y_top == pytest.approx(1.12 * (max(max(cm), thr_cm) if thr_cm <= 2 * max(cm) else max(cm)))
    assert page.evaluate("document.getElementById('xte').data[0].y") == pytest.approx(cm)
    # the threshold: a line when the axis reaches it, else named at the top of the plot
    if thr_cm <= y_top:
        assert xte["thr"] == [pytest.approx(thr_cm)]
    else:
        assert xte["thr"] == [] and f"threshold {thr_cm:.0f} cm (above this axis)" in xte["notes"]
    marks["flown"] = time.time() - t0
    page.wait_for_timeout(500)
    page.screenshot(path=str(shot), full_page=True)
    _assert_not_blank(shot)

    # a second flight, stopped midway
    page.click("#fly-btn")
    _wait_text(page, "#flight-status", "reached item", 240)
    assert page.is_enabled("#stop-btn")
    page.click("#stop-btn")
    spec = server.client().get("/openapi.json").json()
    if "delete" in spec["paths"].get("/flights/{flight_id}", {}):
        page.wait_for_function("document.getElementById('stop-btn').disabled", timeout=120_000)
        status = _text(page, "#flight-status")
        assert "done" not in status.split(":")[1].split()[0], status
    else:  # the server cannot stop flights yet: the page must show its answer, not swallow it
        _wait_text(page, "#message", "Stop failed", 120)
        assert "405" in _text(page, "#message") or "404" in _text(page, "#message")
    assert page.foreign == [], f"the page asked other hosts for {page.foreign}"
    assert page.errors == []
    marks["stopped"] = time.time() - t0
    print("browser test, seconds since the page loaded:", {k: round(v, 1) for k, v in marks.items()})


def _assert_not_blank(png: Path) -> None:
    from PIL import Image

    im = Image.open(png).convert("RGB")
    assert im.width >= 1200 and im.height >= 900
    colours = im.getcolors(maxcolors=1 << 20)
    assert colours is None or len(colours) > 500, "the screenshot is (nearly) one colour"
    # the 3-D plot's region is drawn (WebGL worked): many colours there too
    box = im.crop((450, 80, 1450, 560)).quantize(64)
    assert len(box.getcolors()) > 8


def test_upload_a_point_cloud(page, server, tmp_path):
    """Upload from the page: the new map is selected and drawn, with a start and an end to edit."""
    import numpy as np

    g = np.mgrid[0:10:0.1, 0:3:0.1]
    floor = np.c_[g[0].ravel(), g[1].ravel(), np.zeros(g[0].size)]
    ceiling = floor + [0, 0, 3.0]
    w = np.mgrid[0:10:0.1, 0:3:0.1]
    wall = np.c_[w[0].ravel(), np.zeros(w[0].size), w[1].ravel()]
    pts = np.vstack([floor, ceiling, wall, wall + [0, 3.0, 0]])
    f = tmp_path / "tube.xyz"
    f.write_text("\n".join(f"{x:.3f} {y:.3f} {z:.3f}" for x, y, z in pts))
    page.goto(server.base + "/")
    page.wait_for_selector("body[data-ready='1']", timeout=180_000)
    page.fill("#token", server.token)
    page.click("#map-section summary")
    page.set_input_files("#upload-file", str(f))
    page.fill("#upload-res", "0.2")
    page.click("#upload-btn")
    _wait_text(page, "#message", "created", 240)
    # the page selects the new map once its list is read again: the id is read after that
    page.wait_for_function("document.getElementById('map-select').value.startsWith('map-')", timeout=120_000)
    map_id = page.input_value("#map-select")
    info = server.client().get(f"/maps/{map_id}").json()
    assert info["resolution"] == 0.2 and info["name"] == "tube"
    page.wait_for_function("document.getElementById('scene3d').data.some(t => (t.name || '').startsWith('walls'))",
                           timeout=120_000)
    assert [r.split()[0] for r in page.locator("#points-table tbody tr").all_inner_texts()] == ["start", "end"]
    assert page.foreign == [] and page.errors == []


@pytest.mark.slow
def test_token_only_server_asks_for_the_token(browser, tmp_path):
    """A server without public reads (the default): the page says it needs the token, refuses a
    wrong one with the reason, and with the right one lists the scenes and the plans, opens a
    plan and downloads its .plan with the token."""
    import json

    with ServerProcess(tmp_path / "data", workers=1) as srv:
        assert srv.anon_client().get("/maps").status_code == 401          # reads need the token here
        with srv.client() as c:   # planned while the page loads: the page may open it running (events) or done
            plan_id = c.post("/plans", json={"map_id": "scene1", "population": 8, "iterations": 4, "waypoints": 4}).json()["id"]
        ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
        pg = ctx.new_page()
        errors = []
        pg.on("pageerror", lambda e: errors.append(str(e)))
        try:
            pg.goto(srv.base + "/")
            pg.wait_for_selector("body[data-token='needed']", timeout=120_000)
            assert "needs the API token" in _text(pg, "#message")
            assert pg.locator("#map-select option").count() == 0
            pg.fill("#token", "not-the-token")
            pg.press("#token", "Enter")
            _wait_text(pg, "#message", "refused this API token", 60)
            pg.fill("#token", srv.token)
            pg.press("#token", "Enter")
            pg.wait_for_selector("body[data-ready='1']", timeout=120_000)
            assert pg.get_attribute("body", "data-token") == "given" and not pg.is_visible("#message")
            maps = pg.eval_on_selector_all("#map-select option", "os => os.map(o => o.value)")
            assert {"scene1", "scene2", "scene3"} <= set(maps)
            assert plan_id in pg.eval_on_selector_all("#plan-select option", "os => os.map(o => o.value)")
            pg.select_option("#plan-select", plan_id)
            _wait_text(pg, "#plan-status", "done", 180)
            assert srv.client().get(f"/plans/{plan_id}").json()["status"] == "done"
            pg.wait_for_function("document.getElementById('scene3d').data.some(t => t.name === 'planned path')",
                                 timeout=60_000)
            with pg.expect_download(timeout=60_000) as dl:
                pg.click("#dl-plan")
            doc = json.loads(Path(dl.value.path()).read_text())
            assert doc["fileType"] == "Plan" and dl.value.suggested_filename == f"{plan_id}.plan"
            assert errors == []
        finally:
            ctx.close()
