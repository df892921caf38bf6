"""geloc.correspondences_3d2d and geloc.weighted_ransac_pnp from Python."""

import numpy as np
import pytest

geloc = pytest.importorskip("geloc")

K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])


def rot(axis, deg):
    a = np.deg2rad(deg)
    x, y, z = np.asarray(axis, float) / np.linalg.norm(axis)
    c, s = np.cos(a), np.sin(a)
    return np.array(
        [
            [c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
            [y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s],
            [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)],
        ]
    )


def pose(r, t):
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = t
    return m


def problem(seed, n=300, outliers=0.3):
    rng = np.random.default_rng(seed)
    gt = pose(rot([0.2, 1.0, 0.1], 12.0), [0.3, -0.1, 0.2])
    pts = np.column_stack(
        [rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), rng.uniform(3, 8, n)]
    )
    x2 = pts @ gt[:3, :3].T + gt[:3, 3]
    px = (x2[:, :2] / x2[:, 2:]) * 500.0 + np.array([319.5, 239.5])
    px += rng.normal(0, 0.3, px.shape)
    bad = rng.random(n) < outliers
    px[bad] = rng.uniform([0, 0], [640, 480], (bad.sum(), 2))
    w = np.full(n, 1.0 / n)
    return pts, px, w, gt, bad


def rot_err_deg(a, b):
    m = a[:3, :3] @ b[:3, :3].T
    return np.degrees(np.arccos(np.clip((np.trace(m) - 1) / 2, -1, 1)))


def test_identity_projection_returns_the_points_own_pixels():
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [639, 479], (50, 2))
    z = rng.uniform(1, 5, 50)
    pts = np.column_stack([(uv[:, 0] - 319.5) / 500 * z, (uv[:, 1] - 239.5) / 500 * z, z])
    pts[3] = np.nan
    r = geloc.correspondences_3d2d(pts, K, np.eye(4), 640, 480)
    assert r["pixels"].shape == (50, 2) and r["valid"].dtype == bool
    assert not r["valid"][3] and r["valid"].sum() == 49
    ok = r["valid"]
    np.testing.assert_allclose(r["pixels"][ok], uv[ok], atol=1e-9)
    np.testing.assert_allclose(r["depth"][ok], z[ok], atol=1e-12)


def test_correspondences_depth_test_float32_and_batch():
    h, w = 48, 64
    k = np.array([50.0, 50.0, 31.5, 23.5])
    ys, xs = np.mgrid[0:h, 0:w]
    pts = np.stack([(xs - 31.5) / 50 * 4, (ys - 23.5) / 50 * 4, np.full((h, w), 4.0)], -1)
    back = pose(np.eye(3), [0, 0, 1.0])  # camera 2 one metre back: z2 = 5
    d5 = np.full((h, w), 5.0, np.float32)
    d4 = np.full((h, w), 4.0, np.float32)
    ok = geloc.correspondences_3d2d(pts, k, back, w, h, depth2=d5)
    occl = geloc.correspondences_3d2d(pts.astype(np.float32), k, back, w, h, depth2=d4)
    assert ok["valid"].shape == (h, w) and ok["pixels"].shape == (h, w, 2)
    assert ok["valid"].all() and not occl["valid"].any()
    many = geloc.correspondences_3d2d([pts, pts], [k, k], [back, np.eye(4)], w, h)
    assert isinstance(many, list) and len(many) == 2
    np.testing.assert_array_equal(many[0]["pixels"], ok["pixels"])


def test_pnp_recovers_pose_in_both_modes_and_dtypes():
    pts, px, w, gt, bad = problem(1)
    for mode in ("robust", "paper"):
        for dt in (np.float64, np.float32):
            r = geloc.weighted_ransac_pnp(pts.astype(dt), px.astype(dt), K.astype(dt), w.astype(dt), None, mode=mode, seed=7)
            assert r.success and r.status == "solved", (mode, dt, r)
            assert rot_err_deg(r.pose, gt) < 1.0
            assert np.linalg.norm(r.pose[:3, 3] - gt[:3, 3]) < 0.05
            inl = r.inliers
            assert inl.shape == (len(pts),) and r.num_inliers == inl.sum()
            # Most true inliers are found and few outliers are accepted.
            assert inl[~bad].mean() > 0.9 and inl[bad].mean() < 0.1


def test_pnp_same_seed_same_result_and_batch_equals_singles():
    probs = [problem(s) for s in range(4)]
    prior = pose(rot([0, 1, 0], 10.0), [0.25, 0, 0.2])
    a = geloc.weighted_ransac_pnp(probs[0][0], probs[0][1], K, probs[0][2], prior, seed=3)
    b = geloc.weighted_ransac_pnp(probs[0][0], probs[0][1], K, probs[0][2], prior, seed=3)
    np.testing.assert_array_equal(a.pose, b.pose)
    batch = geloc.weighted_ransac_pnp(
        [p[0] for p in probs], [p[1] for p in probs], [K] * 4, [p[2] for p in probs],
        [prior] * 4, mode="paper", seed=11,
    )
    assert len(batch) == 4
    for i, (p, r) in enumerate(zip(probs, batch)):
        s = geloc.problem_seed(11, i)
        assert r.seed == s
        one = geloc.weighted_ransac_pnp(p[0], p[1], K, p[2], prior, mode="paper", seed=s)
        np.testing.assert_array_equal(one.pose, r.pose)
        np.testing.assert_array_equal(one.inliers, r.inliers)
        assert one.iterations == r.iterations == 50


def test_too_few_is_not_applicable():
    pts, px, w, _, _ = problem(2, n=40)
    r = geloc.weighted_ransac_pnp(pts, px, K, w)
    assert not r.success and r.status == "not_applicable_too_few" and r.pose is None


def test_bad_inputs_raise():
    pts, px, w, _, _ = problem(3)
    with pytest.raises(TypeError, match="points3d.*float32 or float64"):
        geloc.weighted_ransac_pnp(pts.astype(np.int64), px, K, w)
    with pytest.raises(TypeError, match="pixels"):
        geloc.weighted_ransac_pnp(pts, px.tolist(), K, w)
    with pytest.raises(ValueError, match=r"points3d: expected shape \(N, 3\)"):
        geloc.weighted_ransac_pnp(pts[:, :2], px, K, w)
    with pytest.raises(ValueError, match="pixels: 299 rows"):
        geloc.weighted_ransac_pnp(pts, px[:-1], K, w)
    with pytest.raises(ValueError, match="weights: expected shape"):
        geloc.weighted_ransac_pnp(pts, px, K, w[:-1])
    with pytest.raises(ValueError, match="mode"):
        geloc.weighted_ransac_pnp(pts, px, K, w, mode="fast")
    with pytest.raises(ValueError, match="K"):
        geloc.weighted_ransac_pnp(pts, px, np.eye(2), w)
    with pytest.raises(ValueError, match="unknown RANSAC option"):
        geloc.weighted_ransac_pnp(pts, px, K, w, threshhold=2.0)
    nan = pts.copy()
    nan[5, 1] = np.nan
    with pytest.raises(geloc.SolverError):
        geloc.weighted_ransac_pnp(nan, px, K, w)
    with pytest.raises(ValueError):  # SolverError is a ValueError too
        geloc.weighted_ransac_pnp(pts, px, K, w * 2)
    with pytest.raises(ValueError, match="prior"):
        geloc.weighted_ransac_pnp(pts, px, K, w, np.full((4, 4), 2.0))
    with pytest.raises(ValueError, match="pixels: 1 problems"):
        geloc.weighted_ransac_pnp([pts, pts], [px], [K, K], [w, w])
    with pytest.raises(ValueError, match="problem 1"):
        geloc.weighted_ransac_pnp([pts, pts[:, :2]], [px, px], [K, K], [w, w])
    with pytest.raises(ValueError, match=r"points: expected shape"):
        geloc.correspondences_3d2d(np.zeros((5, 4)), K, np.eye(4), 10, 10)
    with pytest.raises(ValueError, match="depth2"):
        geloc.correspondences_3d2d(np.zeros((5, 3)), K, np.eye(4), 10, 10, depth2=np.ones((3, 3)))
