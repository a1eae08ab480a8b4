"""A non-editable install works: build the wheel like a user would, install it into a fresh
venv (``python3.11 -m venv``, nothing from this checkout on the path), start ``corridor serve``
from an empty folder, and check that it lists scene1-3, plans one, and serves the operator page
and the offline docs.

By default the fresh venv borrows the dependencies already installed in the test's own
environment (a ``.pth`` line naming its site-packages: ``.pth`` files there, such as the
editable install's, are not processed, so the project itself comes only from the wheel) and
the wheel goes in with ``--no-deps``: that checks everything the wheel carries in about a
minute. ``CORRIDOR_WHEEL_FULL=1`` (``scripts/check_wheel.sh``) installs every dependency from
the registry into the fresh venv instead: about 11 minutes here."""
from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from service.testing import free_port

ROOT = Path(__file__).resolve().parent.parent

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1500)]


def _run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


def _clean_env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "CORRIDOR_SCENES_DIR")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


def test_wheel_in_a_fresh_venv_serves_the_scenes_and_plans(tmp_path):
    figures = {}
    t = time.time()
    src = tmp_path / "src"  # build from a copy: no build/ or egg-info left in the checkout
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", ".venv", "out", "build", "*.egg-info",
                                                                 "__pycache__", "corridor-data", "dist"))
    _run([sys.executable, "-m", "build", "--wheel", "-o", str(tmp_path / "dist"), str(src)], env=_clean_env())
    wheel = next((tmp_path / "dist").glob("corridor_planner-*.whl"))
    figures["build wheel"] = time.time() - t

    t = time.time()
    py = shutil.which("python3.11") or sys.executable
    venv = tmp_path / "venv"
    full = os.environ.get("CORRIDOR_WHEEL_FULL") == "1"
    _run([py, "-m", "venv", str(venv)] + ([] if full else ["--without-pip"]))
    if full:
        _run([str(venv / "bin" / "pip"), "install", "-q", str(wheel)], env=_clean_env())
        figures["fresh venv + pip install wheel with every dependency"] = time.time() - t
    else:
        import sysconfig

        site = Path(_run([str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]
                         ).stdout.strip())
        (site / "borrowed-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
        _run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "-q", "--no-deps",
              str(wheel)], env=_clean_env())
        figures["fresh venv + pip install --no-deps wheel (dependencies borrowed)"] = time.time() - t

    work = tmp_path / "empty"
    work.mkdir()
    r = _run([str(venv / "bin" / "python"), "-c", "import mapping.scenes as s, service, cli.main; "
              "print(s.SCENES_DIR); print(s.scene_names()); print(service.__file__); print(cli.main.__file__)"],
             cwd=work, env=_clean_env())
    scenes_dir, names, *files = r.stdout.split("\n")[:4]
    assert all(str(venv) in f for f in (scenes_dir, *files)), r.stdout  # the installed copy, not the checkout
    assert {"scene1", "scene2", "scene3"} <= set(ast.literal_eval(names)), names  # every scene of the checkout is packed
    version = _run([str(venv / "bin" / "corridor"), "--version"], cwd=work, env=_clean_env()).stdout.strip()
    assert version.startswith("corridor ")

    port = free_port()
    log = open(tmp_path / "server.log", "wb")
    t = time.time()
    proc = subprocess.Popen([str(venv / "bin" / "corridor"), "serve", "--port", str(port), "--data-dir", str(work / "data"),
                             "--workers", "2", "--log-level", "warning"], cwd=work, stdout=log, stderr=subprocess.STDOUT,
                            env={**_clean_env(), "CORRIDOR_API_TOKEN": "wheel-token"}, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        with httpx.Client(base_url=base, timeout=30, headers={"Authorization": "Bearer wheel-token"}) as c:
            while True:
                assert proc.poll() is None, (tmp_path / "server.log").read_text()[-3000:]
                assert time.time() - t < 600, "server did not answer /health in 600 s"
                try:
                    if c.get("/health").status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                time.sleep(0.5)
            figures["server start (builds or loads the scene maps)"] = time.time() - t
            maps = {m["id"] for m in c.get("/maps").json()["maps"]}
            assert {"scene1", "scene2", "scene3"} <= maps
            page = c.get("/")
            assert page.status_code == 200 and "corridor-planner" in page.text
            for asset in ("/ui/static/app.js", "/ui/vendor/plotly.min.js", "/ui/vendor/docs/swagger-ui-bundle.js"):
                assert c.get(asset).status_code == 200, asset
            t = time.time()
            pid = c.post("/plans", json={"map_id": "scene1", "population": 20, "iterations": 20, "waypoints": 6},
                         headers={"Authorization": "Bearer wheel-token"}).json()["id"]
            while (d := c.get(f"/plans/{pid}").json())["status"] not in ("done", "failed", "cancelled"):
                assert time.time() - t < 300, d
                time.sleep(0.5)
            assert d["status"] == "done", d
            assert len(d["result"]["waypoints"]) > 6
            figures["plan scene1 (P=20, I=20, N=6)"] = time.time() - t
    finally:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
        log.close()
    print("wheel deployment, seconds:", {k: round(v, 1) for k, v in figures.items()})
