"""The independent Python reader (shard_reader.py, written from docs/FORMAT.md) reads shards
written by the Rust writer and checks every field of every record against values the Rust
sample tool dumps from memory; it also reads the committed golden v1 file and rejects
truncated and corrupted files."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from shard_reader import Shard, ShardError, whole_file_xxh3
from xxh3 import xxh3_64

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "crates/shard/tests/golden/v1.gshd"


@pytest.fixture(scope="module")
def sample_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("set")
    expect = out.parent / "expected.json"
    cmd = ["cargo", "run", "-q", "--locked", "-p", "geloc-shard", "--bin", "geloc-shard-sample", "--",
           str(out / "views"), "--records", "23", "--rgb-bytes", "2500", "--target-bytes", "20000",
           "--prefix", "views", "--no-fsync", "--expect-json", str(expect)]
    subprocess.run(cmd, cwd=ROOT, check=True, env=dict(os.environ))
    return out / "views", json.loads(expect.read_text())["records"]


def test_xxh3_known_vector():
    assert xxh3_64(b"") == 0x2D06800538D394C2


def test_manifest_shards_and_every_field(sample_set):
    root, expected = sample_set
    manifest = json.loads((root / "manifest.json").read_text())
    assert manifest["format"] == "geloc-shard-manifest" and manifest["version"] == 1
    assert manifest["record_count"] == len(expected) == 23
    assert len(manifest["shards"]) >= 2, "the target size forces a rollover"
    gid = 0
    for entry in manifest["shards"]:
        path = root / entry["file"]
        assert path.stat().st_size == entry["bytes"]
        assert f"{whole_file_xxh3(path):016x}" == entry["xxh3"]
        assert entry["first_record"] == gid
        shard = Shard(path)
        assert (shard.major, shard.minor) == (1, 0)
        assert shard.schema == manifest["schema"]
        assert shard.count == entry["records"]
        for i in range(shard.count):
            want = expected[gid + i]
            assert shard.key(i) == want["key"]
            assert shard.find(want["key"]) == i
            got = shard.record(i)
            assert set(got) == set(want["fields"])
            for spec in shard.schema["fields"]:
                dims, raw, value = got[spec["name"]]
                w = want["fields"][spec["name"]]
                assert dims == w["shape"], spec["name"]
                assert raw.hex() == w["hex"], spec["name"]
                if spec["dtype"] == "bytes":
                    assert value == bytes.fromhex(w["hex"])
                elif spec["dtype"] == "utf8":
                    assert value == w["values"]
                else:
                    assert value.shape == tuple(w["shape"])
                    if spec["dtype"].startswith("f"):  # JSON holds the exact f64 of each value
                        want_arr = np.array(w["values"], dtype=np.float64)
                        np.testing.assert_array_equal(value.reshape(-1).astype(np.float64), want_arr)
                    else:
                        np.testing.assert_array_equal(value.reshape(-1), np.array(w["values"], dtype=value.dtype))
        assert shard.find("no/such/key") is None
        gid += shard.count
    assert gid == manifest["record_count"]


def test_golden_v1():
    shard = Shard(GOLDEN)
    assert shard.count == 3 and shard.schema["name"] == "geloc-golden-v1"
    assert [shard.key(i) for i in range(3)] == ["golden/b/0002", "golden/a/0001", "golden/c/0000"]
    assert shard.find("golden/a/0001") == 1
    rec = shard.record(1)
    np.testing.assert_array_equal(rec["depth"][2], np.array([[2.0, 2.25, 2.5, 2.75]], dtype="<f4"))
    np.testing.assert_array_equal(rec["K"][2], [500.0, 502.5, 321.0, 240.0])
    assert rec["pts"][2].shape == (1, 4, 3) and rec["pts"][2].dtype == np.float16
    np.testing.assert_array_equal(rec["pts"][2].reshape(-1), np.arange(12) * 0.5 - 1.0)
    np.testing.assert_array_equal(rec["valid"][2], [[0, 1, 0, 1]])
    np.testing.assert_array_equal(rec["ids"][2], np.array([1, 2**64 - 2], dtype=np.uint64))
    assert rec["label"][2] == "record 1: ü"
    assert rec["jpeg"][2][:4] == b"\xff\xd8\xff\xe0"


def test_truncated_golden_is_rejected():
    data = GOLDEN.read_bytes()
    for n in list(range(0, 130)) + list(range(130, len(data), 7)):
        with pytest.raises(ShardError) as e:
            Shard(data[:n])
        assert e.value.kind == "truncated", n


def test_flipped_record_byte_names_the_record():
    data = bytearray(GOLDEN.read_bytes())
    shard = Shard(bytes(data))
    e = shard.index[2]
    data[int(e["offset"]) + int(e["length"]) // 2] ^= 0x10
    bad = Shard(bytes(data))
    bad.record(0)
    with pytest.raises(ShardError) as err:
        bad.record(2)
    assert err.value.kind == "checksum" and err.value.record == 2
