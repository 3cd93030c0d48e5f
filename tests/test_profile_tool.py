"""tools/profile_step.py: the grouping of a profile's samples into regions of hot code (the
sampling itself needs perf, run by hand: docs/performance.md)."""

import collections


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
