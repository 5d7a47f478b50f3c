"""A configuration from its sources: defaults < a YAML file < CLI flags < ``--set`` overrides.

Dotted keys (``teacher.epochs``) address a section's field; a mapping merges into its section.
Learner presets expand into explicit values before validation (:mod:`mbtrpo.config.presets`).
Every problem is a :class:`~mbtrpo.config.sections.ConfigError` of one line.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from mbtrpo.config.experiment import ExperimentConfig
from mbtrpo.config.presets import expand_presets
from mbtrpo.config.sections import ConfigError
from mbtrpo.config.strict_yaml import InputError, describe, read_yaml_mapping, yaml_value


def _merge(target: dict[str, Any], key: str, value: Any) -> None:
    """``target[key] = value``, but a mapping merges into a mapping already there (deeply)."""
    existing = target.get(key)
    if isinstance(value, dict) and isinstance(existing, dict):
        for inner_key, inner_value in value.items():
            _merge(existing, str(inner_key), inner_value)
    else:
        target[key] = value


def _set_nested(values: dict[str, Any], dotted_key: str, value: Any) -> None:
    """Set ``values[a][b] = value`` for ``dotted_key == "a.b"``, creating sections; a mapping
    value merges into the section (``teacher={epochs: 2}`` keeps the other teacher keys)."""
    *sections, key = dotted_key.split(".")
    if not key or any(not section for section in sections):
        raise ConfigError(f"{dotted_key}: not a key")
    target = values
    for section in sections:
        existing = target.setdefault(section, {})
        if not isinstance(existing, dict):
            raise ConfigError(f"{dotted_key}: {section} is not a section")
        target = existing
    _merge(target, key, value)


def parse_assignment(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` from ``--set``; the value is YAML (``5``, ``true``, ``[1, 2]``)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {text!r}: expected key=value")
    if not key.isprintable():  # a newline in a key would split the one-line error it gets
        raise ConfigError(f"--set {text!r}: a key has no control characters")
    try:
        value = yaml_value(raw) if raw.strip() else ""
    except InputError as error:
        raise ConfigError(f"--set {text!r}: {error}") from None
    return key.strip(), value


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping of configuration values; problems raise :class:`ConfigError`."""
    return read_yaml_mapping(path, "config file", ConfigError)


def build_config(
    file_values: dict[str, Any] | None = None,
    overrides: dict[str, Any] | None = None,
    assignments: list[tuple[str, Any]] | None = None,
) -> ExperimentConfig:
    """Defaults < ``file_values`` < ``overrides`` (dotted keys) < ``assignments`` (dotted keys).

    ``learner.preset`` and ``transfer.preset`` then fill in the keys that none of them set
    (:mod:`mbtrpo.config.presets`)."""
    values: dict[str, Any] = json.loads(json.dumps(file_values or {}, default=str))
    for key, value in (overrides or {}).items():
        _set_nested(values, key, value)
    for key, value in assignments or []:
        _set_nested(values, key, value)
    try:
        expand_presets(values)  # explicit values, before validation: see mbtrpo.config.presets
    except ValueError as error:
        raise ConfigError(str(error)) from None
    try:
        return ExperimentConfig.model_validate(values)
    except ValidationError as error:
        raise ConfigError(describe(error)) from None


def build_from_base(
    base: dict[str, Any],
    overrides: dict[str, Any],
    assignments: list[tuple[str, Any]] | None = None,
) -> ExperimentConfig:
    """:func:`build_config` where ``base`` may mix nested sections and dotted keys.

    Precedence: nested values of ``base`` < its dotted keys < ``overrides`` < ``assignments``.
    """
    nested = {key: value for key, value in base.items() if "." not in key}
    dotted = {key: value for key, value in base.items() if "." in key}
    return build_config(nested, {**dotted, **overrides}, assignments)
