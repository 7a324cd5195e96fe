"""The nonlinear response's compiled kernel is compiled once per user, not once per FMU instantiation.

Importers extract an FMU into a new temporary folder each time; numba caches the kernel in
``__pycache__`` next to its source, so a cache in the extracted folder is never found again.
The slaves import the bundled ``squeal_model`` from a per-user copy named by its sources'
digest (:func:`fmu.slave_support.use_cached_core`). Judged by numba's own cache events
(``NUMBA_DEBUG_CACHE`` and the dispatcher's hit and miss counts printed by the child), never
by timing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import threading
from pathlib import Path
from typing import Any

import pytest

from fmu import slave_support

CORE_PACKAGE = "squeal_model"

pytestmark = pytest.mark.fmu

_SIMULATE = textwrap.dedent(
    """
    import json, sys
    from fmpy import simulate_fmu
    result = simulate_fmu(sys.argv[1], stop_time=1e-3, output_interval=1e-4,
                          start_values={"nx": 30, "nz": 20}, output=["normal_force_n"])
    assert len(result) == 11 and result["normal_force_n"][-1] > 0
    kernel = sys.modules["squeal_model._transient_kernel"]
    stats = getattr(kernel.run_hold, "stats", None)  # None: numba's JIT is disabled
    print("RESULT " + json.dumps({
        "kernel": kernel.__file__,
        "hits": None if stats is None else sum(stats.cache_hits.values()),
        "misses": None if stats is None else sum(stats.cache_misses.values()),
    }), flush=True)
    """
)


def _simulate(fmu: Path, cwd: Path, **env: str) -> tuple[dict[str, Any], str]:
    """Simulate ``fmu`` with fmpy in a fresh interpreter; its kernel's cache counts and numba's cache log."""
    environ = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    environ.update({"PYTHONWARNINGS": "ignore", "NUMBA_DEBUG_CACHE": "1", **env})
    cmd = [sys.executable, "-c", _SIMULATE, str(fmu)]
    run = subprocess.run(cmd, capture_output=True, text=True, env=environ, cwd=cwd, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    lines = run.stdout.splitlines()
    result = next(line for line in lines if line.startswith("RESULT "))
    log = "\n".join(line for line in lines if line.startswith("[cache]"))
    return json.loads(result.removeprefix("RESULT ")), log


@pytest.mark.slow
def test_a_second_fresh_interpreter_loads_the_kernel_from_the_cache(fmu_paths: dict[int, Path], tmp_path: Path) -> None:
    pytest.importorskip("numba")
    cache = tmp_path / "cache"
    first, first_log = _simulate(fmu_paths[2], tmp_path, XDG_CACHE_HOME=str(cache))
    second, second_log = _simulate(fmu_paths[2], tmp_path, XDG_CACHE_HOME=str(cache))
    assert first["misses"] >= 1 and "data saved to" in first_log, first_log
    assert second["hits"] >= 1 and second["misses"] == 0, second_log  # loaded, not compiled again
    assert "data loaded from" in second_log and "data saved to" not in second_log, second_log
    kernel = Path(first["kernel"])
    assert second["kernel"] == first["kernel"]
    assert kernel.is_relative_to(cache / "squeal"), kernel  # the per-user copy, not the extracted folder
    assert list(kernel.parent.joinpath("__pycache__").glob("_transient_kernel.run_hold-*.nbi")), "no numba index"

    # both FMUs bundle the same core: the FMI 3.0 one finds the kernel the FMI 2.0 one compiled
    third, third_log = _simulate(fmu_paths[3], tmp_path, XDG_CACHE_HOME=str(cache))
    assert third["kernel"] == first["kernel"]
    assert third["hits"] >= 1 and third["misses"] == 0, third_log


def test_an_unwritable_cache_falls_back_to_the_bundled_core(fmu_paths: dict[int, Path], tmp_path: Path) -> None:
    not_a_folder = tmp_path / "cache"
    not_a_folder.write_text("a file where the cache folder would be\n")
    # the kernel as plain Python: this checks where it is imported from, not numba
    result, _ = _simulate(fmu_paths[3], tmp_path, XDG_CACHE_HOME=str(not_a_folder), NUMBA_DISABLE_JIT="1")
    kernel = Path(result["kernel"])
    assert kernel.parent.name == CORE_PACKAGE and kernel.parent.parent.name == "resources", kernel
    assert not kernel.is_relative_to(tmp_path), kernel


@pytest.fixture
def resources(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A small FMU ``resources`` folder with a ``squeal_model`` package; the cache under ``tmp_path/cache``."""
    folder = tmp_path / "resources"
    (folder / CORE_PACKAGE / "sub").mkdir(parents=True)
    (folder / CORE_PACKAGE / "__init__.py").write_text('"""A core."""\n')
    (folder / CORE_PACKAGE / "sub" / "kernel.py").write_text("X = 1\n")
    (folder / CORE_PACKAGE / "__pycache__").mkdir()
    (folder / CORE_PACKAGE / "__pycache__" / "stale.cpython-311.pyc").write_bytes(b"not copied")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return folder


def test_the_copy_is_made_once_and_named_by_the_sources(resources: Path, tmp_path: Path) -> None:
    folder = slave_support.cached_core(str(resources))
    digest = slave_support.core_digest(resources / CORE_PACKAGE)
    assert folder == tmp_path / "cache" / "squeal" / f"fmu-{digest}"
    copied = folder / CORE_PACKAGE / "sub" / "kernel.py"
    assert copied.read_text() == "X = 1\n"
    assert not (folder / CORE_PACKAGE / "__pycache__").exists()  # the bundled caches are not copied
    stamp = copied.stat().st_mtime_ns
    assert slave_support.cached_core(str(resources)) == folder
    assert copied.stat().st_mtime_ns == stamp  # the same file: numba's cache beside it stays valid
    assert [p.name for p in folder.parent.iterdir()] == [folder.name]  # no staging folder left

    (resources / CORE_PACKAGE / "sub" / "kernel.py").write_text("X = 2\n")
    other = slave_support.cached_core(str(resources))
    assert other is not None and other != folder
    assert (other / CORE_PACKAGE / "sub" / "kernel.py").read_text() == "X = 2\n"


def test_concurrent_instantiations_share_one_complete_copy(resources: Path, tmp_path: Path) -> None:
    n = 8
    start = threading.Barrier(n)
    folders: list[Path | None] = [None] * n

    def instantiate(i: int) -> None:
        start.wait()
        folders[i] = slave_support.cached_core(str(resources))

    threads = [threading.Thread(target=instantiate, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert folders[0] is not None and folders == [folders[0]] * n
    assert slave_support.core_digest(folders[0] / CORE_PACKAGE) == slave_support.core_digest(resources / CORE_PACKAGE)
    assert [p.name for p in (tmp_path / "cache" / "squeal").iterdir()] == [folders[0].name]


def test_an_unwritable_cache_gives_none_and_leaves_sys_path(
    resources: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    blocker = tmp_path / "blocker"
    blocker.write_text("a file\n")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    monkeypatch.delitem(sys.modules, CORE_PACKAGE)
    monkeypatch.setattr(sys, "path", list(sys.path))
    before = list(sys.path)
    assert slave_support.use_cached_core(str(resources)) is None
    assert sys.path == before


def test_an_edited_copy_is_not_used(resources: Path) -> None:
    folder = slave_support.cached_core(str(resources))
    assert folder is not None
    (folder / CORE_PACKAGE / "sub" / "kernel.py").write_text("X = 'edited'\n")
    assert slave_support.cached_core(str(resources)) is None  # the bundled copy is imported instead


def test_the_copy_goes_first_on_sys_path_unless_the_core_is_imported(
    resources: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(sys, "path", list(sys.path))
    assert CORE_PACKAGE in sys.modules  # the importer's own squeal_model (this test process)
    assert slave_support.use_cached_core(str(resources)) is None
    assert not (resources.parent / "cache").exists()

    monkeypatch.delitem(sys.modules, CORE_PACKAGE)
    folder = slave_support.use_cached_core(str(resources))
    assert folder is not None and sys.path[0] == str(folder)


def test_the_cache_root(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert slave_support.core_cache_root() == tmp_path / "xdg" / "squeal"
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")  # ignored, as the XDG specification says
    assert slave_support.core_cache_root() == tmp_path / "home" / ".cache" / "squeal"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert slave_support.core_cache_root() == tmp_path / "home" / ".cache" / "squeal"
    assert slave_support.cached_core(None) is None
