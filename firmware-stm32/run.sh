#!/usr/bin/env bash
# Builds the STM32F405RG firmware twice (the chip's image, and the image with the
# in-image plant for QEMU), runs the second on QEMU's netduinoplus2 (an STM32F405RG) and
# prints its metric, target and check lines and the images' sizes. Exit status 0 only
# when both built and every check passed. docs/firmware-stm32.md says what QEMU emulates.
#
# firmware/toolchain.sh finds or installs what builds for thumbv7em-none-eabihf and QEMU.
#
#   firmware-stm32/run.sh            # build both, run the QEMU image
#   BUILD_ONLY=1 firmware-stm32/run.sh   # build both, run nothing
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here"

[ "${BUILD_ONLY:-0}" = 1 ] && need_qemu=0
who=firmware-stm32
. "$here/../firmware/toolchain.sh"

build() {
    target_cargo build --release --target "$target" "$@"
}

sizes() {
    # text = flash (code and read-only data, the vector table included); data + bss = RAM.
    python3 - "$1" "$2" <<'PY'
import struct, sys
path, name = sys.argv[1], sys.argv[2]
b = open(path, 'rb').read()
shoff, = struct.unpack_from('<I', b, 0x20)
shentsize, shnum, shstrndx = struct.unpack_from('<HHH', b, 0x2E)
secs = [struct.unpack_from('<IIIIIIIIII', b, shoff + i * shentsize) for i in range(shnum)]
strtab = secs[shstrndx]
def nm(off):
    s = strtab[4] + off
    return b[s:b.index(b'\0', s)].decode()
flash = ram = 0
for s in secs:
    n, typ, flags, size = nm(s[0]), s[1], s[2], s[5]
    if not flags & 2:            # SHF_ALLOC
        continue
    if n in ('.vector_table', '.text', '.rodata', '.data'):
        flash += size
    if n in ('.data', '.bss', '.uninit'):
        ram += size
print(f"metric {name}_flash {flash} bytes")
print(f"metric {name}_static_ram {ram} bytes")
PY
}

out="$(mktemp)"
bin="target/$target/release/dttm-firmware-stm32"
# The chip's image (no plant, no semihosting): what CI builds for the chip.
build
cp "$bin" "target/dttm-firmware-stm32-chip.elf"
echo "check chip_image_builds ok" | tee -a "$out"
sizes "target/dttm-firmware-stm32-chip.elf" chip_image | tee -a "$out"
# The QEMU image: the same application over the in-image plant.
build --features qemu-plant
cp "$bin" "target/dttm-firmware-stm32-qemu.elf"
sizes "target/dttm-firmware-stm32-qemu.elf" qemu_image | tee -a "$out"

if [ "${BUILD_ONLY:-0}" = 1 ]; then
    echo "firmware-stm32: built (BUILD_ONLY=1: not run)"
    exit 0
fi

set +e
# Semihosting output arrives on the emulator's standard error. With -icount shift=0
# one instruction takes one nanosecond of emulated time; sleep=off lets emulated time
# jump over the idle loop's WFI instead of waiting for it in real time.
timeout 300 qemu-system-arm -machine netduinoplus2 -nographic \
    -semihosting-config enable=on,target=native -icount shift=0,sleep=off \
    -kernel "target/dttm-firmware-stm32-qemu.elf" 2>&1 | tee -a "$out"
status=${PIPESTATUS[0]}
set -e
finish_run "$status" "$out"
