#!/usr/bin/env python3
"""Prints the flash and static RAM of the test image, and dttm-core's share.

Usage: sizes.py IMAGE [FOOTPRINT BARE] (the image's own sizes only without the two
probes: run.sh's defmt mode). Flash = .vector_table + .text + .rodata (+ .data's
load image); static RAM = .data + .bss + .uninit. dttm-core's share (its code, the
paper device's tables and metadata) is FOOTPRINT - BARE: two minimal images, the same
skeleton with and without a controller, a lookup and a classification (LTO inlines
dttm-core into its callers, so symbol names cannot attribute it). Standard library only:
the ELF32 headers are parsed by elf.py."""
import sys

import elf


def sizes(path):
    """(flash, static RAM, dttm_core-named symbol bytes in flash, in RAM) of an image."""
    data = open(path, "rb").read()
    secs = elf.sections(data, path)
    names = [n for n, _ in secs]
    size = {n: s[5] for n, s in secs}
    flash_secs = [".vector_table", ".text", ".rodata"]
    ram_secs = [".data", ".bss", ".uninit"]
    flash = sum(size.get(n, 0) for n in flash_secs) + size.get(".data", 0)
    ram = sum(size.get(n, 0) for n in ram_secs)

    core_flash = core_ram = 0
    for sym, _, st_size, _, st_shndx in elf.symbols(data, secs):
        if st_size == 0 or st_shndx == 0 or st_shndx >= len(secs):
            continue
        if "dttm_core" not in sym:
            continue
        sec = names[st_shndx]
        if sec in (".text", ".rodata"):
            core_flash += st_size
        elif sec in ram_secs:
            core_ram += st_size
    return flash, ram, core_flash, core_ram


def main(image, footprint=None, bare=None):
    flash, ram, _, _ = sizes(image)
    print(f"metric image_flash {flash} bytes")
    print(f"metric image_static_ram {ram} bytes")
    if footprint is None or bare is None:
        return
    fp_flash, fp_ram, _, _ = sizes(footprint)
    b_flash, b_ram, _, _ = sizes(bare)
    core_flash = fp_flash - b_flash
    core_ram = fp_ram - b_ram
    print(f"metric footprint_image_flash {fp_flash} bytes")
    print(f"metric bare_image_flash {b_flash} bytes")
    print(f"metric dttm_core_with_tables_flash {core_flash} bytes")
    print(f"metric dttm_core_with_tables_static_ram {core_ram} bytes")
    met = lambda ok: "met" if ok else "MISSED"
    print(f"target dttm_core_with_tables_flash {core_flash} <= 8192 bytes {met(core_flash <= 8192)}")
    print(f"target dttm_core_with_tables_static_ram {core_ram} <= 1024 bytes {met(core_ram <= 1024)}")


if __name__ == "__main__":
    main(*sys.argv[1:4])
