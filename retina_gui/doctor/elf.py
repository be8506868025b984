"""The dynamic section of an ELF shared object: what it needs and where it looks (no execution).

Read from the program headers, as the dynamic loader does (a stripped library keeps them):
PT_DYNAMIC's DT_NEEDED, DT_RPATH and DT_RUNPATH entries, their strings found through DT_STRTAB
mapped from its virtual address to the file by the PT_LOAD segments.
"""

from __future__ import annotations

import mmap
import struct
from dataclasses import dataclass
from pathlib import Path

MAGIC = b"\x7fELF"
PT_LOAD, PT_DYNAMIC = 1, 2
DT_NULL, DT_NEEDED, DT_STRTAB, DT_RPATH, DT_RUNPATH = 0, 1, 5, 15, 29
# per ELF class: header fields after e_ident, one program header, one dynamic entry
LAYOUTS = {
    1: ("HHIIIIIHHHHHH", "IIIIIIII", "iI"),  # ELFCLASS32
    2: ("HHIQQQIHHHHHH", "IIQQQQQQ", "qQ"),  # ELFCLASS64
}


class NotElfError(ValueError):
    """The file is not an ELF object this reader understands."""


@dataclass(frozen=True)
class DynamicInfo:
    """What the loader reads of one object to find its libraries."""

    elf_class: int  # 1: 32-bit, 2: 64-bit
    machine: int  # e_machine (62: x86-64, 183: AArch64)
    needed: tuple[str, ...]
    rpath: tuple[str, ...]
    runpath: tuple[str, ...]


def read_dynamic(path: Path) -> DynamicInfo:
    """The dynamic section of the ELF object at `path`; NotElfError if it is not one."""
    with path.open("rb") as file:
        try:
            data = mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ)
        except ValueError:  # an empty file cannot be mapped
            raise NotElfError(f"{path}: empty file") from None
        with data:
            return _parse(data, path)


def _parse(data: mmap.mmap, path: Path) -> DynamicInfo:
    if len(data) < 64 or data[:4] != MAGIC or data[4] not in LAYOUTS or data[5] not in (1, 2):
        raise NotElfError(f"{path}: not an ELF file")
    header_format, phdr_format, dyn_format = LAYOUTS[data[4]]
    order = "<" if data[5] == 1 else ">"
    try:
        header = struct.unpack_from(order + header_format, data, 16)
        machine, phoff, phentsize, phnum = header[1], header[4], header[8], header[9]
        segments = [
            struct.unpack_from(order + phdr_format, data, phoff + i * phentsize)
            for i in range(phnum)
        ]
        if data[4] == 1:  # 32-bit program headers put p_flags after p_memsz
            segments = [(s[0], s[6], s[1], s[2], s[3], s[4], s[5], s[7]) for s in segments]
        entries = []
        for p_type, _, p_offset, _, _, p_filesz, _, _ in segments:
            if p_type == PT_DYNAMIC:
                size = struct.calcsize(order + dyn_format)
                for offset in range(p_offset, p_offset + p_filesz, size):
                    tag, value = struct.unpack_from(order + dyn_format, data, offset)
                    if tag == DT_NULL:
                        break
                    entries.append((tag, value))
    except struct.error:
        raise NotElfError(f"{path}: truncated ELF headers") from None
    loads = [(s[3], s[2], s[5]) for s in segments if s[0] == PT_LOAD]  # vaddr, offset, filesz
    strtab = next((value for tag, value in entries if tag == DT_STRTAB), None)
    table = _file_offset(strtab, loads) if strtab is not None else None

    def strings(wanted: int) -> list[str]:
        if table is None:
            return []
        return [_string(data, table + value) for tag, value in entries if tag == wanted]

    def paths(wanted: int) -> tuple[str, ...]:  # colon-separated directory lists
        return tuple(part for text in strings(wanted) for part in text.split(":") if part)

    needed = tuple(strings(DT_NEEDED))
    return DynamicInfo(data[4], machine, needed, paths(DT_RPATH), paths(DT_RUNPATH))


def _file_offset(address: int, loads: list[tuple[int, int, int]]) -> int | None:
    for vaddr, offset, filesz in loads:
        if vaddr <= address < vaddr + filesz:
            return offset + address - vaddr
    return None


def _string(data: mmap.mmap, offset: int) -> str:
    end = data.find(b"\0", offset)
    return data[offset : end if end >= 0 else len(data)].decode("utf-8", "replace")
