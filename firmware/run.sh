#!/usr/bin/env bash
# Builds the Cortex-M4F image and runs it on QEMU's mps2-an386, printing its metric and
# check lines and the image's sizes. Exit status 0 only when every check passed.
#
# toolchain.sh finds or installs what builds for thumbv7em-none-eabihf (the rustup
# target, or Debian's rustc-web building `core` from source) and QEMU.
#
#   firmware/run.sh              # libm backend (default)
#   FEATURES=micromath firmware/run.sh
#   FEATURES=defmt firmware/run.sh   # or DEFMT=1: the defmt mode
#
# The defmt mode builds the image (in the same target directory: its dependencies and
# `core` are shared, the image is relinked) with defmt and defmt-semihosting:
# it logs its controller events with defmt::info! and prints all its lines as defmt
# frames, which defmt-print (installed into target/tools if not on PATH) decodes here. It
# has an ordinary panic handler: the link-time panic-freedom check is the default mode's.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here"
features="${FEATURES:-}"
[ "${DEFMT:-0}" = 1 ] && features="${features:+$features,}defmt"
defmt_mode=0
case " ${features//,/ } " in *" defmt "*) defmt_mode=1 ;; esac
if [ "$defmt_mode" = 1 ]; then
    echo "firmware: defmt mode (ordinary panic handler; the link-time panic-freedom check is the default mode's)"
    # Its frames and decoded log (the image is built in the shared target directory: a
    # directory of its own would build `core`, the host's solver for build.rs and every
    # dependency again, minutes on a cold machine).
    art="$here/target/defmt-mode"
    mkdir -p "$art"
    export DEFMT_LOG=info
    defmt_print="$(command -v defmt-print || true)"
    if [ -z "$defmt_print" ]; then
        defmt_print="$here/target/tools/bin/defmt-print"
        if [ ! -x "$defmt_print" ]; then
            echo "firmware: installing defmt-print into target/tools (a debug build)" >&2
            # A debug build: it decodes a few hundred frames here, and builds in half
            # the time of a release build (1.7 against 3.2 min on a 2-core machine).
            (cargo install defmt-print --version '^1' --locked --debug --root "$here/target/tools")
        fi
    fi
fi

who=firmware
. "$here/toolchain.sh"

args=(build --release --target "$target")
[ -n "$features" ] && args+=(--features "$features")
# The footprint probes are the default mode's (they do not link defmt's linker script).
[ "$defmt_mode" = 1 ] && args+=(--bin dttm-firmware)
target_cargo "${args[@]}"
bin="target/$target/release"
elf="$bin/dttm-firmware"

if [ "$defmt_mode" = 1 ]; then
    # The image was just built with dttm-core's `defmt` feature, for the target.
    echo "check dttm_core_defmt_builds_for_target ok"
else
# dttm-core with its `defmt` feature must build for the target too (the default image
# prints over semihosting without defmt: the defmt mode links it).
# (In a target directory of its own: dttm-core is no member of this workspace. CI skips
# it with CORE_DEFMT_CHECK=0 before the defmt mode, which builds the same and more.)
if [ "${CORE_DEFMT_CHECK:-1}" != 0 ]; then
core_args=(build --release --target "$target" -p dttm-core --features defmt
           --manifest-path "$here/../core/Cargo.toml")
(export CARGO_TARGET_DIR="$here/target/core-defmt"; target_cargo "${core_args[@]}")
echo "check dttm_core_defmt_builds_for_target ok"
fi
fi

out="$(mktemp)"
if [ "$defmt_mode" = 1 ]; then
    python3 "$here/sizes.py" "$elf" | tee "$out"
else
    python3 "$here/sizes.py" "$elf" "$bin/footprint" "$bin/bare" | tee "$out"
fi

set +e
# Semihosting output arrives on the emulator's standard error.
if [ "$defmt_mode" = 1 ]; then
    # Except in this mode the image writes nothing there: everything it prints leaves as
    # defmt frames through semihosting's ":tt" file, which QEMU (7.2, target=native)
    # maps to its own standard output. Decoded with the image's own interned strings.
    frames="$art/frames.bin"
    qemu_err="$art/qemu-stderr.txt"
    timeout 120 qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic \
        -semihosting-config enable=on,target=native -icount shift=0 -kernel "$elf" \
        >"$frames" 2>"$qemu_err" </dev/null
    status=$?
    if [ -s "$qemu_err" ]; then
        echo "firmware: the emulator's standard error:" >&2
        cat -v "$qemu_err" >&2
    fi
    log="$art/decoded.log"
    "$defmt_print" -e "$elf" --log-format '{L} {s}' <"$frames" >"$log"
    decoded=$?
    tee -a "$out" <"$log"
    # The sequence's switches in order (up, down, center, up), each a SwitchStarted,
    # a PointOfNoReturn and a Verified of its target, in that order (a switch from up to
    # down has a leg to center, verified too, before its own).
    awk -v want="Up Down Center Up" '
        BEGIN { n = split(want, w, " "); i = 1 }
        $1 == "INFO" && $2 == "SwitchStarted" { started = 1 }
        $1 == "INFO" && $2 == "PointOfNoReturn" && started { passed = 1 }
        $1 == "INFO" && $2 == "Verified" {
            st = $5; sub(/,$/, "", st)
            if (i <= n && started && passed && st == w[i]) i++
            started = 0; passed = 0
        }
        END { exit !(i > n) }' "$log"
    want=$?
    if [ "$decoded" -eq 0 ] && [ "$want" -eq 0 ]; then
        echo "check defmt_log_has_switching_events ok" | tee -a "$out"
    else
        [ "$decoded" -eq 0 ] || echo "firmware: defmt-print exit status $decoded" >&2
        echo "check defmt_log_has_switching_events FAIL" | tee -a "$out"
    fi
else
timeout 120 qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic \
    -semihosting-config enable=on,target=native -icount shift=0 -kernel "$elf" 2>&1 | tee -a "$out"
status=${PIPESTATUS[0]}
fi
set -e
finish_run "$status" "$out"
