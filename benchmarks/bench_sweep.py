"""Scenarios per hour for the 24-point EN 50318 speed sweep: batched lanes against one at a time.

Runs the bundled sweep (configs/sweep_en50318_speed.toml, 160-344 km/h) on a local Dask
cluster, in one process, side by side:

* ``one-at-a-time``: 2 workers, each scenario its own kernel (``--lanes 1``);
* ``batched-2x12``: 2 workers, each running 12 scenarios as lanes of one kernel (the default);
* ``batched-1x24``: 1 worker with 2 Taichi threads, all 24 scenarios as lanes of one kernel.

Every mode starts from empty output directories and includes everything a user waits for
(cluster start, model build, compilation, stepping, files, summary). Writes
benchmarks/results/bench_sweep.json.

    python benchmarks/bench_sweep.py [--modes one-at-a-time,batched-2x12,batched-1x24]

``--whole N``: instead, N rounds of whole ``taichi-ocl sweep`` commands (fresh output folders,
a process each), alternating a cluster of its own with the cluster a warm server keeps (the
server started first in a private folder, its cluster started by an untimed first sweep);
each timed beside the host probe of ``bench_load.py``. Writes
benchmarks/results/bench_sweep_whole.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import tempfile
import time
from pathlib import Path

from bench_step import machine

MODES = {"one-at-a-time": (2, 1), "batched-2x12": (2, None), "batched-1x24": (1, None)}


def whole_commands(rounds: int, sweep_file: str) -> None:
    """Whole sweep commands, a cluster of their own against the server's kept one."""
    import os
    import subprocess
    import sys

    from bench_load import host_probe

    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_whole_", dir="/tmp"))
    env = dict(os.environ, TAICHI_OCL_SERVER_DIR=str(tmp / "servers"))
    env.pop("TAICHI_OCL_SERVER", None)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # as a user's install: bytecode written (bench_load)
    (tmp / "servers").mkdir(mode=0o700)

    def cli(*argv, **more):
        return subprocess.run([sys.executable, "-m", "taichi_ocl.cli", *argv],
                              env={**env, **more}, check=True, capture_output=True, text=True)

    def sweep(label: str, **more) -> float:
        t0 = time.perf_counter()
        done = cli("sweep", sweep_file, "-o", str(tmp / f"{label}_{time.monotonic_ns()}"),
                   **more)
        seconds = time.perf_counter() - t0
        if ("(the cluster the server keeps)" in done.stderr) != (label == "kept"):
            raise RuntimeError(f"the {label} sweep ran on the wrong cluster: {done.stderr}")
        return seconds

    res = {"sweep": sweep_file, "machine": machine(), "rounds": [],
           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    try:
        sweep("own", TAICHI_OCL_SERVER="off")  # (the offline cache filled first)
        t0 = time.perf_counter()
        cli("server", "start", "--warm")
        res["server_start_s"] = time.perf_counter() - t0
        res["first_kept_sweep_s"] = sweep("kept")  # the cluster starts, its workers compile
        print(f"server start {res['server_start_s']:.1f} s; first sweep on its cluster "
              f"{res['first_kept_sweep_s']:.1f} s (the cluster's start included)", flush=True)
        for r in range(rounds):
            probe = host_probe()
            own = sweep("own", TAICHI_OCL_SERVER="off")
            kept = sweep("kept")
            res["rounds"].append({"host_probe_s": probe, "own_cluster_s": own, "kept_cluster_s": kept})
            print(f"round {r} (probe {probe:.3f} s): own cluster {own:.2f} s ({24 * 3600 / own:.0f}"
                  f"/h), the server's kept cluster {kept:.2f} s ({24 * 3600 / kept:.0f}/h)",
                  flush=True)
    finally:
        subprocess.run([sys.executable, "-m", "taichi_ocl.cli", "server", "stop"], env=env,
                       capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_sweep_whole.json").write_text(json.dumps(res, indent=2))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--modes", default=",".join(MODES))
    ap.add_argument("--sweep", default=None, help="sweep file (default: the bundled speed sweep)")
    ap.add_argument("--whole", type=int, default=0, metavar="N",
                    help="N rounds of whole commands: a cluster of their own against the "
                    "server's kept one")
    args = ap.parse_args()
    if args.whole:
        whole_commands(args.whole, args.sweep or "sweep_en50318_speed.toml")
        return

    from taichi_ocl.config import BUNDLED
    from taichi_ocl.sweep import load_sweep, run_sweep

    sweep = load_sweep(args.sweep or BUNDLED / "sweep_en50318_speed.toml")
    n = len(sweep.scenarios)
    res = {"sweep": str(sweep.base), "scenarios": n, "machine": machine(), "modes": {}}
    reference_rows = None
    for mode in args.modes.split(","):
        workers, lanes = MODES[mode]
        tmp = Path(tempfile.mkdtemp(prefix=f"bench_sweep_{mode}_"))
        t0 = time.perf_counter()
        rows = run_sweep(dataclasses.replace(sweep, output_dir=tmp), n_workers=workers,
                         lanes=lanes)
        wall = time.perf_counter() - t0
        shutil.rmtree(tmp, ignore_errors=True)
        assert all(r["complete"] for r in rows), [r["message"] for r in rows if not r["complete"]]
        means = [r["p0_mean_N"] for r in rows]
        if reference_rows is None:
            reference_rows = means
        res["modes"][mode] = {"workers": workers, "lanes_per_kernel": lanes or -(-n // workers),
                              "wall_s": wall, "scenarios_per_hour": n * 3600.0 / wall,
                              "same_results_as_first_mode": means == reference_rows}
        print(f"{mode:14s} {workers} worker(s): {wall:7.1f} s, {n * 3600.0 / wall:7.0f} "
              f"scenarios/hour, results equal to the first mode: {means == reference_rows}",
              flush=True)
    base = res["modes"].get("one-at-a-time")
    if base:
        for mode, r in res["modes"].items():
            r["speedup_over_one_at_a_time"] = base["wall_s"] / r["wall_s"]
            print(f"{mode:14s} {r['speedup_over_one_at_a_time']:.2f}x one at a time")
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_sweep.json").write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
