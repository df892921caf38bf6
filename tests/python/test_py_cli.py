"""Training shards written by the Rust CLI (`geloc synth --layout` -> `geloc ingest` ->
`geloc pairs mine` -> `geloc build`) read through the Python package:

* `geloc.Shards` / `PairDataset` / `Reader.read_pairs` deliver exactly what the Rust reader
  delivers (dumped by `cargo run --example dump_pairs` of geloc-train), array for array;
* the stored fields behind those pairs, read by the independent reader `shard_reader.py`
  (written from docs/FORMAT.md), give the delivered K, points, validity and pose by the crop
  rule of docs/TRAINING_SHARDS.md;
* for the same seed, `geloc.Plan` + `BatchSampler` yield the same pair sequence (and bucket
  per batch, and plan hash) as `geloc plan show --json` on the same pair tables, for several
  epochs, ranks and world sizes.

The `geloc` binary is `$GELOC_BIN` (scripts/test.sh exports it) or built with cargo.
"""

import json
import os
import pathlib
import shutil
import subprocess
import tempfile

import numpy as np
import pytest

geloc = pytest.importorskip("geloc")
from geloc.dataset import view_key  # noqa: E402
from shard_reader import Shard  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
# (layout, width, height): a landscape, a portrait and a no-depth dataset.
LAYOUTS = [("co3d", 640, 480), ("arkitscenes", 480, 640), ("realestate10k", 640, 360)]
SHORT_SIDES = (384, 336, 288, 256, 160)
MIX = """
name = "cli-test"
seed = 11
buckets = ["512x384", "512x336", "512x288", "512x256", "512x160"]
[[dataset]]
name = "co3d"
split = "all"
n = 20
[[dataset]]
name = "arkitscenes"
split = "all"
n = 12
[[dataset]]
name = "realestate10k"
split = "all"
n = 8
"""
BATCH = 8


def cargo_executable(args):
    """Build a cargo target and return the path of its executable."""
    out = subprocess.run(
        ["cargo", "build", "-q", "--locked", "--message-format=json-render-diagnostics", *args],
        cwd=ROOT, check=True, capture_output=True, text=True,
    ).stdout
    exe = None
    for line in out.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("executable"):
            exe = msg["executable"]
    assert exe, f"cargo build {args} produced no executable"
    return exe


def tool(env_name, cargo_args):
    path = os.environ.get(env_name)
    if path:
        assert os.access(path, os.X_OK), f"${env_name}={path} is not an executable"
        return path
    return cargo_executable(cargo_args)


def run(*args):
    res = subprocess.run([str(a) for a in args], capture_output=True, text=True)
    assert res.returncode == 0, f"{args}: exit {res.returncode}\n{res.stderr}"
    return res.stdout


@pytest.fixture(scope="module")
def cli_set():
    """(geloc binary, manifest, pair-table dir, mixture path), built by the CLI."""
    exe = tool("GELOC_BIN", ["-p", "geloc", "--bin", "geloc"])
    d = pathlib.Path(tempfile.mkdtemp(prefix="geloc-cli-"))
    try:
        stores = []
        for name, w, h in LAYOUTS:
            raw, store = d / "raw" / name, d / "store" / name
            run(exe, "synth", "--layout", name, "--scenes", 2, "--frames", 6, "--width", w,
                "--height", h, "--seed", 4, "--out", raw)
            run(exe, "ingest", "--dataset", name, "--root", raw, "--out", store,
                "--threads", 1, "--quiet")
            # RealEstate10K has no depth: frame-gap pairs instead of covisibility.
            rule = "co3d" if name == "realestate10k" else "covisibility"
            run(exe, "pairs", "mine", "--store", store, "--out", d / "pairs", "--rule", rule)
            stores += ["--store", store]
        tables = sorted((d / "pairs").glob("*.parquet"))
        assert {t.stem for t in tables} == {n for n, _, _ in LAYOUTS}, tables
        table_args = [a for t in tables for a in ("--pairs", t)]
        run(exe, "build", *stores, *table_args, "--out", d / "shards",
            "--shard-bytes", 600_000)
        mix = d / "mix.toml"
        mix.write_text(MIX)
        yield exe, d / "shards" / "manifest.json", d / "pairs", mix
    finally:
        shutil.rmtree(d, ignore_errors=True)


def py_plan(cli_set):
    _, _, pairs, mix = cli_set
    return geloc.Plan.from_toml(str(mix), sorted(str(t) for t in pairs.glob("*.parquet")), BATCH)


def cli_plan(cli_set, epoch, rank, world):
    exe, _, pairs, mix = cli_set
    out = run(exe, "plan", "show", "--mixture", mix, "--tables", pairs, "--epoch", epoch,
              "--rank", rank, "--world", world, "--batch", BATCH, "--steps", 10_000, "--json")
    return json.loads(out)


def short_of(bucket):
    w, h = (int(x) for x in bucket.split("x"))
    return min(w, h)


def test_python_plan_equals_cli_plan(cli_set):
    plan = py_plan(cli_set)
    checked = 0
    for epoch in (0, 1, 5):
        for world in (1, 2, 4):
            for rank in range(world):
                doc = cli_plan(cli_set, epoch, rank, world)
                assert int(doc["plan_hash"], 16) == plan.hash
                assert doc["steps"] == plan.steps(epoch)
                sampler = geloc.BatchSampler(plan, rank=rank, world=world)
                sampler.set_epoch(epoch)
                batches = list(sampler)
                assert len(batches) == len(doc["batches"]) == doc["steps"] > 0
                for b, want in zip(batches, doc["batches"]):
                    assert {short for _, short in b} == {short_of(want["bucket"])}
                    got = [plan.pair_keys(i) for i, _ in b]
                    exp = [(it["dataset"], it["scene"], it["view_a"], it["view_b"])
                           for it in want["items"]]
                    assert got == exp
                    checked += len(got)
    assert checked > 0


def npy(d, name):
    return np.load(d / f"{name}.npy")


def eq(a, b, what):
    """Exact equality, NaN equal to NaN, same dtype and shape."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, (what, a.dtype, b.dtype, a.shape, b.shape)
    np.testing.assert_array_equal(a, b, err_msg=what)


def planned_pairs(plan, epoch):
    """[(short, [(pair index, key_a, key_b)])] per step of `epoch` (world 1)."""
    out = []
    s = geloc.BatchSampler(plan)
    s.set_epoch(epoch)
    for batch in s:
        items = []
        for i, short in batch:
            d, sc, a, b = plan.pair_keys(i)
            items.append((i, view_key(d, sc, a), view_key(d, sc, b)))
        out.append((batch[0][1], items))
    return out


def independent_record(manifest, key):
    """The fields of view `key` read by shard_reader.py (not the geloc package)."""
    doc = json.loads(manifest.read_text())
    for entry in doc["shards"]:
        shard = Shard(manifest.parent / entry["file"])
        i = shard.find(key)
        if i is not None:
            return {k: v[2] for k, v in shard.record(i).items()}
    raise KeyError(key)


def test_python_reads_equal_rust_reader_dump(cli_set, tmp_path):
    exe, manifest, _, _ = cli_set
    dump_exe = tool("GELOC_DUMP_PAIRS", ["-p", "geloc-train", "--example", "dump_pairs"])
    plan = py_plan(cli_set)
    ds = geloc.PairDataset(geloc.Shards(str(manifest)), plan)
    reader = geloc.Reader(str(manifest))
    assert len(reader.shard_paths()) >= 2, "the small target size forces several shards"
    steps = planned_pairs(plan, 0)
    # Steps covering as many buckets as the epoch has, and every dataset.
    chosen, seen = [], set()
    for short, items in steps:
        if short not in seen:
            seen.add(short)
            chosen.append((short, items))
    datasets = {k.split("/")[0] for _, items in chosen for _, k, _ in items}
    assert datasets == {n for n, _, _ in LAYOUTS} and len(seen) >= 3, (datasets, seen)
    independent_checked = set()
    for step, (short, items) in enumerate(chosen):
        out = tmp_path / f"step{step}"
        run(dump_exe, manifest, out, short, *[f"{a},{b}" for _, a, b in items])
        meta = json.loads((out / "pairs.json").read_text())["pairs"]
        for j, (index, ka, kb) in enumerate(items):
            pre = f"pair{j}_"
            m = meta[j]
            assert (m["view1"]["key"], m["view2"]["key"]) == (ka, kb)
            i1, i2 = ds.shards.find(ka), ds.shards.find(kb)
            assert (i1, i2) == (m["view1"]["id"], m["view2"]["id"])
            # 1. The raw pair dict of the native reader.
            p = ds.shards.pair(i1, i2, short)
            for n in (1, 2):
                for f in ("rgb", "points", "valid", "k", "world_from_cam"):
                    eq(p[f"{f}{n}"], npy(out, f"{pre}{f}{n}"), f"{ka} {f}{n}")
                v = m[f"view{n}"]
                assert p[f"key{n}"] == v["key"] and p[f"has_depth{n}"] == v["has_depth"]
                assert p[f"metric{n}"] == v["metric"]
            for f in ("cam2_from_cam1", "cam1_from_cam2"):
                eq(p[f], npy(out, pre + f), f)
            if m["corr"]:
                for f in ("corr_pixels", "corr_in_image", "corr_depth_ok"):
                    eq(p[f], npy(out, pre + f), f)
            else:
                assert p["corr_pixels"] is None
                assert not (m["view1"]["has_depth"] and m["view2"]["has_depth"])
            # 2. The DUSt3R view dicts of PairDataset (the same values, converted).
            views = ds[(index, short)]
            for n, v in ((1, views[0]), (2, views[1])):
                rgb = npy(out, f"{pre}rgb{n}")
                assert v["true_shape"].tolist() == list(rgb.shape[:2])
                back = np.round((v["img"].transpose(1, 2, 0) + 1) * 127.5).astype(np.uint8)
                eq(back, rgb, f"{ka} img{n}")
                fx, fy, cx, cy = npy(out, f"{pre}k{n}")
                k33 = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=np.float32)
                eq(v["camera_intrinsics"], k33, "camera_intrinsics")
                eq(v["camera_pose"], npy(out, f"{pre}world_from_cam{n}").astype(np.float32),
                   "camera_pose")
                eq(v["pts3d"], npy(out, f"{pre}points{n}"), "pts3d")
                eq(v["valid_mask"], npy(out, f"{pre}valid{n}").astype(bool), "valid_mask")
                assert v["instance"] == (ka, kb)[n - 1]
                assert v["dataset"] == ka.split("/")[0]
                assert v["is_metric_scale"] == m[f"view{n}"]["metric"]
                eq(v["cam2_from_cam1"], npy(out, pre + "cam2_from_cam1").astype(np.float32),
                   "cam2_from_cam1")
            if m["corr"]:
                eq(views[0]["corr_pixels"], npy(out, pre + "corr_pixels"), "corr_pixels")
                eq(views[0]["corr_valid"], npy(out, pre + "corr_depth_ok").astype(bool),
                   "corr_valid")
            else:
                assert "corr_pixels" not in views[0]
            # 3. Independent reading of the stored fields (first time each view is seen).
            for n in (1, 2):
                v = m[f"view{n}"]
                if v["key"] in independent_checked or len(independent_checked) >= 8:
                    continue
                independent_checked.add(v["key"])
                check_stored_fields(manifest, v, short, out, f"{pre}", n)
        # 4. The batch reader from Python equals the batch reader dumped by Rust.
        ids = [(ds.shards.find(a), ds.shards.find(b)) for _, a, b in items]
        rb = reader.read_pairs(ids, short)
        for f, arr in rb.items():
            eq(arr, npy(out, f"batch_{f}"), f"batch {f}")
    assert len(independent_checked) >= 4


def check_stored_fields(manifest, v, short, out, pre, n):
    """The delivered K / points / valid / pose of view `n` of a dumped pair follow from the
    stored record by the crop rule of docs/TRAINING_SHARDS.md section 1."""
    rec = independent_record(manifest, v["key"])
    cw, ch = (int(x) for x in rec["size"])
    assert [cw, ch] == v["canonical_size"] and max(cw, ch) == 512
    flags = int(rec["flags"])
    assert bool(flags & 1) == v["metric"] and bool(flags & 2) == v["has_depth"]
    portrait = bool(flags & 4)
    assert portrait == v["portrait"] == (ch > cw)
    s_max = min(cw, ch)
    off = (s_max - short) // 2 // 8 * 8
    left, top = (off, 0) if portrait else (0, off)
    w, h = (short, 512) if portrait else (512, short)
    assert v["crop"] == [left, top, w, h]
    mask = int(rec["buckets"])
    assert mask & (1 << SHORT_SIDES.index(short))
    fx, fy, cx, cy = rec["K"]
    eq(npy(out, f"{pre}k{n}"), np.array([fx, fy, cx - left, cy - top]), "K by the crop rule")
    eq(npy(out, f"{pre}world_from_cam{n}"), rec["world_from_cam"].astype("<f8"), "pose")
    assert npy(out, f"{pre}rgb{n}").shape == (h, w, 3)
    meta = json.loads(rec["meta"])
    assert f"{meta['dataset']}/{meta['scene']}/{meta['frame']}" == v["key"]
    if v["has_depth"]:
        pts = rec["points"].astype(np.float32)
        grid = pts[top // 8: (top + h) // 8, left // 8: (left + w) // 8]
        eq(npy(out, f"{pre}points{n}"), grid, "points by the crop rule")
        val = rec["valid"][top // 8: (top + h) // 8, left // 8: (left + w) // 8]
        eq(npy(out, f"{pre}valid{n}"), val.astype(np.uint8), "valid by the crop rule")
        # Invalid points are NaN, valid ones in front of the camera.
        assert np.isnan(grid[val == 0]).all() and (grid[val == 1][:, 2] > 0).all()
    else:
        assert rec["points"].shape == (0, 0, 3) and npy(out, f"{pre}points{n}").size == 0


def write_pnpb(path, problems):
    """PNPB v1 (shared/bench/pnp/README.md, crates/corr3d2d pnpb.rs) of `problems`: dicts with
    seed, K, R, t (ground truth), R_prior, t_prior, X1, x2, w, outlier. Empty depth grid."""
    import struct

    out = bytearray(b"PNPB" + struct.pack("<III", 1, len(problems), 16))
    for p in problems:
        n = len(p["X1"])
        size = (64 + 8 * (42 + 10 * n) + n + 7) // 8 * 8
        start = len(out)
        out += b"PNPR" + struct.pack("<IQ8I2d", size, p["seed"], 640, 480, 8, 0, 0, n, 0, 0,
                                     0.3, 0.3)
        f64 = lambda a: np.ascontiguousarray(a, dtype="<f8").tobytes()  # noqa: E731
        out += f64(p["K"]) + f64(p["K"]) + f64(p["R"]) + f64(p["t"])
        out += f64(p["R_prior"]) + f64(p["t_prior"])
        out += f64(p["X1"]) + f64(p["x2"]) + f64(p["x2"]) + f64(np.zeros((n, 2))) + f64(p["w"])
        out += np.asarray(p["outlier"], dtype=np.uint8).tobytes()
        out += bytes(size - (len(out) - start))
    pathlib.Path(path).write_bytes(bytes(out))


def read_pnp_csv(path):
    lines = pathlib.Path(path).read_text().splitlines()
    cols = lines[0].split(",")
    return [dict(zip(cols, line.split(","))) for line in lines[1:]]


def test_weighted_ransac_from_python_equals_the_cli(tmp_path):
    """`geloc pnp` (Rust, problem i seeded problem_seed(--seed, record seed)) and
    geloc.weighted_ransac_pnp with the same seeds give bit-identical poses, inlier counts,
    iterations and scores, in both modes, single calls and batches."""
    from test_py_geometry import K, pose, problem, rot

    exe = tool("GELOC_BIN", ["-p", "geloc", "--bin", "geloc"])
    probs = []
    for i in range(6):
        pts, px, w, gt, bad = problem(100 + i, n=250, outliers=0.2 + 0.1 * (i % 3))
        w = np.random.default_rng(i).uniform(0.5, 1.5, len(w))
        w /= w.sum()
        prior = pose(rot([0.3, 1, 0], 1.5 + i) @ gt[:3, :3], gt[:3, 3] + 0.02 * i)
        probs.append({"seed": i, "K": K, "R": gt[:3, :3], "t": gt[:3, 3],
                      "R_prior": prior[:3, :3], "t_prior": prior[:3, 3], "X1": pts, "x2": px,
                      "w": w, "outlier": bad, "prior": prior})
    probs.append({**probs[0], "seed": 6, "X1": probs[0]["X1"][:30], "x2": probs[0]["x2"][:30],
                  "w": np.full(30, 1 / 30), "outlier": probs[0]["outlier"][:30]})  # too few
    pnpb = tmp_path / "p.pnpb"
    write_pnpb(pnpb, probs)
    base = 9
    for mode in ("paper", "robust"):
        csv = tmp_path / f"{mode}.csv"
        run(exe, "pnp", "--input", pnpb, "--mode", mode, "--seed", base, "--out", csv)
        rows = read_pnp_csv(csv)
        assert len(rows) == len(probs)
        batch = geloc.weighted_ransac_pnp(
            [p["X1"] for p in probs], [p["x2"] for p in probs], [K] * len(probs),
            [p["w"] for p in probs], [p["prior"] for p in probs], mode=mode, seed=base)
        solved = 0
        for p, row, b in zip(probs, rows, batch):
            seed = geloc.problem_seed(base, p["seed"])
            one = geloc.weighted_ransac_pnp(p["X1"], p["x2"], K, p["w"], p["prior"], mode=mode,
                                            seed=seed)
            assert int(row["seed"]) == p["seed"] and b.seed == one.seed == seed
            for r in (one, b):
                assert r.status == row["status"], (mode, p["seed"], r, row["status"])
                if row["status"] != "solved":
                    assert r.pose is None
                    continue
                rot_cli = np.array([float(row[f"r{a}{c}"]) for a in range(3) for c in range(3)])
                t_cli = np.array([float(row[f"t{a}"]) for a in range(3)])
                np.testing.assert_array_equal(r.pose[:3, :3].reshape(-1), rot_cli)
                np.testing.assert_array_equal(r.pose[:3, 3], t_cli)
                assert r.num_inliers == int(row["num_inliers"])
                assert r.iterations == int(row["iterations"])
                assert r.score == float(row["score"]) and r.stop == row["stop"]
            solved += row["status"] == "solved"
        assert solved == len(probs) - 1 and rows[-1]["status"] == "not_applicable_too_few"


def same_views(fast, slow, what):
    """Two view dicts hold the same keys (in order), types, dtypes, shapes and values."""
    assert list(fast) == list(slow), (what, list(fast), list(slow))
    for k, b in slow.items():
        a = fast[k]
        assert type(a) is type(b), (what, k, type(a), type(b))
        if isinstance(b, (str, int, bool, list)):
            assert a == b, (what, k, a, b)
        else:
            eq(a, b, f"{what} {k}")


def test_batched_items_equal_per_item_reads(cli_set):
    """`PairDataset.__getitems__` (one native batch read, items as views) equals
    `[ds[i] for i in batch]` for every batch of two epochs of the CLI-built set (landscape,
    portrait and no-depth views), and `collate` of it equals `collate` of the per-item list
    (or both raise, for batches whose items cannot be stacked)."""
    _, manifest, pairs, _ = cli_set
    tables = sorted(str(t) for t in pairs.glob("*.parquet"))
    # The three-dataset mixture (batches mix orientations and depth) and co3d alone
    # (landscape views with depth: every batch stacks).
    co3d = MIX.split("[[dataset]]")[0] + '[[dataset]]\nname = "co3d"\nsplit = "all"\nn = 20\n'
    plans = [py_plan(cli_set), geloc.Plan.from_toml_str(co3d, tables, BATCH)]
    kinds = {"stacked": 0, "unstackable": 0}
    for plan, epoch in ((p, e) for p in plans for e in (0, 1)):
        ds = geloc.PairDataset(geloc.Shards(str(manifest)), plan)
        sampler = geloc.BatchSampler(plan)
        sampler.set_epoch(epoch)
        for step, batch in enumerate(sampler):
            fast = ds.__getitems__(batch)
            slow = [ds[i] for i in batch]
            assert len(fast) == len(slow) == len(batch)
            for j, ((f1, f2), (s1, s2)) in enumerate(zip(fast, slow)):
                same_views(f1, s1, f"epoch {epoch} step {step} item {j} view1")
                same_views(f2, s2, f"epoch {epoch} step {step} item {j} view2")
            try:
                want = geloc.collate(slow)
            except (ValueError, KeyError) as e:
                with pytest.raises(type(e)):
                    geloc.collate(fast)
                kinds["unstackable"] += 1
                continue
            got = geloc.collate(fast)
            for n in (0, 1):
                same_views(got[n], want[n], f"epoch {epoch} step {step} batch view{n + 1}")
                for k, v in got[n].items():
                    if isinstance(v, np.ndarray):
                        assert v.flags.c_contiguous, k
            kinds["stacked"] += 1
    assert kinds["stacked"] > 0, kinds
