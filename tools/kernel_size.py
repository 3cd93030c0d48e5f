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
    python tools/kernel_size.py --front-end                    # the front end's share instead

With ``--front-end`` it measures the other cost every process pays: Taichi's Python front end,
which rebuilds the step kernel's IR from its syntax tree even when the offline cache holds the
kernel. It counts the tree nodes the front end visits, by the function they belong to (and how
often each function is inlined), and times the front end (the best of three rebuilds in one
process, the kernel loaded or compiled once first).

Prints one line per variant; writes nothing else (the IR goes to a temporary folder).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

#: the step's parts that ``--each`` stubs, with the parameters and result of each (``_epilogue``
#: is left out: without it the step count never moves and the chunk would not end)
PARTS = {"_prologue": ("lane: ti.i32, locate: ti.i32", None), "_middle": ("lane: ti.i32", None),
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


FRONT_CHILD = r'''
import json, sys, time
sys.path.insert(0, ".")
from taichi_ocl import runtime
runtime.init(threads=1)
sys.path.insert(0, sys.argv[2])
import kernel_size
from taichi_ocl.config import BUNDLED, load_case
from taichi_ocl.model import build_model
from taichi_ocl.solvers.fast import make_solver
with kernel_size.materialised() as (seen, materialize):
    make_solver(build_model(load_case(BUNDLED / sys.argv[1])), 8).advance(1)
kernel, key, args, features = seen["_advance"]
best = min(kernel_size.rebuild(materialize, kernel, key, args, features) for _ in range(3))
nodes, inlined = kernel_size.front_end_tally(materialize, kernel, key, args, features)
print(json.dumps({"seconds": best, "nodes": nodes, "inlined": inlined}))
'''


@contextlib.contextmanager
def materialised():
    """Within: every kernel Taichi materialises, by name, with what a rebuild needs
    (``(kernel, key, args, features)``); yields (that dict, Taichi's own ``materialize``)."""
    from taichi.lang import kernel_impl

    seen: dict = {}
    materialize = kernel_impl.Kernel.materialize

    def keep(self, key=None, args=None, arg_features=None):
        seen.setdefault(self.func.__name__, (self, key, args, arg_features))
        return materialize(self, key, args, arg_features)

    kernel_impl.Kernel.materialize = keep
    try:
        yield seen, materialize
    finally:
        kernel_impl.Kernel.materialize = materialize


def rebuild(materialize, kernel, key, args, features) -> float:
    """CPU seconds of the front end building a materialised kernel's IR again."""
    import time

    del kernel.compiled_kernels[key]
    t = time.process_time()
    materialize(kernel, key, args, features)
    return time.process_time() - t


def front_end_tally(materialize, kernel, key, args, features) -> tuple[dict, dict]:
    """Rebuild a materialised kernel's IR counting the syntax-tree nodes the front end visits,
    by the function they are in (``qualname``), and how often each function is inlined."""
    import ast
    import collections

    from taichi.lang.ast import ast_transformer_utils

    builder = ast_transformer_utils.Builder
    build = builder.__call__
    nodes, inlined = collections.Counter(), collections.Counter()

    def counted(self, ctx, node):
        name = ctx.func.func.__qualname__
        nodes[name] += 1
        inlined[name] += isinstance(node, ast.FunctionDef)
        return build(self, ctx, node)

    builder.__call__ = counted
    try:
        del kernel.compiled_kernels[key]
        materialize(kernel, key, args, features)
    finally:
        builder.__call__ = build
    return dict(nodes), dict(inlined)


def front_end(case: str) -> dict:
    """The step kernel's front end for ``case``: its seconds and nodes (``FRONT_CHILD``)."""
    tools = str(Path(__file__).resolve().parent)
    run = subprocess.run([sys.executable, "-c", FRONT_CHILD, case, tools],
                         cwd=Path(__file__).resolve().parent.parent, capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"the front end of {case} failed:\n{run.stderr[-2000:]}")
    return json.loads(run.stdout.strip().splitlines()[-1])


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
    ap.add_argument("--front-end", action="store_true",
                    help="the front end instead: its syntax-tree nodes by function (42 600 for "
                         "the EN 50318 case before 2026-12-23's row products, 34 500 after) "
                         "and its time")
    args = ap.parse_args()
    if args.front_end:
        got = front_end(args.case)
        nodes, inlined = got["nodes"], got["inlined"]
        total = sum(nodes.values())
        print(f"{args.case}: the step kernel's front end: {total} syntax-tree nodes, "
              f"{got['seconds']:.2f} s (CPU, best of 3)")
        for name, n in sorted(nodes.items(), key=lambda kv: -kv[1])[:15]:
            print(f"  {n:6d} {n / total:6.1%}  inlined {inlined.get(name, 0):4d}x  {name}")
        return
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
