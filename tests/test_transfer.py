"""Fields to and from numpy in one launch (``transfer``) against Taichi's own copies."""

import numpy as np
import pytest
import taichi as ti

from taichi_ocl.transfer import FieldTransfer


def test_fields_of_every_kind_go_both_ways(taichi):
    rng = np.random.default_rng(1)
    fields = [ti.field(ti.f64, shape=7), ti.field(ti.i32, shape=(3, 4)),
              ti.Vector.field(2, ti.i32, shape=5), ti.Vector.field(3, ti.f64, shape=(2, 3)),
              ti.Matrix.field(3, 3, ti.f64, shape=(2, 2)),
              ti.field(ti.f64, shape=(2, 3, 3, 5, 5)), ti.field(ti.f64, shape=()),
              ti.Vector.field(2, ti.i32, shape=())]
    io = FieldTransfer(fields)
    arrays = []
    for f in fields:
        shape = f.to_numpy().shape
        a = rng.normal(size=shape) if f.dtype == ti.f64 else rng.integers(-9, 9, size=shape)
        arrays.append(a.astype(np.float64 if f.dtype == ti.f64 else np.int32))
    io.upload(arrays)
    for f, a in zip(fields, arrays, strict=True):
        assert np.array_equal(f.to_numpy(), a)  # as Taichi's own copy reads it
    for f in fields:
        f.from_numpy(np.zeros_like(f.to_numpy()))
    io.upload(arrays)
    back = io.download()
    for a, b in zip(arrays, back, strict=True):
        assert b.dtype == a.dtype and np.array_equal(a, b)
    with pytest.raises(ValueError, match="shape"):
        io.upload([np.zeros(3)] + arrays[1:])


def test_the_copy_kernel_is_written_out_for_its_fields(taichi):
    """``copy_source``: one statement per component behind one size test per field, no static
    tests or inlined functions for the front end to build (some 160 nodes a field before)."""
    from taichi_ocl.transfer import _slot, copy_source

    fields = [ti.Vector.field(2, ti.f64, shape=(3, 4)), ti.field(ti.i32, shape=())]
    slots = [_slot(fields[0], 0), _slot(fields[1], 0)]
    up = copy_source(slots, 12, True)
    assert "F0[j // 4 % 3, j // 1 % 4][1] = f64[at + 1]" in up
    assert "F1[None] = i32[at + 0]" in up and "static" not in up
    assert up.count("if j < ") == 2 and "if j < 12:" in up and "if j < 1:" in up
    down = copy_source(slots, 12, False)
    assert "f64[at + 0] = F0[j // 4 % 3, j // 1 % 4][0]" in down
