"""What a kernel costs to load from Taichi's offline cache, by how its loops are written.

Taichi's offline cache holds a kernel as LLVM IR, and every process that loads it runs LLVM's
code generation on it again, so a kernel's load time follows the size of its code. A loop per
field (the way ``FieldTransfer`` copied fields before) is a loop LLVM vectorises and unrolls;
one loop with every copy in its body, each behind a test of its field's length, is a fraction
of that code. Each variant copies 40 fields of about 5 000 values from one array; it runs in a
fresh process three times with an empty cache of its own (the first compiles, the others load),
and the first call's time and the cached kernel's size are reported.

    python benchmarks/bench_copies.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import sys, time
import numpy as np, taichi as ti
ti.init(arch=ti.cpu, default_fp=ti.f64, log_level=ti.WARN, offline_cache=True,
        advanced_optimization=False, fast_math=False)
variant, NF, N = sys.argv[1], 40, 5000
same = variant.startswith("same")
fields = [ti.field(ti.f64, N if same else N + k) for k in range(NF)]
a = np.arange(NF * (N + NF), dtype=np.float64)


@ti.kernel
def per_field(a: ti.types.ndarray(dtype=ti.f64, ndim=1)):
    for _ in range(1):
        for k in ti.static(range(NF)):
            for i in range(fields[k].shape[0]):
                fields[k][i] = a[k * (N + NF) + i]


@ti.kernel
def one_loop(a: ti.types.ndarray(dtype=ti.f64, ndim=1)):
    for _ in range(1):
        for i in range(N + NF):
            for k in ti.static(range(NF)):
                if i < ti.static(fields[k].shape[0]):
                    fields[k][i] = a[k * (N + NF) + i]


t = time.perf_counter()
(per_field if variant.endswith("per_field") else one_loop)(a)
print(time.perf_counter() - t)
assert fields[3][7] == 3 * (N + NF) + 7
"""

VARIANTS = {"same_per_field": "40 fields of 5 000 values, a loop per field",
            "same_one_loop": "40 fields of 5 000 values, one loop with the 40 copies in its body",
            "mixed_per_field": "40 fields of 5 000-5 039 values, a loop per field",
            "mixed_one_loop": "40 fields of 5 000-5 039 values, one loop, each copy behind "
                              "a test of its field's length"}


def main() -> int:
    for variant, what in VARIANTS.items():
        with tempfile.TemporaryDirectory() as cache:  # (Taichi reads a kernel's source file)
            script = Path(cache) / "child.py"
            script.write_text(CHILD)
            env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(Path(cache) / "ticache"))
            times = [float(subprocess.run([sys.executable, str(script), variant], env=env,
                                          check=True, capture_output=True,
                                          text=True).stdout.split()[-1]) for _ in range(3)]
            size = sum(p.stat().st_size for p in (Path(cache) / "ticache").glob("*.tic"))
        print(f"{what}: compiled {times[0]:.2f} s, loaded {times[1]:.2f} / {times[2]:.2f} s, "
              f"{size / 1e3:.0f} kB cached")
    return 0


if __name__ == "__main__":
    sys.exit(main())
