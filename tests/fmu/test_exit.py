"""No crash at exit (issue: both stock pythonfmu wrappers read freed memory in ``_dl_fini``).

Markers ``fmu`` and ``slow`` (CI runs both): 20 fresh interpreters per FMU under
``MALLOC_PERTURB_=1``, and the C importer under valgrind, where every invalid read or write
in the process counts (valgrind is installed by ``.ci/run``). The interpreters of one FMU share
a kernel cache (``XDG_CACHE_HOME`` in the test's folder, :func:`fmu.slave_support.use_cached_core`):
the first compiles the nonlinear response's kernel alone, the others load it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from .c_harness import ExtractedFmu, run_harness

pytestmark = [pytest.mark.fmu, pytest.mark.slow]

RUNS = 20

_SIMULATE_AND_EXIT = textwrap.dedent(
    """
    import sys
    from fmpy import simulate_fmu
    result = simulate_fmu(sys.argv[1], stop_time=1e-3, output_interval=1e-4,
                          start_values={"nx": 30, "nz": 20}, output=["normal_force_n"])
    assert len(result) == 11 and result["normal_force_n"][-1] > 0
    print("simulated", flush=True)
    """
)  # and the interpreter exits normally: fmpy frees the instance and unloads the library first


@pytest.mark.parametrize("v", [2, 3], ids=["fmi2", "fmi3"])
def test_twenty_fresh_interpreters_exit_cleanly_under_malloc_perturb(
    fmu_paths: dict[int, Path], v: int, tmp_path: Path
) -> None:
    cache = str(tmp_path / "cache")  # one kernel compilation, not one per interpreter
    env = {**os.environ, "MALLOC_PERTURB_": "1", "PYTHONWARNINGS": "ignore", "XDG_CACHE_HOME": cache}

    def run(_: int) -> subprocess.CompletedProcess[str]:
        cmd = [sys.executable, "-c", _SIMULATE_AND_EXIT, str(fmu_paths[v])]
        return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)

    runs = [run(0)]  # alone: it fills the cache the others load
    with ThreadPoolExecutor(max_workers=2) as pool:
        runs += list(pool.map(run, range(1, RUNS)))
    abnormal = [(r.returncode, r.stderr[-500:]) for r in runs if r.returncode != 0 or "simulated" not in r.stdout]
    assert abnormal == [], f"{len(abnormal)} of {RUNS} runs ended abnormally: {abnormal[:3]}"


def test_c_importer_under_valgrind_has_no_invalid_access(
    c_harness: Path, unzipped: dict[int, Path], version: int, tmp_path: Path
) -> None:
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        if os.environ.get("CI"):
            pytest.fail("valgrind is not installed (.ci/run installs Debian's valgrind)")
        pytest.skip("valgrind is not installed (Debian: apt-get install valgrind)")
    fmu = ExtractedFmu(unzipped[version])
    n = "set_int" if version == 2 else "set_uint64"
    script = [
        "instantiate",
        f"{n} {fmu.vr('nx')} 30",
        f"{n} {fmu.vr('nz')} 20",
        "enter_init",
        "exit_init",
        "do_step 0 1e-4",
        "terminate",
        "free",
    ]
    # memcheck without a leak report (an embedded CPython never frees everything)
    wrapper = [valgrind, "--leak-check=no", "--num-callers=30"]
    # the nonlinear response's numba kernel runs as plain Python here: compiling it with LLVM under
    # memcheck took most of the 900 s (the wrapper's memory accesses, not LLVM's, are what this checks)
    env = {"PYTHONMALLOC": "malloc", "NUMBA_DISABLE_JIT": "1", "XDG_CACHE_HOME": str(tmp_path / "cache")}
    result = run_harness(c_harness, fmu, script, wrapper=wrapper, env=env, timeout=900)
    assert result.ok, result.describe()
    assert "ERROR SUMMARY" in result.stderr, result.stderr[-2000:]
    invalid = [e for e in _valgrind_errors(result.stderr) if e[0].startswith(("Invalid read", "Invalid write"))]
    # glibc's loader compares strings 8 bytes at a time past their end (strncmp in is_dst, dl-load.c): harmless
    invalid = [e for e in invalid if not any("is_dst (dl-load.c" in line for line in e)]
    assert invalid == [], "\n\n".join("\n".join(e[:12]) for e in invalid[:3])


def _valgrind_errors(stderr: str) -> list[list[str]]:
    """valgrind's error records: each a list of lines, the first naming the error."""
    records: list[list[str]] = []
    current: list[str] = []
    for raw in stderr.splitlines():
        if not raw.startswith("=="):
            continue
        line = raw.split("== ", 1)[1] if "== " in raw else ""
        if not line.strip():
            if current:
                records.append(current)
            current = []
        elif current or line.startswith(("Invalid", "Conditional", "Use of", "Mismatched", "Source and")):
            current.append(line.strip())
    if current:
        records.append(current)
    return records
