"""Parquet files joined without decoding: their column chunks copied byte for byte, one footer.

A Parquet file is ``PAR1``, the column chunks of its row groups, the footer (the
``FileMetaData`` structure in Thrift's compact protocol), the footer's length (4 bytes,
little-endian) and ``PAR1`` again.  Files written with the same schema are joined by
copying the bytes between the two magic numbers of each, one after the other, and writing
one footer that lists every row group, with every file offset moved by where its bytes
landed and the row groups renumbered.  Nothing is decoded or compressed again, so joining
costs what copying costs.

The footers are not decoded into objects either: :func:`_copy_struct` walks the compact
protocol once and copies every byte, re-encoding only the fields that hold a byte
position (:data:`ROW_GROUP_OFFSETS`, :data:`CHUNK_OFFSETS`, :data:`COLUMN_META_OFFSETS`)
and the row-group ordinal.  (tests/test_footer.py checks it against a full decoder.)
"""
from __future__ import annotations

import io
import os
from pathlib import Path
from typing import BinaryIO, Callable, Sequence

__all__ = ["MAGIC", "concat_parquet", "SchemaMismatch", "footer_of"]

MAGIC = b"PAR1"

# Thrift compact-protocol type codes
T_TRUE, T_FALSE, T_BYTE, T_I16, T_I32, T_I64, T_DOUBLE, T_BINARY, T_LIST, T_SET, T_MAP, T_STRUCT = \
    range(1, 13)
LONG_LIST = 15
"""A list header's size nibble that means "the size follows as a varint"."""

# parquet.thrift field ids
FMD_SCHEMA, FMD_NUM_ROWS, FMD_ROW_GROUPS, FMD_KEY_VALUE = 2, 3, 4, 5
RG_COLUMNS, RG_ORDINAL = 1, 7
CC_META_DATA = 3
ROW_GROUP_OFFSETS = frozenset({5})
"""RowGroup fields that hold a byte position: file_offset."""
CHUNK_OFFSETS = frozenset({2, 4, 6})
"""ColumnChunk fields that hold a byte position: file_offset, offset_index_offset,
column_index_offset."""
COLUMN_META_OFFSETS = frozenset({9, 10, 11, 14})
"""ColumnMetaData fields that hold a byte position: data_page_offset, index_page_offset,
dictionary_page_offset, bloom_filter_offset."""


class SchemaMismatch(ValueError):
    """The files to join do not have the same schema and key-value metadata."""


# --------------------------------------------------------------------------- the protocol
def _varint(buf: bytes, pos: int) -> tuple[int, int]:
    b = buf[pos]
    if b < 0x80:
        return b, pos + 1
    result, shift = b & 0x7F, 7
    while True:
        pos += 1
        b = buf[pos]
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, pos + 1
        shift += 7


def _zigzag(buf: bytes, pos: int) -> tuple[int, int]:
    z, pos = _varint(buf, pos)
    return (z >> 1) ^ -(z & 1), pos


def _put_varint(out: bytearray, n: int) -> None:
    while n >= 0x80:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)


def _put_zigzag(out: bytearray, n: int) -> None:
    _put_varint(out, (n << 1) ^ (n >> 63))


def _skip(buf: bytes, pos: int, kind: int) -> int:
    """The position after the value of type ``kind`` that starts at ``pos``."""
    if kind <= T_FALSE:  # a boolean field carries its value in its type: no bytes
        return pos
    if kind == T_BYTE:
        return pos + 1
    if kind <= T_I64:
        while buf[pos] & 0x80:
            pos += 1
        return pos + 1
    if kind == T_DOUBLE:
        return pos + 8
    if kind == T_BINARY:
        n, pos = _varint(buf, pos)
        return pos + n
    if kind == T_STRUCT:
        while True:
            head = buf[pos]
            pos += 1
            if not head:
                return pos
            if not head >> 4:  # a long field header: the id follows
                pos = _skip(buf, pos, T_I16)
            pos = _skip(buf, pos, head & 0x0F)
    if kind in (T_LIST, T_SET):
        head = buf[pos]
        pos += 1
        size, elem = head >> 4, head & 0x0F
        if size == LONG_LIST:
            size, pos = _varint(buf, pos)
        if elem <= T_FALSE:  # booleans in a list: one byte each
            return pos + size
        for _ in range(size):
            pos = _skip(buf, pos, elem)
        return pos
    if kind == T_MAP:
        size, pos = _varint(buf, pos)
        if not size:
            return pos
        kv = buf[pos]
        pos += 1
        for _ in range(size):
            pos = _skip(buf, _skip(buf, pos, kv >> 4), kv & 0x0F)
        return pos
    raise ValueError(f"not a Parquet footer (Thrift type {kind} at byte {pos})")


def _field_header(buf: bytes, pos: int, last: int) -> tuple[int, int, int]:
    """``(field id, type, position after the header)`` of the field header at ``pos`` of a
    struct whose previous field id is ``last`` (short form: the id as a delta; long form:
    the id follows as a zigzag varint)."""
    head = buf[pos]
    if head >> 4:
        return last + (head >> 4), head & 0x0F, pos + 1
    fid, end = _zigzag(buf, pos + 1)
    return fid, head & 0x0F, end


def _copy_struct(buf: bytes, pos: int, out: bytearray, by: int, offsets: frozenset,
                 nested: dict, ordinal: list | None = None) -> int:
    """Copy the struct at ``pos`` to ``out``; ``by`` is added to its fields in ``offsets``
    (a value 0 means "not set" and stays), ``nested[field id]`` copies that field's value,
    and a field :data:`RG_ORDINAL` becomes ``ordinal[0]`` when ``ordinal`` is given."""
    last = 0
    while True:
        if not buf[pos]:
            out.append(0)
            return pos + 1
        start = pos
        last, kind, pos = _field_header(buf, pos, last)
        if last in offsets:
            out += buf[start:pos]
            value, pos = _zigzag(buf, pos)
            _put_zigzag(out, value + by if value > 0 else value)
        elif ordinal is not None and last == RG_ORDINAL:
            out += buf[start:pos]
            pos = _skip(buf, pos, kind)
            _put_zigzag(out, ordinal[0])
        elif last in nested:
            out += buf[start:pos]
            pos = nested[last](buf, pos, out, by)
        else:
            end = _skip(buf, pos, kind)
            out += buf[start:end]
            pos = end


def _copy_list(buf: bytes, pos: int, out: bytearray, item: Callable[[int], int]) -> int:
    """Copy a list header; ``item(pos)`` copies each element; returns the end position."""
    head = buf[pos]
    out.append(head)
    pos += 1
    size = head >> 4
    if size == LONG_LIST:
        start = pos
        size, pos = _varint(buf, pos)
        out += buf[start:pos]
    for _ in range(size):
        pos = item(pos)
    return pos


def _column_meta(buf: bytes, pos: int, out: bytearray, by: int) -> int:
    return _copy_struct(buf, pos, out, by, COLUMN_META_OFFSETS, {})


def _chunks(buf: bytes, pos: int, out: bytearray, by: int) -> int:
    nested = {CC_META_DATA: _column_meta}
    return _copy_list(buf, pos, out, lambda p: _copy_struct(buf, p, out, by, CHUNK_OFFSETS, nested))


# --------------------------------------------------------------------------- files
class _Footer:
    """The top-level fields of one file's footer: raw byte spans, the row count, and where
    its row-group list is."""

    def __init__(self, buf: bytes):
        self.buf = buf
        self.fields: list[tuple[int, int, int, int]] = []  # (field id, type, start, end) of values
        self.num_rows = 0
        pos, fid = 0, 0
        while buf[pos]:
            fid, kind, pos = _field_header(buf, pos, fid)
            end = _skip(buf, pos, kind)
            self.fields.append((fid, kind, pos, end))
            if fid == FMD_NUM_ROWS:
                self.num_rows = _zigzag(buf, pos)[0]
            pos = end

    def span(self, fid: int) -> bytes:
        return b"".join(self.buf[s:e] for f, _, s, e in self.fields if f == fid)

    def copy_row_groups(self, out: bytearray, by: int, ordinal: list) -> int:
        """Append this file's row groups (offsets moved by ``by``, renumbered from
        ``ordinal[0]``) to ``out``; returns how many."""
        found = [(s, e) for f, _, s, e in self.fields if f == FMD_ROW_GROUPS]
        if not found:
            return 0
        buf, pos = self.buf, found[0][0]
        head = buf[pos]
        pos += 1
        size = head >> 4
        if size == LONG_LIST:
            size, pos = _varint(buf, pos)
        nested = {RG_COLUMNS: _chunks}
        for _ in range(size):
            pos = _copy_struct(buf, pos, out, by, ROW_GROUP_OFFSETS, nested, ordinal)
            ordinal[0] += 1
        return size


def _footer_start(size: int, head: bytes, end: bytes) -> int:
    """Where the footer of a Parquet file of ``size`` bytes starts, from its first 4 and last
    8 bytes.

    Raises
    ------
    ValueError
        Not a Parquet file (magic numbers, footer length).
    """
    if size < 12 or head != MAGIC or end[-4:] != MAGIC:
        raise ValueError("not a Parquet file (no PAR1 magic at both ends)")
    start = size - 8 - int.from_bytes(end[:4], "little")
    if start < 4:
        raise ValueError("not a Parquet file (footer longer than the file)")
    return start


def footer_of(data: bytes) -> tuple[bytes, int]:
    """The footer bytes of a whole Parquet file's ``data`` and where they start
    (:class:`ValueError` for what is not a Parquet file)."""
    start = _footer_start(len(data), data[:4], data[-8:])
    return data[start:len(data) - 8], start


def _header(out: bytearray, fid: int, last: int, kind: int) -> None:
    if 0 < fid - last <= 15:
        out.append(((fid - last) << 4) | kind)
    else:
        out.append(kind)
        _put_zigzag(out, fid)


def concat_parquet(parts: Sequence[Path | bytes], out: BinaryIO) -> int:
    """Write to ``out`` one Parquet file holding the row groups of ``parts``, in order.

    Every part must have the same schema and key-value metadata as the first
    (:class:`SchemaMismatch` otherwise); the footer is the first part's with every row
    group, the total row count and renumbered ordinals.  Returns the number of rows.
    """
    if not parts:
        raise ValueError("no Parquet file to join")
    out.write(MAGIC)
    position = len(MAGIC)
    first: _Footer | None = None
    groups = bytearray()
    n_groups, rows, ordinal = 0, 0, [0]
    for part in parts:
        if isinstance(part, (bytes, bytearray)):
            raw, start = footer_of(part)
        else:
            raw, start = _read_footer(Path(part))
        try:
            footer = _Footer(raw)
        except (IndexError, ValueError):
            raise ValueError("not a Parquet file (its footer does not decode)") from None
        if first is None:
            first = footer
        elif (footer.span(FMD_SCHEMA), footer.span(FMD_KEY_VALUE)) != \
                (first.span(FMD_SCHEMA), first.span(FMD_KEY_VALUE)):
            name = part if not isinstance(part, (bytes, bytearray)) else "a part"
            raise SchemaMismatch(f"{name}: another schema than the first file's")
        n_groups += footer.copy_row_groups(groups, position - len(MAGIC), ordinal)
        rows += footer.num_rows
        if isinstance(part, (bytes, bytearray)):
            out.write(memoryview(part)[len(MAGIC):start])
        else:
            _copy_range(Path(part), out, len(MAGIC), start - len(MAGIC))
        position += start - len(MAGIC)
    encoded, last = bytearray(), 0
    for fid, kind, s, e in first.fields:
        _header(encoded, fid, last, kind)
        last = fid
        if fid == FMD_NUM_ROWS:
            _put_zigzag(encoded, rows)
        elif fid == FMD_ROW_GROUPS:
            if n_groups < LONG_LIST:
                encoded.append((n_groups << 4) | T_STRUCT)
            else:
                encoded.append((LONG_LIST << 4) | T_STRUCT)
                _put_varint(encoded, n_groups)
            encoded += groups
        else:
            encoded += first.buf[s:e]
    encoded.append(0)
    out.write(encoded)
    out.write(len(encoded).to_bytes(4, "little"))
    out.write(MAGIC)
    return rows


FOOTER_GUESS = 1 << 16
"""Bytes read from a file's end to find its footer in one read (a part's footer is smaller)."""


def _read_footer(path: Path) -> tuple[bytes, int]:
    """The footer bytes of the Parquet file ``path`` and where they start (reading only the end)."""
    with open(path, "rb", buffering=0) as fh:
        size = os.fstat(fh.fileno()).st_size
        head = fh.read(4)
        tail_start = max(0, size - FOOTER_GUESS)
        fh.seek(tail_start)
        tail = fh.read(size - tail_start)
        try:
            start = _footer_start(size, head, tail[-8:])
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
        if start < tail_start:
            fh.seek(start)
            return fh.read(size - 8 - start), start
        return tail[start - tail_start:len(tail) - 8], start


def _copy_range(path: Path, out: BinaryIO, offset: int, count: int) -> None:
    """Append ``count`` bytes of ``path`` from ``offset`` to ``out`` (in the kernel where it can)."""
    with open(path, "rb", buffering=0) as src:
        out.flush()
        try:
            fd = out.fileno()
        except (AttributeError, OSError, io.UnsupportedOperation):
            fd = None
        if fd is not None and hasattr(os, "copy_file_range"):
            done = 0
            while done < count:
                n = os.copy_file_range(src.fileno(), fd, count - done, offset + done)
                if n <= 0:
                    break
                done += n
            if done == count:
                out.seek(0, os.SEEK_END)
                return
            raise OSError(f"{path}: short copy ({done} of {count} bytes)")
        src.seek(offset)
        while count:
            block = src.read(min(count, 1 << 24))
            if not block:
                raise OSError(f"{path}: shorter than its footer says")
            out.write(block)
            count -= len(block)
