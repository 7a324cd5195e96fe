"""Property-based requests generated from ``/openapi.json`` (schemathesis) against a real server, authorised.

About 15 operations x 30 examples: no 5xx, and every response conforms to the schema (status code,
content type, body).
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from tests.support.servers import ServiceProcess, create_key, service_process

pytestmark = pytest.mark.service


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[ServiceProcess, str]]:
    tmp = tmp_path_factory.mktemp("schemathesis")
    env = {
        "SQUEAL_DATABASE_URL": f"sqlite:///{tmp / 'service.db'}",
        "SQUEAL_RUNNER": "inline",
        "SQUEAL_MAX_SAMPLES_PER_POINT": "64",
        "SQUEAL_MAX_GRID_POINTS": "4",
        "SQUEAL_MAX_CELLS": "60000",
        "SQUEAL_MAX_RUNNING_PER_KEY": "1000000",
        "SQUEAL_MAX_SWEEP_POINTS": "40",
        "SQUEAL_LOG_LEVEL": "warning",
    }
    key = create_key(env)
    with service_process(env, tmp / "server.log") as server:
        yield server, key
    assert "Traceback" not in server.log_text(), server.log_text()


def test_generated_requests(live: tuple[ServiceProcess, str]) -> None:
    # The schemathesis pytest plugin does not support this pytest; drive hypothesis per operation instead.
    server, key = live
    api = schemathesis.openapi.from_url(f"{server.url}/openapi.json")
    checks = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]
    calls: dict[str, int] = {}
    for result in api.get_all_operations():
        operation = result.ok()

        @given(case=operation.as_strategy())
        @settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
        def run(case: schemathesis.Case) -> None:
            case.call_and_validate(
                base_url=server.url, headers={"Authorization": f"Bearer {key}"}, checks=checks, timeout=60
            )
            calls[case.operation.label] = calls.get(case.operation.label, 0) + 1

        run()
    assert len(calls) >= 14, calls
    assert sum(calls.values()) >= 300, calls
