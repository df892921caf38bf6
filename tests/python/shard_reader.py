"""An independent reader of geloc shards, written from docs/FORMAT.md only.

NumPy maps the index and key-order tables without parsing; XXH3-64 comes from xxh3.py;
zstd-compressed fields are decompressed with the `zstandard` package (a binding of the
reference C library), the only dependency besides NumPy.
"""

import json
import mmap
import os

import numpy as np

from xxh3 import xxh3_64

MAGIC = b"GELOCSHD"
END_MAGIC = b"GSHDEND1"
INDEX_DTYPE = np.dtype(
    [("offset", "<u8"), ("length", "<u8"), ("xxh3", "<u8"), ("key_offset", "<u8"), ("key_len", "<u8")]
)
NUMPY_DTYPES = {
    "u8": "<u1", "i8": "<i1", "u16": "<u2", "i16": "<i2", "u32": "<u4", "i32": "<i4",
    "u64": "<u8", "i64": "<i8", "f16": "<f2", "f32": "<f4", "f64": "<f8",
}


class ShardError(Exception):
    """A rejected shard; `kind` is one of: not_a_shard, unsupported_version, unsupported,
    truncated, malformed, metadata_checksum, checksum."""

    def __init__(self, kind, message, record=None):
        super().__init__(f"{kind}: {message}")
        self.kind = kind
        self.record = record


def align8(x):
    return (x + 7) // 8 * 8


def align64(x):
    return (x + 63) // 64 * 64


def u64(buf, off):
    return int.from_bytes(buf[off:off + 8], "little")


class Shard:
    """One shard file (or bytes), validated in the order of FORMAT.md section 8."""

    def __init__(self, source):
        if isinstance(source, (bytes, bytearray)):
            self.buf = bytes(source)
        else:
            with open(source, "rb") as f:
                size = os.fstat(f.fileno()).st_size
                self.buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) if size else b""
        b = self.buf
        n = len(b)
        if n < 64:
            if MAGIC.startswith(bytes(b[:8])) or bytes(b[:8]) == MAGIC:
                raise ShardError("truncated", f"{n} bytes, shorter than the header")
            raise ShardError("not_a_shard", "bad magic")
        if bytes(b[0:8]) != MAGIC:
            raise ShardError("not_a_shard", "bad magic")
        self.major = int.from_bytes(b[8:10], "little")
        self.minor = int.from_bytes(b[10:12], "little")
        if self.major != 1:
            raise ShardError("unsupported_version", f"{self.major}.{self.minor}")
        if u64(b, 56) != xxh3_64(b[0:56]):
            raise ShardError("metadata_checksum", "header_xxh3")
        if u64(b, 16) != 0:
            raise ShardError("unsupported", "unknown flags")
        header_len = int.from_bytes(b[12:16], "little")
        schema_len = u64(b, 32)
        self.data_offset = u64(b, 40)
        if header_len != 64 or u64(b, 24) != 64 or self.data_offset != align64(64 + schema_len):
            raise ShardError("malformed", "header fields")
        if n < self.data_offset + 64:
            raise ShardError("truncated", "too short for schema and footer")
        foot = b[n - 64:n]
        if bytes(foot[56:64]) != END_MAGIC:
            raise ShardError("truncated", "no footer")
        (self.count, self.index_offset, self.order_offset, self.keys_offset, self.keys_len,
         file_len, meta_xxh3) = (u64(foot, 8 * i) for i in range(7))
        if file_len != n:
            raise ShardError("truncated", f"footer says {file_len} bytes, file has {n}")
        ok = (self.index_offset >= self.data_offset and self.index_offset % 8 == 0
              and self.order_offset == self.index_offset + 40 * self.count
              and self.keys_offset == self.order_offset + 8 * self.count
              and self.keys_offset + align8(self.keys_len) + 64 == n)
        if not ok:
            raise ShardError("malformed", "footer offsets")
        if xxh3_64(bytes(b[0:self.data_offset]) + bytes(b[self.index_offset:n - 16])) != meta_xxh3:
            raise ShardError("metadata_checksum", "meta_xxh3")
        self.schema = json.loads(bytes(b[64:64 + schema_len]).decode("utf-8"))
        self.index = np.frombuffer(b, dtype=INDEX_DTYPE, count=self.count, offset=self.index_offset)
        self.order = np.frombuffer(b, dtype="<u8", count=self.count, offset=self.order_offset)
        self._check_tables()

    def _check_tables(self):
        idx = self.index
        if self.count:
            ends = idx["offset"] + idx["length"]
            starts = np.concatenate([[self.data_offset], ends[:-1]]).astype(np.uint64)
            if not (np.array_equal(idx["offset"], starts) and int(ends[-1]) == self.index_offset):
                raise ShardError("malformed", "records not contiguous")
            kends = idx["key_offset"] + idx["key_len"]
            kstarts = np.concatenate([[0], kends[:-1]]).astype(np.uint64)
            if not np.array_equal(idx["key_offset"], kstarts) or int(kends[-1]) != self.keys_len:
                raise ShardError("malformed", "keys not contiguous")
            if not np.array_equal(np.sort(self.order), np.arange(self.count, dtype=np.uint64)):
                raise ShardError("malformed", "key order is not a permutation")
        keys = [self.key(int(i)).encode() for i in self.order]
        if any(a >= b for a, b in zip(keys, keys[1:])):
            raise ShardError("malformed", "keys not strictly sorted")

    def key(self, i):
        e = self.index[i]
        start = self.keys_offset + int(e["key_offset"])
        return bytes(self.buf[start:start + int(e["key_len"])]).decode("utf-8")

    def find(self, key):
        """Record id of `key` by binary search over the key order table, or None."""
        target = key.encode()
        lo, hi = 0, self.count
        while lo < hi:
            mid = (lo + hi) // 2
            rid = int(self.order[mid])
            k = self.key(rid).encode()
            if k == target:
                return rid
            if k < target:
                lo = mid + 1
            else:
                hi = mid
        return None

    def record_bytes(self, i):
        e = self.index[i]
        off, length = int(e["offset"]), int(e["length"])
        rec = bytes(self.buf[off:off + length])
        if xxh3_64(rec) != int(e["xxh3"]):
            raise ShardError("checksum", f"record {i}", record=i)
        return rec

    def record(self, i):
        """Decode record `i` into {field name: (shape, raw bytes, value)}; value is a NumPy
        array of that shape, `bytes`, or `str`."""
        rec = self.record_bytes(i)
        fields = self.schema["fields"]
        dirs, pos = [], 0
        for f in fields:
            stored_len, raw_len = u64(rec, pos), u64(rec, pos + 8)
            rank = len(f["shape"])
            dims = [int.from_bytes(rec[pos + 16 + 4 * j:pos + 20 + 4 * j], "little") for j in range(rank)]
            pos += 16 + 4 * rank
            dirs.append((stored_len, raw_len, dims))
        payload = align8(pos)
        if any(rec[pos:payload]):
            raise ShardError("malformed", "nonzero directory padding")
        out = {}
        for f, (stored_len, raw_len, dims) in zip(fields, dirs):
            for d, s in zip(dims, f["shape"]):
                if s is not None and d != s:
                    raise ShardError("malformed", f"{f['name']}: dim {d} != {s}")
            data = rec[payload:payload + stored_len]
            if len(data) != stored_len:
                raise ShardError("malformed", f"{f['name']}: payload past the record")
            if any(rec[payload + stored_len:payload + align8(stored_len)]):
                raise ShardError("malformed", f"{f['name']}: nonzero payload padding")
            payload += align8(stored_len)
            if f["compression"] == "none":
                raw = data
            else:
                import zstandard

                raw = zstandard.ZstdDecompressor().decompress(data, max_output_size=raw_len)
            if len(raw) != raw_len:
                raise ShardError("malformed", f"{f['name']}: raw length")
            dt = f["dtype"]
            if dt == "bytes":
                value = raw
            elif dt == "utf8":
                value = raw.decode("utf-8")
            else:
                arr = np.frombuffer(raw, dtype=NUMPY_DTYPES[dt])
                if arr.size != int(np.prod(dims, dtype=np.int64)):
                    raise ShardError("malformed", f"{f['name']}: size does not match shape")
                value = arr.reshape(dims)
            out[f["name"]] = (dims, raw, value)
        if payload != len(rec):
            raise ShardError("malformed", "record length")
        return out


def whole_file_xxh3(path):
    with open(path, "rb") as f:
        return xxh3_64(f.read())
