#!/usr/bin/env python3
"""Where a function's instructions go on the Cortex-M4F image, line by line.

Usage: firmware/profile.py [IMAGE] FUNCTION [FUNCTION...] [--top N]

Runs the image (built by firmware/run.sh) on QEMU one instruction per translation block
(-singlestep) with every executed block logged (-d exec) inside the named functions'
address ranges (their symbols, matched by a part of the demangled name, e.g. isr_step
brake_force), then counts the instructions per source line: the innermost inlined
frame inside dttm-core (core/src/...), else the innermost one. Prints, per function,
its calls and instructions per call, and the lines that take the most, per call of the
first function. The image's own measuring loops run the functions too (the replays of
the worst step): the shares are those of every call, not of the sequence alone.

Needs qemu-system-arm and LLVM's llvm-nm and llvm-symbolizer (Debian: llvm-16; this
script looks for llvm-nm-16 and llvm-nm). Standard library only otherwise."""
import collections
import json
import os
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_IMAGE = os.path.join(HERE, "target/thumbv7em-none-eabihf/release/dttm-firmware")


def tool(name):
    for n in (f"{name}-16", name):
        if shutil.which(n):
            return n
    sys.exit(f"profile.py: {name} not found (apt-get install llvm-16)")


def symbols(image, parts):
    """(name, start, end) of each function whose demangled name contains a part."""
    out = subprocess.run([tool("llvm-nm"), "-S", "-C", image], capture_output=True,
                         text=True, check=True).stdout
    found = []
    for part in parts:
        hits = []
        for line in out.splitlines():
            f = line.split(None, 3)
            if len(f) == 4 and f[2] in "tT" and part in f[3]:
                start, size = int(f[0], 16), int(f[1], 16)
                hits.append((f[3], start & ~1, (start & ~1) + size))
        if not hits:
            sys.exit(f"profile.py: no function named like `{part}` in {image}")
        found.extend(hits)
    return found


def executed(image, ranges):
    """Runs the image on QEMU one instruction per translation block and returns its exit
    status and the address of every instruction it executed inside `ranges` (QEMU's
    -dfilter syntax, e.g. 0x400..0x4ff,0x800..0x8ff), in order."""
    with tempfile.TemporaryDirectory() as d:
        log = os.path.join(d, "exec.log")
        run = subprocess.run(
            ["qemu-system-arm", "-cpu", "cortex-m4", "-machine", "mps2-an386",
             "-nographic", "-semihosting-config", "enable=on,target=native",
             "-icount", "shift=0", "-singlestep", "-d", "exec,nochain",
             "-dfilter", ranges, "-D", log, "-kernel", image],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=600)
        pcs = []
        with open(log) as f:
            for line in f:
                # Trace 0: 0x... [00800400/00004670/00000010/ff020201] symbol
                if line.startswith("Trace"):
                    try:
                        pcs.append(int(line.split("/")[1], 16))
                    except (IndexError, ValueError):
                        pass
    return run.returncode, pcs


def trace(image, funcs):
    """Executions per instruction address inside the functions."""
    ranges = ",".join(f"{hex(a)}..{hex(b - 1)}" for _, a, b in funcs)
    _, pcs = executed(image, ranges)
    return collections.Counter(pcs)


def lines_of(image, pcs):
    """The source line of each address (innermost frame in core/src, else innermost)."""
    out = subprocess.run(
        [tool("llvm-symbolizer"), "--obj=" + image, "-C", "-f", "-i",
         "--output-style=JSON"],
        input="\n".join(hex(p) for p in pcs) + "\n", capture_output=True, text=True,
        check=True).stdout.strip().splitlines()
    where = {}
    for pc, js in zip(pcs, out):
        frames = json.loads(js).get("Symbol", [])
        pick = next((f for f in frames if "/core/src/" in f.get("FileName", "")), None)
        pick = pick or (frames[0] if frames else {"FileName": "?", "Line": 0})
        name = pick["FileName"]
        name = name.split("/core/src/", 1)[1] if "/core/src/" in name else os.path.basename(name)
        where[pc] = (name, pick.get("Line", 0))
    return where


def main(argv):
    top = 30
    if "--top" in argv:
        i = argv.index("--top")
        top = int(argv[i + 1])
        del argv[i:i + 2]
    image = DEFAULT_IMAGE
    if argv and os.path.isfile(argv[0]):
        image = argv.pop(0)
    if not argv:
        sys.exit(__doc__)
    funcs = symbols(image, argv)
    counts = trace(image, funcs)
    where = lines_of(image, sorted(counts))
    first_calls = 0
    for name, a, b in funcs:
        calls = counts.get(a, 0)
        instr = sum(c for pc, c in counts.items() if a <= pc < b)
        per = instr / calls if calls else 0.0
        print(f"{name}: {calls} calls, {per:.1f} instructions per call")
        if not first_calls:
            first_calls = calls
    by_line = collections.Counter()
    for pc, c in counts.items():
        by_line[where[pc]] += c
    src_root = os.path.join(HERE, "..", "core", "src")
    print(f"\nper call of the first function ({first_calls} calls), by source line:")
    for (f, n), c in by_line.most_common(top):
        text = ""
        path = os.path.join(src_root, f)
        if n and os.path.isfile(path):
            with open(path) as fh:
                src = fh.read().splitlines()
            text = src[n - 1].strip()[:80] if n <= len(src) else ""
        print(f"{c / max(first_calls, 1):6.1f}  {f}:{n}  {text}")


if __name__ == "__main__":
    main(sys.argv[1:])
