"""Pickles laid out as pandas 1.5 wrote the original's results, built opcode by opcode.

The project's pandas writes DataFrames with other globals than pandas 1.5 did, so the
fixtures for :mod:`reports.legacy_pickle` are emitted here directly: a tiny writer of pickle
protocol 4 opcodes (:func:`dumps`) over a small tree of :class:`Global`, :class:`Reduce`,
:class:`NewObj` and :class:`Build` nodes and plain Python values, and
:func:`dataframe_15` — the node tree of a DataFrame (float columns ``rew``, ``x``, ``y`` and
an int column ``idx``) exactly as the original's files hold it (see ``python -m pickletools``
on any of them). The same writer builds hostile pickles for the refusal tests; nothing here
ever unpickles.
"""
from __future__ import annotations

import io
import pickle
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Global:
    """``module.name`` pushed by STACK_GLOBAL."""

    module: str
    name: str


@dataclass(frozen=True)
class Reduce:
    """``func(*args)`` by REDUCE."""

    func: Any
    args: tuple


@dataclass(frozen=True)
class NewObj:
    """``cls.__new__(cls, *args)`` by NEWOBJ."""

    cls: Any
    args: tuple


@dataclass(frozen=True)
class Build:
    """``obj`` then BUILD with ``state``."""

    obj: Any
    state: Any


def _emit(out: io.BytesIO, node: Any) -> None:  # noqa: C901 - one branch per opcode kind
    w = out.write
    if isinstance(node, Global):
        _emit(out, node.module)
        _emit(out, node.name)
        w(pickle.STACK_GLOBAL)
    elif isinstance(node, Reduce):
        _emit(out, node.func)
        _emit(out, tuple(node.args))
        w(pickle.REDUCE)
    elif isinstance(node, NewObj):
        _emit(out, node.cls)
        _emit(out, tuple(node.args))
        w(pickle.NEWOBJ)
    elif isinstance(node, Build):
        _emit(out, node.obj)
        _emit(out, node.state)
        w(pickle.BUILD)
    elif node is None:
        w(pickle.NONE)
    elif node is True or node is False:
        w(pickle.NEWTRUE if node else pickle.NEWFALSE)
    elif isinstance(node, int):
        w(pickle.BININT + struct.pack("<i", node))
    elif isinstance(node, str):
        b = node.encode()
        w(pickle.BINUNICODE + struct.pack("<I", len(b)) + b)
    elif isinstance(node, bytes):
        w(pickle.BINBYTES + struct.pack("<I", len(node)) + node)
    elif isinstance(node, tuple):
        w(pickle.MARK)
        for x in node:
            _emit(out, x)
        w(pickle.TUPLE)
    elif isinstance(node, list):
        w(pickle.EMPTY_LIST + pickle.MARK)
        for x in node:
            _emit(out, x)
        w(pickle.APPENDS)
    elif isinstance(node, dict):
        w(pickle.EMPTY_DICT + pickle.MARK)
        for k, v in node.items():
            _emit(out, k)
            _emit(out, v)
        w(pickle.SETITEMS)
    else:
        raise TypeError(f"cannot emit {type(node).__name__}")


def dumps(node: Any) -> bytes:
    """Protocol-4 pickle bytes of a node tree."""
    out = io.BytesIO()
    out.write(pickle.PROTO + bytes([4]))
    _emit(out, node)
    out.write(pickle.STOP)
    return out.getvalue()


_ND = Global("numpy", "ndarray")
_RECON = Global("numpy.core.multiarray", "_reconstruct")


def _dtype(code: str, order: str, flags: int) -> Build:
    return Build(Reduce(Global("numpy", "dtype"), (code, False, True)),
                 (3, order, None, None, None, -1, -1, flags))


def _array(shape: tuple, dtype: Build, payload: Any) -> Build:
    return Build(Reduce(_RECON, (_ND, (0,), b"b")), (1, shape, dtype, False, payload))


def _block(values: Build, start: int, stop: int) -> Reduce:
    partial = Build(Reduce(Global("functools", "partial"),
                           (Global("pandas.core.internals.blocks", "new_block"),)),
                    (Global("pandas.core.internals.blocks", "new_block"), (), {"ndim": 2}, None))
    return Reduce(partial, (values, Reduce(Global("builtins", "slice"), (start, stop, 1))))


def dataframe_15(rew, x, y, idx) -> Build:
    """The node tree of the original's DataFrame(rew, x, y, idx) as pandas 1.5 pickled it.

    Parameters
    ----------
    rew, x, y : sequence of float
        The float columns (``rew`` may hold None: then an object column, as one file has).
    idx : sequence of int
        Environment indices.
    """
    n = len(idx)
    floats = np.ascontiguousarray(np.array([rew, x, y], dtype="<f8"))
    ints = np.ascontiguousarray(np.array([idx], dtype="<i8"))
    blocks = (_block(_array((3, n), _dtype("f8", "<", 0), floats.tobytes()), 0, 3),
              _block(_array((1, n), _dtype("i8", "<", 0), ints.tobytes()), 3, 4))
    columns = Reduce(Global("pandas.core.indexes.base", "_new_Index"), (
        Global("pandas.core.indexes.base", "Index"),
        {"data": _array((4,), _dtype("O8", "|", 63), ["rew", "x", "y", "idx"]), "name": None}))
    index = Reduce(Global("pandas.core.indexes.base", "_new_Index"), (
        Global("pandas.core.indexes.range", "RangeIndex"),
        {"name": None, "start": 0, "stop": n, "step": 1}))
    mgr = Reduce(Global("pandas.core.internals.managers", "BlockManager"), (blocks, [columns, index]))
    return Build(NewObj(Global("pandas.core.frame", "DataFrame"), ()),
                 {"_mgr": mgr, "_typ": "dataframe", "_metadata": [], "attrs": {},
                  "_flags": {"allows_duplicate_labels": True}})


def results_file(tags: dict[str, list[list[float]]], n_env: int) -> bytes:
    """An aggregated results file: ``({tag: DataFrame of its blocks}, {tag: []})``.

    ``tags`` maps a W&B tag to its blocks (each a list of ``n_env`` rewards), in file order.
    """
    frames, bad = {}, {}
    for tag, blocks in tags.items():
        rew = [r for b in blocks for r in b]
        idx = [e for _ in blocks for e in range(n_env)]
        frames[tag] = dataframe_15(rew, [0.0] * len(rew), [0.0] * len(rew), idx)
        bad[tag] = []
    return dumps((frames, bad))


def per_run_file(block: list[float]) -> bytes:
    """A per-run cache ``(DataFrame of one block, [])``."""
    n = len(block)
    return dumps((dataframe_15(block, [0.0] * n, [0.0] * n, list(range(n))), []))
