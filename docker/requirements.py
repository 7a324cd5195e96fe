#!/usr/bin/env python3
"""Print the requirements declared in ``pyproject.toml``, one per line, for ``pip install -r``.

The image installs the dependencies in a layer of their own, before the code is
copied, so that a change of the code does not reinstall numpy, scipy and dask.
This script reads them from the project metadata (the one source of truth):
the base dependencies, those of the extras named with ``--extra``, and with
``--build`` the build-system requirements too.

Usage::

    python docker/requirements.py pyproject.toml --extra service --build > requirements.txt
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def requirements(pyproject: dict[str, Any], extras: Sequence[str], *, build: bool) -> list[str]:
    """Requirement strings of the project, its ``extras`` and (``build=True``) its build system.

    Parameters
    ----------
    pyproject
        The parsed ``pyproject.toml``.
    extras
        Names of ``[project.optional-dependencies]`` to include.
    build
        Include ``[build-system].requires``.

    Returns
    -------
    list of str
        The requirements in declaration order, without duplicates.

    Raises
    ------
    KeyError
        When an extra is not declared; the message lists the declared ones.
    """
    project: dict[str, Any] = pyproject.get("project", {})
    optional: dict[str, list[str]] = project.get("optional-dependencies", {})
    found: list[str] = list(project.get("dependencies", []))
    for extra in extras:
        if extra not in optional:
            declared = ", ".join(sorted(optional))
            raise KeyError(f"extra {extra!r} is not declared in pyproject.toml (declared: {declared})")
        found.extend(optional[extra])
    if build:
        found.extend(pyproject.get("build-system", {}).get("requires", []))
    own_name = str(project.get("name", ""))
    unique: list[str] = []
    for requirement in found:
        # Self-references such as "squeal[service]" would make pip look for the project on the index.
        if requirement.split("[")[0].strip().lower() == own_name.lower():
            raise ValueError(f"requirement {requirement!r} refers to the project itself; name the extras instead")
        if requirement not in unique:
            unique.append(requirement)
    return unique


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pyproject", type=Path, help="path of pyproject.toml")
    parser.add_argument("--extra", action="append", default=[], help="optional-dependencies group (repeatable)")
    parser.add_argument("--build", action="store_true", help="include [build-system].requires")
    args = parser.parse_args(argv)
    try:
        with args.pyproject.open("rb") as handle:
            data = tomllib.load(handle)
        lines = requirements(data, args.extra, build=args.build)
    except (OSError, tomllib.TOMLDecodeError, KeyError, ValueError) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) else exc
        print(f"requirements.py: error: {message}", file=sys.stderr)
        return 2
    sys.stdout.write("".join(f"{line}\n" for line in lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
