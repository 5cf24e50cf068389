"""Reading a GeoJSON file into Python objects, with one clear ``GeoJSONError`` for each way that can fail."""

from __future__ import annotations

import gc
import json
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

_DEEP = 500  # levels of nesting to point at when the parser runs out of stack: far more than any GeoJSON has
_BRACKETS_AND_STRINGS = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}]')


class GeoJSONError(ValueError):
    """The input cannot be used as a city at all; the message says why."""


@contextmanager
def gc_paused() -> Iterator[None]:
    """Run without the cyclic garbage collector.

    Parsing a city makes millions of lists and dicts, none of them in a cycle; each one
    made counts towards the next collection, and the collector would walk the whole
    growing document again and again: the 14 MB, 55k-building test city parses in 0.2 s
    without it and 0.7 s with it. Reference counting still frees everything; whatever
    cycles are made meanwhile wait for the next collection.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def read_json(path: Path) -> Any:
    """The parsed JSON of the file at ``path``."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise GeoJSONError(f"cannot read {path}: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise GeoJSONError(f"{path} is not UTF-8 text (byte {exc.start}); GeoJSON must be UTF-8") from None
    del raw
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        where = f"line {exc.lineno}, column {exc.colno}"
        if not text.strip():
            raise GeoJSONError(f"{path} is empty, not GeoJSON") from None
        if exc.pos >= len(text.rstrip()):
            raise GeoJSONError(
                f"{path} is not valid JSON: it ends at {where} before the JSON is closed "
                f"({exc.msg}); the file looks truncated"
            ) from None
        raise GeoJSONError(f"{path} is not valid JSON: {exc.msg} at {where}") from None
    except ValueError as exc:  # not a syntax error: e.g. an integer longer than Python converts (4300 digits)
        raise GeoJSONError(f"{path} is not usable JSON: {str(exc).split(';')[0]}") from None
    except RecursionError:
        # The C parser recurses once per [ or {; GeoJSON itself needs about six levels.
        at = _deeper_than(text, _DEEP)
        where = "" if at is None else f", passing {_DEEP} levels at {_line_column(text, at)}"
        raise GeoJSONError(
            f"{path} is not usable GeoJSON: its arrays or objects are nested too deeply to read{where} "
            "(GeoJSON needs about six levels)"
        ) from None


def _deeper_than(text: str, depth: int) -> int | None:
    """Where the nesting of arrays and objects first passes ``depth`` levels, brackets in strings aside."""
    level = 0
    for match in _BRACKETS_AND_STRINGS.finditer(text):
        token = match.group()
        if token in ("[", "{"):
            level += 1
            if level > depth:
                return match.start()
        elif token in ("]", "}"):
            level -= 1
    return None


def _line_column(text: str, pos: int) -> str:
    return f"line {text.count(chr(10), 0, pos) + 1}, column {pos - text.rfind(chr(10), 0, pos)}"


def too_big(path: Path) -> GeoJSONError:
    """The error for a file whose contents did not fit in memory."""
    try:
        size = f" is {_size_text(os.path.getsize(path))} and" if path.is_file() else ""
    except OSError:
        size = ""
    return GeoJSONError(
        f"{path}{size} does not fit in memory once read (parsed GeoJSON takes about ten times the file's size); "
        "split it into smaller areas (e.g. ogr2ogr -spat) or use a machine with more memory"
    )


def _size_text(size: int) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:.1f} {unit} ({size:,} bytes)"
    return f"{size} bytes"
