"""The ELF32 images' sections and symbols, for the scripts that measure them (sizes.py,
probes/law-floor/count.py). Standard library only."""
import struct
import sys


def sections(data, path="image"):
    """[(name, header fields)] of an ELF32 image's sections, in order (the fields of
    Elf32_Shdr: name, type, flags, addr, offset, size, link, info, addralign, entsize)."""
    if data[:4] != b"\x7fELF" or data[4] != 1:
        sys.exit(f"{path}: not an ELF32 file")
    (e_shoff,) = struct.unpack_from("<I", data, 0x20)
    e_shentsize, e_shnum, e_shstrndx = struct.unpack_from("<HHH", data, 0x2E)
    secs = [struct.unpack_from("<IIIIIIIIII", data, e_shoff + i * e_shentsize) for i in range(e_shnum)]
    shstr = secs[e_shstrndx]
    return [(name_at(data, shstr[4], s[0]), s) for s in secs]


def name_at(data, table_off, off):
    """The NUL-terminated name at `off` in the string table at `table_off`."""
    end = data.index(b"\0", table_off + off)
    return data[table_off + off : end].decode()


def symbols(data, secs):
    """(name, value, size, info, section index) of every symbol in `.symtab`."""
    out = []
    for name, s in secs:
        if name != ".symtab":
            continue
        strtab = secs[s[6]][1]
        for k in range(s[5] // 16):
            st_name, st_value, st_size, st_info, _, st_shndx = struct.unpack_from(
                "<IIIBBH", data, s[4] + k * 16
            )
            out.append((name_at(data, strtab[4], st_name), st_value, st_size, st_info, st_shndx))
    return out
