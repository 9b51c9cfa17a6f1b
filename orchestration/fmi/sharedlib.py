"""Is a shared library whole? The check of an FMU's platform binary before it is loaded.

``dlopen`` maps the segments its program headers name; a segment that reaches past the end of
a truncated file is mapped all the same, and the first access to a page beyond the end kills
the process with SIGBUS. :func:`library_damage` reads the ELF header and the program headers
(a few hundred bytes, ~30 us) and says what is wrong with a library that cannot be mapped
whole: not ELF, of another class, byte order or machine than this process, not a shared
object, or a header table or segment that ends beyond the file (a truncation also cuts the
section header table at the end of the file, so that is checked too). Only ELF platforms
(Linux) are checked. :func:`check_libraries` checks every library of an FMU's platform folder
(for the FMI 2.0 and the FMI 3.0 blocks alike) and raises :class:`DamagedLibrary`.
"""

from __future__ import annotations

import os
import struct
import sys
from pathlib import Path

from fmpy import sharedLibraryExtension

_ELF_MAGIC = b"\x7fELF"
_ET_DYN = 3
#: (class byte, byte order, header format after e_ident, program header format)
_LAYOUT = {
    1: ("HHIIIIIHHHHHH", "IIIIIIII"),      # ELFCLASS32: offset at 1, filesz at 4
    2: ("HHIQQQIHHHHHH", "IIQQQQQQ"),      # ELFCLASS64: offset at 2, filesz at 5
}
_PHDR_FIELDS = {1: (1, 4), 2: (2, 5)}  # index of p_offset, p_filesz in the unpacked header


def _host_identity() -> tuple[int, int, int] | None:
    """(class, byte order, e_machine) of this process's executable, None where unknown."""
    try:
        with open("/proc/self/exe", "rb") as file:
            head = file.read(20)
    except OSError:
        head = b""
    if len(head) < 20 or head[:4] != _ELF_MAGIC:
        return None
    order = "<" if head[5] == 1 else ">"
    return head[4], head[5], struct.unpack(order + "H", head[18:20])[0]


_HOST = _host_identity() if sys.platform.startswith("linux") else None


def library_damage(path: Path | str) -> str | None:
    """What makes the shared library ``path`` unloadable or dangerous to map (None: nothing
    found, or not an ELF platform)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        with open(path, "rb") as file:
            size = os.fstat(file.fileno()).st_size
            return _damage(file, size)
    except OSError as error:
        return f"it cannot be read ({error.strerror or error})"


def _damage(file, size: int) -> str | None:
    ident = file.read(16)
    if len(ident) < 16 or ident[:4] != _ELF_MAGIC:
        return (f"it is not an ELF shared library ({size} bytes"
                f"{', the file is empty' if size == 0 else ''})")
    elf_class, data = ident[4], ident[5]
    if elf_class not in _LAYOUT or data not in (1, 2):
        return f"its ELF header is malformed (class {elf_class}, byte order {data})"
    order = "<" if data == 1 else ">"
    header_format, phdr_format = (order + f for f in _LAYOUT[elf_class])
    rest = file.read(struct.calcsize(header_format))
    if len(rest) < struct.calcsize(header_format):
        return f"it is truncated: {size} bytes end inside its ELF header"
    (e_type, e_machine, _, _, e_phoff, e_shoff, _, _, e_phentsize, e_phnum, e_shentsize,
     e_shnum, _) = struct.unpack(header_format, rest)
    if _HOST is not None and (elf_class, data) != _HOST[:2]:
        return (f"it is a {32 * elf_class}-bit {'little' if data == 1 else 'big'}-endian library, "
                f"this process is {32 * _HOST[0]}-bit {'little' if _HOST[1] == 1 else 'big'}-endian")
    if _HOST is not None and e_machine != _HOST[2]:
        return f"it is built for machine {e_machine}, this process runs on machine {_HOST[2]}"
    if e_type != _ET_DYN:
        return f"it is not a shared object (ELF type {e_type})"
    if e_phentsize != struct.calcsize(phdr_format) or e_phnum == 0:
        return f"its program header table is malformed ({e_phnum} entries of {e_phentsize} bytes)"
    table_end = e_phoff + e_phnum * e_phentsize
    if table_end > size:
        return (f"it is truncated: {size} bytes, its program headers end at byte {table_end}")
    file.seek(e_phoff)
    table = file.read(e_phnum * e_phentsize)
    at_offset, at_size = _PHDR_FIELDS[elf_class]
    for index in range(e_phnum):
        entry = struct.unpack_from(phdr_format, table, index * e_phentsize)
        end = entry[at_offset] + entry[at_size]
        if end > size:
            return (f"it is truncated: {size} bytes, its segment {index} (type {entry[0]:#x}) "
                    f"ends at byte {end}")
    sections_end = e_shoff + e_shnum * e_shentsize
    if e_shoff and sections_end > size:
        return (f"it is truncated: {size} bytes, its section header table ends at byte "
                f"{sections_end}")
    return None


class DamagedLibrary(Exception):
    """The platform binary of an FMU cannot be loaded safely (the message says what is wrong)."""


def check_libraries(binaries: Path, folder: str) -> None:
    """DamagedLibrary if a shared library in the FMU's platform folder ``binaries``
    (binaries/``folder``) is damaged: the FMU's library and those it ships beside it and may
    load (the project's pythonfmu FMUs: pythonfmu's own library under the status layer) are
    mapped as they are, and a truncated one is a SIGBUS. (A missing FMU library: fmpy says so.)"""
    libraries = sorted(binaries.glob("*" + sharedLibraryExtension)) if binaries.is_dir() else []
    for library in libraries:
        problem = library_damage(library) if library.is_file() else None
        if problem is not None:
            raise DamagedLibrary(f"the FMU's shared library binaries/{folder}/"
                                 f"{library.name} is damaged: {problem}")
