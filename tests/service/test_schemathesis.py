"""schemathesis against a real server: every check, the schema's examples, generated and stateful requests.

``st run`` (schemathesis' CLI, so that all its phases run: examples, coverage, fuzzing and
stateful) with every check enabled, authorised, with a fixed seed and 4 examples per operation
and phase: 948 test cases, most of them the coverage phase's, in 17 s (2026-12-17, load average
about 4). The
stateful phase follows the OpenAPI links of ``POST /v1/studies`` (status, events, result, CSV,
figures, cancel). Two checks are narrowed, each for a documented reason (see ``CONFIG``).
"""

from __future__ import annotations

import re
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.support.servers import ServiceProcess, create_key, service_process, venv_bin

pytestmark = pytest.mark.service

# Every check is enabled by default (a run without --checks), except what this file turns off.
CONFIG = """
[checks.use_after_free]
# DELETE /v1/studies/{id} cancels a study and keeps it: its status and the points it finished stay
# readable (docs/service.md, "DELETE marks the study cancelled"), so a GET after it is 200 by design.
enabled = false

[[operations]]
# Whether the model can answer a schema-valid request depends on the physics and on limits that
# relate several fields (no contact at a high mu, points x cells of a sweep, samples x points x
# cells of a study, an uploaded field's shape against nx and nz), which JSON Schema cannot state:
# such requests are 422 naming the field and the reason. Only these operations' acceptance of
# valid data is not checked; their rejection of invalid data is.
include-method = "POST"
include-path-regex = "^/v1/(studies|analyses|analyses/upload|sweeps|sensitivity|transients|uq)$"
checks.positive_data_acceptance.enabled = false
"""


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[ServiceProcess, str, Path]]:
    tmp = tmp_path_factory.mktemp("schemathesis")
    env = {
        "SQUEAL_DATABASE_URL": f"sqlite:///{tmp / 'service.db'}",
        "SQUEAL_RUNNER": "inline",
        "SQUEAL_MAX_SAMPLES_PER_POINT": "64",
        "SQUEAL_MAX_GRID_POINTS": "4",
        "SQUEAL_MAX_TOTAL_SAMPLES": "4096",  # bounds a generated /v1/uq job too (its model runs)
        "SQUEAL_MAX_CELLS": "60000",
        "SQUEAL_MAX_RUNNING_PER_KEY": "1000000",
        "SQUEAL_MAX_SWEEP_POINTS": "101",  # the default pair of /v1/sensitivity sweeps 101 points
        # transients (spec 15) well within the client's 10 s read timeout on the inline runner: 100 ms
        # unramped, 5 ms of ramp (each 2 us hold needs its own modes), a transient study's samples
        # x maximum duration bounded through the study cost (850 000 cells per ms)
        "SQUEAL_MAX_TRANSIENT_DURATION_MS": "100",
        "SQUEAL_MAX_TRANSIENT_RAMP_HOLDS": "2500",
        "SQUEAL_MAX_STUDY_COST": "200000000",
        "SQUEAL_LOG_LEVEL": "warning",
    }
    key = create_key(env)
    with service_process(env, tmp / "server.log") as server:
        yield server, key, tmp
    assert "Traceback" not in server.log_text(), server.log_text()


def test_schemathesis_all_checks_and_stateful_links(live: tuple[ServiceProcess, str, Path]) -> None:
    server, key, tmp = live
    config = tmp / "schemathesis.toml"
    config.write_text(CONFIG)
    run = subprocess.run(
        [
            venv_bin("st"),
            "--config-file",
            str(config),
            "run",
            f"{server.url}/openapi.json",
            "--header",
            f"Authorization: Bearer {key}",
            "--max-examples",
            "4",
            "--seed",
            "1",
            "--no-color",
        ],
        cwd=tmp,
        capture_output=True,
        text=True,
        timeout=600,
    )
    out = run.stdout + run.stderr
    assert run.returncode == 0, out
    marks = re.findall(r"^\s*(✅|❌|⏭)\s+(Examples|Coverage|Fuzzing|Stateful)", out, re.M)
    phases = {name: mark for mark, name in marks}
    assert phases == dict.fromkeys(("Examples", "Coverage", "Fuzzing", "Stateful"), "✅"), out
    generated = re.search(r"(\d+) generated", out)
    assert generated is not None and int(generated.group(1)) >= 300, out
    print(f"schemathesis: {generated.group(1)} test cases generated")
