"""The one YAML front end of configs, sweep files and tune files.

- :class:`StrictModel`: the pydantic base of every file format (unknown keys are errors, values
  are frozen, defaults are validated too);
- :func:`describe`: a validation error as one line, ``field.path: message (got value)``;
- :func:`read_yaml_mapping`: a YAML file's top-level mapping, every problem one line;
- :data:`Int`, :data:`Float`, :data:`Bool`: field types that take no other type for theirs
  (``true`` is not 1, ``5.0`` is not an integer, no float is infinite or NaN).

YAML is read by a safe loader with limits: duplicate keys are an error (they would silently
keep the last value), and so are recursive aliases, documents of more than 100,000 values once
aliases are expanded (an alias bomb), files over 1 MiB, nesting deeper than 50 levels and
anything but a regular file (a FIFO without a writer would hang the read). Floats are read as
YAML 1.2 reads them: ``1e-4``, ``1E-4`` and ``1.5e3`` are numbers (PyYAML's YAML 1.1 resolver
takes an exponent without a dot, or without a sign, for a string).

Every problem is an :class:`InputError` (or a subclass naming the kind of file), whose message
is one line that names the file and the place, so that the CLI prints it and exits with code 2.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import BaseModel, ConfigDict, Strict, ValidationError

from mbtrpo.errors import printable

MAX_FILE_BYTES = 1 << 20
MAX_DEPTH = 50
MAX_NODES = 100_000

Int = Annotated[int, Strict()]
"""An integer field: booleans and floats are refused."""
Float = Annotated[float, Strict()]
"""A float field: integers are taken, booleans are refused (and infinities, via the models)."""
Bool = Annotated[bool, Strict()]
"""A boolean field: only ``true`` and ``false``."""


class InputError(ValueError):
    """Bad user input (a config, sweep or tune file, a value); the message is one line."""


class StrictModel(BaseModel):
    """Base of every validated file format: unknown keys are errors, instances are frozen."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False
    )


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


class _LimitedLoader(yaml.SafeLoader):
    """PyYAML's safe loader without duplicate keys or recursive aliases, with limits on depth
    and on the size of the document once its aliases are expanded (no alias bombs)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self.depth = 0
        self.expanded = 0  # nodes composed so far, each alias counted as its whole subtree
        self.subtree_sizes: dict[int, int] = {}
        self.open_anchors: set[str] = set()

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()  # type: ignore[no-untyped-call]
        if isinstance(event, yaml.AliasEvent):
            if event.anchor in self.open_anchors:
                raise _Refused(f"recursive alias *{event.anchor}", event.start_mark)
            node = super().compose_node(parent, index)
            self._count(self.subtree_sizes.get(id(node), 1), event)
            return node
        anchor = getattr(event, "anchor", None)
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise _Refused(f"nested deeper than {MAX_DEPTH} levels", event.start_mark)
        if anchor is not None:
            self.open_anchors.add(anchor)
        before = self.expanded
        try:
            node = super().compose_node(parent, index)
        finally:
            self.depth -= 1
            self.open_anchors.discard(anchor or "")
        self._count(1, event)
        self.subtree_sizes[id(node)] = self.expanded - before
        return node

    def _count(self, nodes: int, event: Any) -> None:
        self.expanded += nodes
        if self.expanded > MAX_NODES:
            raise _Refused(f"more than {MAX_NODES} values once aliases expand", event.start_mark)

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # `<<: *base`: merged, not a key
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
                seen.add(key)
            except TypeError:  # an unhashable key: the constructor says so below
                continue
            if duplicate:
                raise _Refused(f"duplicate key {key!r}", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node: Any) -> Any:
        try:
            return super().construct_yaml_int(node)
        except (ValueError, IndexError) as error:  # `!!int abc`, `!!int ""`, 5,000 digits
            # Python limits converting digits to an int (4,300 by default).
            too_long = "digits" in str(error)
            problem = "an integer with too many digits" if too_long else "not an integer"
            raise _Refused(problem, node.start_mark) from None


_LimitedLoader.add_constructor("tag:yaml.org,2002:int", _LimitedLoader.construct_yaml_int)

# YAML 1.2's floats (PyYAML's own pattern, with the exponent's dot and sign made optional):
# without it `1e-4` and `1E-4` are strings and a valid learning rate is refused.
_LimitedLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.VERBOSE,
    ),
    list("-+0123456789."),
)


class _Refused(yaml.YAMLError):
    def __init__(self, problem: str, mark: Any) -> None:
        super().__init__(problem)
        self.problem = problem
        self.problem_mark = mark


def _load(text: str) -> Any:
    loader = _LimitedLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def yaml_value(text: str) -> Any:
    """One YAML value (a ``--set`` value): ``5``, ``true``, ``[1, 2]``, ``{epochs: 2}``.

    Text that is not valid YAML is taken as the string it is; what the loader refuses
    (duplicate keys, recursive aliases, alias bombs, deep nesting) raises :class:`InputError`.
    """
    try:
        return _load(text)
    except _Refused as refused:
        raise InputError(f"not accepted: {refused.problem}") from None
    except (yaml.YAMLError, RecursionError):
        return text


def read_yaml_mapping(
    path: str | Path, what: str, error: type[InputError] = InputError
) -> dict[str, Any]:
    """Read a YAML file holding a mapping; any problem raises ``error`` with a one-line message.

    ``what`` names the kind of file in the message (``config file``, ``sweep file``, ...). An
    empty file is an empty mapping. Only a regular file is read: a FIFO, a device or a socket
    is refused before it is opened (a FIFO without a writer would block the read for ever), and
    the file is opened without blocking and checked again (it may have been swapped since).
    """
    path = Path(path)
    shown = printable(str(path))  # a newline in a path must not split the one-line error
    try:
        _regular_file(path, os.stat(path).st_mode)
        descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(descriptor, "rb") as file:
            _regular_file(path, os.fstat(file.fileno()).st_mode)
            data = file.read(MAX_FILE_BYTES + 1)  # bounded, should a file grow as we read
        if len(data) > MAX_FILE_BYTES:
            raise error(f"{what} {shown}: larger than {MAX_FILE_BYTES} bytes")
        text = data.decode("utf-8")
    except OSError as problem:
        raise error(f"{what} {shown}: cannot read ({problem.strerror})") from None
    except _NotRegular as problem:
        raise error(f"{what} {shown}: {problem}, not a regular file") from None
    except UnicodeDecodeError:
        raise error(f"{what} {shown}: not UTF-8 text") from None
    try:
        values = _load(text)
    except _Refused as refused:
        line = refused.problem_mark.line + 1
        raise error(f"{what} {shown}: {refused.problem} (line {line})") from None
    except yaml.YAMLError as problem:
        mark = getattr(problem, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise error(f"{what} {shown}: not valid YAML{where}") from None
    except RecursionError:
        raise error(f"{what} {shown}: nested too deeply") from None
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise error(f"{what} {shown}: expected a mapping of keys to values")
    return values


class _NotRegular(Exception):
    """A path that is not a regular file; the message says what it is."""


def _regular_file(path: Path, mode: int) -> None:
    """Raise :class:`_NotRegular` unless ``mode`` is a regular file's (directories keep the
    error their ``open`` gives: ``Is a directory``)."""
    if stat.S_ISREG(mode):
        return
    if stat.S_ISDIR(mode):
        raise IsADirectoryError(21, "Is a directory", str(path))
    if stat.S_ISFIFO(mode):
        raise _NotRegular("a FIFO")
    if stat.S_ISSOCK(mode):
        raise _NotRegular("a socket")
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        raise _NotRegular("a device")
    raise _NotRegular("a special file")
