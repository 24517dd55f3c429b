#!/usr/bin/env python3
"""Counts the instructions of each call of the probe's `sample` (run.sh builds the image):
runs it on QEMU one instruction per translation block with the instructions of `sample`
and of the table's lookup functions it calls logged, and prints one `metric` line per
kind of sample (src/main.rs: eight calls of each, in order).

Usage: count.py IMAGE. Uses firmware/elf.py (the symbols) and firmware/profile.py (the
traced run)."""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
import elf  # noqa: E402
import profile  # noqa: E402  (firmware/profile.py, not the standard library's)

KINDS = ["brake_falling_in_outer_well", "brake_in_center_well", "settle_still_no_brake"]
CALLS_PER_KIND = 8


def main(image):
    data = open(image, "rb").read()
    ranges, entry = [], None
    for name, value, size, info, _ in elf.symbols(data, elf.sections(data, image)):
        # STT_FUNC: `sample` (not mangled) and ForceTable's methods (mangled with v0).
        if info & 0xF == 2 and (name == "sample" or "10ForceTable" in name):
            start = value & ~1
            ranges.append(f"{start:#x}..{start + size - 1:#x}")
            if name == "sample":
                entry = start
    if entry is None:
        sys.exit("law-floor: no function `sample` in the image")
    status, pcs = profile.executed(image, ",".join(ranges))
    if status != 0:
        sys.exit(f"law-floor: the probe failed (QEMU exit status {status}): a sample did "
                 "not take the path it is counted for")
    calls = []
    for pc in pcs:
        if pc == entry:
            calls.append(0)
        if calls:
            calls[-1] += 1
    if len(calls) != len(KINDS) * CALLS_PER_KIND:
        sys.exit(f"law-floor: {len(calls)} calls of `sample` traced, "
                 f"{len(KINDS) * CALLS_PER_KIND} expected")
    for i, kind in enumerate(KINDS):
        n = calls[CALLS_PER_KIND * i:CALLS_PER_KIND * (i + 1)]
        print(f"metric law_floor_{kind} {sum(n) / len(n):.1f} instr (min {min(n)}, max {max(n)})")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
