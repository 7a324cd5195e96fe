"""FMI co-simulation units of the squeal model.

``fmu.adapter`` holds the unit shared by the FMI 2.0 (pythonfmu) and FMI 3.0 (pythonfmu3)
slaves, ``fmu.variables`` the variable table, ``fmu.build`` builds both FMUs
(``squeal fmu build --out DIR``). Importing this package needs neither pythonfmu nor
pythonfmu3: it travels inside the FMUs.
"""

from __future__ import annotations
