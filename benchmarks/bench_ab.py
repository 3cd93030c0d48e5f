"""The fast solver of this tree against another revision's, in one process, alternating blocks.

The host's speed moves 2-6x between minutes, so two trees timed one after the other (even
alternating processes, ``bench_trees.py``) differ by more than most changes do. Here the other
revision's package is copied out of git under another name (``taichi_ocl_<rev>``, every
``taichi_ocl`` in its sources renamed), both are imported into one process on one Taichi
runtime, each builds its solvers for the cases, and the solvers step alternating blocks of steps:
each block of one tree is paired with the other tree's block of the same round (either tree
first, in turn), and the figure is the median of the paired ratios (this tree / the other),
which the host's slow minutes move least; a case whose code did not change shows what is left
of the noise. Before timing, each case's solution after the warm-up steps is compared: the largest
difference between the two trees is printed (0 when the change is bit for bit).

    python benchmarks/bench_ab.py --rev HEAD~2 [--threads 1,2] [--rounds 16] [--block 500]
        [--cases en50318_2018_stitched_275.toml,en50318_2018_275.toml]
    python benchmarks/bench_ab.py --rev HEAD~2 --passes   # each banded pass alone, one thread

``--passes`` times each pass of the step in a kernel of its own that repeats it (one thread;
``bench_stitched.py --passes`` does the same for one tree): the top and bottom halves' forward
passes, the backward passes of both halves, the update. Writes nothing; prints one line per
case and thread count (or pass).
"""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from importlib import import_module
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = "en50318_2018_stitched_275.toml,en50318_2018_275.toml"


def other_package(rev: str, where: Path) -> str:
    """Copy revision ``rev``'s ``taichi_ocl`` into folder ``where`` as ``taichi_ocl_<rev>``
    (importable once ``where`` is on ``sys.path``); returns that name."""
    sha = subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    name = f"taichi_ocl_{sha}"
    archive = subprocess.run(["git", "archive", sha, "taichi_ocl"], cwd=ROOT, check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(where)], input=archive, check=True)
    (where / "taichi_ocl").rename(where / name)
    for path in (where / name).rglob("*"):
        if path.is_file() and path.suffix in (".py", ".toml", ".md", ".csv"):
            text = path.read_text(encoding="utf-8")
            if "taichi_ocl" in text:
                path.write_text(text.replace("taichi_ocl", name), encoding="utf-8")
    return name


def solver_for(pkg: str, case: str, threads: int, block: int, warm: int):
    """``pkg``'s solver for bundled ``case`` on ``threads``, bound and stepped ``warm`` steps."""
    cfg, mdl = import_module(pkg + ".config"), import_module(pkg + ".model")
    fast, variants = import_module(pkg + ".solvers.fast"), import_module(pkg + ".variants")
    c = variants.with_values(cfg.load_case(cfg.BUNDLED / case),
                             {"run.solver.adaptive_threads": False,
                              "run.solver.threads": threads}, label="bench")
    m = mdl.build_model(c)
    s = fast.make_solver(m, block)
    s.bind(m)
    s.advance(warm)
    return s, m, import_module(pkg + ".system")


def paired(a: list[float], b: list[float]) -> float:
    return statistics.median(x / y for x, y in zip(a, b, strict=True))


def steps(pkgs: list[str], cases: list[str], threads: int, rounds: int, block: int) -> None:
    import numpy as np
    import taichi as ti

    warm = min(300, block)
    solvers = {(case, p): solver_for(p, case, threads, block, warm) for case in cases
               for p in pkgs}
    for case in cases:
        x = [solvers[(case, p)][0].x.to_numpy() for p in pkgs]
        print(f"{case}: after {warm} steps, largest difference {np.abs(x[0] - x[1]).max():.3g} "
              f"(of {np.abs(x[1]).max():.3g})", flush=True)
    us: dict[tuple, list[float]] = {k: [] for k in solvers}
    order = list(solvers)
    for r in range(rounds):
        for key in order if r % 2 == 0 else order[::-1]:  # either tree first, in turn
            s, m, system = solvers[key]
            if s.step_index + block > m.n_steps:  # from the start again
                s.bind(m)
                s.load_state(system.initial_state(m))
                s.advance(warm)
            t0 = time.perf_counter()
            s.advance(block)
            ti.sync()
            us[key].append((time.perf_counter() - t0) / block * 1e6)
    for case in cases:
        a, b = us[(case, pkgs[0])], us[(case, pkgs[1])]
        print(f"{case}, {threads} thread(s): this tree / {pkgs[1]} {paired(a, b):.3f} (paired "
              f"median of {rounds}); us a step, medians {statistics.median(a):.1f} / "
              f"{statistics.median(b):.1f}, minima {min(a):.1f} / {min(b):.1f}")


def passes(pkgs: list[str], cases: list[str], rounds: int, reps: int = 200) -> None:
    import taichi as ti

    @ti.kernel
    def top(s: ti.template(), n: ti.i32):
        for _ in range(1):  # (serial: one thread)
            for _r in range(n):
                s._forward_half(0, 0)

    @ti.kernel
    def bottom(s: ti.template(), n: ti.i32):
        for _ in range(1):
            for _r in range(n):
                s._forward_half(0, 1)

    @ti.kernel
    def backward(s: ti.template(), n: ti.i32):
        for _ in range(1):
            for _r in range(n):
                s._backward_both(0)

    @ti.kernel
    def update(s: ti.template(), n: ti.i32):
        for _ in range(1):
            for _r in range(n):
                s._update_half(0, 0)
                s._update_half(0, 1)

    kernels = {"forward, top halves": top, "forward, bottom halves": bottom,
               "backward": backward, "update": update}
    solvers = {}
    for case in cases:
        for p in pkgs:
            s = solver_for(p, case, 1, 500, 500)[0]
            for _ in range(3):
                s.advance(500)  # the pantograph on the line, the sections stepped in full
            for k in kernels.values():
                k(s, 2)  # compiled
            solvers[(case, p)] = s
    ti.sync()
    us: dict[tuple, list[float]] = {}
    order = list(solvers)
    for r in range(rounds):
        for name, k in kernels.items():
            for key in order if r % 2 == 0 else order[::-1]:  # either tree first, in turn
                s = solvers[key]
                t0 = time.perf_counter()
                k(s, reps)
                ti.sync()
                us.setdefault((name, *key), []).append((time.perf_counter() - t0) / reps * 1e6)
    for case in cases:
        for name in kernels:
            a, b = us[(name, case, pkgs[0])], us[(name, case, pkgs[1])]
            print(f"{case}, {name}: this tree / {pkgs[1]} {paired(a, b):.3f}; us, medians "
                  f"{statistics.median(a):.1f} / {statistics.median(b):.1f}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rev", required=True, help="the revision to compare with (git)")
    ap.add_argument("--cases", default=CASES, help="bundled run files, comma-separated")
    ap.add_argument("--threads", default="1,2", help="thread counts, comma-separated")
    ap.add_argument("--rounds", type=int, default=16)
    ap.add_argument("--block", type=int, default=500, help="steps a block")
    ap.add_argument("--passes", action="store_true", help="each banded pass alone, one thread")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    with tempfile.TemporaryDirectory() as tmp:
        other = other_package(args.rev, Path(tmp))
        sys.path.insert(0, tmp)
        this, theirs = import_module("taichi_ocl.runtime"), import_module(other + ".runtime")
        this.init(threads=2)
        theirs._initialised, theirs._threads = True, this._threads  # one Taichi runtime
        pkgs, cases = ["taichi_ocl", other], args.cases.split(",")
        if args.passes:
            passes(pkgs, cases, args.rounds)
        else:
            for t in (int(x) for x in args.threads.split(",")):
                steps(pkgs, cases, t, args.rounds, args.block)


if __name__ == "__main__":
    main()
