#!/usr/bin/env python3
"""Prints the flash and static RAM of an ARM ELF image, and dttm-core's share of them.

Flash = .vector_table + .text + .rodata (+ .data's load image); static RAM = .data +
.bss + .uninit. dttm-core's share is the sum of the sizes of the symbols whose
(mangled) names contain `dttm_core` or its generated tables, by the section they sit in.
Standard library only: the ELF32 headers are parsed here."""
import struct
import sys


def main(path):
    data = open(path, "rb").read()
    if data[:4] != b"\x7fELF" or data[4] != 1:
        sys.exit(f"{path}: not an ELF32 file")
    (e_shoff,) = struct.unpack_from("<I", data, 0x20)
    e_shentsize, e_shnum, e_shstrndx = struct.unpack_from("<HHH", data, 0x2E)
    sections = []
    for i in range(e_shnum):
        sections.append(struct.unpack_from("<IIIIIIIIII", data, e_shoff + i * e_shentsize))
    shstr = sections[e_shstrndx]

    def name_at(table_off, off):
        end = data.index(b"\0", table_off + off)
        return data[table_off + off : end].decode()

    names = [name_at(shstr[4], s[0]) for s in sections]
    size = {n: s[5] for n, s in zip(names, sections)}
    flash_secs = [".vector_table", ".text", ".rodata"]
    ram_secs = [".data", ".bss", ".uninit"]
    flash = sum(size.get(n, 0) for n in flash_secs) + size.get(".data", 0)
    ram = sum(size.get(n, 0) for n in ram_secs)

    core_flash = core_ram = 0
    for idx, s in enumerate(sections):
        if names[idx] != ".symtab":
            continue
        strtab = sections[s[6]]
        for k in range(s[5] // 16):
            st_name, st_value, st_size, st_info, st_other, st_shndx = struct.unpack_from(
                "<IIIBBH", data, s[4] + k * 16
            )
            if st_size == 0 or st_shndx == 0 or st_shndx >= len(sections):
                continue
            sym = name_at(strtab[4], st_name)
            if "dttm_core" not in sym:
                continue
            sec = names[st_shndx]
            if sec in (".text", ".rodata"):
                core_flash += st_size
            elif sec in ram_secs:
                core_ram += st_size
    print(f"metric image_flash {flash} bytes")
    print(f"metric image_static_ram {ram} bytes")
    print(f"metric dttm_core_flash {core_flash} bytes")
    print(f"metric dttm_core_static_ram {core_ram} bytes")
    print(f"check flash_under_16KiB {'ok' if flash <= 16384 else 'FAIL'}")
    print(f"check static_ram_under_1KiB {'ok' if ram <= 1024 else 'FAIL'}")


if __name__ == "__main__":
    main(sys.argv[1])
