"""What a Windows DLL exports and imports, read from its PE header in plain Python (no objdump,
no Windows): the native build checks its win64 binaries with it.

The format is Microsoft's "PE Format" specification: the DOS header's e_lfanew (offset 0x3C)
points at "PE\\0\\0", the COFF header (machine, section count, optional header size), the
optional header (PE32 or PE32+) with its data directories (0: exports, 1: imports) and the
section table that maps their relative virtual addresses (RVAs) to file offsets.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

#: COFF machine types by name
MACHINES = {0x8664: "x86-64", 0x14C: "i386", 0xAA64: "arm64"}
_PE32, _PE32_PLUS = 0x10B, 0x20B


class PEFormatError(ValueError):
    """A file that is not a readable PE image."""


@dataclass(frozen=True)
class PEImage:
    """A PE image's machine ("x86-64", ...), exported names and imported DLL names."""

    machine: str
    exports: tuple[str, ...]
    imports: tuple[str, ...]


def read_pe_image(path: Path | str) -> PEImage:
    """The machine, exports and imported DLLs of the PE file ``path``; PEFormatError naming the
    file and what is wrong where it is not a PE image."""
    path = Path(path)
    data = path.read_bytes()
    try:
        return _parse(data)
    except (struct.error, IndexError, UnicodeDecodeError, ValueError) as error:
        raise PEFormatError(f"{path} is not a readable PE image (a Windows DLL or EXE): "
                            f"{error}") from None


def _parse(data: bytes) -> PEImage:
    if data[:2] != b"MZ":
        raise ValueError("no 'MZ' DOS header")
    pe, = struct.unpack_from("<I", data, 0x3C)
    if data[pe:pe + 4] != b"PE\0\0":
        raise ValueError(f"no 'PE' signature at offset {pe}")
    machine, n_sections = struct.unpack_from("<HH", data, pe + 4)
    optional_size, = struct.unpack_from("<H", data, pe + 20)
    optional = pe + 24
    magic, = struct.unpack_from("<H", data, optional)
    if magic not in (_PE32, _PE32_PLUS):
        raise ValueError(f"optional header magic {magic:#x}, not PE32 or PE32+")
    directories = optional + (112 if magic == _PE32_PLUS else 96)
    export_rva, _, import_rva, _ = struct.unpack_from("<IIII", data, directories)
    first_section = optional + optional_size
    # (virtual size, virtual address, raw size, raw offset) of each section
    sections = [struct.unpack_from("<IIII", data, first_section + 40 * k + 8)
                for k in range(n_sections)]

    def offset(rva: int) -> int:
        for virtual_size, address, raw_size, raw in sections:
            if address <= rva < address + max(virtual_size, raw_size):
                return raw + rva - address
        raise ValueError(f"RVA {rva:#x} lies in no section")

    def text(rva: int) -> str:
        start = offset(rva)
        return data[start:data.index(b"\0", start)].decode("ascii")

    exports: list[str] = []
    if export_rva:
        table = offset(export_rva)
        n_names, = struct.unpack_from("<I", data, table + 24)
        names, = struct.unpack_from("<I", data, table + 32)
        exports = [text(struct.unpack_from("<I", data, offset(names) + 4 * k)[0])
                   for k in range(n_names)]
    imports: list[str] = []
    if import_rva:
        descriptor = offset(import_rva)
        while True:  # 20-byte import descriptors up to an all-zero one; the name RVA is the 4th
            fields = struct.unpack_from("<IIIII", data, descriptor)
            if not any(fields):
                break
            imports.append(text(fields[3]))
            descriptor += 20
    return PEImage(MACHINES.get(machine, f"{machine:#x}"), tuple(exports), tuple(imports))
