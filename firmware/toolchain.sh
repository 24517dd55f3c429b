# Sourced by firmware/run.sh and firmware-stm32/run.sh: finds, or installs, what builds
# for thumbv7em-none-eabihf and what runs it (QEMU), and defines `target_cargo ARGS...`
# (cargo for that target either way) and `finish_run STATUS LINES` (a run's verdict). Set `need_qemu=0` before sourcing it to skip the
# emulator, and `who` to name the caller in its messages.
#
# With the rustup target installed, plain cargo builds for it. Without it (this project's
# machines cannot download one), Debian's rustc-web builds `core` for the target from
# rust-web-src, linked by ld.lld-16 (docs/firmware.md).
target=thumbv7em-none-eabihf
need_pkgs=()
[ "${need_qemu:-1}" = 0 ] || command -v qemu-system-arm >/dev/null || need_pkgs+=(qemu-system-arm)
if rustup target list --installed 2>/dev/null | grep -qx "$target"; then
    mode=rustup
else
    mode=build-std
    [ -x /usr/bin/rustc ] && [ -d /usr/lib/rustlib/src/rust/library/core ] || need_pkgs+=(rustc-web rust-web-src)
    command -v ld.lld-16 >/dev/null || need_pkgs+=(lld-16)
fi
if [ ${#need_pkgs[@]} -gt 0 ]; then
    echo "${who:-firmware}: installing ${need_pkgs[*]}" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
fi

target_cargo() {
    if [ "$mode" = rustup ]; then
        cargo "$@"
    else
        # The host's cargo drives Debian's rustc, which builds `core` for the target.
        RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 \
        CARGO_TARGET_THUMBV7EM_NONE_EABIHF_LINKER=ld.lld-16 \
            cargo "$@" -Z build-std=core
    fi
}

# The verdict on an image's run: exit 1 unless the emulator exited 0 (`$1`), no check of
# the lines it printed (the file `$2`) failed and it printed `check all ok`; else the
# budgets it missed, named (a missed budget is a figure, not a failure).
finish_run() {
    local status=$1 out=$2 missed
    if [ "$status" -ne 0 ] || grep -q ' FAIL$' "$out" || ! grep -q '^check all ok$' "$out"; then
        echo "${who:-firmware}: FAILED (emulator exit status $status)" >&2
        exit 1
    fi
    missed=$(grep -c ' MISSED$' "$out" || true)
    if [ "$missed" -gt 0 ]; then
        echo "${who:-firmware}: all checks passed; $missed budget(s) missed:"
        grep ' MISSED$' "$out"
    else
        echo "${who:-firmware}: all checks passed; every budget met"
    fi
}
