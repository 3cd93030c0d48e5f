"""Many Taichi fields to and from numpy in one kernel launch.

``field.from_numpy`` and ``field.to_numpy`` compile a kernel per field (or load it from the
offline cache, through Taichi's whole Python front end), and so does the first element read or
write of a field from Python. A solver with some sixty fields paid about 0.9 s of start-up for
that before its first step (measured on the EN 50318 case). ``FieldTransfer`` copies a fixed
list of fields from two flat arrays (one float64, one int32) and back with one kernel, compiled
once for the list.
"""


import itertools
from dataclasses import dataclass

import numpy as np

from ._taichi import ti


@dataclass(frozen=True)
class _Slot:
    """Where one field lives in the flat arrays."""

    is_float: bool
    start: int  #: first entry in its flat array
    size: int  #: entries: elements times components
    shape: tuple  #: the numpy shape (field shape, then components)
    strides: tuple  #: of the field's own indices, in elements
    rows: int  #: components per element: rows x cols (a scalar field: 1 x 1)
    cols: int

    @property
    def elements(self) -> int:
        return self.size // (self.rows * self.cols)


def _slot(field, start: int) -> _Slot:
    rows = getattr(field, "n", None) or 1
    cols = getattr(field, "m", None) or 1
    ndim = getattr(field, "ndim", 0) if rows > 1 or cols > 1 else 0
    comp = (rows,) if ndim == 1 else (rows, cols) if ndim == 2 else ()
    shape = tuple(field.shape)
    strides = tuple(int(np.prod(shape[d + 1:])) for d in range(len(shape)))
    size = int(np.prod(shape)) * rows * cols
    return _Slot(field.dtype == ti.f64, start, size, shape + comp, strides, rows, cols)


class FieldTransfer:
    """Copies a fixed list of float64 / int32 fields (scalar, vector or matrix) to and from
    numpy arrays of their ``to_numpy`` shapes, in one launch each way."""

    def __init__(self, fields: list):
        self.fields = list(fields)
        self.slots = []
        used = {True: 0, False: 0}
        for f in self.fields:
            if f.dtype not in (ti.f64, ti.i32):
                raise TypeError(f"field of {f.dtype}: only f64 and i32 fields are transferred")
            s = _slot(f, used[f.dtype == ti.f64])
            used[s.is_float] += s.size
            self.slots.append(s)
        self._sizes = (max(used[True], 1), max(used[False], 1))
        self._elements = max((s.elements for s in self.slots), default=0)
        self._kernels: dict[bool, object] = {}  # made on first use, one per direction

    def upload(self, arrays: list[np.ndarray]) -> None:
        """Set every field from its array (``to_numpy`` shape; cast to the field's type)."""
        if len(arrays) != len(self.fields):
            raise ValueError(f"{len(arrays)} arrays for {len(self.fields)} fields")
        flat = np.zeros(self._sizes[0]), np.zeros(self._sizes[1], dtype=np.int32)
        for s, arr in zip(self.slots, arrays, strict=True):
            arr = np.asarray(arr)
            if arr.shape != s.shape:
                raise ValueError(f"array of shape {arr.shape} for a field of shape {s.shape}")
            flat[0 if s.is_float else 1][s.start:s.start + s.size] = arr.ravel()
        self._copy(flat[0], flat[1], True)

    def download(self) -> list[np.ndarray]:
        """Every field as a numpy array of its ``to_numpy`` shape."""
        flat = np.zeros(self._sizes[0]), np.zeros(self._sizes[1], dtype=np.int32)
        self._copy(flat[0], flat[1], False)
        return [flat[0 if s.is_float else 1][s.start:s.start + s.size].reshape(s.shape)
                for s in self.slots]

    def _copy(self, f64: np.ndarray, i32: np.ndarray, into_fields: bool) -> None:
        kernel = self._kernels.get(into_fields)
        if kernel is None:
            kernel = self._kernels[into_fields] = _copy_kernel(self.fields, self.slots,
                                                               self._elements, into_fields)
        kernel(f64, i32)


def copy_source(slots: list[_Slot], elements: int, into_fields: bool) -> str:
    """The source of a copy kernel of fields ``F0, F1, ...`` from or to the flat arrays.

    One loop over element numbers, every field's copy in its body behind a test of its size, in
    one task (each parallel loop would be a task of its own). A loop per field made LLVM
    vectorise and unroll each one: the kernels of the EN 50318 case's set-up were 0.5 MB of
    code each, and every process pays LLVM's code generation for them again when the offline
    cache loads them (it holds LLVM IR): 0.9 s of a run's start on this host, against about
    0.1 s for a kernel of one loop (measured, docs/performance.md). Written out as source for
    the fields at hand, each copy one statement per component: Taichi's front end, which runs
    in every process, had some 160 syntax-tree nodes to build per field through static tests
    and two inlined functions (6 400 for the solver's upload), for the same copies."""
    lines = ["def copy(f64: ti.types.ndarray(dtype=ti.f64, ndim=1),",
             "         i32: ti.types.ndarray(dtype=ti.i32, ndim=1)):",
             "    for _ in range(1):",
             f"        for j in range({elements}):"]
    for k, slot in enumerate(slots):
        flat = "f64" if slot.is_float else "i32"
        if slot.strides:
            index = ", ".join(f"j // {st} % {n}" for st, n in zip(slot.strides, slot.shape,
                                                                    strict=False))
        else:  # a 0-d field: one element
            index = "None"
        lines.append(f"            if j < {slot.elements}:")
        lines.append(f"                at = {slot.start} + j * {slot.rows * slot.cols}")
        for r in range(slot.rows):
            for c in range(slot.cols):
                place = f"{flat}[at + {r * slot.cols + c}]"
                field = f"F{k}[{index}]" + ("" if slot.rows * slot.cols == 1 else
                                             f"[{r}]" if slot.cols == 1 else f"[{r}, {c}]")
                lines.append(f"                {field} = {place}" if into_fields
                             else f"                {place} = {field}")
    return "\n".join(lines) + "\n"


_COPIES = itertools.count()  #: a number for each copy kernel's source (its file name)


def _copy_kernel(fields: list, slots: list[_Slot], elements: int, into_fields: bool):
    """The ``ti.kernel`` of ``copy_source``, its fields bound as its globals."""
    import linecache

    source = copy_source(slots, elements, into_fields)
    filename = f"<taichi_ocl.transfer copy {next(_COPIES)}>"  # Taichi's front end reads it
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    namespace = {"ti": ti, "__name__": __name__, **{f"F{k}": f for k, f in enumerate(fields)}}
    exec(compile(source, filename, "exec"), namespace)  # noqa: S102 (our own source)
    return ti.kernel(namespace["copy"])
