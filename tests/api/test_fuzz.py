"""The API fuzzed from its own OpenAPI document (issue 19): schemathesis generates valid and invalid requests for
every operation, with an admin token and with a viewer token, against a real ``sgtm serve``. Each answer must be
no 5xx, a status the document declares, a body that matches the declared schema, and take under 5 s.
``SGTM_FUZZ_EXAMPLES`` sets the examples per operation (``make fuzz`` runs many more)."""

from __future__ import annotations

import os
from collections.abc import Iterator

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from server.testing.live_server import LiveServer, start

pytestmark = pytest.mark.slow
EXAMPLES = int(os.environ.get("SGTM_FUZZ_EXAMPLES", "12"))
MAX_RESPONSE_S = 5.0


@pytest.fixture(scope="module")
def fuzzed(tmp_path_factory) -> Iterator[tuple[LiveServer, dict[str, dict[str, str]]]]:
    # no runner: fuzzed trials stay queued; a generous per-user queue, so most launches are accepted
    env = {"SGTM_MAX_QUEUED_JOBS_PER_USER": "100000", "SGTM_VIEWER": "false"}
    srv = start(tmp_path_factory.mktemp("fuzz"), env=env, extra_args=("--no-runner",))
    admin = srv.token()
    with httpx.Client(base_url=srv.url, timeout=30) as c:
        r = c.post("/api/users", json={"username": "fuzz-viewer", "password": "fuzz-viewer-pw"}, headers=admin)
        r.raise_for_status()
        r = c.post("/api/auth/login", json={"username": "fuzz-viewer", "password": "fuzz-viewer-pw"})
        t = c.post("/api/tokens", json={"name": "fuzz"}, headers={"X-CSRF-Token": r.json()["csrf_token"]})
        viewer = {"Authorization": f"Bearer {t.json()['token']}"}
    yield srv, {"admin": admin, "viewer": viewer}
    srv.stop()


FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=True,  # the same cases on every run: a failure reproduces
    database=None,
)
CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]


def _fuzz(srv: LiveServer, headers: dict[str, str]) -> None:
    """Every operation, each with its own Hypothesis run; the failures of all of them are reported together."""
    api = schemathesis.openapi.from_url(f"{srv.url}/api/openapi.json", headers=headers)
    failures: list[str] = []
    operations = [result.ok() for result in api.get_all_operations()]
    assert len(operations) > 30

    for op in operations:

        @FUZZ
        @given(case=op.as_strategy())
        def one(case) -> None:
            # the fuzzer may revoke or disable the credentials it runs with: what follows must be a declared 401
            response = case.call(base_url=srv.url, headers=headers, timeout=30)
            case.validate_response(response, checks=CHECKS)
            assert response.elapsed < MAX_RESPONSE_S, f"took {response.elapsed:.1f} s"

        try:
            one()
        except Exception as e:
            failures.append(f"{op.label}: {str(e)[:800]}")
    assert not failures, "\n\n".join(failures)


def test_every_operation_as_an_admin(fuzzed) -> None:
    _fuzz(fuzzed[0], fuzzed[1]["admin"])


def test_every_operation_as_a_viewer(fuzzed) -> None:
    _fuzz(fuzzed[0], fuzzed[1]["viewer"])
