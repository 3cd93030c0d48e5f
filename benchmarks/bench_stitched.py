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
"""

from __future__ import annotations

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


def side_by_side(threads: int, block: int = 1500, rounds: int = 6) -> dict:
    """Both cases in one process, stepped in alternating blocks of ``block`` steps (two fixed
    threads or one): µs per step of each block and the ratio of the medians and of the minima.
    Blocks adjacent in time share the host's state, which moves 1.6-2x between minutes
    (docs/performance.md), so this is the steadier figure."""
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
    for _ in range(rounds):
        for label, (s, m) in solvers.items():
            if s.step_index + block > m.n_steps:  # from the start again
                s.bind(m)
                s.load_state(initial_state(m))
                s.advance(300)
            t0 = time.perf_counter()
            s.advance(block)
            ti.sync()
            us[label].append((time.perf_counter() - t0) / block * 1e6)
    med = {k: statistics.median(v) for k, v in us.items()}
    return {"threads": threads, "block_steps": block, "us_per_step": us,
            "ratio_of_medians": med["unstitched"] / med["stitched"],
            "ratio_of_minima": min(us["unstitched"]) / min(us["stitched"]), "target": TARGET}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--situations", default="idle,idle-1thread,busy,pair")
    ap.add_argument("--repeats", type=int, default=3, help="runs of the case in each process")
    ap.add_argument("--rounds", type=int, default=3, help="times each situation is measured")
    ap.add_argument("--side-by-side", action="store_true", help="only the two cases in one "
                    "process, alternating blocks, on two fixed threads and on one")
    args = ap.parse_args()
    if args.side_by_side:
        res = {"machine": machine(), "cases": CASES,
               "side_by_side": [side_by_side(t) for t in (2, 1)]}
        for r in res["side_by_side"]:
            print(f"{r['threads']} thread(s): ratio stitched/unstitched speed "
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
