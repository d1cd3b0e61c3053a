"""Scenario files: read them, compose them (``base``, ``include``), apply overrides, and remember where each
value came from.

Reading refuses, as a ``Problem`` (never an exception), every file a user can hand over: one that is missing,
a folder, a name with a NUL byte or too long for the file system, bytes that are not UTF-8, TOML that does not
parse (also integers of more than 4 300 digits, which Python refuses to convert, and arrays nested too deep for
the parser's recursion) and documents nested deeper than ``MAX_NESTING`` levels. Composition follows
``base`` and ``include`` at most ``MAX_FILES_DEEP`` files deep and reports a cycle under the key that closes it.

Merging (base, then each include, then the file itself): tables key by key (later wins), ``[[connections]]``
and ``[[events]]`` appended, other values replaced. ``Composed.origins`` maps each merged value — a leaf, or an
appended array's element — to the file and key that gave it, so that a problem found in the merged document is
reported where the user wrote the value (``Composed.place``): a bad ``step`` in a base file is reported against
the base file, the third connection of the merged list against ``connections[0]`` of the fragment that holds
it, a value set by ``--set`` against the command line.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import Problem, ScenarioError
from .model import key_prefixes, place

COMMAND_LINE = "(command line)"
FILE_KEY = "(file)"  # the key of a problem with a file as a whole
APPENDED_ARRAYS = {"connections", "events"}
COMPOSING_KEYS = ("base", "include")
MAX_NESTING = 32  # tables and arrays in one document; a scenario needs 4 (fmus.<name>.parameters.<key>)
MAX_FILES_DEEP = 32  # base/include chain
_ELEMENT = re.compile(r"([a-z]+)\[(\d+)\]")  # "connections[2]"


def _reason(exc: BaseException) -> str:
    return exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)


def read_toml(path: Path, shown: str, problems: list[Problem], named_by: tuple[str, str, str] | None = None
              ) -> dict[str, Any] | None:
    """The TOML document of ``path``, or None with a problem.

    A file that cannot be opened is reported against ``named_by`` (the file, key and text that name it) when
    another file names it, else against the file itself; what is wrong inside it, against the file itself.
    """
    def cannot(message: str) -> None:
        if named_by is None:
            problems.append(Problem(shown, FILE_KEY, message))
        else:
            file, key, name = named_by
            problems.append(Problem(file, key, f"{message}: {name}"))

    try:
        data = path.read_bytes()
    except FileNotFoundError:
        cannot("file not found")
        return None
    except IsADirectoryError:
        cannot("names a folder, not a TOML file")
        return None
    except (OSError, ValueError) as exc:  # a NUL byte, a name too long, no permission
        cannot(f"cannot be read ({_reason(exc)})")
        return None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        problems.append(Problem(shown, FILE_KEY, f"not UTF-8 text: byte 0x{data[exc.start]:02x} at offset "
                                f"{exc.start} (line {line}); TOML files are UTF-8 (save it as UTF-8)"))
        return None
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        problems.append(Problem(shown, FILE_KEY, f"not valid TOML: {exc}"))
        return None
    except RecursionError:
        problems.append(Problem(shown, FILE_KEY, "not readable: arrays or tables nested too deep for the TOML "
                                f"parser (a scenario needs at most {MAX_NESTING} levels)"))
        return None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits (sys.get_int_max_str_digits)
        problems.append(Problem(shown, FILE_KEY, f"not valid TOML: {exc}"))
        return None
    deepest = nesting_depth(document)
    if deepest > MAX_NESTING:
        problems.append(Problem(shown, FILE_KEY, f"arrays and tables nested {deepest} levels deep; a scenario "
                                f"needs at most {MAX_NESTING}"))
        return None
    return document


def nesting_depth(value: Any) -> int:
    """How many tables and arrays deep ``value`` is (0 for a plain value); iterative, any depth."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, Mapping):
            children = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        deepest = max(deepest, depth + 1)
        stack.extend((child, depth + 1) for child in children)
    return deepest


# ----------------------------------------------------------------------------------------------- origins


def join_key(prefix: str, name: str | int) -> str:
    """``simulation`` + ``step`` → ``simulation.step``; ``connections`` + 2 → ``connections[2]``."""
    if isinstance(name, int):
        return f"{prefix}[{name}]"
    return f"{prefix}.{name}" if prefix else name


def _leaf_origins(document: Mapping[str, Any], file: str) -> dict[str, tuple[str, str]]:
    """Every leaf of a file's document (and each element of an appended array) → (file, its key)."""
    origins: dict[str, tuple[str, str]] = {}
    stack: list[tuple[str, Any]] = [("", document)]
    while stack:
        prefix, table = stack.pop()
        for name, value in table.items():
            key = join_key(prefix, name)
            if isinstance(value, Mapping):
                stack.append((key, value))
            elif not prefix and name in APPENDED_ARRAYS and isinstance(value, list):
                origins.update({join_key(key, i): (file, join_key(key, i)) for i in range(len(value))})
            else:
                origins[key] = (file, key)
    return origins


@dataclass
class Part:
    """A document and where each of its values came from."""

    document: dict[str, Any] = field(default_factory=dict)
    origins: dict[str, tuple[str, str]] = field(default_factory=dict)


def merge(base: Part, top: Part) -> Part:
    """``top`` merged over ``base`` (tables key by key, appended arrays appended, the rest replaced)."""
    document = _merge_documents(base.document, top.document)
    origins = dict(base.origins)
    shifts = {name: len(base.document[name]) for name in APPENDED_ARRAYS
              if isinstance(base.document.get(name), list) and isinstance(top.document.get(name), list)}
    for key, origin in top.origins.items():
        element = _ELEMENT.fullmatch(key)
        if element is not None and element[1] in shifts:  # an appended element: after the base's elements
            origins[join_key(element[1], int(element[2]) + shifts[element[1]])] = origin
            continue
        for replaced in [k for k in origins if k.startswith((key + ".", key + "["))] + key_prefixes(key)[1:]:
            origins.pop(replaced, None)  # top's value replaces base's value, subtree or enclosing leaf
        origins[key] = origin
    return Part(document, origins)


def _merge_documents(base: Mapping[str, Any], top: Mapping[str, Any], path: str = "") -> dict[str, Any]:
    merged = dict(base)
    for key, value in top.items():
        if not path and key in APPENDED_ARRAYS and isinstance(value, list) and isinstance(base.get(key), list):
            merged[key] = list(base[key]) + list(value)
        elif isinstance(value, Mapping) and isinstance(base.get(key), Mapping):
            merged[key] = _merge_documents(dict(base[key]), value, f"{path}{key}.")
        else:
            merged[key] = value
    return merged


# ----------------------------------------------------------------------------------------------- composing


@dataclass
class Composed:
    """The merged document of a scenario file, the files it was composed from and where each value came from."""

    document: dict[str, Any]
    files: list[Path]
    origins: dict[str, tuple[str, str]]

    def place(self, file: str, key: str) -> tuple[str, str]:
        """Where the value at ``key`` of the merged document was written: (file, key in that file); for a key
        no single file gave (a table merged from several, a missing key) ``file`` (the scenario's) and ``key``."""
        return place(self.origins, file, key)


def compose(path: Path, problems: list[Problem]) -> Composed:
    """The merged document of ``path`` (reported as ``str(path)``) with its bases and includes."""
    files: list[Path] = []
    part = _compose(Path(path), str(path), (), None, problems, files)
    return Composed(part.document, files, part.origins)


def _compose(path: Path, shown: str, chain: tuple[Path, ...], named_by: tuple[str, str, str] | None,
             problems: list[Problem], files: list[Path]) -> Part:
    def at_parent(message: str) -> None:
        file, key, _ = named_by if named_by is not None else (shown, FILE_KEY, "")
        problems.append(Problem(file, key, message))

    try:
        resolved = path.resolve()
    except (OSError, ValueError) as exc:
        at_parent(f"cannot be used as a file name ({_reason(exc)}): {named_by[2] if named_by else path}")
        return Part()
    if resolved in chain:
        loop = " → ".join(p.name for p in (*chain[chain.index(resolved):], resolved))
        at_parent(f"inheritance cycle: {loop}")
        return Part()
    if len(chain) >= MAX_FILES_DEEP:
        at_parent(f"base/include chain more than {MAX_FILES_DEEP} files deep: {named_by[2] if named_by else path}")
        return Part()
    document = read_toml(resolved, shown, problems, named_by)
    if document is None:
        return Part()
    files.append(resolved)
    merged = Part()
    for key, name in _parents(document, shown, problems):
        target = resolved.parent / name
        try:
            target_shown = str(target.resolve())
        except (OSError, ValueError):
            target_shown = str(target)
        merged = merge(merged, _compose(target, target_shown, (*chain, resolved), (shown, key, name), problems,
                                        files))
    own = {k: v for k, v in document.items() if k not in COMPOSING_KEYS}
    return merge(merged, Part(own, _leaf_origins(own, shown)))


def _parents(document: Mapping[str, Any], shown: str, problems: list[Problem]) -> list[tuple[str, str]]:
    """(key, file name) of the base and includes a document names, in merge order; bad entries are problems."""
    named: list[tuple[str, Any]] = []
    if "base" in document:
        named.append(("base", document["base"]))
    includes = document.get("include", [])
    if isinstance(includes, str):
        named.append(("include", includes))
    elif isinstance(includes, list):
        named += [(f"include[{i}]", name) for i, name in enumerate(includes)]
    else:
        problems.append(Problem(shown, "include", "must be a list of file names"))
    parents = []
    for key, name in named:
        if not isinstance(name, str) or not name:
            problems.append(Problem(shown, key, "must be a file name (a non-empty string)"))
        else:
            parents.append((key, name))
    return parents


# ----------------------------------------------------------------------------------------------- overrides


def toml_value(text: str) -> Any:
    """``text`` read as a TOML value (``1.5``, ``true``, ``"EA"``, ``[1, 2]``); a bare word (anything that is not
    a TOML value) is the string itself, stripped."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError, ValueError):
        return text.strip()


def parse_override(text: str) -> tuple[str, Any]:
    """``"fmu.param=value"`` → (key, value); the value is read as TOML (a bare word is a string)."""
    if "=" not in text:
        raise ScenarioError([Problem(COMMAND_LINE, f"--set {text}", "expected KEY=VALUE")])
    key, raw = (part.strip() for part in text.split("=", 1))
    return key, toml_value(raw)


def apply_overrides(composed: Composed, overrides: Mapping[str, Any], problems: list[Problem]) -> None:
    """Set ``simulation.<key>`` (``simulation.<table>.<key>`` in a sub-table) and ``<fmu>.<parameter>`` values;
    each is placed on the command line."""
    document = composed.document
    for key, value in overrides.items():
        head, _, tail = key.partition(".")
        if not tail:
            problems.append(Problem(COMMAND_LINE, f"--set {key}", "expected <fmu>.<parameter> or simulation.<key>"))
            continue
        if head == "simulation":  # simulation.step, or a key of a sub-table: simulation.step_control.tolerance
            *path, tail = tail.split(".")
            table, target = document.setdefault("simulation", {}), join_key("simulation", ".".join((*path, tail)))
            for part in path:
                table = table.setdefault(part, {}) if isinstance(table, dict) else None
        else:
            fmus = document.get("fmus")
            instance = fmus.get(head) if isinstance(fmus, dict) else None
            if not isinstance(instance, dict):
                problems.append(Problem(COMMAND_LINE, f"--set {key}", f"no FMU named '{head}' in the scenario"))
                continue
            table, target = instance.setdefault("parameters", {}), f"fmus.{head}.parameters.{tail}"
        if not isinstance(table, dict):
            problems.append(Problem(COMMAND_LINE, f"--set {key}", f"{target.rsplit('.', 1)[0]} is not a table"))
            continue
        table[tail] = value
        composed.origins[target] = (COMMAND_LINE, f"--set {key}")
