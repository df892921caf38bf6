"""geloc.Shards / PairDataset / collate over real shards written by the Rust builder:
equality with the Rust batch reader, multi-process epochs (fork and spawn) for world sizes
1, 2 and 4, corruption naming shard and record."""

import multiprocessing as mp
import os
import pathlib
import pickle
import shutil
import subprocess
import sys

import numpy as np
import pytest

geloc = pytest.importorskip("geloc")
from geloc.dataset import view_key  # noqa: E402
from shard_reader import Shard  # noqa: E402
from test_py_common import GLOBAL_BATCH, plan, synthetic_set  # noqa: E402


def dataset():
    manifest, _, _ = synthetic_set()
    return geloc.PairDataset(geloc.Shards(manifest), plan())


def test_views_are_dust3r_dicts():
    ds = dataset()
    assert len(ds) == 20
    v1, v2 = ds[(0, 256)]
    for v in (v1, v2):
        assert v["img"].shape == (3, 256, 512) and v["img"].dtype == np.float32
        assert -1.0 <= v["img"].min() and v["img"].max() <= 1.0
        assert v["true_shape"].tolist() == [256, 512]
        assert v["camera_intrinsics"].shape == (3, 3) and v["camera_intrinsics"][2, 2] == 1
        assert v["camera_pose"].shape == (4, 4)
        np.testing.assert_allclose(v["camera_pose"][3], [0, 0, 0, 1])
        assert v["pts3d"].shape == (32, 64, 3) and v["valid_mask"].shape == (32, 64)
        assert v["valid_mask"].dtype == bool and v["valid_mask"].any()
        z = v["pts3d"][..., 2][v["valid_mask"]]
        assert (z > 0).all()  # camera frame: in front of the camera
        assert v["dataset"] in ("co3d", "scannetpp") and v["is_metric_scale"]
        assert v["instance"].startswith(v["label"] + "/")
    assert v1["corr_pixels"].shape == (32 * 64, 2) and v1["corr_valid"].dtype == bool
    assert 0.0 < v1["overlap"] <= 1.0
    # Points and poses agree: camera-1 points mapped into camera 2 land at corr_pixels.
    c21 = np.linalg.inv(v2["camera_pose"].astype(np.float64)) @ v1["camera_pose"]
    np.testing.assert_allclose(c21, v1["cam2_from_cam1"], atol=1e-5)
    p = v1["pts3d"].reshape(-1, 3).astype(np.float64)
    ok = v1["corr_valid"]
    x2 = p[ok] @ c21[:3, :3].T + c21[:3, 3]
    uv = (x2[:, :2] / x2[:, 2:]) @ np.diag(np.diag(v2["camera_intrinsics"])[:2]) + v2[
        "camera_intrinsics"
    ][:2, 2]
    np.testing.assert_allclose(uv, v1["corr_pixels"][ok], atol=1e-2)
    # Plain integer index: the plan's first bucket.
    assert ds[3][0]["true_shape"].tolist() == [plan().buckets[0], 512]


def test_items_equal_rust_batch_reader():
    ds = dataset()
    reader = geloc.Reader(ds.shards.manifest)
    sampler = geloc.BatchSampler(ds.plan)
    for batch in list(sampler)[:2]:
        short = batch[0][1]
        items = [ds[i] for i in batch]
        ids = [(reader.find(a["instance"]), reader.find(b["instance"])) for a, b in items]
        rb = reader.read_pairs(ids, short)
        for j, (v1, v2) in enumerate(items):
            for n, v in ((1, v1), (2, v2)):
                rgb = rb[f"rgb{n}"][j].reshape(short, 512, 3)
                img = np.round((v["img"].transpose(1, 2, 0) + 1) * 127.5)
                np.testing.assert_array_equal(img.astype(np.uint8), rgb)
                pts = rb[f"points{n}"][j].reshape(short // 8, 64, 3)
                np.testing.assert_array_equal(pts, v["pts3d"])
                np.testing.assert_array_equal(
                    rb[f"valid{n}"][j].reshape(short // 8, 64).astype(bool), v["valid_mask"]
                )
            np.testing.assert_array_equal(rb["corr_depth_ok"][j].astype(bool), v1["corr_valid"])
            ok = v1["corr_valid"]
            np.testing.assert_array_equal(rb["corr_pixels"][j][ok], v1["corr_pixels"][ok])


def test_collate_contiguous_arrays():
    ds = dataset()
    batch = next(iter(geloc.BatchSampler(ds.plan)))
    b1, b2 = geloc.collate([ds[i] for i in batch])
    short = batch[0][1]
    assert b1["img"].shape == (GLOBAL_BATCH, 3, short, 512) and b1["img"].flags.c_contiguous
    assert b2["pts3d"].shape == (GLOBAL_BATCH, short // 8, 64, 3)
    assert b1["camera_pose"].shape == (GLOBAL_BATCH, 4, 4)
    assert b1["corr_valid"].shape == (GLOBAL_BATCH, short // 8 * 64)
    assert isinstance(b1["instance"], list) and len(b1["instance"]) == GLOBAL_BATCH


def _worker(args):
    """Like a DataLoader worker: batches step % workers == worker of one rank."""
    ds, state, worker, workers = args
    sampler = geloc.BatchSampler(ds.plan, state["rank"], state["world"])
    sampler.set_epoch(state["epoch"])
    out = []
    for step, batch in enumerate(sampler):
        if step % workers != worker:
            continue
        items = [ds[i] for i in batch]
        out.append((step, [(a["instance"], b["instance"]) for a, b in items], os.getpid()))
    return out


@pytest.mark.parametrize("method", ["fork", "forkserver", "spawn"])
def test_multiprocess_epoch_every_pair_once(method):
    ds = dataset()
    _ = ds[0]  # the parent has opened its maps; workers must not reuse them
    p = ds.plan
    epoch = 1
    expected = {}
    for step in range(p.steps(epoch)):
        _, idx = p.rank_batch(epoch, step, 0, 1)
        for slot, i in enumerate(idx):
            d, s, a, b = p.pair_keys(i)
            expected[(step, slot)] = (f"{d}/{s}/{a}", f"{d}/{s}/{b}")
    ctx = mp.get_context(method)
    for world in (1, 2, 4):
        jobs = [
            (ds, {"rank": r, "world": world, "epoch": epoch}, w, 2)
            for r in range(world)
            for w in range(2)
        ]
        with ctx.Pool(len(jobs)) as pool:
            results = pool.map(_worker, jobs)
        delivered = {}
        per_rank = {r: 0 for r in range(world)}
        pids = set()
        for (_, state, _, _), res in zip(jobs, results):
            for step, pairs, pid in res:
                pids.add(pid)
                per_rank[state["rank"]] += 1
                per = GLOBAL_BATCH // world
                for k, pair in enumerate(pairs):
                    key = (step, state["rank"] * per + k)
                    assert key not in delivered, f"{key} delivered twice"
                    delivered[key] = pair
        assert delivered == expected  # every planned pair exactly once
        assert set(per_rank.values()) == {p.steps(epoch)}  # equal batch counts
        assert os.getpid() not in pids


def test_pickle_reopens_and_pid_change_reopens():
    ds = dataset()
    a = ds[(1, 288)]
    old = ds.shards.reader
    q = pickle.loads(pickle.dumps(ds))
    assert q.shards._reader is None  # nothing opened until used
    b = q[(1, 288)]
    np.testing.assert_array_equal(a[0]["img"], b[0]["img"])
    ds.shards._pid = -1  # as seen by a forked child
    assert ds.shards.reader is not old


def test_corrupted_record_names_shard_and_record(tmp_path):
    manifest, table, toml = synthetic_set()
    src = pathlib.Path(manifest).parent
    dst = tmp_path / "shards"
    shutil.copytree(src, dst)
    shard = sorted(x for x in dst.iterdir() if x.name != "manifest.json")[0]
    data = bytearray(shard.read_bytes())
    # Flip 64 bytes in the middle of one record (found by the independent reader's index).
    index = Shard(bytes(data)).index
    rec = len(index) // 2
    mid = int(index[rec]["offset"]) + int(index[rec]["length"]) // 2
    data[mid : mid + 64] = bytes(b ^ 0xA5 for b in data[mid : mid + 64])
    shard.write_bytes(bytes(data))
    ds = geloc.PairDataset(geloc.Shards(str(dst / "manifest.json")), plan())
    errors = []
    for i in range(len(ds)):
        try:
            ds[(i, 160)]
        except geloc.CorruptRecordError as e:
            errors.append(str(e))
    assert errors, "no read hit the corrupted record"
    assert all(shard.name in m and f"record {rec}:" in m for m in errors), errors
    # Exactly the pairs that use the corrupted view fail.
    key = Shard(bytes(data)).key(rec)
    uses = []
    for i in range(len(ds)):
        d, scene, a, b = ds.plan.pair_keys(i)
        if key in (view_key(d, scene, a), view_key(d, scene, b)):
            uses.append(i)
    assert len(errors) == len(uses) > 0
    assert issubclass(geloc.CorruptRecordError, geloc.GelocError)


def test_bad_inputs_raise():
    manifest, _, _ = synthetic_set()
    with pytest.raises(ValueError, match="verify"):
        geloc.Shards(manifest, verify="never")
    with pytest.raises(geloc.ShardError):
        _ = len(geloc.Shards(manifest + ".missing"))
    ds = dataset()
    with pytest.raises(IndexError):
        ds[(len(ds), 384)]
    with pytest.raises(geloc.GelocError):
        ds[(0, 500)]  # not a bucket


def test_torch_dataloader_if_available():
    torch = pytest.importorskip("torch")
    ds = dataset()
    sampler = geloc.BatchSampler(ds.plan)
    dl = torch.utils.data.DataLoader(
        ds, batch_sampler=sampler, collate_fn=geloc.collate, num_workers=2
    )
    n = 0
    for b1, _ in dl:
        assert b1["img"].shape[0] == GLOBAL_BATCH
        n += 1
    assert n == ds.plan.steps(0)


def _resume_worker(args):
    """A fresh (spawned) process: load the pickled state and deliver the rest of the epoch."""
    ds, state = args
    s = geloc.BatchSampler(ds.plan, state["rank"], state["world"])
    s.load_state_dict(state)
    return [[(a["instance"], b["instance"], a["true_shape"].tolist()) for a, b in
             (ds[i] for i in batch)] for batch in s]


def test_resume_mid_epoch_in_a_new_process_delivers_the_rest_exactly():
    ds = dataset()
    ctx = mp.get_context("spawn")
    for world, rank in ((1, 0), (2, 1)):
        s = geloc.BatchSampler(ds.plan, rank, world)
        s.set_epoch(2)
        whole = [[(a["instance"], b["instance"], a["true_shape"].tolist()) for a, b in
                  (ds[i] for i in batch)] for batch in s]
        assert len(whole) == ds.plan.steps(2) >= 3
        s.set_epoch(2)
        it = iter(s)
        done = [next(it), next(it)]  # the trainer finished two steps, then crashed
        state = pickle.loads(pickle.dumps(s.state_dict(len(done))))
        with ctx.Pool(1) as pool:
            rest = pool.map(_resume_worker, [(ds, state)])[0]
        assert rest == whole[len(done):]


def _same(a, b, what):
    assert list(a) == list(b), what
    for k in b:
        assert type(a[k]) is type(b[k]), (what, k)
        if isinstance(b[k], np.ndarray):
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, (what, k)
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{what} {k}")
        else:
            assert a[k] == b[k], (what, k)


def test_getitems_equals_getitem_and_collates_without_copy():
    ds = dataset()
    sampler = geloc.BatchSampler(ds.plan)
    for batch in list(sampler)[:3]:
        fast = ds.__getitems__(batch)
        slow = [ds[i] for i in batch]
        for j, (f, s) in enumerate(zip(fast, slow)):
            _same(f[0], s[0], f"item {j} view1")
            _same(f[1], s[1], f"item {j} view2")
        got, want = geloc.collate(fast), geloc.collate(slow)
        for n in (0, 1):
            _same(got[n], want[n], f"batch view{n + 1}")
            assert got[n]["img"].flags.c_contiguous
        # The batch arrays are the ones the items view: no copy.
        assert np.shares_memory(got[0]["img"], fast[3][0]["img"])
        assert np.shares_memory(got[1]["pts3d"], fast[0][1]["pts3d"])
        # Each view has its own cam2_from_cam1 array, as separately built items.
        assert not np.shares_memory(got[0]["cam2_from_cam1"], got[1]["cam2_from_cam1"])
        # A changed list (or dict) is stacked into new arrays, never the stale batch.
        fast[0] = slow[0]
        again = geloc.collate(fast)
        _same(again[0], want[0], "changed list")
        assert not np.shares_memory(again[0]["img"], got[0]["img"])
        items = ds.__getitems__(batch)
        items[1][0]["img"] = np.zeros_like(items[1][0]["img"])
        assert (geloc.collate(items)[0]["img"][1] == 0).all()


def test_getitems_mixed_buckets_fall_back():
    ds = dataset()
    items = [(0, 384), (1, 256)]
    fast = ds.__getitems__(items)
    for f, s in zip(fast, [ds[i] for i in items]):
        _same(f[0], s[0], "view1")
        _same(f[1], s[1], "view2")


def test_recycled_buffers_are_overwritten_and_never_reused_while_alive():
    """A returned array keeps its contents while alive; once freed, its buffer is reused
    (pool hit) and every element of the new result is rewritten: junk written into freed
    arrays never shows up in later reads."""
    manifest, _, _ = synthetic_set()
    reader = geloc.Reader(manifest)
    n = len(reader)
    a_pairs = [(i, i + 1) for i in range(0, n - 1, 2)][:8]
    b_pairs = [(i + 1, i) for i in range(0, n - 1, 2)][:8]
    short = 384
    geloc.clear_buffer_pool()
    a = reader.read_pairs(a_pairs, short)
    keep = {k: v.copy() for k, v in a.items()}
    va = reader.read_view_batch(a_pairs, short)
    keep_v = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in va.items()}
    for _ in range(2):  # other reads while a and va are alive
        reader.read_pairs(b_pairs, short)
        reader.read_view_batch(b_pairs, short)
    for k, v in keep.items():
        np.testing.assert_array_equal(a[k], v, err_msg=k)
    for k, v in keep_v.items():
        if isinstance(v, np.ndarray):
            np.testing.assert_array_equal(va[k], v, err_msg=k)
    # Junk into the buffers, free them, read b: the pool hands them out again.
    for d in (a, va):
        for v in d.values():
            if isinstance(v, np.ndarray) and v.nbytes >= 256 * 1024:
                v.view(np.uint8)[:] = 0x7F
    del a, va
    free = geloc.buffer_pool_stats()
    assert free["free_buffers"] >= 1 and free["cap_bytes"] > 0, free
    hits = free["hits"]
    b = reader.read_pairs(b_pairs, short)
    vb = reader.read_view_batch(b_pairs, short)
    assert geloc.buffer_pool_stats()["hits"] > hits
    for j, (i1, i2) in enumerate(b_pairs):
        p = reader.pair(i1, i2, short)
        for s in (1, 2):
            np.testing.assert_array_equal(b[f"rgb{s}"][j].reshape(p[f"rgb{s}"].shape), p[f"rgb{s}"])
            np.testing.assert_array_equal(b[f"points{s}"][j], p[f"points{s}"].reshape(-1, 3))
            img = np.round((vb[f"img{s}"][j].reshape(3, short, 512).transpose(1, 2, 0) + 1) * 127.5)
            np.testing.assert_array_equal(img.astype(np.uint8), p[f"rgb{s}"])
            np.testing.assert_array_equal(vb[f"pts3d{s}"][j], p[f"points{s}"].reshape(-1, 3))
        ok = p["corr_depth_ok"].astype(bool)
        np.testing.assert_array_equal(b["corr_pixels"][j][ok], p["corr_pixels"][ok])
        np.testing.assert_array_equal(vb["corr_pixels"][j][ok], p["corr_pixels"][ok])
    geloc.clear_buffer_pool()
    assert geloc.buffer_pool_stats()["free_buffers"] == 0


def _pool_in_child(q):
    q.put(geloc.buffer_pool_stats())


def test_buffer_pool_starts_empty_after_fork_and_can_be_disabled():
    manifest, _, _ = synthetic_set()
    reader = geloc.Reader(manifest)
    r = reader.read_pairs([(0, 1), (2, 3)], 384)
    del r
    assert geloc.buffer_pool_stats()["free_buffers"] >= 1
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_pool_in_child, args=(q,))
    p.start()
    child = q.get(timeout=60)
    p.join(60)
    assert child["free_buffers"] == 0 and child["hits"] == 0, child
    # GELOC_POOL_MB=0: nothing is kept (read once per process: a fresh interpreter).
    code = (
        "import geloc, sys; r = geloc.Reader(sys.argv[1]); "
        "[r.read_pairs([(0, 1), (2, 3)], 384) for _ in range(3)]; "
        "s = geloc.buffer_pool_stats(); assert s['cap_bytes'] == 0 and s['free_buffers'] == 0, s"
    )
    env = dict(os.environ, GELOC_POOL_MB="0")
    subprocess.run([sys.executable, "-c", code, manifest], env=env, check=True)


def _parallel_calls_in_child(args):
    manifest, pairs = args
    r = geloc.Reader(manifest)
    b = r.read_view_batch(pairs, 288)
    p = r.read_pairs(pairs, 288)
    return int(b["corr_valid"].sum()), int(p["corr_depth_ok"].sum())


def test_parallel_reads_work_in_forked_children_after_the_parent_used_them():
    """The parent ran batched (rayon) reads before forking; the children's batched reads must
    not wait on the parent's threads, which a forked child does not have."""
    manifest, _, _ = synthetic_set()
    reader = geloc.Reader(manifest)
    pairs = [(i, i + 1) for i in range(0, 8)]
    want = _parallel_calls_in_child((manifest, pairs))
    reader.read_view_batch(pairs, 288)  # the parent's pool exists and has run work
    with mp.get_context("fork").Pool(2) as pool:
        res = pool.map_async(_parallel_calls_in_child, [(manifest, pairs)] * 4)
        assert res.get(timeout=120) == [want] * 4


def test_uint8_images_are_the_decoded_bytes_and_normalise_to_the_float_images():
    """`PairDataset(img="uint8")`: (H, W, 3) uint8 images, the batch path equal to the
    per-item path, every other field equal to the float32 dataset's; DUSt3R's ImgNorm of
    the bytes (float32 x * (1/127.5) - 1, CHW) equals the float32 images bit for bit,
    including views repeated inside one batch (decoded once, copied)."""
    manifest, _, _ = synthetic_set()
    shards = geloc.Shards(manifest)
    f32 = geloc.PairDataset(shards, plan())
    u8 = geloc.PairDataset(shards, plan(), img="uint8")
    with pytest.raises(ValueError, match="img="):
        geloc.PairDataset(shards, plan(), img="float16")
    for batch in list(geloc.BatchSampler(f32.plan))[:3]:
        repeated = batch + batch[:2]  # the same pairs again: every view of them twice
        fast, slow = u8.__getitems__(repeated), [u8[i] for i in repeated]
        ref = f32.__getitems__(repeated)
        for (a1, a2), (b1, b2), (r1, r2) in zip(fast, slow, ref):
            for a, b, r in ((a1, b1, r1), (a2, b2, r2)):
                h, w = a["true_shape"].tolist()
                assert a["img"].dtype == np.uint8 and a["img"].shape == (h, w, 3)
                _same(a, b, "uint8 item")
                norm = a["img"].astype(np.float32) * np.float32(1.0 / 127.5) - np.float32(1)
                np.testing.assert_array_equal(norm.transpose(2, 0, 1), r["img"])
                assert sorted(a) == sorted(r)
                for k in a:
                    if k != "img":
                        np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(r[k]), err_msg=k)
        c1, _ = geloc.collate(fast)
        short = batch[0][1]
        assert c1["img"].shape == (len(repeated), short, 512, 3) and c1["img"].dtype == np.uint8
        assert np.shares_memory(c1["img"], fast[0][0]["img"])
    # Pickles with its image format (DataLoader spawn workers).
    assert pickle.loads(pickle.dumps(u8)).img == "uint8"
