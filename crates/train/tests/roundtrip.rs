#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Synthetic views -> pairs -> build -> read: every delivered field against ground truth
//! recomputed from the synthetic scenes (never from the shard), for every bucket, landscape and
//! portrait, with and without depth.

mod common;

use common::{fixture, Truth};
use geloc_core::resolution::apply::apply_plan_rgb;
use geloc_core::resolution::{plan_crop_resize, Filter};
use geloc_corr3d2d::DepthTestConfig;
use geloc_train::{PairBatch, TrainSet, SHORT_SIDES};
use nalgebra::{Matrix4, Point3, Vector3};

fn set() -> TrainSet {
    TrainSet::open(fixture().dir.join("manifest.json")).unwrap()
}

fn keys() -> Vec<String> {
    let mut k: Vec<String> =
        fixture().pairs.0.iter().flat_map(|p| [p.a.clone(), p.b.clone()]).collect();
    k.sort();
    k.dedup();
    k
}

#[test]
fn every_view_every_bucket_matches_the_scene() {
    let f = fixture();
    let set = set();
    assert_eq!(set.len() as usize, keys().len());
    let mut checked_points = 0usize;
    for key in keys() {
        let id = set.id_of(&key).unwrap();
        for short in SHORT_SIDES {
            let t = Truth::new(f, &key, short);
            let v = set.view(id, short).unwrap();
            assert_eq!(v.bucket, t.bucket, "{key} {short}");
            assert_eq!((v.crop.width, v.crop.height), (t.bucket.width(), t.bucket.height()));
            assert_eq!((v.crop.left, v.crop.top), (t.bucket_left, t.bucket_top), "{key} {short}");
            assert_eq!(v.rgb.len(), t.bucket.width() * t.bucket.height() * 3);
            // K: the delivered ray through (u, v) is the source ray through to_source(u, v).
            for (u, v_) in [(0.0, 0.0), (100.0, 37.0), (t.bucket.width() as f64 - 1.0, 10.0)] {
                let (x, y) = t.to_source(u, v_);
                let a = Vector3::new((u - v.k.cx) / v.k.fx, (v_ - v.k.cy) / v.k.fy, 1.0);
                let b =
                    Vector3::new((x - t.k_src.cx) / t.k_src.fx, (y - t.k_src.cy) / t.k_src.fy, 1.0);
                assert!((a - b).norm() < 1e-9, "{key} {short}: K ray {a:?} vs {b:?}");
            }
            // Pose exactly as the scene's.
            let wfc = t.scene.data.view(t.frame).unwrap().world_from_cam;
            // Stored matrix exactly as the scene's; the rigid transform built from it within
            // rounding of its quaternion.
            let m = wfc.matrix4();
            let exact: Vec<f64> = (0..16).map(|j| m[(j / 4, j % 4)]).collect();
            assert_eq!(&v.info.world_from_cam_rows[..], &exact[..]);
            assert!((v.info.world_from_cam.matrix4() - m).abs().max() < 1e-12);
            assert_eq!(v.info.has_depth, t.scene.has_depth);
            assert_eq!(v.info.metric, t.scene.metric);
            assert_eq!(v.info.portrait, t.bucket.is_portrait());
            if !t.scene.has_depth {
                assert_eq!((v.rows, v.cols), (0, 0));
                assert!(v.points.is_empty() && v.valid.is_empty());
                continue;
            }
            assert_eq!((v.rows, v.cols), (t.bucket.height() / 8, t.bucket.width() / 8));
            for r in 0..v.rows {
                for c in 0..v.cols {
                    let (u, vv) = ((8 * c + 4) as f64, (8 * r + 4) as f64);
                    let i = r * v.cols + c;
                    let p = v.points[i];
                    match t.depth(u, vv) {
                        None => {
                            assert_eq!(v.valid[i], 0, "{key} {short} ({r},{c})");
                            assert!(p.iter().all(|x| x.is_nan()));
                        }
                        Some(z) => {
                            assert_eq!(v.valid[i], 1, "{key} {short} ({r},{c}) z={z}");
                            let want = v.k.unproject(u, vv, z);
                            for (a, b) in p.iter().zip([want.x, want.y, want.z]) {
                                assert!(
                                    (f64::from(*a) - b).abs() <= 1e-6 * z.max(1.0),
                                    "{key} ({r},{c}) {p:?} vs {want:?}"
                                );
                            }
                            // Unprojects exactly from the documented pixel with the delivered K.
                            let q =
                                v.k.project(&Point3::new(p[0].into(), p[1].into(), p[2].into()))
                                    .unwrap();
                            assert!(
                                (q.x - u).abs() < 1e-3 && (q.y - vv).abs() < 1e-3,
                                "{q:?} vs ({u},{vv})"
                            );
                            checked_points += 1;
                        }
                    }
                }
            }
        }
    }
    assert!(checked_points > 50_000, "only {checked_points} valid points checked");
}

#[test]
fn rgb_is_the_dust3r_resample_of_the_rendered_frame() {
    let f = fixture();
    let set = set();
    for key in keys() {
        let (sc, i) = f.source.locate(&key).unwrap();
        let frame = sc.data.render_frame(i).unwrap();
        let plan =
            plan_crop_resize(frame.width, frame.height, &frame.intrinsics, (512, 384), false, 0)
                .unwrap();
        let full = apply_plan_rgb(
            &frame.rgb,
            frame.width,
            frame.height,
            &plan,
            Filter::dust3r(plan.rescale.scale),
        )
        .unwrap();
        let (cw, _) = plan.output_size();
        for short in SHORT_SIDES {
            let t = Truth::new(f, &key, short);
            let v = set.view(set.id_of(&key).unwrap(), short).unwrap();
            let (w, h) = (t.bucket.width(), t.bucket.height());
            let mut err = 0u64;
            let mut shifted = 0u64;
            for y in 0..h {
                for x in 0..w {
                    for ch in 0..3 {
                        let want = full[((y + t.bucket_top) * cw + x + t.bucket_left) * 3 + ch];
                        let got = v.rgb[(y * w + x) * 3 + ch];
                        err += u64::from(want.abs_diff(got));
                        let xs = (x + 1).min(w - 1);
                        shifted += u64::from(
                            full[((y + t.bucket_top) * cw + xs + t.bucket_left) * 3 + ch]
                                .abs_diff(got),
                        );
                    }
                }
            }
            let n = (w * h * 3) as f64;
            let (mae, mae_shift) = (err as f64 / n, shifted as f64 / n);
            // JPEG error bound by the recorded chroma subsampling: 4:2:0 halves the chroma
            // resolution of these synthetic textures (mean abs error measured up to 4.1 at the
            // default q90 4:2:0, up to 3.3 at q95 4:2:0; below 3 at q95 4:4:4).
            let bound = if v.info.meta.jpeg_subsampling == "4:4:4" { 3.0 } else { 5.0 };
            assert!(mae < bound, "{key} {short}: JPEG mean abs error {mae}");
            assert!(
                mae < mae_shift,
                "{key} {short}: a 1-pixel shift fits better ({mae} vs {mae_shift})"
            );
        }
    }
}

fn mat(m: &Matrix4<f64>) -> Matrix4<f64> {
    *m
}

#[test]
fn pairs_poses_and_correspondences_match_the_scene() {
    let f = fixture();
    let set = set();
    let cfg = DepthTestConfig::default();
    let (mut agree, mut ambiguous, mut depth_ok) = (0usize, 0usize, 0usize);
    for p in &f.pairs.0 {
        let (a, b) = (set.id_of(&p.a).unwrap(), set.id_of(&p.b).unwrap());
        for short in SHORT_SIDES {
            let s = set.pair(a, b, short, &cfg).unwrap();
            let (t1, t2) = (Truth::new(f, &p.a, short), Truth::new(f, &p.b, short));
            let m1 = mat(&t1.scene.data.view(t1.frame).unwrap().world_from_cam.matrix4());
            let m2 = mat(&t2.scene.data.view(t2.frame).unwrap().world_from_cam.matrix4());
            let c21 = m2.try_inverse().unwrap() * m1;
            let c12 = m1.try_inverse().unwrap() * m2;
            assert!((s.cam2_from_cam1.matrix4() - c21).abs().max() < 1e-9);
            assert!((s.cam1_from_cam2.matrix4() - c12).abs().max() < 1e-9);
            if !t1.scene.has_depth {
                assert!(s.corr.is_none());
                continue;
            }
            let corr = s.corr.as_ref().unwrap();
            let (k1, k2) = (s.view1.k, s.view2.k);
            let (w2, h2) = (t2.bucket.width() as f64, t2.bucket.height() as f64);
            for r in 0..s.view1.rows {
                for c in 0..s.view1.cols {
                    let i = r * s.view1.cols + c;
                    let (u, v) = ((8 * c + 4) as f64, (8 * r + 4) as f64);
                    let Some(z) = t1.depth(u, v) else {
                        assert_eq!((corr.in_image[i], corr.depth_ok[i]), (0, 0));
                        continue;
                    };
                    let x1 = k1.unproject(u, v, z);
                    let x2 = c21.transform_point(&x1);
                    let (pu, pv) = (k2.fx * x2.x / x2.z + k2.cx, k2.fy * x2.y / x2.z + k2.cy);
                    let inside =
                        x2.z > 0.0 && pu >= -0.5 && pu < w2 - 0.5 && pv >= -0.5 && pv < h2 - 0.5;
                    // Points within f32 noise of a decision boundary are not compared.
                    let near = |x: f64| (x + 0.5 - (x + 0.5).round()).abs() < 1e-3;
                    if near(pu) || near(pv) {
                        ambiguous += 1;
                        continue;
                    }
                    assert_eq!(corr.in_image[i], u8::from(inside), "{} {short} ({r},{c})", p.a);
                    if !inside {
                        assert_eq!(corr.depth_ok[i], 0);
                        continue;
                    }
                    assert!((f64::from(corr.pixels[i][0]) - pu).abs() < 1e-2);
                    assert!((f64::from(corr.pixels[i][1]) - pv).abs() < 1e-2);
                    let (cu, cv) =
                        (((pu + 0.5).floor() as usize) / 8, ((pv + 0.5).floor() as usize) / 8);
                    let want = match t2.depth((8 * cu + 4) as f64, (8 * cv + 4) as f64) {
                        Some(d) => {
                            let m = (x2.z - d).abs() - cfg.rel_tol * d;
                            if m.abs() < 1e-4 * d {
                                ambiguous += 1;
                                continue;
                            }
                            m <= 0.0
                        }
                        None => false,
                    };
                    assert_eq!(corr.depth_ok[i], u8::from(want), "{} {short} ({r},{c})", p.a);
                    depth_ok += usize::from(want);
                    agree += 1;
                }
            }
        }
    }
    assert!(agree > 10_000 && depth_ok > 1_000, "agree {agree}, depth_ok {depth_ok}");
    assert!(ambiguous * 50 < agree, "{ambiguous} ambiguous of {agree}");
}

#[test]
fn batch_reader_equals_single_pair_reads() {
    let f = fixture();
    let set = set();
    let cfg = DepthTestConfig::default();
    let pairs: Vec<(u64, u64)> = f
        .pairs
        .0
        .iter()
        .rev()
        .map(|p| (set.id_of(&p.a).unwrap(), set.id_of(&p.b).unwrap()))
        .collect();
    // Views shared between pairs are decoded once per batch and copied: chain pairs share
    // views; add a repeated and a swapped pair so that copies go in every direction.
    let mut pairs = pairs;
    let (a, b) = pairs[0];
    pairs.extend([(b, a), (a, b)]);
    for short in [384, 256, 160] {
        let mut batch = PairBatch::new(short, pairs.len() + 1).unwrap();
        set.read_pairs(&pairs, &cfg, &mut batch).unwrap();
        assert_eq!(batch.len, pairs.len());
        let px = 512 * short * 3;
        let g = 64 * short / 8;
        for (i, &(a, b)) in pairs.iter().enumerate() {
            let s = set.pair(a, b, short, &cfg).unwrap();
            assert_eq!(&batch.rgb1[i * px..(i + 1) * px], &s.view1.rgb[..]);
            assert_eq!(&batch.rgb2[i * px..(i + 1) * px], &s.view2.rgb[..]);
            assert_eq!(
                &batch.size2[2 * i..2 * i + 2],
                &[s.view2.crop.width as u32, s.view2.crop.height as u32]
            );
            assert_eq!(
                &batch.k1[4 * i..4 * i + 4],
                &[s.view1.k.fx, s.view1.k.fy, s.view1.k.cx, s.view1.k.cy]
            );
            let c21 = s.cam2_from_cam1.matrix4();
            for j in 0..16 {
                assert_eq!(batch.cam2_from_cam1[16 * i + j], c21[(j / 4, j % 4)]);
            }
            assert_eq!(batch.has_points[i], u8::from(s.corr.is_some()));
            if let Some(corr) = &s.corr {
                let flat: Vec<f32> = s.view1.points.iter().flatten().copied().collect();
                let got = &batch.points1[i * 3 * g..(i + 1) * 3 * g];
                assert!(flat.iter().zip(got).all(|(x, y)| x.to_bits() == y.to_bits()));
                assert_eq!(&batch.valid2[i * g..(i + 1) * g], &s.view2.valid[..]);
                assert_eq!(&batch.corr_depth_ok[i * g..(i + 1) * g], &corr.depth_ok[..]);
                assert_eq!(&batch.corr_in_image[i * g..(i + 1) * g], &corr.in_image[..]);
            } else {
                assert!(batch.valid1[i * g..(i + 1) * g].iter().all(|&x| x == 0));
            }
        }
    }
    let mut small = PairBatch::new(384, 1).unwrap();
    assert!(set.read_pairs(&pairs, &cfg, &mut small).is_err());
}

/// `with_normalised_images`: the fused float32 planes equal DUSt3R's `ImgNorm` of the same
/// batch's bytes, computed here independently (`x as f32 * (1 / 127.5) as f32 - 1`, CHW), in
/// every slot, also the copied slots of views repeated in the batch; the bytes and every
/// other buffer equal a batch read without normalisation.
#[test]
fn normalised_images_equal_imgnorm_of_the_bytes() {
    let f = fixture();
    let set = set();
    let cfg = DepthTestConfig::default();
    let mut pairs: Vec<(u64, u64)> =
        f.pairs.0.iter().map(|p| (set.id_of(&p.a).unwrap(), set.id_of(&p.b).unwrap())).collect();
    let (a, b) = pairs[0];
    pairs.extend([(b, a), (a, b)]);
    let short = 288;
    let mut plain = PairBatch::new(short, pairs.len()).unwrap();
    set.read_pairs(&pairs, &cfg, &mut plain).unwrap();
    let mut norm = PairBatch::new(short, pairs.len()).unwrap().with_normalised_images();
    norm.img1.fill(f32::NAN);
    norm.img2.fill(f32::NAN);
    set.read_pairs(&pairs, &cfg, &mut norm).unwrap();
    assert_eq!(norm.rgb1, plain.rgb1);
    assert_eq!(norm.rgb2, plain.rgb2);
    assert_eq!(norm.points1.len(), plain.points1.len());
    assert!(norm.points1.iter().zip(&plain.points1).all(|(x, y)| x.to_bits() == y.to_bits()));
    assert_eq!(norm.corr_depth_ok, plain.corr_depth_ok);
    assert!(plain.img1.is_empty() && !plain.normalise);
    let scale = (1.0f64 / 127.5) as f32;
    let hw = 512 * short;
    for (rgb, img) in [(&norm.rgb1, &norm.img1), (&norm.rgb2, &norm.img2)] {
        for i in 0..pairs.len() {
            let (bytes, planes) =
                (&rgb[i * 3 * hw..(i + 1) * 3 * hw], &img[i * 3 * hw..(i + 1) * 3 * hw]);
            for p in 0..hw {
                for c in 0..3 {
                    let want = f32::from(bytes[3 * p + c]) * scale - 1.0;
                    assert_eq!(
                        planes[c * hw + p].to_bits(),
                        want.to_bits(),
                        "pair {i} px {p} c {c}"
                    );
                }
            }
        }
    }
    // Buffers shorter than the byte images are an error, not a panic.
    let mut bad = PairBatch::new(short, pairs.len()).unwrap().with_normalised_images();
    bad.img2.truncate(3);
    assert!(set.read_pairs(&pairs, &cfg, &mut bad).is_err());
}

#[test]
fn views_without_depth_deliver_images_and_poses_only() {
    let set = set();
    let key = keys().into_iter().find(|k| k.starts_with("re10k/")).unwrap();
    let info = set.info(set.id_of(&key).unwrap()).unwrap();
    assert!(!info.has_depth && !info.metric);
    assert_eq!(info.meta.dataset, "re10k");
    let v = set.view(info.id, 288).unwrap();
    assert_eq!(v.rgb.len(), 512 * 288 * 3);
    assert!(v.rgb.iter().any(|&x| x != 0));
    assert!(v.points.is_empty());
}
