"""Throughput of one HHT-alpha step on the EN 50318 reference case (issue: core simulator).

Measures in one process, side by side: the Taichi step (JIT separately) on two threads (the
halves of the section swept at once) and on one, alternating, the plain scipy reference step,
one banded solve of the same system in Taichi, and scipy's banded Cholesky solve. Prints a
table and writes benchmarks/results/bench_step.json.

    python benchmarks/bench_step.py [--steps 3000] [--reference-steps 150] [--blocks 12]

The two thread counts alternate in ``--blocks`` blocks each; the json keeps every block's µs
per step, their means (the table's figure), medians and best: the host of this machine moves a
block's time 1.5-2x from one second to the next, a split step's the most.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default=None, help="run file (default: EN 50318 at 250 km/h)")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--reference-steps", type=int, default=150)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--blocks", type=int, default=12, help="timed blocks of each thread count")
    args = ap.parse_args()

    import scipy.linalg as sla
    import taichi as ti

    from taichi_ocl import banded, reference, runtime
    from taichi_ocl.config import BUNDLED, load_case
    from taichi_ocl.model import build_model
    from taichi_ocl.system import initial_state
    from taichi_ocl.taichi_solver import effective_matrix, make_solver

    runtime.init(threads=args.threads, offline_cache=False)
    from taichi_ocl.variants import with_values
    # each path timed alone: two threads always (no adaptive choice), then one
    case = with_values(load_case(args.case or BUNDLED / "en50318_250.toml"),
                       {"run.solver.adaptive_threads": False}, label="two threads")
    t0 = time.perf_counter()
    model = build_model(case)
    t_model = time.perf_counter() - t0
    dt = model.hht.dt
    n = model.n_catenary

    t0 = time.perf_counter()
    solver = make_solver(model, args.steps)
    t_setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    solver.advance(5)
    t_jit = time.perf_counter() - t0
    # warm: the first steps after the start include the pantograph's initial transient
    solver.advance(200)
    # the same run on two threads and on one, in alternating blocks (the machine is shared:
    # its host moves a block's time 1.5-2x from one second to the next, two threads the most)
    block = max(args.steps // 6, 1)
    one = with_values(case, {"run.solver.threads": 1}, label="one thread")
    one_model = build_model(one)
    blocks: dict[int, list[float]] = {1: [], 2: []}
    for i in range(args.blocks):
        for threads in ((2, 1) if i % 2 == 0 else (1, 2)):
            solver.bind(one_model if threads == 1 else model)
            if solver.step_index + block > model.n_steps:  # from the start again
                solver.load_state(initial_state(model))
                solver.advance(200)
            t0 = time.perf_counter()
            solver.advance(block)
            ti.sync()
            blocks[threads].append((time.perf_counter() - t0) / block)
    t_taichi = sum(blocks[2]) / len(blocks[2])
    t_one = sum(blocks[1]) / len(blocks[1])
    solver.bind(model)
    split = solver.split

    state = reference.initial_state(model)
    state = reference.step(model, state)
    t0 = time.perf_counter()
    for _ in range(args.reference_steps):
        state = reference.step(model, state)
    t_ref = (time.perf_counter() - t0) / args.reference_steps

    d0 = effective_matrix(model)
    fwd, bwd = banded.cholesky_band(d0)
    g = ti.field(ti.f64, shape=len(fwd))
    g.from_numpy(fwd)
    h = ti.field(ti.f64, shape=len(bwd))
    h.from_numpy(bwd)
    y = ti.field(ti.f64, shape=(1, n + 2 * banded.PAD))
    y.from_numpy(np.r_[np.zeros(banded.PAD), np.random.default_rng(0).normal(size=n),
                       np.zeros(banded.PAD)][None])
    banded.solve_repeat_kernel(g, h, y, n, 1, banded.HB)
    reps = 2000
    t0 = time.perf_counter()
    banded.solve_repeat_kernel(g, h, y, n, reps, banded.HB)
    ti.sync()
    t_solve = (time.perf_counter() - t0) / reps

    ab = np.zeros((banded.HB + 1, n))
    coo = d0.tocoo()
    low = coo.row >= coo.col
    np.add.at(ab, (coo.row[low] - coo.col[low], coo.col[low]), coo.data[low])
    c = sla.cholesky_banded(ab, lower=True)
    rhs = np.ones(n)
    t0 = time.perf_counter()
    for _ in range(500):
        sla.cho_solve_banded((c, True), rhs)
    t_lapack = (time.perf_counter() - t0) / 500

    res = {
        "case": case.run.name, "dofs": model.n_total, "time_step_s": dt,
        "machine": machine(), "taichi_threads": args.threads or os.cpu_count(),
        "model_build_s": t_model, "solver_setup_s": t_setup, "jit_s": t_jit,
        "taichi_step_us": t_taichi * 1e6, "real_time_factor": dt / t_taichi,
        "taichi_step_one_thread_us": t_one * 1e6, "two_threads_speedup": t_one / t_taichi,
        "block_steps": block,
        "blocks_us": {str(k): [round(t * 1e6, 2) for t in v] for k, v in blocks.items()},
        "taichi_step_median_us": statistics.median(blocks[2]) * 1e6,
        "taichi_step_best_us": min(blocks[2]) * 1e6,
        "taichi_step_one_thread_median_us": statistics.median(blocks[1]) * 1e6,
        "taichi_step_one_thread_best_us": min(blocks[1]) * 1e6,
        "share_of_blocks_at_20x": sum(t <= dt / 20 for t in blocks[2]) / len(blocks[2]),
        "step_split_over_two_threads": split,
        "reference_step_us": t_ref * 1e6, "speedup_over_reference": t_ref / t_taichi,
        "banded_solve_us": t_solve * 1e6, "step_over_solve": t_taichi / t_solve,
        "lapack_banded_solve_us": t_lapack * 1e6, "lapack_over_taichi_solve": t_lapack / t_solve,
        "max_iterations_seen": solver.max_iterations_seen,
    }
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_step.json").write_text(json.dumps(res, indent=2))
    print(f"{res['case']}: {res['dofs']} DOFs, dt = {dt * 1e3:g} ms; {res['machine']['cpu']}, "
          f"{res['machine']['cores']} cores")
    print(f"  model build {t_model:.2f} s, solver setup {t_setup:.2f} s, JIT {t_jit:.2f} s")
    print(f"  Taichi step          {t_taichi * 1e6:9.1f} us   real-time factor {dt / t_taichi:6.2f}x"
          f" (two threads; one thread {t_one * 1e6:.1f} us, {t_one / t_taichi:4.2f}x slower)")
    print(f"  blocks of {block} steps, two threads: median {res['taichi_step_median_us']:.1f} us, "
          f"best {res['taichi_step_best_us']:.1f} us, {res['share_of_blocks_at_20x']:.0%} of them at "
          f">= 20x real time; one thread: median {res['taichi_step_one_thread_median_us']:.1f} us, "
          f"best {res['taichi_step_one_thread_best_us']:.1f} us")
    print(f"  scipy reference step {t_ref * 1e6:9.1f} us   Taichi is {t_ref / t_taichi:6.1f}x faster")
    print(f"  one banded solve     {t_solve * 1e6:9.1f} us   a step costs {t_taichi / t_solve:5.2f} solves")
    print(f"  LAPACK banded solve  {t_lapack * 1e6:9.1f} us   ({t_lapack / t_solve:4.2f}x the Taichi solve)")


if __name__ == "__main__":
    main()
