"""Read the original code's pandas 1.5 result pickles without running anything they name.

The original repository commits its offline evaluation as pickles of pandas 1.5 DataFrames
(``checkpoints/comparisons/*.pkl``). A pickle can call any importable callable, so a plain
``pickle.load`` of a file this project did not write is never used. :class:`RestrictedUnpickler`
resolves only the twelve globals those files use (a DataFrame, its block manager and blocks,
its indexes, numpy arrays and dtypes, ``functools.partial`` and ``slice``) and refuses any
other with :class:`RefusedGlobal`, naming it, before anything is called.

pandas 2 and 3 still reconstruct these files: :mod:`pandas.compat.pickle_compat` maps the
pandas 1.x block constructor (``new_block`` with a ``slice`` placement) and the removed
``Int64Index`` to their current homes, and ``numpy.core`` is mapped to ``numpy._core``. The
restriction is applied to the names as written in the file, before pandas' mapping. The
float and integer arrays are rebuilt from the raw bytes in the file, so the values are
exactly those the original wrote; no pandas 1.5 environment is needed.
"""
from __future__ import annotations

import io
import pickle
from typing import Any

from pandas.compat import pickle_compat

#: The globals (module, name) the original's result pickles use; nothing else is resolved.
ALLOWED_GLOBALS: frozenset[tuple[str, str]] = frozenset({
    ("pandas.core.frame", "DataFrame"),
    ("pandas.core.internals.managers", "BlockManager"),
    ("pandas.core.internals.blocks", "new_block"),
    ("pandas.core.indexes.base", "_new_Index"),
    ("pandas.core.indexes.base", "Index"),
    ("pandas.core.indexes.range", "RangeIndex"),
    ("pandas.core.indexes.numeric", "Int64Index"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    # partial only wraps what this allowlist resolved (new_block); slice is a block placement.
    ("functools", "partial"),
    ("builtins", "slice"),
})
#: numpy 2 moved ``numpy.core`` to ``numpy._core`` (the old path warns).
_NUMPY_MOVED = {("numpy.core.multiarray", "_reconstruct"): ("numpy._core.multiarray", "_reconstruct")}


class RefusedGlobal(pickle.UnpicklingError):
    """The pickle names a global outside :data:`ALLOWED_GLOBALS`."""


class RestrictedUnpickler(pickle_compat.Unpickler):
    """pandas' compatibility unpickler that resolves only :data:`ALLOWED_GLOBALS`."""

    def find_class(self, module: str, name: str) -> Any:
        """Resolve an allowed global; refuse any other before it is imported."""
        if (module, name) not in ALLOWED_GLOBALS:
            raise RefusedGlobal(f"refused global {module}.{name}: the original's result pickles "
                                "hold only pandas DataFrames and numpy arrays")
        module, name = _NUMPY_MOVED.get((module, name), (module, name))
        return super().find_class(module, name)


def loads(data: bytes) -> Any:
    """Unpickle ``data`` with :class:`RestrictedUnpickler`.

    Parameters
    ----------
    data : bytes
        A pickle (the original's ``checkpoints/comparisons/*.pkl``).

    Returns
    -------
    object
        The reconstructed object (tuples, dicts, lists, DataFrames).

    Raises
    ------
    RefusedGlobal
        The pickle names a global that is not allowed.
    pickle.UnpicklingError
        The bytes are not a valid pickle.
    """
    try:
        return RestrictedUnpickler(io.BytesIO(data)).load()
    except pickle.UnpicklingError:
        raise
    except Exception as exc:  # the pure-Python unpickler's KeyError, EOFError ... on bad bytes
        raise pickle.UnpicklingError(f"not a valid pickle ({type(exc).__name__}: {exc})") from None


__all__ = ["ALLOWED_GLOBALS", "RefusedGlobal", "RestrictedUnpickler", "loads"]
