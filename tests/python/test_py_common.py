"""Shared fixture of the geloc Python tests: a real training-shard set and pair table written
by the Rust builder (geloc.write_synthetic_set), and the mixture spec used over it."""

import atexit
import pathlib
import shutil
import tempfile

import pytest

geloc = pytest.importorskip("geloc")

# 4 scenes x 6 frames, pairs (i, i + 1): 10 co3d pairs, 10 scannetpp pairs.
MIX_TOML = """
name = "pytest"
seed = 5
[[dataset]]
name = "co3d"
n = 24
[[dataset]]
name = "scannetpp"
repeat = 2
"""
MIX_DUST3R = "24 @ Co3d(split='train') + 2 * ScanNetpp(split='train')"
GLOBAL_BATCH = 8

_CACHE = {}


def synthetic_set():
    """(manifest, table, toml path) of the shared set, built once per process."""
    if "set" not in _CACHE:
        d = pathlib.Path(tempfile.mkdtemp(prefix="geloc-py-"))
        atexit.register(shutil.rmtree, d, True)
        manifest, table = geloc.write_synthetic_set(str(d), scenes=4, frames=6, seed=3)
        toml = d / "mix.toml"
        toml.write_text(MIX_TOML)
        _CACHE["set"] = (str(manifest), str(table), str(toml))
    return _CACHE["set"]


def plan():
    _, table, toml = synthetic_set()
    return geloc.Plan.from_toml(toml, [table], GLOBAL_BATCH)
