"""Restricted unpickling: scenario pickles come from public repositories and must not run code.

Only numpy array/dtype reconstruction and plain builtin containers are admitted; any other global
is refused in `find_class`, i.e. before anything is constructed or called.
"""

from __future__ import annotations

import collections
import io
import os
import pickle
import struct
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ScenarioError

try:  # numpy >= 2 (numpy 1.26 has a numpy._core whose submodules must be imported by name)
    from numpy._core.multiarray import _reconstruct as _NUMPY_RECONSTRUCT
    from numpy._core.multiarray import scalar as _NUMPY_SCALAR
    from numpy._core.numeric import _frombuffer as _NUMPY_FROMBUFFER
except ImportError:  # pragma: no cover
    from numpy.core.multiarray import _reconstruct as _NUMPY_RECONSTRUCT
    from numpy.core.multiarray import scalar as _NUMPY_SCALAR
    from numpy.core.numeric import _frombuffer as _NUMPY_FROMBUFFER

ALLOWED_GLOBALS: dict[tuple[str, str], Any] = {
    ("numpy.core.multiarray", "_reconstruct"): _NUMPY_RECONSTRUCT,
    ("numpy._core.multiarray", "_reconstruct"): _NUMPY_RECONSTRUCT,
    ("numpy.core.multiarray", "scalar"): _NUMPY_SCALAR,
    ("numpy._core.multiarray", "scalar"): _NUMPY_SCALAR,
    ("numpy.core.numeric", "_frombuffer"): _NUMPY_FROMBUFFER,
    ("numpy._core.numeric", "_frombuffer"): _NUMPY_FROMBUFFER,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
    ("collections", "OrderedDict"): collections.OrderedDict,
    ("collections", "defaultdict"): collections.defaultdict,
    **{
        ("builtins", name): getattr(__import__("builtins"), name)
        for name in ("set", "frozenset", "slice", "complex", "int", "float", "str", "bytes", "bytearray",
                     "list", "dict", "tuple", "bool", "range")
    },
}
"""(module, name) -> object: everything a scenario pickle may reference (ScenarioNet files use
numpy `_reconstruct`/`ndarray`/`dtype` and `collections.defaultdict(int)` in their summaries)."""


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that resolves only `ALLOWED_GLOBALS`; refusal raises `pickle.UnpicklingError`."""

    def find_class(self, module: str, name: str) -> Any:
        try:
            return ALLOWED_GLOBALS[(module, name)]
        except KeyError:
            raise pickle.UnpicklingError(f"refused class {module}.{name}") from None

    def persistent_load(self, pid: Any) -> Any:
        raise pickle.UnpicklingError("refused persistent id")


def restricted_loads(data: bytes, path: str | os.PathLike = "<bytes>") -> Any:
    """Unpickle `data` with the restricted unpickler; any failure is a one-line ScenarioError."""
    try:
        return RestrictedUnpickler(io.BytesIO(data)).load()
    except pickle.UnpicklingError as e:
        msg = str(e)
        field = "pickle class" if msg.startswith("refused") else "pickle"
        raise ScenarioError(str(path), field, msg) from None
    except (EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError, OverflowError,
            MemoryError, UnicodeDecodeError, struct.error) as e:
        raise ScenarioError(str(path), "pickle", f"unreadable or truncated ({type(e).__name__}: {e})") from None


def restricted_load(path: str | os.PathLike) -> Any:
    """Read and restricted-unpickle the file at `path`."""
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise ScenarioError(str(path), "file", f"cannot read ({e.strerror or e})") from None
    return restricted_loads(data, path)

