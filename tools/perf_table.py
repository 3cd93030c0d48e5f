"""Write the README's speed table from the last load benchmark (benchmarks/results/bench_load.json).

The table says what ``python benchmarks/bench_load.py`` measured in one run: the EN 50318 case
idle and beside other work, on the machine and at the commit the file records. Run it after the
benchmark so that the README never shows figures of different runs side by side.

    python tools/perf_table.py           # (re)write the table in README.md
    python tools/perf_table.py --check   # exit 1 if the README's table is not the file's
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
RESULTS = ROOT / "benchmarks" / "results" / "bench_load.json"
BEGIN = "<!-- speed table: written by tools/perf_table.py from benchmarks/results/bench_load.json -->"
END = "<!-- end of the speed table -->"

#: situation of bench_load -> its row in the table
SITUATIONS = {"idle": "idle, default settings",
              "idle-1thread": "idle, `run.solver.threads = 1` (the lone one-thread speed)",
              "busy": "beside one busy process (normal priority)",
              "pair": "two runs started at once (each)",
              "sweep": "beside `taichi-ocl sweep` on 2 workers"}


def render(res: dict) -> str:
    """The table (with its markers) for the results of one ``bench_load`` run."""
    tree = res["versions"]["this tree"]
    rows = tree["situations"]
    mach = res["machine"]
    when = res.get("date", "an unrecorded date")
    commit = f" at commit `{res['commit']}`" if res.get("commit") else ""
    rounds = f", {res['rounds']} rounds" if res.get("rounds") else ""
    same_round = any(s.get("worst_over_same_round_lone") is not None for s in rows.values())
    if same_round:  # each loaded run against the lone one-thread run of its own round
        lines = [BEGIN,
                 f"Measured by `python benchmarks/bench_load.py` on {when}{commit}: "
                 f"{mach['cpu']}, {mach['cores']} cores; the bundled EN 50318 case (7.776 s "
                 f"simulated), every run its own process{rounds}. Stepping speed in × real time, "
                 "median (slowest run). Target: each run at least 0.8 × the lone one-thread "
                 "speed × the share of the cores left to it; as the host's speed moves from one "
                 "minute to the next, each run is compared with the lone one-thread run of its "
                 "own round (measured minutes apart at most).",
                 "",
                 "| situation | stepping speed | slowest run ÷ its round's lone one-thread run "
                 "| target | met |",
                 "|---|---|---|---|---|"]
    else:
        lines = [BEGIN,
                 f"Measured by `python benchmarks/bench_load.py` on {when}{commit}: "
                 f"{mach['cpu']}, {mach['cores']} cores; the bundled EN 50318 case (7.776 s "
                 f"simulated), every run its own process{rounds}. Stepping speed in × real time, "
                 "median (slowest run); target: 0.8 × the lone one-thread speed × the share of "
                 "the cores left to the run.",
                 "",
                 "| situation | stepping speed | target | met |",
                 "|---|---|---|---|"]
    for name, label in SITUATIONS.items():
        if name not in rows:
            continue
        s = rows[name]
        speed = f"{s['median']:.1f}× ({s['worst']:.1f}×)"
        if same_round:
            ratio = s.get("worst_over_same_round_lone")
            if name == "idle-1thread" or ratio is None:
                lines.append(f"| {label} | {speed} | — | — | — |")
            else:
                met = "yes" if s["meets_target_same_round"] else "**no**"
                lines.append(f"| {label} | {speed} | {ratio:.2f} | {s['target_ratio']:.2f} "
                             f"| {met} |")
            continue
        target = "—" if name == "idle-1thread" or s["target"] is None else f"{s['target']:.1f}×"
        met = "—" if target == "—" else ("yes" if s["meets_target"] else "**no**")
        lines.append(f"| {label} | {speed} | {target} | {met} |")
    blank = " — |" if same_round else ""
    whole = tree.get("whole_process_s") or []
    if whole:
        lines.append(f"| whole `taichi-ocl run -q` process, idle, warm cache (Python start "
                     f"included) | {min(whole):.1f}–{max(whole):.1f} s |{blank} 1.55 s | "
                     f"{'yes' if max(whole) <= 1.55 else '**no**'} |")
    served = tree.get("whole_process_served_s") or []
    if served:
        lines.append(f"| the same with `taichi-ocl server` running (started once, in "
                     f"{tree['server_start_s']:.1f} s) | {min(served):.1f}–{max(served):.1f} s |"
                     f"{blank} 1.55 s | {'yes' if max(served) <= 1.55 else '**no**'} |")
    cold = tree.get("whole_process_cold_cache_s") or []
    if cold:
        lines.append(f"| the same with an empty offline cache (the first run after installing: "
                     f"every kernel compiles) | {', '.join(f'{t:.1f}' for t in cold)} s |{blank}"
                     " — | — |")
    probes = [p for s in rows.values() for p in s.get("host_probe_s", [])]
    if probes:
        lines.append(f"\nThe host's speed during the benchmark: a fixed Python loop timed before "
                     f"each situation took {min(probes):.2f}–{max(probes):.2f} s "
                     f"({max(probes) / min(probes):.1f}× between its fastest and slowest minute).")
    missed_key = "meets_target_same_round" if same_round else "meets_target"
    for name, label in SITUATIONS.items():  # why a loaded target was missed, where the file says
        s = rows.get(name, {})
        if s.get(missed_key) is False and s.get("threads"):
            if same_round and s.get("over_same_round_lone"):
                ratios = s["over_same_round_lone"]
                worst = ratios.index(min(ratios))
                which = (f"the run furthest below it ({s['rates_x_real_time'][worst]:.1f}×, "
                         f"{min(ratios):.2f} of its round's lone one-thread run)")
            else:
                worst = s["rates_x_real_time"].index(s["worst"])
                which = f"the slowest run ({s['worst']:.1f}×)"
            t = s["threads"][worst]
            how = ("on one thread throughout (no two-thread waits: not the step's barriers; "
                   "it shared the cores and their caches with the other processes)" if
                   t.get("steps_two_threads") == 0 else
                   f"{t.get('steps_two_threads')} of its steps on two threads")
            lines.append(f"\nMissed: {label}: {which} stepped {how}.")
    lines.append(END)
    return "\n".join(lines) + "\n"


def replace_table(text: str, table: str) -> str:
    """README text with its speed table replaced (the markers must be there)."""
    if BEGIN not in text or END not in text:
        raise ValueError(f"{README.name} has no speed table markers ({BEGIN!r} ... {END!r})")
    head, rest = text.split(BEGIN, 1)
    tail = rest.split(END, 1)[1].lstrip("\n")
    return head + table + "\n" + tail


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check that it is up to date")
    args = parser.parse_args(argv)
    text = README.read_text(encoding="utf-8")
    new = replace_table(text, render(json.loads(RESULTS.read_text(encoding="utf-8"))))
    if args.check:
        if new != text:
            sys.stderr.write(f"{README} shows other figures than {RESULTS}: run python "
                             "tools/perf_table.py\n")
            return 1
        return 0
    README.write_text(new, encoding="utf-8")
    sys.stdout.write(f"written: the speed table of {README}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
