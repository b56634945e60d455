"""Parquet files joined byte for byte (clfstudy.store.footer): what every reader reads back is
exactly the concatenation of the parts, and the footer agrees with an independent decoder."""
from __future__ import annotations

import io
import struct

import duckdb
import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings, strategies as st

from clfstudy.store import footer


# ----------------------------------------------------------------- a reference decoder / encoder
# A second, independent implementation of the compact protocol: it decodes the whole footer
# into nested lists, moves the offsets there, and encodes it again.
def _decode(buf, pos=0):
    def varint():
        nonlocal pos
        shift = result = 0
        while True:
            b = buf[pos]
            pos += 1
            result |= (b & 0x7F) << shift
            shift += 7
            if not b & 0x80:
                return result

    def zigzag():
        n = varint()
        return (n >> 1) ^ -(n & 1)

    def value(kind):
        nonlocal pos
        if kind == 3:
            pos += 1
            return buf[pos - 1]
        if kind in (4, 5, 6):
            return zigzag()
        if kind == 7:
            pos += 8
            return struct.unpack("<d", buf[pos - 8:pos])[0]
        if kind == 8:
            n = varint()
            pos += n
            return bytes(buf[pos - n:pos])
        if kind in (9, 10):
            head = buf[pos]
            pos += 1
            size, elem = head >> 4, head & 15
            if size == 15:
                size = varint()
            return elem, [value(elem) if elem > 2 else value(3) for _ in range(size)]
        if kind == 12:
            return fields()
        raise AssertionError(kind)

    def fields():
        nonlocal pos
        out, last = [], 0
        while buf[pos]:
            head = buf[pos]
            pos += 1
            fid = last + (head >> 4) if head >> 4 else zigzag()
            kind = head & 15
            out.append([fid, kind, kind == 1 if kind <= 2 else value(kind)])
            last = fid
        pos += 1
        return out

    return fields()


def _encode(fields):
    out = bytearray()

    def varint(n):
        while n >= 0x80:
            out.append((n & 0x7F) | 0x80)
            n >>= 7
        out.append(n)

    def value(kind, v):
        if kind == 3:
            out.append(v)
        elif kind in (4, 5, 6):
            varint((v << 1) ^ (v >> 63))
        elif kind == 7:
            out.extend(struct.pack("<d", v))
        elif kind == 8:
            varint(len(v))
            out.extend(v)
        elif kind in (9, 10):
            elem, items = v
            out.append((min(len(items), 15) << 4) | elem)
            if len(items) >= 15:
                varint(len(items))
            for item in items:
                value(elem if elem > 2 else 3, item)
        elif kind == 12:
            struct_(v)

    def struct_(fs):
        last = 0
        for fid, kind, v in fs:
            wire = (1 if v else 2) if kind <= 2 else kind
            if 0 < fid - last <= 15:
                out.append(((fid - last) << 4) | wire)
            else:
                out.append(wire)
                varint((fid << 1) ^ (fid >> 63))
            if kind > 2:
                value(kind, v)
            last = fid
        out.append(0)

    struct_(fields)
    return bytes(out)


def _get(fs, fid):
    return next(f for f in fs if f[0] == fid)


def _reference_footer(parts: list[bytes]) -> bytes:
    """The joined footer, built the slow, obvious way."""
    head, groups, rows, position = None, [], 0, 4
    for data in parts:
        raw, start = footer.footer_of(data)
        meta = _decode(raw)
        head = head or meta
        by = position - 4
        for group in _get(meta, 4)[2][1]:
            for f in group:
                if f[0] == 5 and f[2] > 0:
                    f[2] += by
            for chunk in _get(group, 1)[2][1]:
                for f in chunk:
                    if f[0] in (2, 4, 6) and f[2] > 0:
                        f[2] += by
                    if f[0] == 3:
                        for g in f[2]:
                            if g[0] in (9, 10, 11, 14) and g[2] > 0:
                                g[2] += by
            groups.append(group)
        rows += _get(meta, 3)[2]
        position += start - 4
    for k, group in enumerate(groups):
        for f in group:
            if f[0] == 7:
                f[2] = k
    out = []
    for f in head:
        if f[0] == 3:
            f = [3, f[1], rows]
        elif f[0] == 4:
            f = [4, f[1], (12, groups)]
        out.append(f)
    return _encode(out)


# ----------------------------------------------------------------- parts like the store's
def _part(seed: int, n: int, groups: int, *, extra: bool = False) -> tuple[pa.Table, bytes]:
    rng = np.random.default_rng(seed)
    ids = np.repeat([f"{seed:04d}{k:012x}" for k in range(groups)], -(-n // groups))[:n]
    cols = {"case_id": pa.array(ids), "model": pa.array(["full"] * n),
            "t": pa.array(np.arange(n) * 0.05),
            "x": pa.array(rng.normal(size=n), mask=rng.random(n) < 0.1),
            "flag": pa.array(rng.random(n) < 0.5)}
    if extra:
        cols["y"] = pa.array(rng.normal(size=n))
    table = pa.table(cols).replace_schema_metadata({"units": '{"t": "s"}'})
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="lz4", use_dictionary=["case_id", "model"],
                   write_statistics=["case_id", "model", "t"], row_group_size=max(1, n // groups))
    return table, buf.getvalue()


def _join(parts: list[bytes]) -> bytes:
    out = io.BytesIO()
    footer.concat_parquet(parts, out)
    return out.getvalue()


@pytest.mark.parametrize("n_parts, groups", [(1, 1), (3, 2), (7, 4)])  # 28 row groups: a long list
def test_every_reader_reads_the_concatenation_of_the_parts(tmp_path, n_parts, groups):
    made = [_part(seed, 200 + 37 * seed, groups) for seed in range(n_parts)]
    path = tmp_path / "joined.parquet"
    path.write_bytes(_join([data for _, data in made]))
    want = pa.concat_tables([table for table, _ in made])
    got = pq.read_table(path)
    assert got.equals(want)
    assert got.schema.metadata == want.schema.metadata
    meta = pq.ParquetFile(path).metadata
    n_groups = sum(pq.ParquetFile(io.BytesIO(data)).metadata.num_row_groups for _, data in made)
    assert meta.num_rows == want.num_rows and meta.num_row_groups == n_groups >= n_parts * groups
    pl_got = pl.read_parquet(path)
    assert pl_got.height == want.num_rows
    assert np.allclose(pl_got["x"].fill_null(0).to_numpy(), want["x"].fill_null(0).to_numpy())
    sums = duckdb.sql(f"SELECT count(*), count(x), sum(x), sum(flag::int), max(case_id) "
                      f"FROM read_parquet('{path}')").fetchall()[0]
    x = want["x"].to_numpy(zero_copy_only=False)
    assert sums[:2] == (want.num_rows, want.num_rows - want["x"].null_count)
    assert sums[2] == pytest.approx(np.nansum(x))
    assert sums[3] == int(np.sum(want["flag"].to_numpy(zero_copy_only=False)))
    assert sums[4] == max(want["case_id"].to_pylist())


def test_the_footer_equals_the_reference_decoders():
    parts = [_part(seed, 300, 3)[1] for seed in range(5)]
    joined = _join(parts)
    raw, _ = footer.footer_of(joined)
    assert raw == _reference_footer(parts)
    for data in parts:  # the reference decoder itself: every footer decodes and encodes back
        raw, _ = footer.footer_of(data)
        assert _encode(_decode(raw)) == raw


def test_a_row_group_filter_reads_one_group_per_part(tmp_path):
    import pyarrow.dataset as ds

    made = [_part(seed, 400, 4) for seed in range(3)]
    path = tmp_path / "joined.parquet"
    path.write_bytes(_join([data for _, data in made]))
    wanted = made[1][0]["case_id"][150].as_py()
    fragment = next(iter(ds.dataset(path).get_fragments()))
    groups = fragment.split_by_row_group(ds.field("case_id") == wanted)
    assert len(groups) == 1
    rows = ds.dataset(path).to_table(filter=ds.field("case_id") == wanted)
    assert set(rows["case_id"].to_pylist()) == {wanted} and rows.num_rows == 100


def test_another_schema_is_refused():
    with pytest.raises(footer.SchemaMismatch, match="another schema than the first file's"):
        _join([_part(0, 100, 1)[1], _part(1, 100, 1, extra=True)[1]])


@pytest.mark.parametrize("data, match", [(b"", "no PAR1 magic"), (b"PAR1" + b"\0" * 20 + b"PAR1", "footer"),
                                         (b"PAR1\x00\x00\x00\x7fPAR1", "footer longer")])
def test_not_a_parquet_file_is_an_error(data, match):
    with pytest.raises(ValueError, match=match):
        _join([data])


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 300), st.integers(1, 6)), min_size=1, max_size=5))
def test_joining_any_parts_equals_concatenating_their_tables(shapes):
    made = [_part(seed, n, min(groups, n)) for seed, (n, groups) in enumerate(shapes)]
    joined = _join([data for _, data in made])
    got = pq.read_table(io.BytesIO(joined))
    assert got.equals(pa.concat_tables([table for table, _ in made]))
    assert footer.footer_of(joined)[0] == _reference_footer([data for _, data in made])
