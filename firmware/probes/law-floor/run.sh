#!/usr/bin/env bash
# The control law's floor (docs/firmware.md): builds this probe for the Cortex-M4F and
# counts the instructions of each kind of sample on QEMU's mps2-an386 (count.py; src/main.rs
# says what the probe is and what it leaves out).
#
#   firmware/probes/law-floor/run.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here"
who=law-floor
. "$here/../../toolchain.sh"
target_cargo build --release --target "$target" -q
python3 "$here/count.py" "$here/target/$target/release/dttm-law-floor"
