//! Worked examples of datasets.md §1.6 and the grid-alignment rules.

use super::apply::{apply_plan_depth, apply_plan_rgb, crop_depth};
use super::*;
use crate::grid::{grid_pixel, grid_shape};
use crate::DepthMap;
use nalgebra::Point3;

#[test]
fn raw_size_rescale_factors_for_512x384() {
    // datasets.md §1.6: 960x540 -> 682x384, 768x576 -> 512x384, 640x480 -> 512x384,
    // 1920x1080 -> 682x384, 1296x968 -> 514x384.
    for ((w, h), out) in [
        ((960, 540), (682, 384)),
        ((768, 576), (512, 384)),
        ((640, 480), (512, 384)),
        ((1920, 1080), (682, 384)),
        ((1296, 968), (514, 384)),
    ] {
        let r = Rescale::to_cover(w, h, 512, 384).unwrap();
        assert_eq!((r.out_w, r.out_h), out, "{w}x{h}");
    }
}

#[test]
fn staticthings3d_960x540_to_682x384_to_512x288() {
    // Raw StaticThings3D: 960x540 with the principal point at the image centre
    // (479.5, 269.5) (FlyingThings3D K, fx = fy = 1050). DUSt3R's preprocessing rescales to
    // cover 512x384: s1 = 384/540 + 1e-8, 682x384 and (§1.6) cx = 340.5, cy = 191.5, because
    // cx' = s1 * 480 - 0.5 - (960 s1 - 682) / 2 = 340.5 exactly (s1 cancels).
    let k0 = Intrinsics::new(1050.0, 1050.0, 479.5, 269.5).unwrap();
    let r1 = Rescale::to_cover(960, 540, 512, 384).unwrap();
    assert_eq!((r1.out_w, r1.out_h), (682, 384));
    let s1 = 384.0 / 540.0 + 1e-8;
    assert_eq!(r1.scale, s1);
    let k1 = r1.intrinsics(&k0);
    assert!((k1.cx - 340.5).abs() < 1e-9 && (k1.cy - 191.5).abs() < 1e-9);
    assert!((k1.fx - 1050.0 * s1).abs() < 1e-12);

    // Loader at resolution (512, 288), aug_crop = 0 (§1.6 worked example): round(340.5) = 340
    // and round(191.5) = 192 (half to even), mx = 340, my = 192 -> 680x384 crop at (0, 0);
    // s = max(512/680, 288/384) + 1e-8 -> 512x289; t = round(0.5) = 0 -> 512x288.
    let p = plan_crop_resize(682, 384, &k1, (512, 288), false, 0).unwrap();
    assert_eq!(p.pp_crop, CropBox { left: 0, top: 0, width: 680, height: 384 });
    let s2 = 512.0 / 680.0 + 1e-8;
    assert_eq!(p.rescale.scale, s2);
    assert_eq!((p.rescale.out_w, p.rescale.out_h), (512, 289));
    assert_eq!(p.final_crop, CropBox { left: 0, top: 0, width: 512, height: 288 });
    assert_eq!(p.output_size(), (512, 288));
    // By hand: cx = s2 (340.5 + 0.5) - 0.5 - (680 s2 - 512)/2 = s2 + 255.5;
    //          cy = s2 (191.5 + 0.5) - 0.5 - (384 s2 - 289)/2 = 144.
    let k = p.intrinsics;
    assert!((k.cx - (s2 + 255.5)).abs() < 1e-9, "{}", k.cx);
    assert!((k.cy - 144.0).abs() < 1e-9, "{}", k.cy);
    assert!((k.fx - 1050.0 * s1 * s2).abs() < 1e-9);
}

#[test]
fn habitat_512x512_square_orientation() {
    // §1.6: 512x512 at (512, 384): square -> orientation by coin; s = 1 + 1e-8 -> 512x512;
    // centre crop to 512x384 (t = 64) or 384x512 (l = 64).
    let k = Intrinsics::new(256.0, 256.0, 255.5, 255.5).unwrap();
    let p = plan_crop_resize(512, 512, &k, (512, 384), false, 0).unwrap();
    assert_eq!(p.pp_crop, CropBox::full(512, 512)); // round(255.5) = 256, margins 256
    assert_eq!((p.rescale.out_w, p.rescale.out_h), (512, 512));
    assert_eq!(p.final_crop, CropBox { left: 0, top: 64, width: 512, height: 384 });
    assert!((p.intrinsics.cx - 255.5).abs() < 1e-9 && (p.intrinsics.cy - 191.5).abs() < 1e-9);
    let q = plan_crop_resize(512, 512, &k, (512, 384), true, 0).unwrap();
    assert_eq!(q.final_crop, CropBox { left: 64, top: 0, width: 384, height: 512 });
}

#[test]
fn portrait_and_off_centre_principal_point() {
    // 480x640 portrait (H > 1.1 W): resolution (512, 384) becomes 384x512.
    let k = Intrinsics::new(500.0, 500.0, 239.5, 319.5).unwrap();
    let p = plan_crop_resize(480, 640, &k, (512, 384), false, 0).unwrap();
    assert_eq!(p.output_size(), (384, 512));
    // Off-centre principal point (cx = 400.2 in a 640-wide image): round -> 400,
    // mx = min(400, 240) = 240, crop columns [160, 640).
    let k = Intrinsics::new(500.0, 500.0, 400.2, 239.5).unwrap();
    let c = principal_point_crop(640, 480, &k).unwrap();
    assert_eq!(c, CropBox { left: 160, top: 0, width: 480, height: 480 });
    let k = Intrinsics::new(500.0, 500.0, 700.0, 239.5).unwrap();
    assert!(principal_point_crop(640, 480, &k).is_err());
    // Scale jitter enlarges the rescale target only; the output is still the resolution.
    let k = Intrinsics::new(500.0, 500.0, 319.5, 239.5).unwrap();
    let j = plan_crop_resize(640, 480, &k, (512, 384), false, 16).unwrap();
    assert_eq!((j.rescale.out_w, j.rescale.out_h), (533, 400));
    assert_eq!(j.final_crop, CropBox { left: 10, top: 8, width: 512, height: 384 });
}

#[test]
fn round_half_even_like_numpy() {
    assert_eq!(
        [0.5, 1.5, 2.5, -0.5, 340.5, 191.5].map(round_half_even),
        [0.0, 2.0, 2.0, -0.0, 340.0, 192.0]
    );
}

#[test]
fn bucket_crops_keep_the_grid() {
    // 512x384 -> every smaller landscape bucket: offsets 24, 48, 64, 112 (multiples of 8).
    let tops: Vec<usize> =
        Bucket::LANDSCAPE.iter().map(|&b| grid_aligned_crop(512, 384, b).unwrap().top).collect();
    assert_eq!(tops, [0, 24, 48, 64, 112]);
    assert!(grid_aligned_crop(512, 288, Bucket::L512x336).is_err());
    assert_eq!(grid_aligned_crop(682, 384, Bucket::L512x384).unwrap().left, 80); // 85 -> 80

    // Grid point (r, c) of the 512x288 crop is grid point (r + 6, c) of the 512x384 image, and
    // a 3D point that projects there in the source projects there in the crop with the new K.
    let k = Intrinsics::new(400.0, 400.0, 255.5, 191.5).unwrap();
    let crop = grid_aligned_crop(512, 384, Bucket::L512x288).unwrap();
    let kc = crop.intrinsics(&k);
    let (rows, cols) = grid_shape(512, 288);
    for (r, c) in [(0, 0), (rows - 1, cols - 1), (17, 40)] {
        let (u, v) = grid_pixel(r, c);
        let (us, vs) = grid_pixel(r + crop.top / 8, c + crop.left / 8);
        assert_eq!((u + crop.left, v + crop.top), (us, vs));
        let p = k.unproject(us as f64, vs as f64, 3.0);
        let q = kc.project(&p).unwrap();
        assert!((q.x - u as f64).abs() < 1e-12 && (q.y - v as f64).abs() < 1e-12);
    }
    // Depth at the grid pixel is carried unchanged by the crop.
    let data: Vec<f32> = (0..512 * 384).map(|i| 1.0 + i as f32).collect();
    let (d, _) = DepthMap::from_f32(512, 384, data).unwrap();
    let dc = crop_depth(&d, &crop).unwrap();
    assert_eq!(dc.get(4, 4), d.get(4, 4 + 48));
}

#[test]
fn depth_and_rgb_follow_k() {
    // A depth map whose value is 1 + its column index: after the plan, output pixel u must
    // hold the column whose cell contains the mapped point plan.to_input(u, v).
    let (w, h) = (640, 480);
    let data: Vec<f32> = (0..w * h).map(|i| 1.0 + (i % w) as f32).collect();
    let (d, _) = DepthMap::from_f32(w, h, data).unwrap();
    let k = Intrinsics::new(500.0, 500.0, 321.7, 239.5).unwrap();
    let p = plan_crop_resize(w, h, &k, (512, 288), false, 0).unwrap();
    let out = apply_plan_depth(&d, &p).unwrap();
    assert_eq!((out.width(), out.height()), p.output_size());
    for u in [0, 1, 100, 255, 511] {
        let (x, _) = p.to_input(u as f64, 10.0);
        let col = f64::from(out.get(u, 10).unwrap() - 1.0);
        assert!((col - x).abs() <= 0.5 + 1e-9, "u {u}: col {col} x {x}");
    }
    // RGB: a horizontal ramp R = column keeps its geometry: output value ~ mapped column.
    let (w, h) = (256, 64);
    let rgb: Vec<u8> = (0..w * h).flat_map(|i| [(i % w) as u8, 7, 200]).collect();
    let k = Intrinsics::new(100.0, 100.0, 127.5, 31.5).unwrap();
    let p = plan_crop_resize(w, h, &k, (128, 32), false, 0).unwrap();
    assert_eq!(p.output_size(), (128, 32));
    let out = apply_plan_rgb(&rgb, w, h, &p, Filter::dust3r(p.rescale.scale)).unwrap();
    for u in 4..124 {
        let (x, _) = p.to_input(u as f64, 16.0);
        let px = &out[(16 * 128 + u) * 3..][..3];
        assert!((f64::from(px[0]) - x).abs() <= 0.5 + 1e-3, "u {u}: {} vs {x}", px[0]);
        assert_eq!((px[1], px[2]), (7, 200));
    }
    assert!(apply_plan_rgb(&rgb[3..], w, h, &p, Filter::Bilinear).is_err());
}

#[test]
fn rescale_maps_pixels_like_k() {
    let r = Rescale::with_scale(10, 10, 0.5).unwrap();
    let k = Intrinsics::new(10.0, 10.0, 4.5, 4.5).unwrap().scaled(1.0, 1.0);
    let k2 = r.intrinsics(&k);
    // A point on the optical axis stays at the principal point; the input centre 4.5 maps
    // to the output centre 2.0 and back.
    assert_eq!((k2.cx, k2.fx), (2.0, 5.0));
    assert_eq!(r.to_input(2.0, 2.0), (4.5, 4.5));
    let p = k.unproject(7.0, 1.0, 2.0);
    let (u, v) = r.to_input(k2.project(&p).unwrap().x, k2.project(&p).unwrap().y);
    assert!((u - 7.0).abs() < 1e-12 && (v - 1.0).abs() < 1e-12);
    assert!(Rescale::with_scale(10, 10, 0.01).is_err());
    let _ = Point3::<f64>::origin();
}
