"""The httpx example of docs/service.md runs verbatim, in order, against a real server."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from tests.support.servers import create_key, service_process

from .test_server import server_env

pytestmark = pytest.mark.service

DOC = Path(__file__).resolve().parents[2] / "docs" / "service.md"


def httpx_example() -> str:
    text = DOC.read_text()
    section = text[text.index("### Examples with httpx") :]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match is not None
    return match.group(1)


def test_the_httpx_example_runs_verbatim(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    env = server_env(tmp_path)
    key = create_key(env)
    code = httpx_example()
    assert code.count("http://127.0.0.1:8000") == 3 and code.count("sq_...") == 1
    with service_process(env, tmp_path / "server.log") as server:
        code = code.replace("http://127.0.0.1:8000", server.url).replace("sq_...", key)
        monkeypatch.chdir(tmp_path)
        scope: dict[str, object] = {"__name__": "example"}
        exec(compile(code, str(DOC), "exec"), scope)
    assert scope["cancelled"]["status"] == "cancelled"  # type: ignore[index]
    assert len(scope["result"]) == 6  # type: ignore[arg-type]
    assert scope["uploaded"]["mu"] == 0.3  # type: ignore[index]
    assert os.path.getsize(tmp_path / "vs-patch.png") > 0
