"""What a stitch wire costs the Taichi backend: the EN 50318:2018 reference catenary without and
with stitch wire at 275 km/h (one pantograph, the same 13 680 steps), side by side, idle and
beside other work.

Each run is its own process (``bench_load``'s situations: ``idle``, ``idle-1thread``, ``busy``
beside one busy process, ``pair`` two runs of the same case at once); the two cases alternate
within every round, so both are measured in the same minutes. The figure is the speed ratio
stitched / unstitched (simulated seconds per stepping second) of the runs measured together,
per situation. Target (issue "beyond the seed"): >= 0.8. Also the band each case steps: rows,
rows in wide runs (half-bandwidth 7), column window.

    python benchmarks/bench_stitched.py [--rounds 3] [--repeats 3]
    python benchmarks/bench_stitched.py --side-by-side   # one process, alternating blocks
    python benchmarks/bench_stitched.py --passes         # each pass of the step alone

``--passes`` times each banded pass of a step (forward with predictors and right-hand side,
backward, update; the contact columns) in a kernel of its own that repeats it, one thread,
the two cases alternating: where the stitched step's extra time goes. The repeated passes work
on a state they keep changing (timing only; the constraints, whose work depends on that state,
are left out).
"""


import argparse
import json
import statistics
import tempfile
from pathlib import Path

from bench_load import ROOT, situation
from bench_step import machine

CASES = {"unstitched": "en50318_2018_275.toml", "stitched": "en50318_2018_stitched_275.toml"}
TARGET = 0.8


def band(case: str) -> dict:
    """Rows, rows in wide runs and the column window of the case's fast-path band."""
    from taichi_ocl import runtime
    from taichi_ocl.config import BUNDLED, load_case
    from taichi_ocl.model import build_model
    from taichi_ocl.solvers.fast import make_solver

    runtime.init()
    m = build_model(load_case(BUNDLED / case))
    s = make_solver(m, 64)
    info = {"rows": int(m.n_catenary), "half_bandwidth": s.hb,
            "window_half_width": int(m.extras["window_half_width"]), "wide_rows": 0}
    if m.band_order is not None:
        runs, sec = s.runs.to_numpy(), s.sec_runs.to_numpy()
        info["wide_rows"] = int(sum(hi - lo for lo, hi, wide, _ in runs[sec[0][0]:sec[-1][1]]
                                    if wide))
    return info


def side_by_side(threads: int, block: int = 500, rounds: int = 24) -> dict:
    """Both cases in one process, stepped in alternating blocks of ``block`` steps (two fixed
    threads or one; each round in the other order than the one before): µs per step of each
    block, the median of the rounds' ratios (each round's two blocks, adjacent in time), and
    the ratios of the medians and of the minima. Blocks adjacent in time share the host's
    state, which moves 1.6-2x between minutes (docs/performance.md), so this is the steadier
    figure, and the rounds' median the steadiest of its three: on 2026-12-24 the ratio of the
    medians of six blocks of 1 500 steps moved between 0.74 and 0.89 in three runs a minute
    apart."""
    import time

    import taichi as ti

    from taichi_ocl import runtime
    from taichi_ocl.config import BUNDLED, load_case
    from taichi_ocl.model import build_model
    from taichi_ocl.solvers.fast import make_solver
    from taichi_ocl.system import initial_state
    from taichi_ocl.variants import with_values

    runtime.init(threads=2)
    solvers = {}
    for label, case in CASES.items():
        c = with_values(load_case(BUNDLED / case), {"run.solver.adaptive_threads": False,
                                                     "run.solver.threads": threads}, label="bench")
        m = build_model(c)
        s = make_solver(m, block)
        s.bind(m)
        s.advance(300)  # past the pantograph's start
        solvers[label] = (s, m)
    us: dict[str, list[float]] = {label: [] for label in CASES}
    for r in range(rounds):
        for label, (s, m) in (list(solvers.items()) if r % 2 == 0 else list(solvers.items())[::-1]):
            if s.step_index + block > m.n_steps:  # from the start again
                s.bind(m)
                s.load_state(initial_state(m))
                s.advance(300)
            t0 = time.perf_counter()
            s.advance(block)
            ti.sync()
            us[label].append((time.perf_counter() - t0) / block * 1e6)
    med = {k: statistics.median(v) for k, v in us.items()}
    paired = statistics.median(a / b for a, b in zip(us["unstitched"], us["stitched"], strict=True))
    return {"threads": threads, "block_steps": block, "rounds": rounds, "us_per_step": us,
            "paired_median_ratio": paired,
            "ratio_of_medians": med["unstitched"] / med["stitched"],
            "ratio_of_minima": min(us["unstitched"]) / min(us["stitched"]), "target": TARGET}


def passes(reps: int = 300, rounds: int = 10) -> dict:
    """µs per pass of each case (median and minimum of ``rounds`` alternating measurements of
    ``reps`` repetitions) and the paired median ratio stitched / unstitched, per pass."""
    import time

    import taichi as ti

    from taichi_ocl import runtime
    from taichi_ocl.config import BUNDLED, load_case
    from taichi_ocl.model import build_model
    from taichi_ocl.solvers.fast import make_solver
    from taichi_ocl.variants import with_values

    runtime.init(threads=1)

    @ti.kernel
    def forward(s: ti.template(), n: ti.i32):
        for _ in range(1):  # (serial: one thread)
            for _r in range(n):
                s._forward_half(0, 0)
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

    @ti.kernel
    def columns(s: ti.template(), n: ti.i32):
        for _ in range(1):
            for _r in range(n):
                s._columns(0, 1)

    kernels = {"forward": forward, "backward": backward, "update": update, "columns": columns}
    solvers = {}
    for label, case in CASES.items():
        c = with_values(load_case(BUNDLED / case), {"run.solver.threads": 1}, label="bench")
        m = build_model(c)
        s = make_solver(m, 500)
        s.bind(m)
        for _ in range(4):
            s.advance(500)  # the pantograph on the line, the sections stepped in full
        solvers[label] = s
        for k in kernels.values():
            k(s, 2)  # compiled
    ti.sync()
    us = {p: {label: [] for label in CASES} for p in kernels}
    for _ in range(rounds):
        for p, k in kernels.items():
            for label, s in solvers.items():
                t0 = time.perf_counter()
                k(s, reps)
                ti.sync()
                us[p][label].append((time.perf_counter() - t0) / reps * 1e6)
    out = {}
    for p, by in us.items():
        ratios = [a / b for a, b in zip(by["stitched"], by["unstitched"], strict=True)]
        out[p] = {"us": by, "median_us": {k: statistics.median(v) for k, v in by.items()},
                  "min_us": {k: min(v) for k, v in by.items()},
                  "paired_median_stitched_over_unstitched": statistics.median(ratios)}
    return {"reps": reps, "rounds": rounds, "threads": 1, "passes": out}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--situations", default="idle,idle-1thread,busy,pair")
    ap.add_argument("--repeats", type=int, default=3, help="runs of the case in each process")
    ap.add_argument("--rounds", type=int, default=3, help="times each situation is measured")
    ap.add_argument("--side-by-side", action="store_true", help="only the two cases in one "
                    "process, alternating blocks, on two fixed threads and on one")
    ap.add_argument("--passes", action="store_true", help="each banded pass of the step in a "
                    "kernel of its own, repeated, both cases alternating (one thread)")
    args = ap.parse_args()
    if args.passes:
        res = {"machine": machine(), "cases": CASES,
               "bands": {label: band(c) for label, c in CASES.items()}, **passes()}
        for p, r in res["passes"].items():
            med, low = r["median_us"], r["min_us"]
            print(f"{p:9s} unstitched {med['unstitched']:6.1f} us (min {low['unstitched']:6.1f}) "
                  f"stitched {med['stitched']:6.1f} us (min {low['stitched']:6.1f}): "
                  f"stitched / unstitched {r['paired_median_stitched_over_unstitched']:.2f}")
        out = Path(__file__).parent / "results"
        out.mkdir(exist_ok=True)
        (out / "bench_stitched_passes.json").write_text(json.dumps(res, indent=2))
        return
    if args.side_by_side:
        res = {"machine": machine(), "cases": CASES,
               "side_by_side": [side_by_side(t) for t in (2, 1)]}
        for r in res["side_by_side"]:
            print(f"{r['threads']} thread(s): ratio stitched/unstitched speed "
                  f"{r['paired_median_ratio']:.2f} (median of {r['rounds']} rounds), "
                  f"{r['ratio_of_medians']:.2f} (medians), {r['ratio_of_minima']:.2f} (minima); "
                  "us/step: " + "; ".join(f"{k} " + ", ".join(f"{x:.0f}" for x in v)
                                         for k, v in r["us_per_step"].items()))
        out = Path(__file__).parent / "results"
        out.mkdir(exist_ok=True)
        (out / "bench_stitched_side_by_side.json").write_text(json.dumps(res, indent=2))
        return
    tmp = Path(tempfile.mkdtemp(prefix="bench_stitched_"))
    rows: dict = {name: {label: [] for label in CASES} for name in args.situations.split(",")}
    for case in CASES.values():  # compile into the offline cache first
        situation("idle", ROOT, 1, tmp, case)
    for rnd in range(args.rounds):
        for name in rows:
            for label, case in CASES.items():
                runs = situation(name, ROOT, args.repeats, tmp, case)
                rows[name][label].extend(r["rate"] for r in runs)
                print(f"round {rnd} {name:12s} {label:10s} "
                      + ", ".join(f"{r['rate']:5.1f}x" for r in runs), flush=True)
    res = {"machine": machine(), "cases": CASES, "repeats": args.repeats,
           "rounds": args.rounds, "bands": {label: band(c) for label, c in CASES.items()},
           "situations": {}}
    for name, by in rows.items():
        ratios = [s / u for s, u in zip(by["stitched"], by["unstitched"], strict=False)]
        res["situations"][name] = {
            "rates_x_real_time": by, "ratios": ratios, "median_ratio": statistics.median(ratios),
            "target": TARGET, "meets_target": statistics.median(ratios) >= TARGET}
        print(f"{name:12s} unstitched {statistics.median(by['unstitched']):5.1f}x stitched "
              f"{statistics.median(by['stitched']):5.1f}x ratio {statistics.median(ratios):.2f} "
              f"({', '.join(f'{r:.2f}' for r in ratios)})")
    print(json.dumps(res["bands"]))
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_stitched.json").write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
