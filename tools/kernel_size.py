"""How large the step kernel is, in LLVM instructions, and which of its parts make it so.

Every process pays LLVM's code generation for the step kernel again (Taichi's offline cache holds
LLVM IR, docs/performance.md), about 45 µs per instruction on the 2-core EPYC VM, and the front
end's time grows with the kernel's code too. This compiles the step kernel of a bundled case in
a fresh process with an empty cache of its own, has Taichi print its optimised LLVM IR, and
counts the instructions (and the share LLVM's loop unrolling added). With ``--each`` it does
the same with each named part of the step replaced by an empty function: the instructions that
disappear are that part's (the stubbed kernel computes nonsense; only its size is read).

    python tools/kernel_size.py [en50318_250.toml]            # the kernel as it is
    python tools/kernel_size.py --each                         # and without each part in turn
    python tools/kernel_size.py --stub _constraints,_columns   # without these parts

Prints one line per variant; writes nothing else (the IR goes to a temporary folder).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

#: the step's parts that ``--each`` stubs, with the parameters and result of each (``_epilogue``
#: is left out: without it the step count never moves and the chunk would not end)
PARTS = {"_prologue": ("lane: ti.i32", None), "_middle": ("lane: ti.i32", None),
         "_forward_half": ("lane: ti.i32, half: ti.i32", None),
         "_backward_both": ("lane: ti.i32", None),
         "_backward_half": ("lane: ti.i32, half: ti.i32", None),
         "_update_half": ("lane: ti.i32, half: ti.i32", None),
         "_columns": ("lane: ti.i32, ahead: ti.i32", None),
         "_constraints": ("lane: ti.i32", "ti.i32"),
         "_record": ("lane: ti.i32, sample: ti.i32, it: ti.i32", None)}

CHILD = r'''
import sys
sys.path.insert(0, ".")
from taichi_ocl import runtime
runtime.init(threads=1)
from taichi_ocl.solvers.fast.solver import TaichiSolver
import stubs  # (a module of files: Taichi reads a function's source)
for name in stubs.NAMES:
    setattr(TaichiSolver, name, getattr(stubs, name))
from taichi_ocl.config import BUNDLED, load_case
from taichi_ocl.model import build_model
from taichi_ocl.solvers.fast import make_solver
model = build_model(load_case(BUNDLED / sys.argv[1]))
make_solver(model, 8).advance(1)
'''


def stub_module(names: list[str]) -> str:
    """Source of a module with an empty ``ti.func`` for each named part."""
    out = ["import taichi as ti", f"NAMES = {names!r}"]
    for n in names:
        params, result = PARTS[n]
        ret = f" -> {result}" if result else ""
        out += ["", "", "@ti.func", f"def {n}(self, {params}){ret}:",
                "    return 0" if result else "    pass"]
    return "\n".join(out) + "\n"


BLOCK = re.compile(r"^([A-Za-z_.$0-9-]+):")
UNROLLED = re.compile(r"\.(\d+|prol\w*|epil\w*)(\.|$)")


def count(ir: Path) -> tuple[int, int]:
    """(instructions, instructions in blocks LLVM's unroller copied) of an .ll file."""
    total = unrolled = 0
    copied = False
    for line in ir.read_text().splitlines():
        m = BLOCK.match(line)
        if m:
            copied = bool(UNROLLED.search(m.group(1)))
        elif line.startswith("  ") and not line.lstrip().startswith(";"):
            total += 1
            unrolled += copied
    return total, unrolled


def measure(case: str, stubs: list[str]) -> tuple[int, int]:
    """Instructions of the largest kernel compiled for ``case`` with ``stubs`` emptied."""
    with tempfile.TemporaryDirectory(prefix="kernel_size_") as tmp:
        env = dict(os.environ, TI_PRINT_KERNEL_LLVM_IR_OPTIMIZED="1",
                   TI_OFFLINE_CACHE_FILE_PATH=str(Path(tmp) / "cache"))
        (Path(tmp) / "stubs.py").write_text(stub_module(stubs))
        run = subprocess.run([sys.executable, "-c", CHILD, case], cwd=tmp, env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if run.returncode != 0:
            sys.exit(f"compiling {case} without {stubs or 'nothing'} failed:\n{run.stderr[-2000:]}")
        files = sorted(Path(tmp).glob("*.ll"), key=lambda p: p.stat().st_size)
        return count(files[-1])


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0] + " Each variant compiles in a fresh process: "
        "10-20 s each; --each compiles ten. For the EN 50318 case the kernel had 27 200 "
        "instructions on 2026-12-23 before it was made smaller, 21 900 after; every 1 000 are "
        "about 45 ms of every run's start (docs/performance.md).")
    ap.add_argument("case", nargs="?", default="en50318_250.toml",
                    help="a bundled run file (default: en50318_250.toml)")
    ap.add_argument("--each", action="store_true",
                    help="also compile without each part of the step in turn, and print what "
                         "each part adds")
    ap.add_argument("--stub", default="", help="comma-separated parts to empty: " + ", ".join(PARTS))
    args = ap.parse_args()
    stubs = [s for s in args.stub.split(",") if s]
    unknown = [s for s in stubs if s not in PARTS]
    if unknown:
        ap.error(f"--stub: {', '.join(unknown)} not a part of the step (one of {', '.join(PARTS)})")
    total, unrolled = measure(args.case, stubs)
    label = "the step kernel" + (f" without {', '.join(stubs)}" if stubs else "")
    print(f"{args.case}: {label}: {total} LLVM instructions ({unrolled} in loops LLVM unrolled)",
          flush=True)
    if args.each:
        for part in PARTS:
            if part not in stubs:
                n, _ = measure(args.case, [*stubs, part])
                print(f"  without {part:15s} {n:7d}  ({total - n:+d} are its)", flush=True)


if __name__ == "__main__":
    main()
