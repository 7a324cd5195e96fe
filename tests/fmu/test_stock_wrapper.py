"""With pythonfmu's stock wrapper (the Windows DLLs; Linux without g++) the slaves never raise (marker ``fmu``).

The stock wrapper turns any Python exception into Fatal and then crashes in ``freeInstance``.
squeal rebuilds only the Linux wrapper, so on Windows the slaves must report every error in the
log and return a status instead. These tests create the slaves in this process with a
``resources/squeal_wrapper.txt`` that marks the running platform's binary as stock, and make
every call that fails with squeal's wrapper: none may raise, each must log an Error.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

import pytest

from fmu.build import wrapper_marker
from fmu.slave_support import WRAPPER_MARKER, state_from_bytes
from fmu.variables import value_references

pytestmark = pytest.mark.fmu

ERROR = 3


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def slave(request: pytest.FixtureRequest, tmp_path: Path) -> Any:
    (tmp_path / WRAPPER_MARKER).write_text(wrapper_marker(False, "test: the stock binary"))  # every platform stock
    module = importlib.import_module(f"fmu.squeal_fmi{request.param}_slave")
    instance = module.SquealPinOnDisc(instance_name="stock", resources=str(tmp_path))
    assert not instance.raises_errors
    instance.fmi = request.param
    return instance


def errors(slave: Any) -> list[str]:
    return [m.msg for m in slave.log_queue if int(m.status) == ERROR]


def call(slave: Any, name: str, *args: Any) -> Any:
    """One call; it must not raise and must log one more Error."""
    before = len(errors(slave))
    result = getattr(slave, name)(*args)
    assert len(errors(slave)) > before, (name, args, [m.msg for m in slave.log_queue])
    return result


def test_no_call_raises_into_the_stock_wrapper(slave: Any) -> None:
    vr = value_references(slave.fmi)
    v2 = slave.fmi == 2
    set_real, get_real = ("set_real", "get_real") if v2 else ("set_float64", "get_float64")
    set_int = "set_integer" if v2 else "set_uint64"
    call(slave, "exit_initialization_mode")  # before enter
    call(slave, get_real, [vr["preset"]])  # a String read as Real
    call(slave, get_real, [99999])  # an unknown value reference
    call(slave, set_real, [vr["nx"]], [3.0])  # an integer set as Real
    if not v2:
        call(slave, set_real, [vr["cell_young_modulus_pa"]], [1.0, 2.0])  # the wrong count
    slave.enter_initialization_mode()
    call(slave, "enter_initialization_mode")  # twice
    getattr(slave, set_int)([vr["nx"]], [1])  # accepted now, fails initialisation
    call(slave, "exit_initialization_mode")
    result = call(slave, "do_step", 0.0, 1e-5)  # did not initialise
    assert (result is False) if v2 else int(result.status) == ERROR
    call(slave, set_real, [vr["disc_mass_kg"]], [5.0])  # a parameter after initialisation
    call(slave, "_set_fmu_state", state_from_bytes(b"\xff\xfe not json"))
    call(slave, "_set_fmu_state", {"format": "squeal-fmu-state", "version": 1, "checksum": "0", "payload": {}})
    slave.terminate()
    call(slave, "terminate")  # twice
    result = call(slave, "do_step", 0.0, 1e-5)  # after terminate
    assert (result is False) if v2 else int(result.status) == ERROR
    call(slave, set_real, [vr["mu"]], [0.2])


def test_a_good_run_with_the_stock_wrapper_logs_no_error(slave: Any) -> None:
    vr = value_references(slave.fmi)
    set_int = "set_integer" if slave.fmi == 2 else "set_uint64"
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    getattr(slave, set_int)([vr["nx"], vr["nz"]], [30, 20])
    slave.exit_initialization_mode()
    for k in range(3):
        result = slave.do_step(k * 1e-5, 1e-5)
        assert result is True if slave.fmi == 2 else int(result.status) == 0
    state = slave._get_fmu_state()
    slave._set_fmu_state(state_from_bytes(slave._fmu_state_to_bytes(state)))
    assert errors(slave) == []
