"""What the ``quadrants`` fork's fastcache would save at start-up, weighed on a kernel of the
step kernel's size (issue "speed that holds where users run it", part 2).

taichi-ocl's step kernel reads the solver's fields, so fastcache (which takes only *pure*
kernels, all data as ndarray parameters) cannot serve it without rewriting every kernel's data
access. This measures, before any such rewrite, what it would buy: a synthetic pure kernel
whose cached LLVM module is about the step kernel's size (``--passes 72``: about 23 000 lines,
1.0 MB, against the step kernel's 21 000 lines, 1.2-1.4 MB), each process timed from its first
import: quadrants' import, init, the kernel's first call (front end + cached code's load, or
fastcache's load alone) and a second call. Every run is a fresh process on an offline cache of
its own (the first compiles).

    pip install quadrants numpy    # in a virtual environment of its own (it installs beside taichi)
    python benchmarks/bench_fastcache.py [--passes 72] [--rounds 3]

Result on this 2-core VM (2026-12-18 06:11 UTC, quadrants 1.3.3, three alternating rounds): the
first call with the offline cache only 2.21 s, with fastcache 0.92 s (paired 0.38-0.46); import
and init 0.55 s. The cached code's load stays (LLVM compiles the module to machine code in every
process), so with fastcache a whole EN 50318 run would still take its imports, set-up, about
0.9 s of load and its stepping: above the 1.55 s target.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap

KERNEL = textwrap.dedent('''
    import sys, time
    t0 = time.perf_counter()
    import quadrants as qd
    t1 = time.perf_counter()
    fast, passes = sys.argv[1] == "fast", int(sys.argv[2])
    qd.init(arch=qd.cpu, default_fp=qd.f64, offline_cache=True, log_level=qd.ERROR,
            unrolling_limit=0)
    t2 = time.perf_counter()

    @qd.func
    def shift(w: qd.template(), v: qd.f64):  # a register window, as the step's passes shift
        for k in qd.static(range(15 - 1)):
            w[k] = w[k + 1]
        w[15 - 1] = v

    @qd.func
    def row(w: qd.template(), a: qd.types.NDArray[qd.f64, 1], i: qd.i32, p: qd.template()
            ) -> qd.f64:
        s = 0.0
        for k in qd.static(range(15)):
            s += a[(i * 15 + k + p) % (15 * 7)] * w[k]
        return s

    def make(fastcache, passes):
        @qd.kernel(fastcache=fastcache)
        def step(x: qd.types.NDArray[qd.f64, 1], y: qd.types.NDArray[qd.f64, 1],
                 a: qd.types.NDArray[qd.f64, 1], n: qd.i32, rounds: qd.template()):
            for _ in range(1):  # serial, as the step's time loop
                for p in qd.static(range(rounds)):
                    w = qd.Vector.zero(qd.f64, 15)
                    for i in range(n):
                        shift(w, x[i])
                        y[i] = row(w, a, i, p) * (1.0 + p) + y[i] * 0.5
        return step

    step = make(fast, passes)
    n = 4000
    x, y, a = qd.ndarray(qd.f64, n), qd.ndarray(qd.f64, n), qd.ndarray(qd.f64, 15 * 7)
    t3 = time.perf_counter()
    step(x, y, a, n, passes)
    qd.sync()
    t4 = time.perf_counter()
    step(x, y, a, n, passes)
    qd.sync()
    t5 = time.perf_counter()
    print(t1 - t0, t2 - t1, t4 - t3, t5 - t4)
''')


def run(mode: str, passes: int, cache: str) -> list[float]:
    """One fresh process (the kernel's source in a file: the front end reads it)."""
    script = os.path.join(cache, "kernel.py")
    with open(script, "w") as fh:
        fh.write(KERNEL)
    env = dict(os.environ, QD_OFFLINE_CACHE_FILE_PATH=os.path.join(cache, "cache"))
    out = subprocess.run([sys.executable, script, mode, str(passes)], env=env,
                         capture_output=True, text=True, check=True).stdout
    return [float(v) for v in out.split()[-4:]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--passes", type=int, default=72, help="unrolled passes (72: the step "
                    "kernel's size)")
    ap.add_argument("--rounds", type=int, default=3, help="warm processes per mode")
    args = ap.parse_args()
    try:
        import quadrants  # noqa: F401
    except ImportError:
        sys.exit("quadrants is not installed here: pip install quadrants (in a venv of its own)")
    modes = {"slow": "offline cache only", "fast": "fastcache"}
    with tempfile.TemporaryDirectory() as slow, tempfile.TemporaryDirectory() as fast:
        caches = {"slow": slow, "fast": fast}
        cold = {m: run(m, args.passes, caches[m]) for m in modes}  # (compiles)
        warm = {m: [] for m in modes}
        for _ in range(args.rounds):  # the two alternating: the host moves between minutes
            for m in modes:
                warm[m].append(run(m, args.passes, caches[m]))
    for m, label in modes.items():
        w = warm[m]
        print(f"{label:18s}: first call cold {cold[m][2]:6.2f} s, warm "
              f"{statistics.median(x[2] for x in w):5.2f} s (median of {args.rounds}); import "
              f"{statistics.median(x[0] for x in w):.2f} s, init "
              f"{statistics.median(x[1] for x in w):.2f} s, second call "
              f"{statistics.median(x[3] for x in w) * 1e3:.1f} ms")
    ratios = [f[2] / s[2] for s, f in zip(warm["slow"], warm["fast"], strict=True)]
    print(f"first call, fastcache / offline cache only, paired: "
          f"{', '.join(f'{r:.2f}' for r in ratios)}")


if __name__ == "__main__":
    main()
