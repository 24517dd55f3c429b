#!/usr/bin/env bash
# The control law's floor (docs/firmware.md): builds this probe for the Cortex-M4F, runs
# it on QEMU's mps2-an386 one instruction per translation block with the executed blocks
# of `sample` and the force lookup logged, and prints the instructions of each kind of
# sample (src/main.rs says what it is and what it leaves out).
#
#   firmware/probes/law-floor/run.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here"
who=law-floor
. "$here/../../toolchain.sh"
target_cargo build --release --target "$target" -q
image="target/$target/release/dttm-law-floor"
# The address ranges of `sample` and of the table's lookup functions it calls, and the
# entry of `sample`, from the image's symbol table.
read -r ranges entry < <(python3 - "$image" <<'PY'
import struct, sys
b = open(sys.argv[1], "rb").read()
shoff, = struct.unpack_from("<I", b, 0x20)
shentsize, shnum = struct.unpack_from("<HH", b, 0x2E)
secs = [struct.unpack_from("<IIIIIIIIII", b, shoff + i * shentsize) for i in range(shnum)]
ranges, entry = [], None
for s in secs:
    if s[1] != 2:  # SHT_SYMTAB
        continue
    strtab = secs[s[6]]
    for off in range(s[4], s[4] + s[5], 16):
        name_off, value, size, info = struct.unpack_from("<IIIB", b, off)
        if info & 0xF != 2:  # STT_FUNC
            continue
        start = strtab[4] + name_off
        name = b[start:b.index(b"\0", start)].decode()
        if name == "sample" or "10ForceTable" in name:
            a = value & ~1
            ranges.append(f"{a:#x}..{a + size - 1:#x}")
            if name == "sample":
                entry = a
if entry is None:
    sys.exit("law-floor: no function `sample` in the image")
print(",".join(ranges), hex(entry))
PY
)
log=$(mktemp)
trap 'rm -f "$log"' EXIT
timeout 120 qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic \
    -semihosting-config enable=on,target=native -icount shift=0 -singlestep \
    -d exec,nochain -dfilter "$ranges" -D "$log" -kernel "$image" </dev/null ||
    { echo "law-floor: the probe failed: a sample did not take the path it is counted for" >&2; exit 1; }
python3 - "$log" "$entry" <<'PY'
import sys
log, entry = sys.argv[1], int(sys.argv[2], 16)
calls, cur = [], None
for line in open(log):
    if not line.startswith("Trace"):
        continue
    pc = int(line.split("/")[1], 16)
    if pc == entry:
        cur = []
        calls.append(cur)
    if cur is not None:
        cur.append(pc)
if len(calls) != 24:
    sys.exit(f"law-floor: {len(calls)} calls of `sample` traced, 24 expected")
for i, name in enumerate(["brake_falling_in_outer_well", "brake_in_center_well", "settle_still_no_brake"]):
    n = [len(c) for c in calls[8 * i:8 * i + 8]]
    print(f"metric law_floor_{name} {sum(n) / len(n):.1f} instr (min {min(n)}, max {max(n)})")
PY
