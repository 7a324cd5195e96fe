"""Read the container definitions the way Docker does: Dockerfile instructions, env files, compose files.

Only what the tests need, but exactly: Compose variable interpolation (``$$``, ``$VAR``, ``${VAR}``,
``${VAR:-default}``, ``${VAR-default}``, ``${VAR:?error}``, ``${VAR?error}``, ``${VAR:+alt}``,
``${VAR+alt}``) applied to every string of the parsed YAML (YAML merge keys included), list or
mapping forms of ``environment`` normalised to a mapping, string commands split like a shell.
When Debian's ``docker-compose`` is installed a test checks this reading against its ``config``.
"""

from __future__ import annotations

import os
import re
import shlex
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[2]
DOCKER = ROOT / "docker"
DOCKERFILE = DOCKER / "Dockerfile"
COMPOSE = DOCKER / "compose.yaml"
ENV_EXAMPLE = DOCKER / ".env.example"
_NOT_SOURCES = {"build", "dist", "node_modules", "__pycache__"}

_VARIABLE = re.compile(
    r"\$(?:(?P<escaped>\$)|(?P<bare>[A-Za-z_][A-Za-z0-9_]*)|\{(?P<braced>[A-Za-z_][A-Za-z0-9_]*)"
    r"(?:(?P<op>:-|-|:\?|\?|:\+|\+)(?P<arg>[^}]*))?\})"
)


class InterpolationError(ValueError):
    """A ``${VAR:?message}`` (or ``?``) variable is missing, or a ``$`` is malformed."""


def interpolate(text: str, env: Mapping[str, str]) -> str:
    """Substitute Compose variables in ``text`` from ``env``."""

    def substitute(match: re.Match[str]) -> str:
        if match["escaped"]:
            return "$"
        name = match["bare"] or match["braced"]
        op, arg = match["op"], match["arg"] or ""
        value = env.get(name)
        if op is None:
            return value or ""
        unset_or_empty = not value
        missing = unset_or_empty if op.startswith(":") else value is None
        if op in (":-", "-"):
            return arg if missing else str(value)
        if op in (":?", "?"):
            if missing:
                raise InterpolationError(f"required variable {name} is missing: {arg}")
            return str(value)
        return "" if missing else arg  # ":+" and "+"

    result = _VARIABLE.sub(substitute, text)
    leftover = _VARIABLE.sub("", text).count("$")
    if leftover:
        raise InterpolationError(f"invalid interpolation format in {text!r}")
    return result


def _interpolate_tree(node: Any, env: Mapping[str, str]) -> Any:
    if isinstance(node, str):
        return interpolate(node, env)
    if isinstance(node, list):
        return [_interpolate_tree(item, env) for item in node]
    if isinstance(node, dict):
        return {key: _interpolate_tree(value, env) for key, value in node.items()}
    return node


def read_env_file(path: Path) -> dict[str, str]:
    """``KEY=VALUE`` lines of a Compose ``.env`` file (comments and blank lines skipped)."""
    values: dict[str, str] = {}
    for number, raw in enumerate(path.read_text().splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        key, sep, value = line.partition("=")
        if not sep or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key.strip()):
            raise ValueError(f"{path}:{number}: not a KEY=VALUE line: {raw!r}")
        value = value.strip()
        if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
            value = value[1:-1]
        values[key.strip()] = value
    return values


def _as_mapping(environment: Any) -> dict[str, str]:
    if environment is None:
        return {}
    if isinstance(environment, dict):
        return {str(k): "" if v is None else str(v) for k, v in environment.items()}
    pairs = (str(item).partition("=") for item in environment)
    return {key: value for key, _, value in pairs}


def _as_argv(command: Any) -> list[str] | None:
    if command is None:
        return None
    if isinstance(command, str):
        return shlex.split(command)
    return [str(part) for part in command]


def load_compose(path: Path, env: Mapping[str, str]) -> dict[str, Any]:
    """Parse and interpolate a compose file; ``environment`` as a mapping, ``command`` as argv.

    Top-level ``x-`` extension fields are dropped after YAML merge keys have been applied.
    """
    raw = yaml.safe_load(path.read_text())
    data: dict[str, Any] = {k: v for k, v in raw.items() if not str(k).startswith("x-")}
    data = _interpolate_tree(data, env)
    for service in data.get("services", {}).values():
        service["environment"] = _as_mapping(service.get("environment"))
        argv = _as_argv(service.get("command"))
        if argv is not None:
            service["command"] = argv
    return data


@dataclass
class Instruction:
    """One Dockerfile instruction (continuation lines joined)."""

    keyword: str
    arguments: str
    line: int


@dataclass
class Stage:
    """The instructions from one ``FROM`` to the next."""

    base: str
    name: str | None
    instructions: list[Instruction] = field(default_factory=list)

    def env(self) -> dict[str, str]:
        """The ``ENV key=value`` settings of this stage, in order (``$PATH``-style references kept)."""
        values: dict[str, str] = {}
        for instruction in self.instructions:
            if instruction.keyword == "ENV":
                for token in shlex.split(instruction.arguments):
                    key, sep, value = token.partition("=")
                    if not sep:
                        raise ValueError(f"line {instruction.line}: use ENV key=value, not {instruction.arguments!r}")
                    values[key] = value
        return values

    def copies(self) -> list[tuple[list[str], str, list[str]]]:
        """``COPY`` instructions as ``(flags, destination, sources)``."""
        found = []
        for instruction in self.instructions:
            if instruction.keyword == "COPY":
                tokens = shlex.split(instruction.arguments)
                flags = [t for t in tokens if t.startswith("--")]
                paths = [t for t in tokens if not t.startswith("--")]
                found.append((flags, paths[-1], paths[:-1]))
        return found


def parse_dockerfile(path: Path) -> list[Stage]:
    """The stages of a Dockerfile, ``ARG`` defaults substituted into ``FROM`` lines."""
    instructions: list[Instruction] = []
    pending, start = "", 0
    for number, raw in enumerate(path.read_text().splitlines(), start=1):
        stripped = raw.strip()
        if not pending and (not stripped or stripped.startswith("#")):
            continue
        if pending and stripped.startswith("#"):
            continue
        if not pending:
            start = number
        if stripped.endswith("\\"):
            pending += stripped[:-1] + " "
            continue
        text = pending + stripped
        pending = ""
        keyword, _, arguments = text.partition(" ")
        instructions.append(Instruction(keyword.upper(), arguments.strip(), start))
    args: dict[str, str] = {}
    stages: list[Stage] = []
    for instruction in instructions:
        if instruction.keyword == "ARG" and not stages:
            key, _, value = instruction.arguments.partition("=")
            args[key] = value
        elif instruction.keyword == "FROM":
            words = instruction.arguments.split()
            base = re.sub(r"\$\{?(\w+)\}?", lambda m: args.get(m[1], m[0]), words[0])
            name = words[2] if len(words) >= 3 and words[1].upper() == "AS" else None
            stages.append(Stage(base, name))
        elif stages:
            stages[-1].instructions.append(instruction)
    return stages


def find_dockerfiles(root: Path = ROOT) -> list[Path]:
    """Every Dockerfile of the repository (``Dockerfile``, ``Dockerfile.*``, ``*.Dockerfile``)."""
    found = []
    for directory, subdirectories, files in os.walk(root):
        subdirectories[:] = [d for d in subdirectories if not d.startswith(".") and d not in _NOT_SOURCES]
        for name in files:
            if name.endswith(".dockerignore"):
                continue
            if name == "Dockerfile" or name.startswith("Dockerfile.") or name.endswith(".Dockerfile"):
                found.append(Path(directory) / name)
    return sorted(found)
