"""JSON read from files the project did not write: size and nesting capped before parsing.

A run.json, a manifest, a folder marker or a checkpoint's state may come from anyone. A
300 MB file is refused by its size without being read whole, and arrays nested 100,000
deep are refused by a scan of the brackets (outside strings) before the parser, which
would otherwise recurse until ``RecursionError``. Every problem is one
:class:`JSONFileError` (a ``ValueError``) naming the file.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

#: Default cap on a JSON file's size (a run.json is ~20 KB, a checkpoint's state ~1 MB).
MAX_JSON_BYTES = 32 * 1024 * 1024
#: Default cap on nesting (the project's files nest at most ~6 levels).
MAX_JSON_DEPTH = 64

_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
_NOT_BRACKET = bytes(b for b in range(256) if b not in b"[]{}")


class JSONFileError(ValueError):
    """A JSON file too large, too deeply nested, or not valid JSON (the message names it)."""


def nesting_depth(raw: bytes) -> int:
    """Deepest nesting of arrays/objects in the JSON text ``raw`` (brackets in strings ignored)."""
    skeleton = _STRING.sub(b"", raw).translate(None, _NOT_BRACKET)
    if not skeleton:
        return 0
    codes = np.frombuffer(skeleton, np.uint8)
    steps = np.where((codes == ord("[")) | (codes == ord("{")), 1, -1)
    return int(np.cumsum(steps).max())


def loads(raw: bytes, source: str, *, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """Parse ``raw`` after checking its nesting; errors name ``source``."""
    depth = nesting_depth(raw)
    if depth > max_depth:
        raise JSONFileError(f"{source}: JSON nested {depth} levels deep, over the cap of {max_depth}; "
                            "not a file of this project")
    try:
        return json.loads(raw)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, bad UTF-8, a 5,000-digit number
        raise JSONFileError(f"{source}: not valid JSON ({' '.join(str(exc).split())[:200]})") from None


def read_capped(path: str | os.PathLike, *, max_bytes: int = MAX_JSON_BYTES, what: str = "a JSON file") -> bytes:
    """The bytes of the regular file ``path``, refused unread when over ``max_bytes``.

    Parameters
    ----------
    path : the file.
    max_bytes : larger files are refused before they are read.
    what : how the refusal names the kind of file (e.g. "a run.json").

    Returns
    -------
    The file's bytes (at most ``max_bytes``).

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    JSONFileError
        Too large, or a folder.
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size > max_bytes:
                raise JSONFileError(f"{path}: {size} bytes, over the {max_bytes}-byte cap for {what}; "
                                    f"not {what} of this project")
            raw = fh.read(max_bytes + 1)  # the file may grow between fstat and read
    except IsADirectoryError:
        raise JSONFileError(f"{path}: is a folder, not {what}") from None
    if len(raw) > max_bytes:
        raise JSONFileError(f"{path}: over the {max_bytes}-byte cap for {what}")
    return raw


def read_json(path: str | os.PathLike, *, max_bytes: int = MAX_JSON_BYTES,
              max_depth: int = MAX_JSON_DEPTH) -> Any:
    """Read and parse the JSON file ``path`` with size and nesting caps.

    Parameters
    ----------
    path : the file.
    max_bytes : larger files are refused unread.
    max_depth : deeper nesting is refused before parsing.

    Returns
    -------
    The parsed value (any JSON type: the caller checks the shape it expects).

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    JSONFileError
        Too large, too deep, not a regular file, or not valid JSON.
    """
    raw = read_capped(path, max_bytes=max_bytes)
    return loads(raw, str(path), max_depth=max_depth)
