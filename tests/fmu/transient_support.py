"""Checks of the nonlinear transient that the pythonfmu FMUs and the native FMU must both pass."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from fmpy import simulate_fmu

from fmu.variables import TRANSIENT_VARIABLES
from squeal_model import make_params, sweep

from .conftest import Driver

PAPER = make_params("paper")


def check_growth_under_a_friction_ramp(fmu: Path, step_s: float) -> None:
    """Ramp ``mu`` through the paper's lock-in window: the response grows only inside it, and slowly at first."""
    mu_a, mu_b, t_ramp = 0.25, 0.32, 0.05
    (window,) = sweep(PAPER, np.round(np.arange(mu_a, mu_b + 1e-9, 1e-3), 6)).lock_in
    u = PAPER.support_displacement_m
    signal = np.array(
        [(0.0, mu_a, u), (t_ramp, mu_b, u)], dtype=[("time", float), ("mu", float), ("support_displacement_m", float)]
    )
    result = simulate_fmu(
        str(fmu),
        stop_time=t_ramp,
        step_size=step_s,
        output_interval=step_s,
        input=signal,
        start_values={"initial_disc_displacement_m": 1e-9},
        output=["mu", "disc_displacement_m", "unstable"],
    )
    t, mu, y = result["time"], result["mu"], np.abs(result["disc_displacement_m"])
    before = mu < window.mu_start
    quiet = y[before].max()
    assert quiet < 1e-8  # stable: the 1e-9 m perturbation and the ramp's own small excitation
    assert y[-500:].max() > 30 * quiet  # it grew inside the window (to about 1e-7 m, where columns open)
    onset = int(np.argmax(y > 10 * quiet))  # the first time the response left its stable level
    assert mu[onset] > window.mu_start, (mu[onset], window.mu_start)
    # the FMU's own modes agree (the window's edge is located to 1e-4; a row's outputs are its step's)
    assert result["unstable"][onset] and not result["unstable"][mu < window.mu_start - 2e-4].any()
    assert t[onset] > t[np.argmax(~before)]  # slow at first: the growth rate rises from 0 at the window's start


def check_state_restarts_exactly(driver: Driver, step_s: float) -> None:
    """A state taken mid-run, set again (and serialised and back), repeats the run to the bit across kinks."""
    driver.start(mu=0.3, initial_disc_displacement_m=1e-9)
    for k in range(50):
        driver.step(k * step_s, step_s)
    fmu, v2 = driver.fmu, driver.version == 2
    state = fmu.getFMUstate() if v2 else fmu.getFMUState()
    blob = fmu.serializeFMUstate(state) if v2 else fmu.serializeFMUState(state)
    names = [v.name for v in TRANSIENT_VARIABLES if v.causality == "output"] + ["disc_displacement_m"]

    def run() -> list[dict[str, Any]]:
        rows = []
        for k in range(50, 120):
            driver.set("mu", 0.3 + 1e-4 * (k - 50))
            driver.step(k * step_s, step_s)
            rows.append({n: driver.get(n) for n in names})
        return rows

    reference = run()
    assert len({r["contact_columns"] for r in reference}) > 1  # the run crosses kinks after the restart
    (fmu.setFMUstate if v2 else fmu.setFMUState)(state)
    assert run() == reference
    restored = fmu.deSerializeFMUstate(blob) if v2 else fmu.deserializeFMUState(blob)
    (fmu.setFMUstate if v2 else fmu.setFMUState)(restored)
    assert run() == reference
