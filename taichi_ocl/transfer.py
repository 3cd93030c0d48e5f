"""Many Taichi fields to and from numpy in one kernel launch.

``field.from_numpy`` and ``field.to_numpy`` compile a kernel per field (or load it from the
offline cache, through Taichi's whole Python front end), and so does the first element read or
write of a field from Python. A solver with some sixty fields paid about 0.9 s of start-up for
that before its first step (measured on the EN 50318 case). ``FieldTransfer`` copies a fixed
list of fields from two flat arrays (one float64, one int32) and back with one kernel, compiled
once for the list.
"""


from dataclasses import dataclass

import numpy as np
import taichi as ti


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


@ti.data_oriented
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

    @ti.kernel
    def _copy(self, f64: ti.types.ndarray(dtype=ti.f64, ndim=1),
              i32: ti.types.ndarray(dtype=ti.i32, ndim=1), into_fields: ti.template()):
        # One loop over element numbers, every field's copy in its body behind a test of its
        # size, in one task (each parallel loop would be a task of its own). A loop per field
        # made LLVM vectorise and unroll each one: the kernels of the EN 50318 case's set-up
        # were 0.5 MB of code each, and every process pays LLVM's code generation for them
        # again when the offline cache loads them (it holds LLVM IR): 0.9 s of a run's start
        # on this host, against about 0.1 s for a kernel of one loop (measured, docs/
        # performance.md). Nested static loops of at most 32 (Taichi warns about longer
        # unrolled loops).
        for _ in range(1):
            for j in range(self._elements):
                for k0 in ti.static(range(0, len(self.fields), 32)):
                    for k in ti.static(range(k0, min(k0 + 32, len(self.fields)))):
                        if j < ti.static(self.slots[k].elements):
                            if ti.static(self.slots[k].is_float):
                                self._move(self.fields[k], j, f64, self.slots[k], into_fields)
                            else:
                                self._move(self.fields[k], j, i32, self.slots[k], into_fields)

    @ti.func
    def _move(self, field: ti.template(), j: ti.i32, flat: ti.template(), slot: ti.template(),
              into_fields: ti.template()):
        """Element ``j`` of a field (in the order of its numpy array) to or from its place."""
        if ti.static(len(slot.strides) == 0):  # a 0-d field: one element
            self._components(field, None, j, flat, slot, into_fields)
        else:
            idx = ti.Vector.zero(ti.i32, ti.static(len(slot.strides)))
            for d in ti.static(range(len(slot.strides))):
                idx[d] = (j // slot.strides[d]) % slot.shape[d]
            self._components(field, idx, j, flat, slot, into_fields)

    @ti.func
    def _components(self, field: ti.template(), idx: ti.template(), j: ti.i32,
                    flat: ti.template(), slot: ti.template(), into_fields: ti.template()):
        at = slot.start + j * slot.rows * slot.cols
        if ti.static(slot.rows * slot.cols == 1):
            if ti.static(into_fields):
                field[idx] = flat[at]
            else:
                flat[at] = field[idx]
        elif ti.static(slot.cols == 1):
            for r in ti.static(range(slot.rows)):
                if ti.static(into_fields):
                    field[idx][r] = flat[at + r]
                else:
                    flat[at + r] = field[idx][r]
        else:
            for r, c in ti.static(ti.ndrange(slot.rows, slot.cols)):
                if ti.static(into_fields):
                    field[idx][r, c] = flat[at + r * slot.cols + c]
                else:
                    flat[at + r * slot.cols + c] = field[idx][r, c]
