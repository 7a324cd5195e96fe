"""The Monte-Carlo path of the UQ core holds its inputs in memory bounded by the runs' own arrays.

A valid service job of 3 million runs with 14 uncertain inputs failed in its 2 GB pool worker
(``std::bad_alloc`` or ``Not a sequence object`` from OpenTURNS): ``ot.Point(array)`` keeps a
Python float object per element for ever (32 bytes each), and the quantile functions ran over
whole columns.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from squeal_model.uq import UQModel, _uniforms

pytest.importorskip("openturns")

U = {"dist": "uniform", "low": 0.25, "high": 0.35}
INPUTS: dict[str, dict[str, object]] = {
    "mu": U,
    "support_stiffness_1_n_per_m": {"dist": "uniform", "low": 230e3, "high": 282e3},
    "support_stiffness_2_n_per_m": {"dist": "normal", "mean": 256e3, "std": 20e3, "low": 200e3},
    "young_modulus_pa": {"dist": "triangular", "low": 2.7e9, "mode": 3.0e9, "high": 3.3e9},
    "disc_damping_ratio": {"dist": "uniform", "low": 0.0, "high": 0.01},
    "pad_damping_ratio": {"dist": "uniform", "low": 0.0, "high": 0.01},
    "tilt_damping_ratio": {"dist": "uniform", "low": 0.0, "high": 0.01},
    "chamfer_leading_m": {"dist": "uniform", "low": 0.0, "high": 2e-3},
    "pad_offset_m": {"dist": "uniform", "low": -4e-3, "high": -3e-3},
    "pad_length_m": {"dist": "uniform", "low": 0.029, "high": 0.031},
    "friction_arm_m": {"dist": "lognormal", "mean": 0.0195, "std": 0.0005},
    "disc_stiffness_n_per_m": {"dist": "uniform", "low": 2.9e9, "high": 3.1e9},
    "pad_mass_kg": {"dist": "uniform", "low": 0.06, "high": 0.08},
    "disc_mass_kg": {"dist": "uniform", "low": 3.5, "high": 4.2},
}


def test_blocked_draws_and_quantiles_are_the_whole_column_numbers() -> None:
    """Blocks of rows change no number: the draws are one (n, d) draw, the quantiles those of whole columns."""
    import openturns as ot

    from squeal_model.uq import _ot_marginal

    n, d = 150_001, len(INPUTS)  # more than two blocks of rows
    rng = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(3,)))
    whole = rng.random((n, d))
    whole = np.where(whole > 0.0, whole, 2.0**-54)
    u = _uniforms(7, 3, n, d)
    assert np.array_equal(u, whole)
    model = UQModel({"inputs": INPUTS})
    ref = np.empty_like(u)
    for j, name in enumerate(model.names):  # the unblocked transform (before the blocks)
        marginal = _ot_marginal(model.spec.inputs[name])
        ref[:, j] = np.asarray(marginal.computeQuantile(ot.Point(u[:, j]))).ravel()
    assert np.array_equal(model.transform(u), ref)
    assert np.array_equal(model.transform(u, out=u), ref)  # in place too
    assert np.array_equal(u, ref)


_CHILD = textwrap.dedent(
    """
    import json, resource, sys
    import numpy as np
    from squeal_model.uq import UQModel, _uniforms

    def peak():
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024

    n, inputs, inplace = int(sys.argv[1]), json.loads(sys.argv[2]), sys.argv[3] == "1"
    model = UQModel({"inputs": inputs})
    model.transform(np.full((10, len(inputs)), 0.5))  # OpenTURNS loaded and warm
    u = _uniforms(0, 1, n, len(inputs))
    before = peak()
    model.transform(u, out=u) if inplace else model.transform(u)
    print(json.dumps({"extra": peak() - before, "array": u.nbytes}))
    """
)


@pytest.mark.slow
@pytest.mark.parametrize("inplace", [True, False])
def test_transforming_a_million_runs_takes_memory_of_the_output_only(inplace: bool) -> None:
    """The peak extra memory of ``transform`` on 500 000 x 14 uniforms (a fresh process's ru_maxrss):
    at most the output array's size (in place: almost nothing). Before: ~4 times the output, and
    growing with every call (the leaked float objects)."""
    import json

    n = 500_000
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(n), json.dumps(INPUTS), "1" if inplace else "0"],
        capture_output=True,
        text=True,
        check=True,
    )
    m = json.loads(proc.stdout.strip().splitlines()[-1])
    assert m["array"] == n * len(INPUTS) * 8
    limit = 0.25 * m["array"] if inplace else 1.25 * m["array"]
    assert m["extra"] < limit, (m["extra"] / 2**20, m["array"] / 2**20)


@pytest.mark.service
def test_an_openturns_allocation_failure_in_a_worker_is_the_worker_memory_error() -> None:
    """OpenTURNS reports a failed allocation as ``RuntimeError('std::bad_alloc')``: a pool task that
    meets one fails with the error that names the workers' memory limit, and the worker lives on."""
    import operator

    import openturns as ot

    from service.jobs.pool import WorkerMemoryError
    from service.jobs.runners import ProcessRunner

    r = ProcessRunner(1, memory_limit_mb=1024)
    try:
        pids = r.pool.pids
        with pytest.raises(WorkerMemoryError, match=r"1024 MB, SQUEAL_WORKER_MEMORY_MB"):
            r.submit(ot.Sample, 2**27, 14).result()  # 14 GB
        assert r.submit(operator.add, 20, 22).result() == 42
        assert r.pool.pids == pids and r.pool.deaths == 0
    finally:
        r.close()
