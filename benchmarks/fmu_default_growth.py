"""How much the time response grows over the FMUs' DefaultExperiment (the figure docs/fmu.md quotes).

Builds the four FMUs (or takes FMU files as arguments), runs each with fmpy's ``simulate_fmu`` at
the model description's default experiment (0 to 0.02 s, steps of 1e-5 s, the defaults: mu = 0.3,
paper preset, 1e-6 m initial disc displacement, response_model 'linear' where the FMU has it)
and prints

- the growth of |y_d| at the last communication point over the start, and
- the growth of the envelope: max |y_d| over the last period of the unstable mode, over the start.

    .venv/bin/python benchmarks/fmu_default_growth.py [FMU ...]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu


def growth(path: Path) -> tuple[float, float, float]:
    """``(|y_d(end)| / y0, max |y_d| over the last period / y0, unstable frequency in Hz)``."""
    names = {v.name for v in read_model_description(str(path)).modelVariables}
    start = {"response_model": "linear"} if "response_model" in names else {}  # the linearised response
    result = simulate_fmu(str(path), start_values=start, output=["disc_displacement_m", "unstable_frequency_hz"])
    t, y = result["time"], np.abs(result["disc_displacement_m"])
    frequency = float(result["unstable_frequency_hz"][-1])
    last_period = t >= t[-1] - 1.0 / frequency
    return float(y[-1] / y[0]), float(y[last_period].max() / y[0]), frequency


def main(paths: list[str]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        if paths:
            fmus = [Path(p) for p in paths]
        else:
            from fmu.build import build_all_fmus

            fmus = build_all_fmus(Path(tmp))
        for path in fmus:
            final, envelope, frequency = growth(path)
            print(
                f"{path.name}: |y_d| x{final:.0f} at the end, envelope x{envelope:.0f} "
                f"(unstable mode {frequency:.0f} Hz)"
            )


if __name__ == "__main__":
    main(sys.argv[1:])
