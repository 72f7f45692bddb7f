"""Reading ``.npy`` object arrays (pickled payloads) without unpickling arbitrary objects.

Two dataset layouts need ``allow_pickle``: DexGraspNet's grasp arrays and DexGraspBench's grasp dicts.
Both go through :func:`load_object_npy`, whose unpickler allows only numpy's own reconstruction helpers,
builtin scalars and dicts (and whatever a caller adds, e.g. strings), refuses anything else, and checks
the payload against the header.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path

import numpy as np

from evograsp.errors import InputError

ALLOWED = frozenset(
    {
        ("numpy.core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "scalar"),
        ("numpy._core.multiarray", "scalar"),
        ("numpy", "ndarray"),
        ("numpy", "dtype"),
        ("builtins", "dict"),
        ("builtins", "float"),
    }
)


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, f, allowed: frozenset):
        super().__init__(f)
        self._allowed = allowed

    def find_class(self, module, name):
        if (module, name) in self._allowed:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refused to unpickle {module}.{name}")


def load_object_npy(path: str | Path, what: str, expected: str, extra: frozenset | set = frozenset()) -> np.ndarray:
    """The object array in ``path``, shaped as its header says. ``what`` names the file in errors ("not a
    readable {what}"), ``expected`` what a non-object array should have been; ``extra``: (module, name)
    pairs allowed beside :data:`ALLOWED`."""
    path = Path(path)
    try:
        f = io.BytesIO(path.read_bytes())
        version = np.lib.format.read_magic(f)
        read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, _, dtype = read_header(f)
        if dtype != np.dtype(object):
            raise InputError(f"{path}: expected {expected}, got an array of {dtype}")
        arr = _RestrictedUnpickler(f, ALLOWED | frozenset(extra)).load()
    except InputError:
        raise
    except Exception as e:
        raise InputError(f"{path}: not a readable {what}: {e}") from None
    arr = np.asarray(arr, dtype=object)
    if arr.size != int(np.prod(shape)):
        raise InputError(
            f"{path}: the .npy header says shape {tuple(shape)} but the file holds {arr.size} entries "
            "(a damaged or hand-edited file): re-download or re-export it"
        )
    return arr.reshape(shape)
