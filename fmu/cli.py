"""The ``squeal fmu`` commands, registered through the ``squeal.commands`` entry-point group.

``pyproject.toml`` declares ``fmu = "fmu.cli:register"``; the core's CLI calls
:func:`register` with its sub-parsers, so ``squeal fmu build --out DIR`` works while
the core never imports this package.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["register"]


def _build(args: argparse.Namespace) -> None:
    from .build import build_all_fmus
    from .native.build import windows_compiler

    for path in build_all_fmus(args.out):
        print(path)
    if windows_compiler() is None:
        print("note: the native FMUs have no Windows binary (install gcc-mingw-w64-x86-64)", file=sys.stderr)


def register(commands: Any) -> None:
    """Add ``fmu build`` to the ``squeal`` sub-parsers ``commands`` (an ``argparse`` sub-parsers action)."""
    p = commands.add_parser("fmu", help="FMI co-simulation units")
    fsub = p.add_subparsers(dest="fmu_command", required=True, parser_class=type(p))
    b = fsub.add_parser("build", help="build the FMI 2.0 and FMI 3.0 FMUs (pythonfmu and native C)")
    b.add_argument("--out", type=Path, required=True, metavar="DIR")
    b.set_defaults(handler=_build)
