"""What can be checked of the docker deployment without a Docker engine: the compose file
against the compose-spec JSON schema (the copy check-jsonschema vendors), its profiles (never
two servers on one store, PX4 SITL in SIH mode registered as vehicle ``px4``), and the
Dockerfile's install steps against scripts/setup.sh's (what the README's setup runs)."""
from __future__ import annotations

import itertools
import json
import re
import shlex
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
COMPOSE = ROOT / "docker" / "compose.yaml"
DOCKERFILE = ROOT / "docker" / "Dockerfile"
SETUP = ROOT / "scripts" / "setup.sh"


def _compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


def _default(value: str) -> str:
    """``${VAR:-default}`` as compose resolves it with VAR unset."""
    m = re.fullmatch(r"\$\{\w+:-(.*)\}", value)
    return m.group(1) if m else value


def _compose_schema() -> dict:
    import check_jsonschema

    p = Path(check_jsonschema.__file__).parent / "builtin_schemas" / "vendor" / "compose-spec.json"
    return json.loads(p.read_text())


def test_compose_file_is_valid_against_the_compose_spec():
    import jsonschema

    schema = _compose_schema()
    jsonschema.validators.validator_for(schema).check_schema(schema)
    errors = sorted(jsonschema.Draft202012Validator(schema).iter_errors(_compose()), key=lambda e: list(e.path))
    assert not errors, "\n".join(f"{'/'.join(map(str, e.path))}: {e.message}" for e in errors)


def test_the_schema_check_catches_a_broken_file():
    """The check above is not vacuous: a typo'd key and a wrong type are reported."""
    import jsonschema

    bad = _compose()
    bad["services"]["api"]["restart_policy"] = "always"  # not a compose key
    bad["services"]["api"]["ports"] = "8000:8000"  # must be a list
    errors = list(jsonschema.Draft202012Validator(_compose_schema()).iter_errors(bad))
    assert len(errors) >= 2


def _active(services: dict, profiles: set[str]) -> dict:
    return {n: s for n, s in services.items() if not s.get("profiles") or set(s["profiles"]) & profiles}


def _runs_server(svc: dict) -> bool:
    """The image's ENTRYPOINT is ``corridor serve``; a service that keeps it runs a server."""
    return svc.get("image", "").startswith("corridor-planner") and "entrypoint" not in svc


def _writes_store(svc: dict) -> bool:
    return any(str(v).split(":")[0] == "corridor-data" and not str(v).endswith(":ro") for v in svc.get("volumes", []))


ALL_PROFILES = sorted({p for s in _compose()["services"].values() for p in s.get("profiles", [])})


@pytest.mark.parametrize("profiles", [set(c) for k in range(len(ALL_PROFILES) + 1)
                                      for c in itertools.combinations(ALL_PROFILES, k)],
                         ids=lambda p: "+".join(sorted(p)) or "default")
def test_every_profile_combination_runs_exactly_one_server_on_the_store(profiles):
    active = _active(_compose()["services"], profiles)
    servers = [n for n, s in active.items() if _runs_server(s)]
    writers = [n for n, s in active.items() if _writes_store(s)]
    assert servers == ["api"], f"profiles {profiles}: servers {servers}"
    assert writers == ["api"], f"profiles {profiles}: services writing the store volume {writers}"
    for name, s in active.items():  # every hard dependency is started by the same profiles
        deps = s.get("depends_on", {})
        deps = {d: {} for d in deps} if isinstance(deps, list) else deps
        for d, cond in deps.items():
            assert d in active or cond.get("required") is False, f"{name} needs {d}, not in profiles {profiles}"


def test_px4_profile_is_the_official_sitl_image_in_sih_mode_registered_as_px4():
    from service.settings import VehicleConfig

    c = _compose()
    px4 = c["services"]["px4-sitl"]
    assert _default(px4["image"]).split(":")[0] == "px4io/px4-sitl"  # Docker Hub's unless PX4_SITL_IMAGE is set
    assert px4["environment"]["PX4_SIM_MODEL"] == "sihsim_quadx"
    assert px4["network_mode"] == "service:api"  # PX4's API link to 127.0.0.1:14540 reaches the api
    vehicles = [VehicleConfig(**v) for v in json.loads(c["services"]["api"]["environment"]["CORRIDOR_VEHICLES"])]
    v = next(v for v in vehicles if v.name == "px4")
    assert v.kind == "mavlink" and v.url == "udpin://0.0.0.0:14540"


def _bash_array(name: str) -> list[str]:
    m = re.search(rf"^{name}=\((.*?)\)", SETUP.read_text(), re.M)
    assert m, f"{name}=(...) not found in {SETUP}"
    return shlex.split(m.group(1))


def _dockerfile_runs() -> list[str]:
    text = re.sub(r"\\\n", " ", DOCKERFILE.read_text())
    return [ln.split(None, 1)[1] for ln in text.splitlines() if ln.startswith("RUN ")]


def test_dockerfile_installs_what_setup_installs():
    runtime = _bash_array("RUNTIME_PACKAGES")
    assert "${RUNTIME_PACKAGES[@]}" in _bash_array("SYSTEM_PACKAGES")  # setup installs them on every machine
    apt = next(r for r in _dockerfile_runs() if "apt-get install" in r)
    pkgs = re.search(r"for p in ([^;]*); do", apt).group(1).split()  # installed when the base lacks them
    assert sorted(pkgs) == sorted(runtime)
    assert '$missing' in apt.split("apt-get install", 1)[1]
    pips = [r for r in _dockerfile_runs() if "pip install" in r]
    # the dependencies (the project's and the ray extra's, read from pyproject.toml), then the project, not editable
    assert "['dependencies'] + p['optional-dependencies']['ray']" in pips[0] and "-r /tmp/requirements.txt" in pips[0]
    assert re.search(r'pip install (--[a-z-]+ )*("\.\[ray\]"|\.)(\s|$)', pips[1]), pips[1]
    assert re.search(r'pip install -q -e "\.\[[a-z,]*\btest\b[a-z,]*\]"', SETUP.read_text())  # the same project (+ extras)


def test_dockerfile_copies_what_the_build_needs_and_owns_data():
    text = DOCKERFILE.read_text()
    copied = {p for ln in text.splitlines() if ln.startswith("COPY ") for p in ln.split()[1:-1]}
    import tomllib

    include = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]["include"]
    for pkg in (i.rstrip("*") for i in include):
        assert pkg in copied, f"package {pkg} not copied into the image"
    assert {"pyproject.toml", "setup.py", "missions/scenes"} <= copied  # setup.py packs the scenes
    user = re.search(r"^USER (\S+)", text, re.M).group(1)
    assert re.search(rf"chown -R {user}(:{user})? /data", text)
    assert text.index("chown -R") < text.index(f"USER {user}")
    hc = re.search(r"^HEALTHCHECK .*", re.sub(r"\\\n", " ", text), re.M).group(0)
    assert "/health" in hc
    assert "CORRIDOR_DATA_DIR=/data" in text


def test_the_image_compiles_the_kernels_as_setup_does_into_a_cache_its_user_owns():
    """setup.sh compiles the planner's kernels once (``planner.precompile``); the image does too,
    into NUMBA_CACHE_DIR owned by the user the service runs as: numba uses a cache only in a folder
    it can write, and the installed sources' __pycache__ are root's. The docker group checks that
    a container's first plan writes no kernel (tests/test_docker_image.py)."""
    assert ".venv/bin/python -m planner.precompile" in SETUP.read_text()
    text = DOCKERFILE.read_text()
    cache = re.search(r"^ENV NUMBA_CACHE_DIR=(\S+)$", text, re.M)
    assert cache, "the image sets no NUMBA_CACHE_DIR"
    run = next((r for r in _dockerfile_runs() if "-m planner.precompile" in r), None)
    assert run is not None, "the image does not run planner.precompile"
    user = re.search(r"^USER (\S+)", text, re.M).group(1)
    assert f"chown -R {user}:{user} {cache.group(1)}" in run, run
    assert text.index(cache.group(0)) < text.index(run.split("&&")[0].strip()) < text.index(f"USER {user}")
