"""Property-based API test: schemathesis generates requests from ``/openapi.json`` of a real
server (with the token, so state-changing operations are exercised too) and checks every
response with all of schemathesis' checks: no 5xx, status code and headers documented, content
type and body match the schema, the token is enforced (ignored_auth), bad data refused
(negative_data_rejection), valid data accepted, 405 with ``Allow`` for other methods...

No operation is skipped. Half the examples get the id of an existing plan or map, so the
handlers past the 404 are fuzzed too (mission rendering with random profiles, plan requests on
a real scene, cancel of a finished plan). ``POST /flights`` is the one that keeps its generated
plan id: it never names a finished plan, so no vehicle is launched (the flight flow has its
own test). Examples are
bounded (``MAX_EXAMPLES`` per operation) and derandomised, so the run is short and repeatable.
(schemathesis' own pytest plugin does not run under pytest 9 yet, so the operations are
parametrised here and each is driven by hypothesis through ``APIOperation.as_strategy``.)
"""
from __future__ import annotations

import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from schemathesis.checks import CHECKS as REGISTRY  # noqa: E402

from service.testing import ServerProcess  # noqa: E402

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

MAX_EXAMPLES = 25
CHECKS = REGISTRY.get_all()  # every check schemathesis has (issue 9: "--checks all")


def _operation_labels() -> list[str]:
    from service.app import create_app
    from service.settings import Settings

    spec = create_app(Settings(api_token="x")).openapi()  # no lifespan: nothing starts
    return [f"{m.upper()} {p}" for p, ops in spec["paths"].items() for m in ops]


@pytest.fixture(scope="module")
def fuzz_server(tmp_path_factory):
    s = ServerProcess(tmp_path_factory.mktemp("fuzz"), workers=1,
                      env={"CORRIDOR_MAX_VOXELS": "2000000", "CORRIDOR_MAX_UPLOAD_BYTES": "1000000"})
    s.start()
    with s.client(headers=s.auth) as c:  # one finished plan, so fuzzing reaches past the 404s
        s.done_plan = s.wait_plan(c.post("/plans", json={"map_id": "scene2", "population": 8, "iterations": 4,
                                                         "waypoints": 4}).json()["id"])["id"]
    yield s
    s.stop()


@pytest.fixture(scope="module")
def api_schema(fuzz_server):
    return schemathesis.openapi.from_url(f"{fuzz_server.base}/openapi.json")


@pytest.mark.parametrize("label", _operation_labels())
@pytest.mark.slow
def test_operation_conforms_to_its_schema(label, api_schema, fuzz_server):
    op = api_schema.find_operation_by_label(label)
    assert op is not None, f"{label} missing from the served /openapi.json"

    @given(case=op.as_strategy(), real=st.booleans())
    @settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    def run(case, real):
        purge = label == "DELETE /plans/{plan_id}" and (case.query or {}).get("purge") not in (None, False, "false")
        if real and not purge:  # half the examples name objects that exist (never purge the shared plan)
            params = case.path_parameters or {}
            if "plan_id" in params:
                params["plan_id"] = fuzz_server.done_plan
            if "map_id" in params:
                params["map_id"] = "scene1"
            if isinstance(case.body, dict) and "map_id" in case.body:
                case.body["map_id"] = "scene1"
            if isinstance(case.body, dict) and "plan_id" in case.body and label != "POST /flights":
                case.body["plan_id"] = fuzz_server.done_plan
        case.call_and_validate(base_url=fuzz_server.base, headers=fuzz_server.auth, checks=CHECKS, timeout=30)

    run()
