"""Lanes side by side: would a sweep or a Monte-Carlo worker gain from stepping its lanes in
lockstep, row by row, instead of one lane after another (the lanes share the factor)?

A banded LDL^T forward and backward sweep (half-bandwidth 5, 4 804 rows, register windows, as the
step's) for 1, 2, 4 and 8 lanes whose entries of a row sit side by side; one thread, in one
process, the lane counts alternating; µs per lane-sweep. ``product`` adds to each forward row a
product of an 11-entry matrix row with a shifted window (as the step's right-hand side K v~):
work independent of the sweep's chain.

    python benchmarks/bench_lanes.py            # the sweeps alone
    python benchmarks/bench_lanes.py product    # with the right-hand side's product

On this VM (2026-12-18 06:20 UTC, two runs in slow minutes: the probe 0.39-0.45 s): the sweeps
alone 1.77-1.79x (2 lanes), 1.87-1.96x (4), 1.61-1.75x (8) one lane's throughput: a lone sweep
waits on its chain of dependent multiply-adds. With the product 1.18-1.23x, 1.15-1.17x,
0.88-1.03x: the product fills those waits already. In
the step the forward passes fuse the products with the sweep (about half the step), the backward
sweeps run alone (a seventh) and the update has no chain (a third): lanes in lockstep would buy
about 1.2x, for a kernel several times larger to compile and load. Not pursued.
"""

import statistics
import sys
import time

import numpy as np
import taichi as ti

N, HB, REPS = 4804, 5, 200  #: rows, half-bandwidth, sweeps timed per measurement
PAD = N + 3 * HB
PRODUCT = len(sys.argv) > 1 and sys.argv[1] == "product"


def make(lanes: int, factor, diag, krow, rng):
    """A kernel that sweeps ``lanes`` right-hand sides side by side, row by row."""
    b = ti.field(ti.f64, shape=(PAD, lanes))
    x = ti.field(ti.f64, shape=(PAD, lanes))
    b.from_numpy(rng.uniform(-1, 1, (PAD, lanes)))

    @ti.kernel
    def sweep(reps: ti.i32):
        for _ in range(1):  # serial
            for _rep in range(reps):
                w = ti.Matrix.zero(ti.f64, HB, lanes)
                wv = ti.Matrix.zero(ti.f64, 2 * HB + 1, lanes)
                for i0 in range(N):  # forward: y_i = b_i - sum_k L[i, k] y_{i-k}
                    i = i0 + HB
                    for ln in ti.static(range(lanes)):
                        s = b[i, ln]
                        if ti.static(PRODUCT):  # a row of K v over a shifted window
                            for k in ti.static(range(2 * HB)):
                                wv[k, ln] = wv[k + 1, ln]
                            wv[2 * HB, ln] = b[i + HB, ln]
                            for k in ti.static(range(2 * HB + 1)):
                                s -= krow[k] * wv[k, ln]
                        for k in ti.static(range(HB)):
                            s -= factor[i, k + 1] * w[HB - 1 - k, ln]
                        for k in ti.static(range(HB - 1)):
                            w[k, ln] = w[k + 1, ln]
                        w[HB - 1, ln] = s
                        x[i, ln] = s * diag[i]
                v = ti.Matrix.zero(ti.f64, HB, lanes)
                for j in range(N):  # backward: x_i = z_i - sum_k L[i + k, k] x_{i+k}
                    i = N - 1 - j + HB
                    for ln in ti.static(range(lanes)):
                        s = x[i, ln]
                        for k in ti.static(range(HB)):
                            s -= factor[i + k + 1, k + 1] * v[k, ln]
                        for k in ti.static(range(HB - 1)):
                            v[HB - 1 - k, ln] = v[HB - 2 - k, ln]
                        v[0, ln] = s
                        x[i, ln] = s
    return sweep


def main() -> None:
    ti.init(arch=ti.cpu, default_fp=ti.f64, cpu_max_num_threads=1, offline_cache=False,
            log_level=ti.WARN, fast_math=False, advanced_optimization=False)
    rng = np.random.default_rng(1)
    factor = ti.field(ti.f64, shape=(PAD, HB + 1))
    diag = ti.field(ti.f64, shape=PAD)
    krow = ti.field(ti.f64, shape=2 * HB + 1)
    factor.from_numpy(rng.uniform(-0.1, 0.1, (PAD, HB + 1)))
    diag.from_numpy(rng.uniform(1.0, 2.0, PAD))
    krow.from_numpy(rng.uniform(-0.1, 0.1, 2 * HB + 1))
    kernels = {n: make(n, factor, diag, krow, rng) for n in (1, 2, 4, 8)}
    for kernel in kernels.values():
        kernel(1)  # compiles
    us: dict[int, list[float]] = {n: [] for n in kernels}
    for _round in range(5):  # the lane counts alternating
        for n, kernel in kernels.items():
            t0 = time.perf_counter()
            kernel(REPS)
            ti.sync()
            us[n].append((time.perf_counter() - t0) / REPS * 1e6)
    one = statistics.median(us[1])
    for n, values in us.items():
        m = statistics.median(values)
        print(f"{n} lane(s): {m:7.1f} us a sweep, {m / n:6.1f} us a lane-sweep, "
              f"{one / (m / n):.2f}x one lane's throughput")


if __name__ == "__main__":
    main()
