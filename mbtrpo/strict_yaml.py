"""The one YAML front end of configs, sweep files and tune files.

- :class:`StrictModel`: the pydantic base of every file format (unknown keys are errors, values
  are frozen, defaults are validated too);
- :func:`describe`: a validation error as one line, ``field.path: message (got value)``;
- :func:`read_yaml_mapping`: a YAML file's top-level mapping, every problem one line.

Every problem is an :class:`InputError` (or a subclass naming the kind of file), whose message
is one line that names the file and the place, so that the CLI prints it and exits with code 2.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError


class InputError(ValueError):
    """Bad user input (a config, sweep or tune file, a value); the message is one line."""


class StrictModel(BaseModel):
    """Base of every validated file format: unknown keys are errors, instances are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


def describe(error: ValidationError) -> str:
    """The first validation problem as ``field.path: message (got value)``."""
    first = error.errors()[0]
    location = ".".join(str(part) for part in first["loc"])
    message = str(first["msg"]).removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        message = "unknown key"
    if not location:  # a check across fields: its message names them
        return message
    if "input" in first and first["type"] not in ("extra_forbidden", "missing"):
        return f"{location}: {message} (got {_short(first['input'])})"
    return f"{location}: {message}"


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def read_yaml_mapping(
    path: str | Path, what: str, error: type[InputError] = InputError
) -> dict[str, Any]:
    """Read a YAML file holding a mapping; any problem raises ``error`` with a one-line message.

    ``what`` names the kind of file in the message (``config file``, ``sweep file``, ...). An
    empty file is an empty mapping.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as problem:
        raise error(f"{what} {path}: cannot read ({problem.strerror})") from None
    except UnicodeDecodeError:
        raise error(f"{what} {path}: not a text file") from None
    try:
        values = yaml.safe_load(text)
    except yaml.YAMLError as problem:
        mark = getattr(problem, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise error(f"{what} {path}: not valid YAML{where}") from None
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise error(f"{what} {path}: expected a mapping of keys to values")
    return values
