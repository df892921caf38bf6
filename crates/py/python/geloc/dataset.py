"""`Shards` and `PairDataset`: training shards as DUSt3R / ReLoc3R view dicts.

Fork safety: nothing is opened at construction time or import. Each process opens the shard
set (memory maps) the first time it reads, and reopens it when it notices a new pid (a
DataLoader worker started by fork inherits the object but never the parent's maps). Objects
pickle as (manifest, plan, options), so spawn / forkserver workers reopen in the worker.
Items are built fresh from the maps; nothing is cached per item (no growth over an epoch).

Example::

    shards = geloc.Shards("out/shards/manifest.json")
    plan = geloc.Plan.from_toml("mix.toml", ["pairs.parquet"], global_batch=8)
    ds = geloc.PairDataset(shards, plan)
    sampler = geloc.BatchSampler(plan, rank=0, world=1)
    # torch.utils.data.DataLoader(ds, batch_sampler=sampler, collate_fn=geloc.collate)
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from . import _geloc
from ._errors import KeyNotFoundError

_VERIFY = ("record",)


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

    * `img` (3, H, W) float32 in [-1, 1]; `true_shape` int32 [H, W];
    * `camera_intrinsics` (3, 3) float32 of the delivered image; `camera_pose` (4, 4)
      float32 camera-to-world;
    * `pts3d` (H/8, W/8, 3) float32 stride-8 points in the view's own camera frame (grid point
      (r, c) = pixel (8c + 4, 8r + 4)), `valid_mask` (H/8, W/8) bool;
    * `dataset`, `label` (scene), `instance` (view key) strings; `idx` the pair index;
    * extras: `is_metric_scale` bool; on view1 `corr_pixels` (H/8 * W/8, 2) float32 pixels
      in view 2 of view 1's grid, `corr_valid` bool (depth-tested), `overlap` float32 =
      depth-tested correspondences / valid view-1 points; on both `cam2_from_cam1` (4, 4).
    """

    def __init__(self, shards: Shards, plan: Any, rel_tol: float = 0.05) -> None:
        self.shards = shards
        self.plan = plan
        self.rel_tol = float(rel_tol)

    def __len__(self) -> int:
        return len(self.plan)

    def __getitem__(self, item: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        if isinstance(item, tuple):
            index, short = int(item[0]), int(item[1])
        else:
            index, short = int(item), int(self.plan.buckets[0])
        if index < 0:
            index += len(self)
        dataset, scene, va, vb = self.plan.pair_keys(index)
        i1 = self.shards.find(view_key(dataset, scene, va))
        i2 = self.shards.find(view_key(dataset, scene, vb))
        p = self.shards.pair(i1, i2, short, self.rel_tol)
        views = []
        for j in (1, 2):
            rgb = p[f"rgb{j}"]
            valid = p[f"valid{j}"].astype(bool)
            views.append(
                {
                    "img": _img(rgb),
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


def collate(items: list[tuple[dict[str, Any], ...]]) -> list[dict[str, Any]]:
    """Stack a list of (view1, view2) into [batch_view1, batch_view2]: one contiguous array
    per numeric field (leading batch axis), lists for strings."""
    if not items:
        raise ValueError("collate: empty batch")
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
