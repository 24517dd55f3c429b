#!/usr/bin/env bash
# Builds the Cortex-M4F image and runs it on QEMU's mps2-an386, printing its metric and
# check lines and the image's sizes. Exit status 0 only when every check passed.
#
# With the rustup target thumbv7em-none-eabihf installed, plain cargo builds it. Without
# it (this machine: no target can be downloaded), Debian's rustc-web builds `core` for
# the target from rust-web-src (DESIGN.md section 6); this script installs what it needs.
#
#   firmware/run.sh              # libm backend (default)
#   FEATURES=micromath firmware/run.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here"
features="${FEATURES:-}"
target=thumbv7em-none-eabihf

need_pkgs=()
command -v qemu-system-arm >/dev/null || need_pkgs+=(qemu-system-arm)
if rustup target list --installed 2>/dev/null | grep -qx "$target"; then
    mode=rustup
else
    mode=build-std
    [ -x /usr/bin/rustc ] && [ -d /usr/lib/rustlib/src/rust/library/core ] || need_pkgs+=(rustc-web rust-web-src)
    command -v ld.lld-16 >/dev/null || need_pkgs+=(lld-16)
fi
if [ ${#need_pkgs[@]} -gt 0 ]; then
    echo "firmware: installing ${need_pkgs[*]}" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
fi

args=(build --release --target "$target")
[ -n "$features" ] && args+=(--features "$features")
if [ "$mode" = rustup ]; then
    cargo "${args[@]}"
else
    # The host's cargo drives Debian's rustc 1.96, which builds `core` for the target.
    RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 \
    CARGO_TARGET_THUMBV7EM_NONE_EABIHF_LINKER=ld.lld-16 \
        cargo "${args[@]}" -Z build-std=core
fi
elf="target/$target/release/dttm-firmware"

# dttm-core with its `defmt` feature must build for the target too (the image itself
# prints over semihosting without defmt: see the README for why it does not link defmt).
core_args=(build --release --target "$target" -p dttm-core --features defmt
           --manifest-path "$here/../core/Cargo.toml")
if [ "$mode" = rustup ]; then
    CARGO_TARGET_DIR="$here/target/core-defmt" cargo "${core_args[@]}"
else
    RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 CARGO_TARGET_DIR="$here/target/core-defmt" \
        cargo "${core_args[@]}" -Z build-std=core
fi
echo "check dttm_core_defmt_builds_for_target ok"

out="$(mktemp)"
python3 "$here/sizes.py" "$elf" "target/$target/release/footprint" "target/$target/release/bare" | tee "$out"

set +e
# Semihosting output arrives on the emulator's standard error.
timeout 120 qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic \
    -semihosting-config enable=on,target=native -icount shift=0 -kernel "$elf" 2>&1 | tee -a "$out"
status=${PIPESTATUS[0]}
set -e
if [ "$status" -ne 0 ] || grep -q ' FAIL$' "$out" || ! grep -q '^check all ok$' "$out"; then
    echo "firmware: FAILED (emulator exit status $status)" >&2
    exit 1
fi
missed=$(grep -c ' MISSED$' "$out" || true)
if [ "$missed" -gt 0 ]; then
    echo "firmware: all checks passed; $missed budget(s) missed:"
    grep ' MISSED$' "$out"
else
    echo "firmware: all checks passed; every budget met"
fi
