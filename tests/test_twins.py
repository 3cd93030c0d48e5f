"""Each law once: the numpy form and its ``ti.func`` twin, which the fast kernel calls, agree
bit for bit on random inputs."""

import numpy as np
import taichi as ti

from taichi_ocl.contact import contact_force, contact_force_ti
from taichi_ocl.droppers import dropper_linear_force, dropper_linear_force_ti
from taichi_ocl.strain import surface_strain, surface_strain_ti

N = 257


def test_dropper_and_contact_laws_equal_their_kernel_twins(taichi):
    rng = np.random.default_rng(5)
    args = rng.normal(size=(N, 5)) * [80.0, 1e5, 5.0, 1e-3, 0.1]
    pen = rng.normal(scale=1e-3, size=N)
    pen[:4] = 0.0, -0.0, 1e-300, -1e-300
    stiffness = rng.uniform(1e3, 1e5, size=N)
    bilateral = (rng.uniform(size=N) < 0.3).astype(np.int32)
    out = ti.ndarray(ti.f64, shape=(N, 2))

    @ti.kernel
    def twins(a: ti.types.ndarray(), p: ti.types.ndarray(), k: ti.types.ndarray(),
              b: ti.types.ndarray(), y: ti.types.ndarray()):
        for i in range(N):
            y[i, 0] = dropper_linear_force_ti(a[i, 0], a[i, 1], a[i, 2], a[i, 3], a[i, 4])
            y[i, 1] = contact_force_ti(p[i], k[i], b[i])

    twins(args, pen, stiffness, bilateral, out)
    got = out.to_numpy()
    assert np.array_equal(got[:, 0], dropper_linear_force(*args.T))
    want = [contact_force(pi, ki, bool(bi)) for pi, ki, bi in zip(pen, stiffness, bilateral,
                                                                   strict=True)]
    assert np.array_equal(got[:, 1], want)
    assert (got[:, 1] == 0.0).any() and (got[:, 1] < 0.0).any()  # slack and bilateral pulls


def test_strain_law_equals_its_kernel_twin(taichi):
    rng = np.random.default_rng(7)
    curvature, slope = rng.normal(scale=1e-3, size=N), rng.normal(scale=1e-2, size=N)
    y = rng.uniform(0.0, 0.01, size=N)
    out = ti.ndarray(ti.f64, shape=N)

    @ti.kernel
    def twin(c: ti.types.ndarray(), s: ti.types.ndarray(), d: ti.types.ndarray(),
             e: ti.types.ndarray()):
        for i in range(N):
            e[i] = surface_strain_ti(c[i], s[i], d[i])

    twin(curvature, slope, y, out)
    assert np.array_equal(out.to_numpy(), surface_strain(curvature, slope, y))


def test_a_twin_made_on_demand_is_a_module_name_again():
    """Made inside a function (``twins.kernel_twin``), it is named as a module-level one:
    pickled by reference, found again."""
    import pickle

    from taichi_ocl import droppers

    twin = droppers.dropper_linear_force_ti
    assert twin.__qualname__ == "dropper_linear_force_ti" and pickle.loads(pickle.dumps(twin)) is twin
