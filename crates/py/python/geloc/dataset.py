"""`Shards` and `PairDataset`: training shards as DUSt3R / ReLoc3R view dicts.

Fork safety: nothing is opened at construction time or import. Each process opens the shard
set (memory maps) the first time it reads, and reopens it when it notices a new pid (a
DataLoader worker started by fork inherits the object but never the parent's maps). Objects
pickle as (manifest, plan, options), so spawn / forkserver workers reopen in the worker.
Items are built fresh from the maps; nothing is cached per item (no growth over an epoch).
A batch (`PairDataset.__getitems__` + `collate`) is one native read into numpy arrays in the
view dicts' dtypes, the items views of them: no per-item copies, conversions or stacking.

Example::

    shards = geloc.Shards("out/shards/manifest.json")
    plan = geloc.Plan.from_toml("mix.toml", ["pairs.parquet"], global_batch=8)
    ds = geloc.PairDataset(shards, plan)
    sampler = geloc.BatchSampler(plan, rank=0, world=1)
    # torch.utils.data.DataLoader(ds, batch_sampler=sampler, collate_fn=geloc.collate)
    view1, view2 = geloc.collate(ds.__getitems__(next(iter(sampler))))  # what it runs
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from . import _geloc
from ._errors import KeyNotFoundError

_VERIFY = ("record",)
_IMG = ("float32", "uint8")


class Shards:
    """A training-shard set, opened lazily per process.

    `verify="record"`: every record's xxh3 checksum is checked when it is read; a mismatch
    raises `CorruptRecordError` naming the shard file and record.
    """

    def __init__(self, manifest: str | os.PathLike[str], verify: str = "record") -> None:
        if verify not in _VERIFY:
            raise ValueError(f"verify={verify!r}: supported: {', '.join(_VERIFY)}")
        self.manifest = os.fspath(manifest)
        self.verify = verify
        self._reader: Any = None
        self._pid = -1

    @property
    def reader(self) -> Any:
        """The native reader of this process (opened on first use, reopened after fork)."""
        pid = os.getpid()
        if self._reader is None or self._pid != pid:
            self._reader = _geloc.Reader(self.manifest)
            self._pid = pid
        return self._reader

    def __len__(self) -> int:
        return len(self.reader)

    def find(self, key: str) -> int:
        """Global id of view `dataset/scene/frame`."""
        i = self.reader.find(key)
        if i is None:
            raise KeyNotFoundError(f"{self.manifest}: no view {key!r}")
        return i

    def pair(self, id1: int, id2: int, short: int, rel_tol: float = 0.05) -> dict[str, Any]:
        """The raw pair dict of the native reader (see `Reader.pair`)."""
        return self.reader.pair(id1, id2, short, rel_tol)

    def __getstate__(self) -> dict[str, Any]:
        return {"manifest": self.manifest, "verify": self.verify}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["manifest"], state["verify"])  # type: ignore[misc]

    def __repr__(self) -> str:
        return f"Shards({self.manifest!r}, verify={self.verify!r})"


def view_key(dataset: str, scene: str, view: str) -> str:
    """The shard key `dataset/scene/frame` of a pair-table view id (mined tables store the
    whole key, imported / synthetic ones the frame only), as `geloc_train::pair_table::row_key`."""
    prefix = f"{dataset}/{scene}/"
    return view if view.startswith(prefix) else prefix + view


def _img(rgb: np.ndarray) -> np.ndarray:
    """DUSt3R's ImgNorm: (3, H, W) float32 in [-1, 1]."""
    x = rgb.astype(np.float32).transpose(2, 0, 1)
    x *= np.float32(1.0 / 127.5)
    x -= np.float32(1.0)
    return np.ascontiguousarray(x)


def _k33(k: np.ndarray) -> np.ndarray:
    fx, fy, cx, cy = k
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=np.float32)


class PairDataset:
    """Map-style dataset over the pairs of `plan`, read from `shards`.

    `ds[(index, short)]` (what `BatchSampler` yields) or `ds[index]` (at the plan's first
    bucket) returns `(view1, view2)`, two dicts in DUSt3R / ReLoc3R form:

    * `img` (3, H, W) float32 in [-1, 1] (DUSt3R's `ImgNorm`), or with `img="uint8"` the
      decoded (H, W, 3) uint8 image, unconverted: a quarter of the bytes and no conversion
      pass, for trainers that normalise on the GPU: `x.permute(0, 3, 1, 2).float() *
      (1 / 127.5) - 1` is the float32 arithmetic of `img="float32"` (whose values equal
      numpy's `x.astype(np.float32) * np.float32(1 / 127.5) - np.float32(1)` bit for bit);
      `true_shape` int32 [H, W];
    * `camera_intrinsics` (3, 3) float32 of the delivered image; `camera_pose` (4, 4)
      float32 camera-to-world;
    * `pts3d` (H/8, W/8, 3) float32 stride-8 points in the view's own camera frame (grid point
      (r, c) = pixel (8c + 4, 8r + 4)), `valid_mask` (H/8, W/8) bool;
    * `dataset`, `label` (scene), `instance` (view key) strings; `idx` the pair index;
    * extras: `is_metric_scale` bool; on view1 `corr_pixels` (H/8 * W/8, 2) float32 pixels
      in view 2 of view 1's grid, `corr_valid` bool (depth-tested), `overlap` float32 =
      depth-tested correspondences / valid view-1 points; on both `cam2_from_cam1` (4, 4).

    A view without depth has `pts3d` (0, 0, 3) and `valid_mask` (0, 0), and view1 of such a
    pair has no `corr_*` / `overlap` keys. `__getitems__` (used by a torch `DataLoader`
    with a batch sampler) reads a whole batch in one native call; `collate` of its result
    returns the batch arrays without copying.
    """

    def __init__(
        self, shards: Shards, plan: Any, rel_tol: float = 0.05, img: str = "float32"
    ) -> None:
        if img not in _IMG:
            raise ValueError(f"img={img!r}: expected one of {', '.join(map(repr, _IMG))}")
        self.shards = shards
        self.plan = plan
        self.rel_tol = float(rel_tol)
        self.img = img

    def __len__(self) -> int:
        return len(self.plan)

    def _resolve(self, item: Any) -> tuple[int, int, str, str, int, int]:
        """(index, short, dataset, scene, id1, id2) of an item."""
        if isinstance(item, tuple):
            index, short = int(item[0]), int(item[1])
        else:
            index, short = int(item), int(self.plan.buckets[0])
        if index < 0:
            index += len(self)
        dataset, scene, va, vb = self.plan.pair_keys(index)
        i1 = self.shards.find(view_key(dataset, scene, va))
        i2 = self.shards.find(view_key(dataset, scene, vb))
        return index, short, dataset, scene, i1, i2

    def __getitem__(self, item: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        index, short, dataset, scene, i1, i2 = self._resolve(item)
        p = self.shards.pair(i1, i2, short, self.rel_tol)
        views = []
        for j in (1, 2):
            rgb = p[f"rgb{j}"]
            valid = p[f"valid{j}"].astype(bool)
            views.append(
                {
                    "img": _img(rgb) if self.img == "float32" else rgb,
                    "true_shape": np.array(rgb.shape[:2], dtype=np.int32),
                    "camera_intrinsics": _k33(p[f"k{j}"]),
                    "camera_pose": p[f"world_from_cam{j}"].astype(np.float32),
                    "pts3d": p[f"points{j}"],
                    "valid_mask": valid,
                    "dataset": dataset,
                    "label": f"{dataset}/{scene}",
                    "instance": p[f"key{j}"],
                    "idx": index,
                    "is_metric_scale": bool(p[f"metric{j}"]),
                    "cam2_from_cam1": p["cam2_from_cam1"].astype(np.float32),
                }
            )
        v1 = views[0]
        if p["corr_pixels"] is not None:
            ok = p["corr_depth_ok"].astype(bool)
            nv = int(v1["valid_mask"].sum())
            v1["corr_pixels"] = p["corr_pixels"]
            v1["corr_valid"] = ok
            v1["overlap"] = np.float32(ok.sum() / nv if nv else 0.0)
        return views[0], views[1]


    def __getitems__(self, items: list[Any]) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        """The items of one batch (what `torch.utils.data.DataLoader` calls with a batch
        sampler): equal to `[self[i] for i in items]`, read by one batched native call
        (`Reader.read_view_batch`, GIL released) and sliced from its batch arrays, so
        `collate` of the returned list hands back those batch arrays without copying.

        The item arrays are views of the batch arrays: the items of one call and the result
        of `collate` on them share memory (nothing else does; geloc never writes them).
        Items of different buckets fall back to `[self[i] for i in items]`.
        """
        rs = [self._resolve(it) for it in items]
        if not rs or any(r[1] != rs[0][1] for r in rs):
            return [self[it] for it in items]
        short = rs[0][1]
        b = self.shards.reader.read_view_batch(
            [(r[4], r[5]) for r in rs], short, self.rel_tol, self.img
        )
        return _batch_items(b, rs, short, self.img == "uint8")


class _BatchItems(list):  # type: ignore[type-arg]
    """The items of `PairDataset.__getitems__` (a list of (view1, view2)), carrying the
    collated batch they are views of; `collate` returns that batch if the list and its dicts
    are still what `__getitems__` made."""

    def __init__(self, items: list[Any], batch: list[dict[str, Any]] | None) -> None:
        super().__init__(items)
        self._batch = batch
        self._snap = [(it, [dict(v) for v in it]) for it in items] if batch else []

    def _intact(self) -> bool:
        if self._batch is None or len(self) != len(self._snap):
            return False
        for it, (orig, dicts) in zip(self, self._snap):
            if it is not orig or len(it) != len(dicts):
                return False
            for v, d in zip(it, dicts):
                if len(v) != len(d) or any(v.get(k, d) is not x for k, x in d.items()):
                    return False
        return True


def _batch_items(
    b: dict[str, Any], rs: list[tuple[int, int, str, str, int, int]], short: int, hwc: bool
) -> _BatchItems:
    """Per-item view dicts (views of the batch arrays of `Reader.read_view_batch`) and, when
    every item has the same keys and shapes, the collated batch. `hwc`: the images are
    (H, W, 3) bytes rather than (3, H, W) floats."""
    n = len(rs)
    px = 512 * short
    idx = [r[0] for r in rs]
    datasets = [r[2] for r in rs]
    labels = [f"{r[2]}/{r[3]}" for r in rs]
    empty_pts = np.empty((0, 0, 3), dtype=np.float32)
    empty_valid = np.empty((0, 0), dtype=bool)
    views: list[list[dict[str, Any]]] = [[], []]
    shapes = [b["true_shape1"].tolist(), b["true_shape2"].tolist()]
    depth = [b["has_depth1"].tolist(), b["has_depth2"].tolist()]
    c21_2 = b["cam2_from_cam1"].copy()  # view 2's own array, as separate items would have
    for j in (1, 2):
        img = b[f"img{j}"]
        pts, valid = b[f"pts3d{j}"], b[f"valid_mask{j}"]
        ts, k, pose = b[f"true_shape{j}"], b[f"camera_intrinsics{j}"], b[f"camera_pose{j}"]
        metric = b[f"is_metric_scale{j}"].tolist()
        inst = b[f"instance{j}"]
        c21 = b["cam2_from_cam1"] if j == 1 else c21_2
        for i in range(n):
            h, w = shapes[j - 1][i]
            if depth[j - 1][i]:
                p3, vm = pts[i].reshape(h // 8, w // 8, 3), valid[i].reshape(h // 8, w // 8)
            else:
                p3, vm = empty_pts, empty_valid
            views[j - 1].append(
                {
                    "img": img[i].reshape((h, w, 3) if hwc else (3, h, w)),
                    "true_shape": ts[i],
                    "camera_intrinsics": k[i],
                    "camera_pose": pose[i],
                    "pts3d": p3,
                    "valid_mask": vm,
                    "dataset": datasets[i],
                    "label": labels[i],
                    "instance": inst[i],
                    "idx": idx[i],
                    "is_metric_scale": metric[i],
                    "cam2_from_cam1": c21[i],
                }
            )
    has_corr = b["has_corr"].tolist()
    corr_pixels, corr_valid, overlap = b["corr_pixels"], b["corr_valid"], b["overlap"]
    for i, v1 in enumerate(views[0]):
        if has_corr[i]:
            v1["corr_pixels"] = corr_pixels[i]
            v1["corr_valid"] = corr_valid[i]
            v1["overlap"] = overlap[i]
    items = list(zip(views[0], views[1]))
    batch = None
    uniform = (
        all(s == shapes[0][0] for s in shapes[0])
        and all(s == shapes[1][0] for s in shapes[1])
        and all(depth[0])
        and all(depth[1])
        and all(has_corr)
    )
    if uniform:
        batch = []
        for j in (1, 2):
            h, w = shapes[j - 1][0]
            d: dict[str, Any] = {
                "img": b[f"img{j}"].reshape((n, h, w, 3) if hwc else (n, 3, h, w)),
                "true_shape": b[f"true_shape{j}"],
                "camera_intrinsics": b[f"camera_intrinsics{j}"],
                "camera_pose": b[f"camera_pose{j}"],
                "pts3d": b[f"pts3d{j}"].reshape(n, h // 8, w // 8, 3),
                "valid_mask": b[f"valid_mask{j}"].reshape(n, h // 8, w // 8),
                "dataset": datasets,
                "label": labels,
                "instance": b[f"instance{j}"],
                "idx": np.array(idx, dtype=np.int64),
                "is_metric_scale": b[f"is_metric_scale{j}"],
                "cam2_from_cam1": b["cam2_from_cam1"] if j == 1 else c21_2,
            }
            if j == 1:
                d["corr_pixels"] = corr_pixels
                d["corr_valid"] = corr_valid
                d["overlap"] = overlap
            batch.append(d)
    return _BatchItems(items, batch)


def collate(items: list[tuple[dict[str, Any], ...]]) -> list[dict[str, Any]]:
    """Stack a list of (view1, view2) into [batch_view1, batch_view2]: one contiguous array
    per numeric field (leading batch axis), lists for strings.

    The list returned by `PairDataset.__getitems__` (unchanged) is collated without copying:
    the result holds the batch arrays its items are views of (new dicts and lists each call,
    the same arrays). Anything else is stacked into new arrays.
    """
    if not items:
        raise ValueError("collate: empty batch")
    if isinstance(items, _BatchItems) and items._intact() and items._batch is not None:
        return [{k: (list(v) if isinstance(v, list) else v) for k, v in d.items()}
                for d in items._batch]
    out = []
    for j in range(len(items[0])):
        views = [it[j] for it in items]
        d: dict[str, Any] = {}
        for k in views[0]:
            vals = [v[k] for v in views]
            if isinstance(vals[0], str):
                d[k] = vals
            else:
                d[k] = np.ascontiguousarray(np.stack([np.asarray(v) for v in vals]))
        out.append(d)
    return out
