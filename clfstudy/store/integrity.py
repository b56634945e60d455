"""The integrity checks of the store's Parquet files: page checksums verified on every read, file and schema digests, and footers bounded before anything is decoded.

Every Parquet file the store writes carries a CRC of each data page
(:data:`~clfstudy.store.durable.PAGE_CHECKSUMS`) and every read verifies them
(:data:`VERIFY_PAGES`).  Page checksums do not cover the footer (the schema, the row
groups' offsets and the statistics the readers prune by), so the digest of each committed
file (:func:`file_digest`, every byte) is recorded where it is checked: a batch's runs part
records those of its pairs and trajectory parts and the digest of its own columns
(:func:`schema_digest`); the manifest of a complete study records those of the tables and of
every trajectory file.
"""
from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa

from .durable import NOFOLLOW

__all__ = ["MAX_DECODED_BYTES", "VERIFY_PAGES", "digest_problem", "file_digest", "footer_problem",
           "recorded", "schema_digest"]

VERIFY_PAGES = {"page_checksum_verification": True}
"""Read options of every Parquet read of the store: a damaged page is an error, never a value."""
DIGEST_BYTES = 16
"""Size of a file digest (BLAKE2b) [bytes]."""
DIGEST_CHUNK = 1 << 20
"""Bytes read at a time while a file is digested [bytes]."""
MAX_DECODED_BYTES = 256 << 20
"""The most a column chunk of a trajectory file may decode to, bounded from its footer [bytes]:
a dictionary-encoded chunk at most its rows times its uncompressed size (each row one entry
of the dictionary), another its uncompressed size.  The store's chunks stay far below (a row
group holds about :data:`~clfstudy.store.writer.ROW_GROUP_BYTES`); a planted file of a few
rows that decode to megabytes each is refused before anything is read."""

def file_digest(path: str | os.PathLike) -> str:
    """The BLAKE2b digest (hex, :data:`DIGEST_BYTES` bytes) of the file at ``path``, read
    without following a link; it covers every byte, the Parquet footer too."""
    digest = hashlib.blake2b(digest_size=DIGEST_BYTES)
    fd = os.open(path, os.O_RDONLY | NOFOLLOW | getattr(os, "O_CLOEXEC", 0))
    try:
        while chunk := os.read(fd, DIGEST_CHUNK):
            digest.update(chunk)
    finally:
        os.close(fd)
    return digest.hexdigest()


def _type_text(kind: pa.DataType) -> str:
    """An Arrow type as text, without the names of list items (Parquet names them its way)."""
    if pa.types.is_list(kind) or pa.types.is_large_list(kind) or pa.types.is_fixed_size_list(kind):
        return f"list<{_type_text(kind.value_type)}>"
    if pa.types.is_struct(kind):
        return "struct<" + ", ".join(f"{kind.field(i).name}: {_type_text(kind.field(i).type)}"
                                     for i in range(kind.num_fields)) + ">"
    return str(kind)


def schema_digest(schema: pa.Schema) -> str:
    """A digest of a table's column names and Arrow types (metadata aside)."""
    text = json.dumps([[f.name, _type_text(f.type)] for f in schema])
    return hashlib.blake2b(text.encode(), digest_size=DIGEST_BYTES).hexdigest()


def digest_problem(path: Path, expected: Any) -> str | None:
    """What is wrong with ``path`` against its recorded digest ``expected``, or ``None``."""
    if not isinstance(expected, str):
        return "no digest recorded"
    try:
        found = file_digest(path)
    except OSError as exc:
        return f"unreadable ({exc.strerror or exc})"
    if found != expected:
        return "its bytes differ from the ones written (digest mismatch)"
    return None


def footer_problem(metadata: Any) -> str | None:
    """What is wrong with a Parquet footer (:class:`pyarrow.parquet.FileMetaData`) before any
    value is decoded: a column chunk whose decoded size may exceed :data:`MAX_DECODED_BYTES`
    (see there); ``None`` when it is sound."""
    for g in range(metadata.num_row_groups):
        group = metadata.row_group(g)
        for c in range(group.num_columns):
            chunk = group.column(c)
            size = max(0, int(chunk.total_uncompressed_size))
            if any("DICTIONARY" in str(e) for e in chunk.encodings):
                size *= max(1, group.num_rows)
            if size > MAX_DECODED_BYTES:
                return (f"column {chunk.path_in_schema} of row group {g} may decode to {size} bytes "
                        f"({group.num_rows} rows), more than the {MAX_DECODED_BYTES} clfstudy reads "
                        f"of one column chunk")
    return None

def recorded(mapping: Mapping[str, Any] | None, key: str) -> Any:
    """The digest recorded under ``key`` in ``mapping`` (None when absent or not a mapping)."""
    return mapping.get(key) if isinstance(mapping, Mapping) else None
