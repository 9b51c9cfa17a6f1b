"""The serialized FMU state: a versioned, self-describing byte format with no code in it.

``fmi2SerializeFMUstate`` writes, and ``fmi2DeSerializeFMUstate`` reads, this layout (all
integers little-endian; the C actuator ``native/actuator/FaultyActuatorC.c`` writes and reads
the same)::

    magic            8 bytes   89 'T' 'C' 'S' 0D 0A 1A 0A  (a text-mode copy breaks it)
    format version   u32       FORMAT_VERSION
    total length     u32       of the whole state, this header and the checksum included
    model identifier u16 length + UTF-8 bytes
    GUID             u16 length + UTF-8 bytes (the model description's)
    field count      u32
    fields           each: u16 name length + UTF-8 name, u8 kind, u32 count, data
    CRC-32           u32       of every byte before it (zlib's CRC-32, as in zip and PNG)

A field's kind says what its data is: ``NONE`` (count 0, no data), ``FLOAT`` (count 1, an
IEEE float64), ``FLOATS`` (count float64s), ``INTEGER`` (count 1, an i64), ``BOOLEAN`` (count
1, a byte 0 or 1), ``TEXT`` (count UTF-8 bytes). Nothing else can be expressed: decoding only
unpacks numbers and text, whatever the bytes hold. The checksum catches damage (a truncated
or altered file), not forgery: the FMU that reads a state still checks every value it applies.

:func:`decode` raises :class:`StateFormatError`, with what is wrong and what is allowed, for
anything that does not parse, has another format version or fails the checksum; the caller
compares the model identifier and the GUID with its own. Plain Python (struct, zlib), no FMI.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

MAGIC = b"\x89TCS\r\n\x1a\n"
FORMAT_VERSION = 1

NONE, FLOAT, FLOATS, INTEGER, BOOLEAN, TEXT = range(6)
_KIND_NAMES = ("none", "float", "floats", "integer", "boolean", "text")

_PREAMBLE = struct.Struct("<8sII")     # magic, format version, total length
_LENGTH16 = struct.Struct("<H")
_COUNT32 = struct.Struct("<I")
_FIELD_HEAD = struct.Struct("<BI")     # kind, count
_CRC = struct.Struct("<I")
_INT64_RANGE = (-(2 ** 63), 2 ** 63 - 1)


class StateFormatError(ValueError):
    """Bytes that are not a serialized state this code can read (the message says why)."""


@dataclass(frozen=True)
class SerializedState:
    """A decoded state: whose it is and its fields by name (floats, ints, bools, str, None,
    lists of floats)."""

    model_identifier: str
    guid: str
    fields: dict


def encode(model_identifier: str, guid: str, fields: dict) -> bytes:
    """The bytes of a state of ``model_identifier``/``guid`` with ``fields`` (name -> None,
    bool, int, float, str, or a sequence of floats). Raises StateFormatError on a value that
    has no field kind."""
    parts = [_text16(model_identifier, "model identifier"), _text16(guid, "GUID"),
             _COUNT32.pack(len(fields))]
    parts.extend(_field(name, value) for name, value in fields.items())
    body = b"".join(parts)
    total = _PREAMBLE.size + len(body) + _CRC.size
    head = _PREAMBLE.pack(MAGIC, FORMAT_VERSION, total)
    crc = zlib.crc32(body, zlib.crc32(head))
    return head + body + _CRC.pack(crc)


def decode(data: bytes) -> SerializedState:
    """The state in ``data``; StateFormatError if it is not a well-formed state of this
    format version with a correct checksum."""
    data = bytes(data)
    size = len(data)
    if size < _PREAMBLE.size + _CRC.size or data[:len(MAGIC)] != MAGIC:
        raise StateFormatError(f"{size} bytes that do not start with the serialized-state magic "
                               f"({MAGIC.hex(' ')}): not an FMU state of timoshenko-cosim "
                               "(states written before format version 1 were pickles: refused, "
                               "they could run code)")
    _, version, total = _PREAMBLE.unpack_from(data)
    if version != FORMAT_VERSION:
        raise StateFormatError(f"format version {version}: this FMU reads version "
                               f"{FORMAT_VERSION} only")
    if total != size:
        raise StateFormatError(f"{size} bytes where the header declares {total}: "
                               "truncated or padded")
    (crc,) = _CRC.unpack_from(data, size - _CRC.size)
    if zlib.crc32(data[:-_CRC.size]) != crc:
        raise StateFormatError("the CRC-32 checksum does not match: the state is damaged")
    reader = _Reader(data, _PREAMBLE.size, size - _CRC.size)
    model_identifier = reader.text16("model identifier")
    guid = reader.text16("GUID")
    count = reader.unpack(_COUNT32, "field count")[0]
    fields = {}
    for index in range(count):
        name = reader.text16(f"name of field {index}")
        if name in fields:
            raise StateFormatError(f"field {name!r} appears twice")
        fields[name] = reader.value(name)
    if reader.position != reader.end:
        raise StateFormatError(f"{reader.end - reader.position} bytes after the last of "
                               f"{count} fields")
    return SerializedState(model_identifier, guid, fields)


def _text16(text: str, what: str) -> bytes:
    raw = text.encode("utf-8", "replace")
    if len(raw) > 0xFFFF:
        raise StateFormatError(f"{what} of {len(raw)} bytes: at most 65535 allowed")
    return _LENGTH16.pack(len(raw)) + raw


def _field(name: str, value) -> bytes:
    head = _text16(name, "field name")
    if value is None:
        return head + _FIELD_HEAD.pack(NONE, 0)
    if isinstance(value, bool):
        return head + _FIELD_HEAD.pack(BOOLEAN, 1) + bytes((value,))
    if isinstance(value, int):
        if not _INT64_RANGE[0] <= value <= _INT64_RANGE[1]:
            raise StateFormatError(f"field {name!r} = {value}: outside the 64-bit integer range")
        return head + _FIELD_HEAD.pack(INTEGER, 1) + struct.pack("<q", value)
    if isinstance(value, float):
        return head + _FIELD_HEAD.pack(FLOAT, 1) + struct.pack("<d", value)
    if isinstance(value, str):
        raw = value.encode("utf-8", "replace")
        return head + _FIELD_HEAD.pack(TEXT, len(raw)) + raw
    try:
        floats = [float(v) for v in value]
    except (TypeError, ValueError) as error:
        raise StateFormatError(f"field {name!r} = {type(value).__name__}: not None, bool, int, "
                               f"float, str or a sequence of floats ({error})") from None
    return head + _FIELD_HEAD.pack(FLOATS, len(floats)) + struct.pack(f"<{len(floats)}d", *floats)


class _Reader:
    """Reads ``data[position:end]`` front to back; every length is checked against what is left."""

    def __init__(self, data: bytes, position: int, end: int):
        self.data, self.position, self.end = data, position, end

    def take(self, length: int, what: str) -> bytes:
        if length > self.end - self.position:
            raise StateFormatError(f"{what} needs {length} bytes, only "
                                   f"{self.end - self.position} are left")
        start = self.position
        self.position += length
        return self.data[start:self.position]

    def unpack(self, layout: struct.Struct, what: str) -> tuple:
        return layout.unpack(self.take(layout.size, what))

    def text16(self, what: str) -> str:
        (length,) = self.unpack(_LENGTH16, what)
        return self.utf8(self.take(length, what), what)

    @staticmethod
    def utf8(raw: bytes, what: str) -> str:
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as error:
            raise StateFormatError(f"{what} is not UTF-8 text: {error}") from None

    def value(self, name: str):
        kind, count = self.unpack(_FIELD_HEAD, f"kind of field {name!r}")
        what = f"field {name!r}"
        expected = {NONE: 0, FLOAT: 1, INTEGER: 1, BOOLEAN: 1}.get(kind, count)
        if kind >= len(_KIND_NAMES) or count != expected:
            raise StateFormatError(f"{what}: kind {kind} with count {count}; allowed: "
                                   + ", ".join(f"{k} {n}" for k, n in enumerate(_KIND_NAMES))
                                   + " (none count 0; float, integer, boolean count 1)")
        if kind == NONE:
            return None
        if kind == FLOAT:
            return struct.unpack("<d", self.take(8, what))[0]
        if kind == FLOATS:
            return list(struct.unpack(f"<{count}d", self.take(8 * count, what)))
        if kind == INTEGER:
            return struct.unpack("<q", self.take(8, what))[0]
        if kind == BOOLEAN:
            byte = self.take(1, what)[0]
            if byte > 1:
                raise StateFormatError(f"{what}: boolean byte {byte}; allowed: 0 or 1")
            return bool(byte)
        return self.utf8(self.take(count, what), what)
