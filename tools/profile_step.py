"""Where the step kernel's time goes, measured in the step itself: a case's fast-path step
sampled by ``perf`` (the kernel's software clock: no hardware counters needed, so it works in
this VM), its machine code read back from the process and the samples grouped into the code's
hot regions.

    python tools/profile_step.py en50318_2018_275.toml en50318_2018_stitched_275.toml
        [--threads 1] [--seconds 7] [--min-share 0.4]
    python tools/profile_step.py --jumps [CASES]   # the JIT code's indirect jumps (none)
    python tools/profile_step.py --waits [CASES]   # where the two threads of a step wait

Each case steps on its own in a child process (blocks of 1 000 steps, from the start again when
the run ends) while ``perf record -e cpu-clock`` samples it; the child then copies its
executable anonymous memory (Taichi's JIT code) to files, and ``objdump`` disassembles them.
Per region of hot code (512-byte blocks with samples, gaps of at most 1 KiB joined) the table
gives its share of the samples, that share of the step's time (µs a step, from the child's own
timing), its instructions, its divisions and the displacements its stores write to most (a
displacement names a field: the same one in two regions is the same field).

Reading it: the passes are the large regions. The update pass is the one with the divisions
(``g = (alpha g - M a) / (1 + alpha)``, a row each); the forward passes (predictors, right-hand
side, sweep; the top and bottom halves) are the largest two; the backward passes the one
storing to the solution's field in several places (its rows interleaved). Compare two cases'
shares pass by pass: a case that costs more per row in one pass shows it there.

``--waits`` needs neither: the cases step on two threads in one process, in alternating blocks
of 200 steps, with a step kernel that counts each thread's polls at each of its three waits of a
step (``make_solver(count_waits=True)``; the results are the same bit for bit). The polls are
turned into µs by the time of one poll, measured alone first (the other thread's word does not
change while a thread waits, so its polls hit its own cache). Per case, the medians over the
blocks: µs a step, then what the first thread waited for (the second thread's forward passes,
its backward passes and contact columns, its update) and what the second waited for (the
step's start, the interfaces, the corrected solution), in µs a step. A thread that waits long
at one point is the faster one there.

Requires ``perf`` and ``objdump`` (binutils), but not for ``--waits``; two threads under
``perf`` are disturbed by perf itself (its own process shares the two cores: a stitched case's
split step ran at half speed under it), so profile one thread. Writes its files to a
temporary folder; prints the tables.
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BLOCK = 512  #: bytes of code a sample is counted in
JOIN = 2  #: blocks of cold code a region may span


def child(case: str, seconds: float, threads: int, folder: Path) -> None:
    """Step ``case`` for ``seconds`` (after writing its pid), then dump the JIT code."""
    import taichi as ti

    from taichi_ocl import runtime
    from taichi_ocl.config import load_case
    from taichi_ocl.model import build_model
    from taichi_ocl.solvers.fast import make_solver
    from taichi_ocl.system import initial_state
    from taichi_ocl.variants import with_values

    runtime.init(threads=max(threads, 1))
    c = with_values(load_case(case), {"run.solver.adaptive_threads": False,
                                      "run.solver.threads": threads}, label="profile")
    m = build_model(c)
    s = make_solver(m, 1000)
    s.bind(m)
    s.advance(300)
    ti.sync()
    (folder / "pid").write_text(str(os.getpid()))
    time.sleep(1.0)  # (perf starts)
    t0, steps = time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        if s.step_index + 1000 > m.n_steps:
            s.bind(m)
            s.load_state(initial_state(m))
            s.advance(300)
        s.advance(1000)
        ti.sync()
        steps += 1000
    (folder / "child.json").write_text(json.dumps(
        {"us_per_step": (time.perf_counter() - t0) / steps * 1e6, "steps": steps,
         "rows": int(m.n_catenary), "regions": dump_code(folder)}))


def dump_code(folder: Path) -> list:
    """Copy this process's executable anonymous memory (Taichi's JIT code) to files in
    ``folder``; returns [first address, end, file] of each region."""
    regions = []
    for line in Path("/proc/self/maps").read_text().splitlines():
        parts = line.split()
        path = parts[5] if len(parts) > 5 else ""
        if "x" in parts[1] and (not path or path.startswith("[anon")):
            lo, hi = (int(v, 16) for v in parts[0].split("-"))
            name = folder / f"code_{lo:x}.bin"
            name.write_bytes(ctypes.string_at(lo, hi - lo))
            regions.append([lo, hi, str(name)])
    return regions


def indirect_jumps(code: list[tuple[int, str]]) -> list[tuple[int, str]]:
    """The indirect jumps (``jmp *...``: a jump table's) among disassembled instructions.

    The step kernel has none: LLVM made one of a chain of four or more tests of one value (the
    row products' pattern kinds, before ``banded.coded_row`` tested their bits), and the
    prediction of that jump, taken once a row, depended on where the code landed: the same
    stitched step took 1.2-1.6x as long from one compile to the next (docs/performance.md)."""
    return [(a, t) for a, t in code if re.match(r"(notrack )?jmpq? +\*", t)]


def jumps_child(case: str, folder: Path) -> None:
    """Compile ``case``'s step kernel (a few steps, one thread) and dump the JIT code."""
    from taichi_ocl import runtime
    from taichi_ocl.config import load_case
    from taichi_ocl.model import build_model
    from taichi_ocl.solvers.fast import make_solver
    from taichi_ocl.variants import with_values

    runtime.init(threads=1)
    c = with_values(load_case(case), {"run.solver.adaptive_threads": False,
                                      "run.solver.threads": 1}, label="jumps")
    m = build_model(c)
    s = make_solver(m, 16)
    s.bind(m)
    s.advance(16)
    (folder / "child.json").write_text(json.dumps({"regions": dump_code(folder)}))


def jumps(case: str) -> int:
    """Print the indirect jumps in the JIT code of a process that stepped ``case``; returns
    their count."""
    folder = Path(tempfile.mkdtemp(prefix="profile_step_"))
    env = dict(os.environ)
    subprocess.run([sys.executable, __file__, "--jumps-child", case, "--folder", str(folder)],
                   env=env, check=True)
    info = json.loads((folder / "child.json").read_text())
    found = indirect_jumps(instructions(folder, info["regions"]))
    print(f"{case}: {len(found)} indirect jump(s) in the JIT code"
          + "".join(f"\n  {a:#x}: {t}" for a, t in found))
    shutil.rmtree(folder, ignore_errors=True)
    return len(found)


def instructions(folder: Path, regions: list) -> list[tuple[int, str]]:
    """(address, instruction) of every dumped region, disassembled by objdump."""
    out = []
    for lo, _, name in regions:
        text = subprocess.run(["objdump", "-D", "-b", "binary", "-m", "i386:x86-64",
                               f"--adjust-vma={lo:#x}", name], capture_output=True, text=True,
                              check=True).stdout
        for line in text.splitlines():
            m = re.match(r"\s*([0-9a-f]+):\t[0-9a-f ]+\t(.*)", line)
            if m:
                out.append((int(m.group(1), 16), m.group(2).strip()))
    return out


def hot_regions(ips: collections.Counter, code: list[tuple[int, str]], min_share: float
                ) -> list[dict]:
    """The sampled addresses grouped into regions of hot code (``BLOCK``-byte blocks with at
    least ``min_share`` % of the samples, joined across at most ``JOIN`` cold blocks), each
    with its share of the samples, instructions, divisions and most written store targets."""
    total = sum(ips.values())
    blocks: collections.Counter = collections.Counter()
    for ip, n in ips.items():
        blocks[ip // BLOCK] += n
    hot = sorted(b for b, n in blocks.items() if 100.0 * n / total >= min_share / 10)
    spans: list[list[int]] = []
    for b in hot:
        if spans and b - spans[-1][1] <= JOIN + 1:
            spans[-1][1] = b
        else:
            spans.append([b, b])
    out = []
    for b0, b1 in spans:
        a0, a1 = b0 * BLOCK, (b1 + 1) * BLOCK
        share = 100.0 * sum(n for ip, n in ips.items() if a0 <= ip < a1) / total
        if share < min_share:
            continue
        body = [t for a, t in code if a0 <= a < a1]
        stores = collections.Counter(m.group(1) for t in body
                                     for m in [re.match(r"vmovsd %xmm\d+,(0x[0-9a-f]+)\(", t)] if m)
        out.append({"from": a0, "to": a1, "share": share, "instructions": len(body),
                    "divisions": sum("div" in t for t in body),
                    "stores": [f"{k}x{v}" for k, v in stores.most_common(3)]})
    return out


def profile(case: str, threads: int, seconds: float, min_share: float) -> None:
    folder = Path(tempfile.mkdtemp(prefix="profile_step_"))
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    proc = subprocess.Popen([sys.executable, __file__, "--child", case, "--threads", str(threads),
                             "--seconds", str(seconds), "--folder", str(folder)], env=env)
    while not (folder / "pid").exists():
        if proc.poll() is not None:
            raise SystemExit(f"{case}: the stepping process ended with {proc.returncode}")
        time.sleep(0.2)
    time.sleep(1.5)
    data = folder / "perf.data"
    subprocess.run(["perf", "record", "-q", "-e", "cpu-clock", "-F", "4000", "-p",
                    (folder / "pid").read_text(), "-o", str(data), "--", "sleep",
                    str(max(seconds - 3.0, 1.0))], check=True, capture_output=True)
    if proc.wait() != 0:
        raise SystemExit(f"{case}: the stepping process ended with {proc.returncode}")
    info = json.loads((folder / "child.json").read_text())
    script = subprocess.run(["perf", "script", "-i", str(data), "-F", "ip"],
                            capture_output=True, text=True, check=True).stdout
    ips = collections.Counter(int(v, 16) for v in script.split())
    code = instructions(folder, info["regions"])
    us = info["us_per_step"]
    print(f"{case}: {info['rows']} rows, {us:.1f} µs a step ({threads} thread(s), "
          f"{info['steps']} steps), {sum(ips.values())} samples")
    print(f"{'region':>29} {'share':>6} {'µs/step':>8} {'insns':>6} {'div':>4}  stores")
    for r in hot_regions(ips, code, min_share):
        print(f"{r['from']:#x}-{r['to'] & 0xffffff:06x} {r['share']:5.1f}% "
              f"{us * r['share'] / 100:8.1f} {r['instructions']:6d} {r['divisions']:4d}  "
              + ", ".join(r["stores"]))
    shutil.rmtree(folder, ignore_errors=True)


WAIT_NAMES = (("thread 0", ("forward", "backward", "update")),
              ("thread 1", ("start", "interfaces", "solution")))  #: what each wait is for


def poll_seconds(polls: int = 5_000_000) -> float:
    """Seconds one poll of a split step's wait takes (an atomic read of a word no other thread
    writes, tested before the next: ``Stepping._wait``'s loop), timed in a kernel of its own."""
    import taichi as ti

    word = ti.field(ti.i32, shape=2)  # [0] the word, [1] the polls (this module's annotations
    # are strings, which a kernel's arguments may not be)

    @ti.kernel
    def spin():
        for _ in range(1):  # (serial) the wait's loop: each poll's test waits for its result
            k = 0
            while k < word[1]:
                if ti.atomic_add(word[0], 0) > 0:
                    break
                k += 1

    word[1] = 10
    spin()
    word[1] = polls
    t0 = time.perf_counter()
    spin()
    return (time.perf_counter() - t0) / polls


def waits(cases: list[str], seconds: float, block: int = 200) -> dict:
    """Each case stepped on two threads in blocks of ``block`` steps, the cases in turn, about
    ``seconds`` each: medians over the blocks of µs a step and of the µs a step each thread
    waited at each of its waits (``WAIT_NAMES``). Prints a line per case; returns the figures."""
    import statistics

    import taichi as ti

    from taichi_ocl import runtime
    from taichi_ocl.config import load_case
    from taichi_ocl.model import build_model
    from taichi_ocl.solvers.fast import make_solver
    from taichi_ocl.system import initial_state
    from taichi_ocl.variants import with_values

    runtime.init(threads=2)
    per_poll = poll_seconds()
    solvers = []
    for case in cases:
        c = with_values(load_case(case), {"run.solver.adaptive_threads": False,
                                          "run.solver.threads": 2}, label="waits")
        m = build_model(c)
        s = make_solver(m, block, count_waits=True)
        s.advance(min(block, m.n_steps - 1))
        solvers.append((case, m, s))
    blocks: dict[str, list] = {case: [] for case in cases}
    t_end = time.perf_counter() + seconds * len(cases)
    while time.perf_counter() < t_end or min(len(v) for v in blocks.values()) < 5:
        for case, m, s in solvers:
            if s.step_index + block > m.n_steps:
                s.bind(m)
                s.load_state(initial_state(m))
                s.advance(min(block, m.n_steps - 1))
            before = s.waits()
            t0 = time.perf_counter()
            s.advance(block)
            ti.sync()
            us = (time.perf_counter() - t0) / block * 1e6
            blocks[case].append([us, *((s.waits() - before).ravel() / block * per_poll * 1e6)])
    out = {"poll_ns": per_poll * 1e9, "block_steps": block, "cases": {}}
    print(f"one poll {per_poll * 1e9:.1f} ns; medians over blocks of {block} steps, µs a step")
    for case, rows in blocks.items():
        med = [statistics.median(col) for col in zip(*rows, strict=True)]
        waited = {who: dict(zip(names, med[1 + 3 * t: 4 + 3 * t], strict=True))
                  for t, (who, names) in enumerate(WAIT_NAMES)}
        out["cases"][case] = {"us_per_step": med[0], "blocks": len(rows), "waited_us": waited}
        print(f"{Path(case).name}: {med[0]:.1f} µs a step ({len(rows)} blocks); waited: "
              + "; ".join(f"{who} " + ", ".join(f"{k} {v:.1f}" for k, v in w.items())
                          for who, w in waited.items()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cases", nargs="*", default=["en50318_2018_275.toml",
                                                  "en50318_2018_stitched_275.toml"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=7.0, help="stepping time of each case")
    ap.add_argument("--min-share", type=float, default=0.4,
                    help="regions with less of the samples (%%) are left out")
    ap.add_argument("--jumps", action="store_true",
                    help="only count the indirect jumps in each case's JIT code (none expected)")
    ap.add_argument("--waits", action="store_true",
                    help="how long each thread of a two-thread step waits for the other, where "
                         "(no perf needed)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--jumps-child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--folder", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.cases[0], args.seconds, args.threads, Path(args.folder))
        return
    if args.jumps_child:
        jumps_child(args.cases[0], Path(args.folder))
        return
    if args.waits:
        waits(args.cases, args.seconds)
        return
    missing = [t for t in ("perf", "objdump") if shutil.which(t) is None]
    if missing:
        raise SystemExit(f"profile_step needs {' and '.join(missing)} (perf: linux-tools; "
                         "objdump: binutils)")
    if args.jumps:
        raise SystemExit(1 if sum(jumps(case) for case in args.cases) else 0)
    for case in args.cases:
        profile(case, args.threads, args.seconds + 3.0, args.min_share)


if __name__ == "__main__":
    main()
