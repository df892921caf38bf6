"""Type stubs of the native module geloc._geloc."""

import os
from typing import Any, Literal, overload

import numpy as np
import numpy.typing as npt

_F = npt.NDArray[np.float32] | npt.NDArray[np.float64]
_Path = str | os.PathLike[str]

class PnpResult:
    success: bool
    status: str
    num_inliers: int
    score: float
    iterations: int
    stop: str
    seed: int
    @property
    def pose(self) -> npt.NDArray[np.float64] | None: ...
    @property
    def inliers(self) -> npt.NDArray[np.bool_]: ...

@overload
def correspondences_3d2d(
    points: _F, K2: _F, cam2_from_cam1: _F, width: int, height: int,
    depth2: _F | None = None, rel_tol: float = 0.05,
) -> dict[str, np.ndarray]: ...
@overload
def correspondences_3d2d(
    points: list[_F], K2: list[_F], cam2_from_cam1: list[_F], width: int, height: int,
    depth2: list[_F] | None = None, rel_tol: float = 0.05,
) -> list[dict[str, np.ndarray]]: ...
@overload
def weighted_ransac_pnp(
    points3d: _F, pixels: _F, K: _F, weights: _F | None = None, prior: _F | None = None,
    mode: str = "robust", seed: int = 0, **options: Any,
) -> PnpResult: ...
@overload
def weighted_ransac_pnp(
    points3d: list[_F], pixels: list[_F], K: list[_F], weights: list[_F] | None = None,
    prior: list[_F] | None = None, mode: str = "robust", seed: int = 0, **options: Any,
) -> list[PnpResult]: ...
def problem_seed(base_seed: int, index: int) -> int: ...

class Plan:
    @staticmethod
    def from_toml(path: _Path, tables: list[_Path], global_batch: int, seed: int | None = None) -> Plan: ...
    @staticmethod
    def from_toml_str(text: str, tables: list[_Path], global_batch: int, seed: int | None = None) -> Plan: ...
    @staticmethod
    def from_dust3r(string: str, tables: list[_Path], global_batch: int, seed: int | None = None) -> Plan: ...
    global_batch: int
    seed: int
    buckets: list[int]
    canonical: str
    hash: int
    def steps(self, epoch: int) -> int: ...
    def __len__(self) -> int: ...
    def pair_keys(self, index: int) -> tuple[str, str, str, str]: ...
    def rank_batch(self, epoch: int, step: int, rank: int, world: int) -> tuple[int, list[int]]: ...
    def rank_positions(self, epoch: int, step: int, rank: int, world: int) -> list[int]: ...
    def check_resume(self, plan_hash: int, epoch: int, step: int) -> None: ...

class Reader:
    def __init__(self, manifest: _Path) -> None: ...
    def __len__(self) -> int: ...
    def find(self, key: str) -> int | None: ...
    def shard_paths(self) -> list[str]: ...
    def locate(self, id: int) -> tuple[int, int] | None: ...
    def pair(self, id1: int, id2: int, short: int, rel_tol: float = 0.05) -> dict[str, Any]: ...
    def read_pairs(self, pairs: list[tuple[int, int]], short: int, rel_tol: float = 0.05) -> dict[str, np.ndarray]:
        """The Rust batch reader's buffers, batch axis first: `rgb1`/`rgb2` (B, 512*short*3)
        uint8, `size1`/`size2` (B, 2) uint32 (width, height), `points1`/`points2`
        (B, G, 3) float32, `valid1`/`valid2` (B, G) uint8, `k1`/`k2` (B, 4) float64,
        `cam2_from_cam1` (B, 4, 4) float64, `corr_pixels` (B, G, 2) float32,
        `corr_depth_ok` (B, G) uint8, `ids` (B, 2) uint64; G = 64 * short / 8. Fresh arrays
        (large ones in recycled memory, see `buffer_pool_stats`), never written again."""
        ...
    def read_view_batch(self, pairs: list[tuple[int, int]], short: int, rel_tol: float = 0.05, img: Literal["float32", "uint8"] = "float32") -> dict[str, Any]:
        """A batch in the dtypes of the DUSt3R view dicts (what `PairDataset.__getitems__`
        slices), batch axis first, per view j in (1, 2): `img{j}` (B, 3*512*short) float32
        in [-1, 1] (item i is `img{j}[i].reshape(3, H, W)`; with `img="uint8"` the decoded
        bytes, item i `img{j}[i].reshape(H, W, 3)`), `true_shape{j}` (B, 2) int32
        [H, W], `camera_intrinsics{j}` (B, 3, 3) float32, `camera_pose{j}` (B, 4, 4)
        float32, `pts3d{j}` (B, G, 3) float32 (zeros without depth), `valid_mask{j}` (B, G)
        bool, `is_metric_scale{j}` / `has_depth{j}` (B,) bool, `instance{j}` list[str];
        and `cam2_from_cam1` (B, 4, 4) float32, `corr_pixels` (B, G, 2) float32,
        `corr_valid` (B, G) bool, `overlap` (B,) float32, `has_corr` (B,) bool, `ids`
        (B, 2) uint64. Fresh arrays, never written again by geloc."""
        ...

def buffer_pool_stats() -> dict[str, int]:
    """This process's pool of recycled output buffers: `free_buffers`, `free_bytes`,
    `cap_bytes` (GELOC_POOL_MB, default 512; 0 disables), `hits`, `misses`."""
    ...
def clear_buffer_pool() -> None:
    """Free every pooled buffer of this process."""
    ...
def _rust_read_pairs_loop(reader: Reader, batches: list[list[tuple[int, int]]], short: int, rel_tol: float = 0.05) -> int:
    """Benchmark reference: the Rust batch reader over `batches` into one reused buffer
    (nothing converted or returned); the number of pairs read."""
    ...

def write_synthetic_set(out: _Path, scenes: int = 2, frames: int = 6, seed: int = 1, shard_bytes: int = 400000) -> tuple[str, str]: ...
