"""Reading the input files, safely: regular files of bounded size only (:func:`_read_file`),
YAML without duplicate keys and bounded in values and depth before its aliases are expanded
(:func:`read_yaml`), and the demonstration's samples, from a CSV file (parsed once per version of
the file) or inline, checked before the DMP sees them (:func:`_demonstration`).
"""

from __future__ import annotations

import csv
import functools
import io
import os
import re
import stat
import typing
from pathlib import Path

import numpy as np
import yaml

from ..errors import ScenarioError
from ._errors import _short
from ._spec import MAX_ABS, MAX_DIMS, MAX_SAMPLES, MIN_SAMPLES

MAX_FILE_BYTES = 16 * 2**20
"""Largest input file (scenario or demonstration), 16 MiB: room for :data:`MAX_SAMPLES` samples of a
7-D motion at full precision (about 160 bytes a row), and a bound on what a typo
(``file: /dev/zero`` is refused anyway: only regular files are read) can make cdmp read."""
MAX_YAML_VALUES = 200_000
"""Most values (mappings, lists and scalars, aliases counted as often as they are used) in a
scenario file: it then loads in about a second, and an alias bomb (each level repeating the last
one nine times) is refused before it is expanded. Long demonstrations belong in a CSV file."""
MAX_YAML_DEPTH = 32
"""Deepest nesting of a scenario file (the schema's is 7: ``safe_set.avoid[0].A[i][j]``); a deeper
file is a mistake, and reading it recursively could exhaust Python's stack."""


def _read_file(path, named_by=None):
    """The bytes of an input file, refused unless it is a regular file of at most
    :data:`MAX_FILE_BYTES` (a pipe would block, a device may never end)."""
    where = f" (named by {named_by})" if named_by else ""
    if "\0" in str(path):
        raise ScenarioError(_short(str(path)), f"is not a file name: it contains a NUL character{where}")
    try:
        # non-blocking: opening a pipe for reading would otherwise wait for a writer
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise ScenarioError(path, f"file not found{where}") from None
    except OSError as err:
        raise ScenarioError(path, f"cannot be read ({err.strerror or err}){where}") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise ScenarioError(path, f"is a folder, not a file{where}")
        if not stat.S_ISREG(info.st_mode):
            raise ScenarioError(
                path,
                f"is not a regular file (a device, pipe or socket){where}; cdmp reads regular files only",
            )
        size = info.st_size
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(MAX_FILE_BYTES + 1) if size <= MAX_FILE_BYTES else b""
    except OSError as err:
        raise ScenarioError(path, f"cannot be read ({err.strerror or err}){where}") from None
    finally:
        os.close(fd)
    if size > MAX_FILE_BYTES or len(data) > MAX_FILE_BYTES:
        raise ScenarioError(path, f"is larger than {MAX_FILE_BYTES // 2**20} MiB, the most cdmp reads{where}")
    return data


def _text(path, data, encoding="utf-8"):
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as err:
        raise ScenarioError(path, f"cannot be read: byte {err.start} is not UTF-8 text") from None


_YamlBase = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's parser is 7 times faster


class _Loader(_YamlBase):
    """Safe YAML that rejects duplicate keys and reads ``1e-3`` as a number (YAML 1.1 wants a dot)."""

    def construct_mapping(self, node, deep=False):
        keys = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if not isinstance(key, typing.Hashable):
                raise yaml.constructor.ConstructorError(
                    None, None, f"a {type(key).__name__} cannot be a key", key_node.start_mark
                )
            if key in keys:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
            keys.add(key)
        return super().construct_mapping(node, deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _check_size(text):
    """Refuse a YAML text with more than :data:`MAX_YAML_VALUES` values once its aliases are
    expanded, or nested deeper than :data:`MAX_YAML_DEPTH`; read as a stream of events, without
    building (or recursing into) anything."""
    anchors, stack, total = {}, [], 0  # anchor -> (values, height); stack of [anchor, values, height]
    for event in yaml.parse(text, Loader=_YamlBase):
        if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            stack.append([event.anchor, 1, 1])
            values, height = 1, 0
            total += 1
        else:
            if isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                anchor, values, height = stack.pop()
                if anchor is not None:
                    anchors[anchor] = (values, height)
            elif isinstance(event, yaml.ScalarEvent):
                values, height = 1, 0
                if event.anchor is not None:
                    anchors[event.anchor] = (1, 0)
                total += 1
            elif isinstance(event, yaml.AliasEvent):
                values, height = anchors.get(event.anchor, (1, 0))
                total += values
            else:
                continue
            if stack:
                stack[-1][1] += values
                stack[-1][2] = max(stack[-1][2], height + 1)
        if total > MAX_YAML_VALUES:
            raise yaml.MarkedYAMLError(
                problem=f"more than {MAX_YAML_VALUES} values (an alias counts as often as it is used)",
                problem_mark=event.start_mark,
            )
        if len(stack) + height > MAX_YAML_DEPTH:
            raise yaml.MarkedYAMLError(
                problem=f"nesting deeper than {MAX_YAML_DEPTH} levels", problem_mark=event.start_mark
            )


def read_yaml(path, needs="at least 'demonstration' and 'safe_set'"):
    """The parsed YAML mapping of a file (a scenario, or a sweep of one), unvalidated.

    Raises
    ------
    ScenarioError
        If the file cannot be read or parsed, or is not a mapping; ``needs`` says what it should
        hold.
    """
    path = Path(path)
    text = _text(path, _read_file(path))
    try:
        _check_size(text)
        data = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
        where = f"line {mark.line + 1} column {mark.column + 1}: " if mark else ""
        what = getattr(err, "problem", None) or str(err)
        raise ScenarioError(path, f"{where}invalid YAML ({what})") from None
    if data is None:
        raise ScenarioError(path, f"is empty; it needs {needs}")
    if not isinstance(data, dict):
        raise ScenarioError(path, f"must be a YAML mapping with {needs}, got {type(data).__name__}")
    return data


def _read_csv(path, named_by):
    """Samples ``(t (n,), y (n, d), column names (d,))`` of a CSV demonstration, read once per
    version of the file (a sweep loads the same demonstration for every variant: parsing it was a
    fifth of a variant's time); read-only."""
    try:
        info = path.stat()
    except (OSError, ValueError):  # missing, unreadable, a NUL in its name
        return _parse_csv(path, named_by)  # its error says why
    return _parsed_csv(str(path), str(path.resolve()), info.st_mtime_ns, info.st_size, named_by)


@functools.lru_cache(maxsize=16)
def _parsed_csv(path, resolved, mtime_ns, size, named_by):
    """:func:`_parse_csv` of ``path`` (as named in errors), cached by what identifies its version."""
    T, Y, columns = _parse_csv(Path(path), named_by)
    T.flags.writeable = Y.flags.writeable = False
    return T, Y, columns


def _parse_csv(path, named_by):
    """Samples of a CSV demonstration; errors name the file and its line ("row") number."""
    text = _text(path, _read_file(path, named_by), "utf-8-sig")
    try:
        rows = [
            (i, row)
            for i, row in enumerate(csv.reader(io.StringIO(text, newline="")), start=1)
            if any(c.strip() for c in row)
        ]
    except csv.Error as err:
        raise ScenarioError(path, f"cannot be read as CSV ({_clip(str(err), 80)})") from None
    if not rows:
        raise ScenarioError(path, "is empty; expected a header row 't,x,y,...' and samples")
    line, header = rows[0]
    header = [c.strip() for c in header]
    if header[0] != "t" or len(header) < 2:
        raise ScenarioError(
            path,
            f"row {line} must be a header 't,x,y,...' (time first, then one "
            f"column per coordinate), got {_short(','.join(header))}",
        )
    if len(header) > 1 + MAX_DIMS:
        raise ScenarioError(
            path, f"row {line} has {len(header) - 1} coordinates; a demonstration has at most {MAX_DIMS}"
        )
    if len(rows) - 1 > MAX_SAMPLES:
        raise ScenarioError(
            path, f"has {len(rows) - 1} samples, more than the {MAX_SAMPLES} a demonstration may have"
        )
    for line, row in rows[1:]:
        if len(row) != len(header):
            raise ScenarioError(path, f"row {line} has {len(row)} values, the header has {len(header)}")
    try:
        values = np.array([row for _, row in rows[1:]], dtype=float).reshape(len(rows) - 1, len(header))
    except ValueError:  # cell by cell, to say which one is not a number
        values = np.array(
            [[_number(path, line, header[j], cell) for j, cell in enumerate(row)] for line, row in rows[1:]]
        ).reshape(len(rows) - 1, len(header))
    bad = np.argwhere(~(np.abs(values) <= MAX_ABS))  # also NaN
    if bad.size:
        k, j = bad[0]
        line, cell = rows[k + 1][0], _clip(rows[k + 1][1][j].strip(), 40)
        rule = (
            "is not finite"
            if not np.isfinite(values[k, j])
            else f"is too large (|value| must be <= {MAX_ABS:g})"
        )
        raise ScenarioError(path, f"row {line} column {_short(header[j])}: {cell} {rule}")
    lines = [line for line, _ in rows[1:]]
    _check_samples(values[:, 0], lambda k: (path, f"row {lines[k]}"), (path, "has"))
    return values[:, 0], values[:, 1:], tuple(header[1:])


def _number(path, line, column, cell):
    try:
        return float(cell)
    except ValueError:
        raise ScenarioError(
            path, f"row {line} column {_short(column)}: {_short(cell.strip())} is not a number"
        ) from None


def _clip(text, n):
    return text if len(text) <= n else text[: n - 3] + "..."


def _check_samples(T, where, count_where):
    """At least :data:`MIN_SAMPLES` samples, strictly increasing times; ``where(k)`` locates sample k."""
    if len(T) < MIN_SAMPLES:
        file, field = count_where
        raise ScenarioError(file, f"{field} {len(T)} samples, a demonstration needs at least {MIN_SAMPLES}")
    bad = np.flatnonzero(np.diff(T) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        file, field = where(k)
        raise ScenarioError(
            file,
            f"{field} t = {T[k]:g} is not after the previous t = {T[k - 1]:g} (times must strictly increase)",
        )


def _demonstration(path, spec):
    """``(t (n,), y (n, d), column names (d,) or None)`` of the scenario's demonstration: a CSV
    file's header names its columns, inline points have none."""
    if spec.file is not None:
        return _read_csv(path.parent / spec.file, f"demonstration.file in {path}")
    T, rows = np.asarray(spec.points.t), spec.points.y
    if len(rows) != len(T):
        raise ScenarioError(path, f"demonstration.points.y has {len(rows)} samples but t has {len(T)}")
    d = len(rows[0]) if rows else 0
    if d > MAX_DIMS:
        raise ScenarioError(
            path, f"demonstration.points.y[0] has {d} coordinates; a demonstration has at most {MAX_DIMS}"
        )
    for k, row in enumerate(rows):
        if len(row) != d or d == 0:
            raise ScenarioError(
                path,
                f"demonstration.points.y[{k}] has {len(row)} coordinates, expected {max(d, 1)} like y[0]",
            )
    _check_samples(T, lambda k: (path, f"demonstration.points.t[{k}]"), (path, "demonstration.points has"))
    return T, np.asarray(rows, dtype=float).reshape(len(T), d), None
