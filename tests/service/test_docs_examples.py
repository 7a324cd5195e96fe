"""The curl and httpx examples of docs/service.md run verbatim, in order, against one real server."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.servers import create_key, service_process

from .test_server import server_env

pytestmark = pytest.mark.service

DOC = Path(__file__).resolve().parents[2] / "docs" / "service.md"
URL, KEY = "http://127.0.0.1:8000", "sq_..."


def example(heading: str, language: str) -> str:
    """The first ``language`` code block after ``heading``."""
    text = DOC.read_text()
    section = text[text.index(heading) :]
    match = re.search(rf"```{language}\n(.*?)```", section, re.S)
    assert match is not None, heading
    return match.group(1)


def _json_lines(out: str) -> list[object]:
    """The JSON documents that curl printed (one per answer; an answer may end without a newline)."""
    decoder = json.JSONDecoder()
    found, i = [], 0
    while (start := out.find("{", i)) != -1:
        try:
            value, i = decoder.raw_decode(out, start)
        except json.JSONDecodeError:
            i = start + 1
            continue
        found.append(value)
    return found


@pytest.mark.skipif(shutil.which("curl") is None, reason="curl is not installed")
def test_the_curl_and_httpx_examples_run_verbatim_in_order(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    env = server_env(tmp_path)
    key = create_key(env)
    shell = example("### Examples with curl", "bash")
    code = example("### Examples with httpx", "python")
    assert shell.count(URL) == 1 and shell.count(KEY) == 1, "only the first line names the URL and the key"
    assert code.count(URL) == 3 and code.count("sq_...") == 1
    with service_process(env, tmp_path / "server.log") as server:
        # python3 of the block: the one of this environment (numpy, as in the service's venv)
        path = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
        run = subprocess.run(
            ["bash", "-c", shell.replace(URL, server.url).replace(KEY, key)],
            cwd=tmp_path,
            env={**os.environ, "PATH": path},
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert run.returncode == 0 and not run.stderr, run.stderr
        out = run.stdout
        answers = _json_lines(out)
        errors = [a for a in answers if isinstance(a, dict) and set(a) == {"detail"}]
        assert not errors, errors  # no answer of the block is an error
        assert "event: end" in out and '"status":"succeeded"' in out
        cancelled = [a for a in answers if isinstance(a, dict) and a.get("status") == "cancelled"]
        assert len(cancelled) == 1 and cancelled[0]["samples"] == 100_000
        results = [a for a in answers if isinstance(a, dict) and set(a) == {"points", "partial_points"}]
        assert len(results) == 2 and len(results[0]["points"]) == 12  # the study's, then the cancelled one's
        assert (tmp_path / "study.csv").read_text().count("\n") == 13
        for png in ("vs-patch.png", "vs-sigma.png"):
            assert (tmp_path / png).read_bytes().startswith(b"\x89PNG"), png
        assert any(isinstance(a, dict) and "lock_in" in a for a in answers)  # the sweep
        assert '{"status":"ok","checks":{}}' in out and "squeal_jobs{" in out

        # the httpx example next, on the same server (its own Idempotency-Key, its own studies)
        code = code.replace(URL, server.url).replace("sq_...", key)
        monkeypatch.chdir(tmp_path)
        scope: dict[str, object] = {"__name__": "example"}
        exec(compile(code, str(DOC), "exec"), scope)
    assert scope["cancelled"]["status"] == "cancelled"  # type: ignore[index]
    assert len(scope["result"]) == 6  # type: ignore[arg-type]
    assert scope["uploaded"]["mu"] == 0.3  # type: ignore[index]
    assert os.path.getsize(tmp_path / "vs-patch.png") > 0
