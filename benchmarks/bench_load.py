"""Speed where users run it: the EN 50318 case idle and beside other work, side by side.

Every run is its own process, as a user starts it. Situations (one benchmark run, in turn):

* ``idle``: one run, default settings; ``idle-1thread``: one run with ``run.solver.threads = 1``
  (the "lone one-thread rate" the targets are relative to);
* ``busy``: one run beside one busy process at normal priority (a Python spin loop);
* ``pair``: two runs started at once (each is reported);
* ``sweep``: one run while ``taichi-ocl sweep`` of the bundled 24-point speed sweep runs on 2
  workers.

Each run process steps the case ``--repeats`` times (the kernels compile once; the later runs
start in a fraction of a second), so that the stepping of runs started together overlaps. The
rate is simulated seconds per stepping second (x real time), taken from the middle repeat.
Target (issue "speed under load"): each run >= 0.8 x (lone one-thread rate) x min(1, cores /
busy processes). The host's speed moves 2-3x between minutes (a fixed Python loop, timed before
each situation, says how fast it was), so each run is also compared with the lone one-thread
run of its own round, measured minutes apart at most: that ratio decides the README's "met".
With ``--compare REV`` the same situations are measured with the code of a git revision (a
temporary worktree), alternating, so both are measured in the same minutes.

Also: the whole process of ``taichi-ocl run`` (Python start, imports, set-up, compilation from
the offline cache, stepping, statistics, file) idle, ``--whole N`` times each (the versions
alternating), and once with an empty offline cache (every kernel compiled, as the first run
after installing); and the same whole process with ``taichi-ocl server`` running (started once,
its start timed), alternating with those of the process of its own.

    python benchmarks/bench_load.py [--compare d6209fb] [--repeats 3] [--whole 3]

The results (benchmarks/results/bench_load.json, with the date, the commit and the machine) are
the README's speed table: ``python tools/perf_table.py`` writes it from them.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_step import machine

ROOT = Path(__file__).resolve().parents[1]
CASE = "en50318_250.toml"
CHILD = r"""
import json, sys, time
from taichi_ocl import runtime
from taichi_ocl.config import BUNDLED, load_case
try:
    from taichi_ocl.driver import simulate
except ImportError:  # the code before the driver module had its name
    from taichi_ocl.simulate import simulate
from taichi_ocl.variants import with_values
runtime.init()
case = load_case(BUNDLED / sys.argv[1])
over = json.loads(sys.argv[2])
if over:
    case = with_values(case, over, label="bench")
out = []
for _ in range(int(sys.argv[3])):
    r = simulate(case)
    m = r.model
    out.append({"stepping_s": r.stepping_time_s, "wall_s": r.wall_time_s,
                "rate": m.n_steps * m.hht.dt / r.stepping_time_s,
                **{k: int(v) for k, v in r.extras.items() if k.startswith(("steps_", "two_"))}})
print("RESULT " + json.dumps(out))
"""
BUSY = "import time\nt = time.time() + float(__import__('sys').argv[1])\nwhile time.time() < t: pass"


def host_probe() -> float:
    """Seconds of a fixed pure-Python loop (this process, the machine otherwise idle): the host's
    speed at the time. On this shared virtual machine it moves 2-3x from one minute to the next,
    so each situation records it, and each loaded run is compared with the lone one-thread run
    of its own round."""
    t0 = time.perf_counter()
    s = 0
    for i in range(2_000_000):
        s += i
    return time.perf_counter() - t0


def child_env(code: Path) -> dict:
    """The environment of a run of ``code``, as a user's: Python writes our modules' bytecode
    (this sandbox sets ``PYTHONDONTWRITEBYTECODE=1``, which made every measured process compile
    them from source again: 0.07-0.1 s of a whole EN 50318 run, docs/performance.md; an
    installed package, editable or not, has it written at its first import or by pip)."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPATH"] = str(code)
    return env


def start_run(code: Path, over: dict, repeats: int, case: str = CASE) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", CHILD, case, json.dumps(over), str(repeats)],
                            env=child_env(code), stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, cwd=tempfile.gettempdir())


def result(proc: subprocess.Popen) -> dict:
    out, _ = proc.communicate()
    lines = [ln for ln in out.splitlines() if ln.startswith("RESULT ")]
    if not lines:
        raise RuntimeError(f"a run failed (exit {proc.returncode})")
    runs = json.loads(lines[-1][7:])
    mid = runs[len(runs) // 2]
    mid["rates"] = [r["rate"] for r in runs]
    return mid


def situation(name: str, code: Path, repeats: int, tmp: Path, case: str = CASE) -> list[dict]:
    """The runs of one situation with the code at ``code`` (of the bundled run file ``case``)."""
    if name == "idle":
        return [result(start_run(code, {}, repeats, case))]
    if name == "idle-1thread":
        return [result(start_run(code, {"run.solver.threads": 1}, repeats, case))]
    if name == "busy":
        busy = subprocess.Popen([sys.executable, "-c", BUSY, "600"])
        try:
            time.sleep(0.5)
            return [result(start_run(code, {}, repeats, case))]
        finally:
            busy.kill()
            busy.wait()
    if name == "pair":
        procs = [start_run(code, {}, repeats, case) for _ in range(2)]
        return [result(p) for p in procs]
    if name == "sweep":
        sweep = start_sweep(code, tmp)
        try:
            time.sleep(6.0)  # the cluster is up and its workers load their kernels and step
            return [result(start_run(code, {}, repeats, case))]
        finally:
            sweep.kill()
            sweep.wait()
    raise ValueError(name)


def start_sweep(code: Path, tmp: Path) -> subprocess.Popen:
    """``taichi-ocl sweep`` of the bundled 24-point speed sweep on 2 workers, in a fresh folder
    (nothing to skip)."""
    out = tmp / f"sweep-{time.monotonic_ns()}"
    out.mkdir()
    return subprocess.Popen(
        [sys.executable, "-c", "from taichi_ocl.cli import main; import sys; "
         "sys.exit(main(sys.argv[1:]))", "sweep",
         str(ROOT / "taichi_ocl/configs/sweep_en50318_speed.toml"), "--workers", "2"],
        env=child_env(code), cwd=out, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


BUSY_PROCESSES = {"idle": 1, "idle-1thread": 1, "busy": 2, "pair": 2, "sweep": 3}


def whole_process(code: Path, n: int, tmp: Path, cold: bool = False) -> list[float]:
    """Seconds of ``n`` whole ``taichi-ocl run -q`` processes, each in a process of its own
    (no server), through the console script's entry as a user's command runs (its quick exit
    included: measured through ``cli.main`` instead, each process paid the interpreter's and
    Taichi's teardown, about 0.1 s, which the command skips); ``cold``: each with an empty
    offline cache of its own (every kernel compiles), as the first run after installing."""
    times = []
    for _ in range(n):
        env = child_env(code)
        env["TAICHI_OCL_SERVER"] = "off"
        if cold:
            env["TI_OFFLINE_CACHE_FILE_PATH"] = tempfile.mkdtemp(prefix="cold_cache_", dir=tmp)
        entry = CLIENT if (code / "taichi_ocl" / "server.py").exists() else \
            "from taichi_ocl.cli import main; import sys; sys.exit(main(sys.argv[1:]))"
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", entry, "run", "-q", "-o",
                        str(tmp / f"w{time.monotonic_ns()}.h5")],
                       env=env, check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, cwd=tmp)
        times.append(time.perf_counter() - t0)
    return times


CLIENT = "import sys; from taichi_ocl.server import console; sys.argv[0] = 'taichi-ocl'; console()"


def start_server(code: Path, tmp: Path) -> tuple[dict, float] | None:
    """A warm server of ``code`` (``taichi-ocl server start``, the default case's kernels
    compiled) in a folder of its own: the environment its clients take, and its start's
    seconds; None for code without one."""
    if not (code / "taichi_ocl" / "server.py").exists():
        return None
    env = child_env(code)
    env["TAICHI_OCL_SERVER_DIR"] = tempfile.mkdtemp(prefix="servers_", dir=tmp)
    env.pop("TAICHI_OCL_SERVER", None)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "taichi_ocl.cli", "server", "start", "--idle-minutes",
                    "60"], env=env, check=True, stdout=subprocess.DEVNULL, cwd=tmp)
    return env, time.perf_counter() - t0


def stop_server(env: dict, tmp: Path) -> None:
    subprocess.run([sys.executable, "-m", "taichi_ocl.cli", "server", "stop"], env=env,
                   check=False, stdout=subprocess.DEVNULL, cwd=tmp)


def _served_count(env: dict) -> int:
    out = subprocess.run([sys.executable, "-c", "import sys; from taichi_ocl import server; "
                          "f = server.server_folder(); k = server.installation_key(); "
                          "a = server._ask(server.socket_path(f, k), {'ping': True}); "
                          "print(a['served'] if a else -1)"],
                         env=env, capture_output=True, text=True, check=True).stdout
    return int(out.strip())


def served_process(env: dict, tmp: Path) -> float:
    """Seconds of one whole ``taichi-ocl run -q`` process (the console script's entry) with the
    server running: Python's start, the client, the served run (checked to be served)."""
    before = _served_count(env)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", CLIENT, "run", "-q", "-o",
                    str(tmp / f"s{time.monotonic_ns()}.h5")], env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp)
    seconds = time.perf_counter() - t0
    if _served_count(env) != before + 1:
        raise RuntimeError("the run was not served (the server declined it)")
    return seconds


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--compare", default=None, help="git revision measured beside this tree")
    ap.add_argument("--situations", default="idle,idle-1thread,busy,pair,sweep")
    ap.add_argument("--repeats", type=int, default=3, help="runs of the case in each process")
    ap.add_argument("--rounds", type=int, default=2, help="times each situation is measured")
    ap.add_argument("--whole", type=int, default=3, help="whole-process runs of taichi-ocl run")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_load_"))
    codes = {"this tree": ROOT}
    if args.compare:
        old = tmp / "compare"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "-q", "--detach", str(old),
                        args.compare], check=True)
        codes[args.compare] = old
    cores = os.cpu_count() or 1
    res = {"machine": machine(), "case": CASE, "repeats": args.repeats, "rounds": args.rounds,
           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
           "commit": subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
                                    capture_output=True, text=True).stdout.strip(),
           "versions": {}}
    try:
        for code in codes.values():  # compile into the offline cache first
            whole_process(code, 1, tmp)
            if "sweep" in args.situations.split(","):  # and the sweep workers' 12-lane kernel
                # (else a changed kernel compiles beside the first measured run: measured 0.48
                # of the lone one-thread run where the next round, cached, gave 0.86)
                if start_sweep(code, tmp).wait() != 0:
                    raise RuntimeError("the sweep failed")
        rows: dict = {label: {} for label in codes}
        for rnd in range(args.rounds):
            for name in args.situations.split(","):
                for label, code in codes.items():
                    probe = host_probe()
                    runs = situation(name, code, args.repeats, tmp)
                    for r in runs:
                        r["round"], r["host_probe_s"] = rnd, probe
                    rows[label].setdefault(name, []).extend(runs)
                    print(f"round {rnd} {name:12s} {label:12s} "
                          + ", ".join(f"{r['rate']:5.1f}x" for r in runs), flush=True)
        wholes = {label: [] for label in codes}  # alternating, so the versions share minutes
        servers: dict = {}
        served = {label: [] for label in codes}
        try:
            for label, code in codes.items():
                servers[label] = start_server(code, tmp) if args.whole else None
            for _ in range(args.whole):
                for label, code in codes.items():
                    wholes[label] += whole_process(code, 1, tmp)
                    if servers[label] is not None:
                        served[label].append(served_process(servers[label][0], tmp))
        finally:
            for started in servers.values():
                if started is not None:
                    stop_server(started[0], tmp)
        colds = {label: whole_process(code, 1, tmp, cold=True) if args.whole else []
                 for label, code in codes.items()}
        for label in codes:
            whole, cold = wholes[label], colds[label]
            lone = statistics.median(r["rate"] for r in rows[label].get("idle-1thread", [{}])
                                     if "rate" in r) if "idle-1thread" in rows[label] else None
            # the lone one-thread rate of each round: the reference of that round's runs
            lone_of = {r["round"]: r["rate"] for r in rows[label].get("idle-1thread", [])}
            summary = {}
            for name, runs in rows[label].items():
                rates = [r["rate"] for r in runs]
                share = 0.8 * min(1.0, cores / BUSY_PROCESSES[name])
                target = share * lone if lone else None
                ratios = [r["rate"] / lone_of[r["round"]] for r in runs
                          if r["round"] in lone_of]
                same_round = min(ratios) if len(ratios) == len(runs) and ratios else None
                summary[name] = {"rates_x_real_time": rates, "median": statistics.median(rates),
                                 "worst": min(rates), "target": target,
                                 "worst_over_lone_1thread": min(rates) / lone if lone else None,
                                 "meets_target": (min(rates) >= target) if target else None,
                                 "target_ratio": share,
                                 "worst_over_same_round_lone": same_round,
                                 "over_same_round_lone": ratios,
                                 "meets_target_same_round": (same_round >= share
                                                             if same_round is not None else None),
                                 "rounds": [r["round"] for r in runs],
                                 "host_probe_s": [r["host_probe_s"] for r in runs],
                                 "threads": [{k: v for k, v in r.items() if k.startswith(
                                     ("steps_", "two_"))} for r in runs]}
            res["versions"][label] = {"situations": summary, "whole_process_s": whole,
                                      "whole_process_cold_cache_s": cold,
                                      "whole_process_served_s": served[label],
                                      "server_start_s": servers[label][1]
                                      if servers[label] is not None else None,
                                      "lone_one_thread_rate": lone}
            print(f"{label}: whole process {', '.join(f'{t:.2f}' for t in whole)} s; cold "
                  f"cache {', '.join(f'{t:.2f}' for t in cold)} s; with the server running "
                  f"{', '.join(f'{t:.2f}' for t in served[label]) or '-'} s")
            for name, s in summary.items():
                ratio = s["worst_over_same_round_lone"]
                print(f"  {name:12s} median {s['median']:5.1f}x worst {s['worst']:5.1f}x "
                      f"target {s['target'] or 0:5.1f}x "
                      f"{'' if s['meets_target'] is None else ('met' if s['meets_target'] else 'MISSED')}"
                      f"; slowest / its round's lone one-thread run "
                      f"{'-' if ratio is None else f'{ratio:.2f}'} (target {s['target_ratio']:.2f})")
    finally:
        if args.compare:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                            str(tmp / "compare")], check=False)
        shutil.rmtree(tmp, ignore_errors=True)  # (the empty-cache run filled a cache there)
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_load.json").write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
