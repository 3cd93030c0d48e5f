"""tools/profile_step.py: the grouping of a profile's samples into regions of hot code (the
sampling itself needs perf, run by hand: docs/performance.md), and the JIT code's indirect
jumps (none in the step kernels)."""

import collections
import platform
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest


def test_samples_group_into_the_regions_of_hot_code(tool):
    tool = tool("profile_step")
    base = 0x7F0000000000
    b = tool.BLOCK
    ips = collections.Counter()
    ips.update({base + 10: 500, base + b + 20: 300})  # two adjacent blocks: one region
    ips.update({base + (2 + tool.JOIN) * b + 5: 100})  # a cold gap of JOIN blocks: joined
    ips.update({base + 40 * b: 90})  # far away: a region of its own
    ips.update({base + 80 * b: 10})  # 1 % of the samples: left out at min_share 2
    code = [(base + 8, "vdivsd %xmm8,%xmm0,%xmm0"),
            (base + 12, "vmovsd %xmm0,0x647d50(%rbx,%rdx,8)"),
            (base + b + 4, "vmovsd %xmm1,0x647d50(%rdi,%rdx,8)"),
            (base + 40 * b + 2, "vmulsd %xmm1,%xmm2,%xmm3")]
    regions = tool.hot_regions(ips, code, min_share=2.0)
    assert [(r["from"] - base, r["to"] - base) for r in regions] == [(0, (3 + tool.JOIN) * b),
                                                                    (40 * b, 41 * b)]
    assert [round(r["share"], 6) for r in regions] == [90.0, 9.0]
    first = regions[0]
    assert (first["instructions"], first["divisions"], first["stores"]) == (3, 1, ["0x647d50x2"])
    assert regions[1]["stores"] == [] and regions[1]["instructions"] == 1


def test_indirect_jumps_are_the_jump_tables_ones(tool):
    """``indirect_jumps``: a jump through a table (``jmp *``), not a direct jump or a call."""
    tool = tool("profile_step")
    code = [(1, "jmp    *(%rax,%rcx,8)"), (2, "jmp    0x7fadfc672f10"), (3, "call   *%rax"),
            (4, "notrack jmp *%rdx"), (5, "jne    0x7fadfc672ca0"), (6, "jmpq   *0x8(%rax)")]
    assert [a for a, _ in tool.indirect_jumps(code)] == [1, 4, 6]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("objdump") is None or platform.machine() != "x86_64"
                    or not sys.platform.startswith("linux"),
                    reason="reads the JIT code with objdump (x86-64 Linux)")
def test_the_step_kernels_have_no_jump_table():
    """The step kernels of the 2018 cases, without and with stitch wire, have no indirect jump:
    a chain of tests of the row products' pattern kinds became one (a jump a row), and the
    stitched step took 1.2-1.6x as long from one compile to the next (``banded.coded_row``)."""
    root = Path(__file__).parent.parent
    out = subprocess.run([sys.executable, str(root / "tools" / "profile_step.py"), "--jumps",
                          "en50318_2018_275.toml", "en50318_2018_stitched_275.toml"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.count(": 0 indirect jump(s)") == 2, out.stdout


@pytest.mark.slow
def test_the_waits_of_a_split_step_are_counted_per_thread():
    """``--waits``: a case stepped on two threads with its waits counted; one line per case with
    its µs a step and what each thread waited for, in µs a step (a thread of a split step waits
    three times a step)."""
    root = Path(__file__).parent.parent
    out = subprocess.run([sys.executable, str(root / "tools" / "profile_step.py"), "--waits",
                          "--seconds", "0", "en50318_250.toml"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    line = next(t for t in out.stdout.splitlines() if t.startswith("en50318_250.toml:"))
    assert "µs a step (" in line and "blocks); waited: thread 0 forward " in line, line
    assert "; thread 1 start " in line and ", interfaces " in line and ", solution " in line
    assert re.search(r"one poll \d+\.\d ns", out.stdout), out.stdout
