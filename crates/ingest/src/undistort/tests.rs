//! Tests of the undistortion map and the resampling (the module docs' rules, from the
//! source positions themselves).

use super::*;

/// xorshift in [0, 1).
fn rng(mut s: u64) -> impl FnMut() -> f64 {
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Source positions of every output pixel: random ones (some outside), and the cases at
/// the border: exactly on the last column / row, just below them (the fraction rounds to
/// 1), integers, just outside, NaN.
fn positions(w: usize, h: usize, seed: u64) -> Vec<(f64, f64)> {
    let mut r = rng(seed);
    let (wm, hm) = (w as f64 - 1.0, h as f64 - 1.0);
    let special = |m: f64, r: &mut dyn FnMut() -> f64| match (r() * 8.0) as u32 {
        0 => m,
        1 => m - 1e-9,
        2 => (r() * (m + 1.0)).floor().min(m),
        3 => m + 1e-9,
        4 => -1e-9,
        5 => 0.0,
        _ => r() * (m + 1.0) - 0.5,
    };
    (0..w * h)
        .map(|_| match (r() * 10.0) as u32 {
            0 => (f64::NAN, 0.0),
            1..=4 => (special(wm, &mut r), special(hm, &mut r)),
            _ => (r() * (wm + 1.0) - 0.5, r() * (hm + 1.0) - 0.5),
        })
        .collect()
}

/// The module docs' rule, from the position itself: the bilinear source sample
/// (top-left tap, 1/2048 fractions) and the nearest pixel, `None` outside.
fn rule(
    (sx, sy): (f64, f64),
    w: usize,
    h: usize,
    region: SourceRegion,
) -> Option<((usize, usize, u32, u32), usize)> {
    let ok = |s: f64, m: f64| match region {
        SourceRegion::Closed => s >= 0.0 && s <= m,
        SourceRegion::HalfOpen => s >= 0.0 && s < m,
    };
    if !(ok(sx, w as f64 - 1.0) && ok(sy, h as f64 - 1.0)) {
        return None;
    }
    let (x0, y0) = (sx.floor(), sy.floor());
    let (fx, fy) = (((sx - x0) * 4096.0).trunc() as u32, ((sy - y0) * 4096.0).trunc() as u32);
    let (x0, y0) = (x0 as usize, y0 as usize);
    let nx = (x0 + usize::from(fx >= 2048)).min(w - 1);
    let ny = (y0 + usize::from(fy >= 2048)).min(h - 1);
    Some(((x0, y0, fx.div_ceil(2), fy.div_ceil(2)), ny * w + nx))
}

/// Bilinear value of channel `c` by the rule (taps of weight 0 past the image not read).
fn bilinear_ref(src: &[u8], w: usize, ch: usize, c: usize, t: (usize, usize, u32, u32)) -> u8 {
    let (x0, y0, qx, qy) = t;
    let taps = [
        (x0, y0, (2048 - qx) * (2048 - qy)),
        (x0 + 1, y0, qx * (2048 - qy)),
        (x0, y0 + 1, (2048 - qx) * qy),
        (x0 + 1, y0 + 1, qx * qy),
    ];
    let mut v = 0u64;
    for (x, y, wt) in taps {
        if wt > 0 {
            v += u64::from(wt) * u64::from(src[(y * w + x) * ch + c]);
        }
    }
    ((v + (1 << 21)) >> 22) as u8
}

#[test]
fn remaps_equal_the_rule_on_random_maps_and_borders() {
    let k = Intrinsics { fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0 };
    let sizes = [(37, 23), (7, 5), (2, 2), (1, 4), (4, 1), (1, 1), (64, 3)];
    let mut checked = [0usize; 3];
    for (si, &(w, h)) in sizes.iter().enumerate() {
        for region in [SourceRegion::Closed, SourceRegion::HalfOpen] {
            let pos = positions(w, h, 0x51_7cc1_b727_220a ^ si as u64);
            let mut it = pos.iter();
            let map = UndistortMap::from_normalized(&k, w, h, region, |_, _| *it.next().unwrap());
            let mut r = rng(99 + si as u64);
            for ch in [1usize, 3, 4] {
                // Values near 255 too, so that the mask threshold is exercised.
                let src: Vec<u8> = (0..w * h * ch)
                    .map(|_| if r() < 0.7 { 255 } else { (r() * 256.0) as u8 })
                    .collect();
                let out = map.remap_u8(&src, ch).unwrap();
                for (i, p) in pos.iter().enumerate() {
                    for c in 0..ch {
                        let want = rule(*p, w, h, region)
                            .map_or(0, |(t, _)| bilinear_ref(&src, w, ch, c, t));
                        assert_eq!(out[i * ch + c], want, "{w}x{h} ch {ch} px {i} at {p:?}");
                    }
                }
                if ch == 3 {
                    // The fused pass equals the two calls.
                    let mask: Vec<u8> = src.iter().step_by(3).copied().collect();
                    let (rgb, m) = map.remap_rgb_and_mask(&src, &mask).unwrap();
                    assert_eq!(rgb, out);
                    assert_eq!(m, map.remap_mask(&mask).unwrap());
                    assert!(map.remap_rgb_and_mask(&src, &mask[1..]).is_err());
                }
                if ch == 1 {
                    let m = map.remap_mask(&src).unwrap();
                    let want: Vec<u8> =
                        out.iter().map(|&v| if v == 255 { 255 } else { 0 }).collect();
                    assert_eq!(m, want);
                    let near = map.remap_nearest(&src, 7).unwrap();
                    let cover = map.coverage_mask();
                    for (i, p) in pos.iter().enumerate() {
                        let rl = rule(*p, w, h, region);
                        assert_eq!(near[i], rl.map_or(7, |(_, j)| src[j]), "nearest {i}");
                        assert_eq!(cover[i], if rl.is_some() { 255 } else { 0 });
                        checked[usize::from(rl.is_some())] += 1;
                        if rl.is_some_and(|((x, y, _, _), _)| x + 1 == w || y + 1 == h) {
                            checked[2] += 1;
                        }
                    }
                }
            }
            assert!(map.remap_u8(&[0u8; 3], 2).is_err() || w * h * 2 == 3);
        }
    }
    // Outside pixels, inside ones and ones on the last column / row were all exercised.
    assert!(checked.iter().all(|&n| n > 50), "{checked:?}");
}

/// A map's bilinear samples, nearest pixels and outside runs.
type Fields = (Vec<(u32, u16, u16)>, Vec<u32>, Vec<(u32, u32)>);

/// The fields of a map, comparable.
fn fields(m: &UndistortMap) -> Fields {
    let bil = m.bil.iter().map(|b| (b.off, b.qx, b.qy)).collect();
    (bil, m.near.clone(), m.outside.clone())
}

#[test]
fn fisheye_map_from_one_quadrant_equals_the_per_pixel_projection() {
    // Even and odd sizes, lenses whose image is cropped and ones that leave an outside border.
    let lenses = [
        Fisheye { fx: 358.4, fy: 356.6, cx: 321.3, cy: 212.3, k: [0.03, -0.012, 0.004, -6e-4] },
        Fisheye { fx: 90.0, fy: 95.0, cx: 30.2, cy: 20.9, k: [-0.2, 0.05, 0.0, 0.0] },
    ];
    let mut mirrored = 0;
    for f in &lenses {
        for (w, h) in [(64, 43), (61, 40), (7, 5), (2, 2), (1, 3)] {
            let k = pinhole_for_fisheye(f, w, h).unwrap_or(Intrinsics {
                fx: 40.0,
                fy: 41.0,
                cx: (w as f64 - 1.0) / 2.0,
                cy: (h as f64 - 1.0) / 2.0,
            });
            let fast = UndistortMap::new(f, &k, w, h);
            let plain = UndistortMap::from_normalized(&k, w, h, SourceRegion::Closed, |a, b| {
                f.project_normalized(a, b)
            });
            assert_eq!(fields(&fast), fields(&plain), "{w}x{h} {f:?}");
            mirrored += usize::from(UndistortMap::fisheye_mirrored(f, &k, w, h).is_some());
        }
        // A principal point off the centre takes the per-pixel path, with the same result.
        let k = Intrinsics { fx: 40.0, fy: 41.0, cx: 30.25, cy: 20.0 };
        assert!(UndistortMap::fisheye_mirrored(f, &k, 61, 40).is_none());
        let plain = UndistortMap::from_normalized(&k, 61, 40, SourceRegion::Closed, |a, b| {
            f.project_normalized(a, b)
        });
        assert_eq!(fields(&UndistortMap::new(f, &k, 61, 40)), fields(&plain));
    }
    assert!(mirrored >= 8, "{mirrored}");
}

/// A map whose source positions are [`positions`] (closed region, identity intrinsics).
fn random_map(w: usize, h: usize, seed: u64) -> UndistortMap {
    let k = Intrinsics { fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0 };
    let pos = positions(w, h, seed);
    let mut it = pos.iter();
    UndistortMap::from_normalized(&k, w, h, SourceRegion::Closed, |_, _| *it.next().unwrap())
}

#[test]
fn fused_mask_of_valid_blocks_equals_the_separate_remap() {
    // Masks valid everywhere but in a few pixels: most blocks take the all-valid shortcut,
    // the ones near an invalid pixel blend; both must equal `remap_mask`.
    let (w, h) = (97, 61);
    let k = Intrinsics { fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0 };
    let random = random_map(w, h, 0x0dd_ba11);
    // A smooth map with every pixel inside: whole blocks of valid taps.
    let smooth = UndistortMap::from_normalized(&k, w, h, SourceRegion::Closed, |a, b| {
        (a * 0.93 + 1.1, b * 0.91 + 0.7)
    });
    assert!(smooth.outside.is_empty());
    let mut r = rng(5);
    let rgb: Vec<u8> = (0..w * h * 3).map(|_| (r() * 256.0) as u8).collect();
    for map in [&random, &smooth] {
        // (And an anonymised rectangle, as the DSLR masks have: blocks whose source rows
        // are all valid skip the mask's taps, the others blend them.)
        let rect: Vec<usize> =
            (h / 3..h / 2).flat_map(|v| (w / 2..w / 2 + w / 6).map(move |u| v * w + u)).collect();
        for invalid in [vec![], vec![0], vec![w * h / 2, w * h / 2 + 1], vec![w * h - 1], rect] {
            let mut mask = vec![255u8; w * h];
            for &i in &invalid {
                mask[i] = 17;
            }
            let (out, m) = map.remap_rgb_and_mask(&rgb, &mask).unwrap();
            assert_eq!(out, map.remap_u8(&rgb, 3).unwrap());
            assert_eq!(m, map.remap_mask(&mask).unwrap(), "invalid pixels {invalid:?}");
            // The middle of the image is sampled by the smooth map: its invalid pixels show.
            let zeros = m.iter().filter(|&&v| v == 0).count();
            if std::ptr::eq(map, &smooth) {
                let sampled = invalid.contains(&(w * h / 2)) || invalid.len() > 2;
                assert_eq!(zeros > 0, sampled, "{invalid:?}");
            }
        }
    }
}

#[test]
fn masked_nearest_equals_nearest_then_mask() {
    let (w, h) = (37, 23);
    let map = random_map(w, h, 0xfee1);
    let mut r = rng(11);
    let depth: Vec<f32> = (0..w * h).map(|_| (r() * 10.0) as f32 - 1.0).collect();
    let mask: Vec<u8> =
        (0..w * h).map(|_| if r() < 0.8 { 255 } else { (r() * 255.0) as u8 }).collect();
    let d = map.remap_nearest(&depth, 0.0).unwrap();
    let m = map.remap_nearest(&mask, 0).unwrap();
    let want: Vec<f32> = d.iter().zip(&m).map(|(&d, &m)| if m < 255 { 0.0 } else { d }).collect();
    let got = map.remap_nearest_masked(&depth, &mask).unwrap();
    assert_eq!(got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), {
        want.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    });
    assert!(got.iter().filter(|&&v| v != 0.0).count() > 100);
    assert!(map.remap_nearest_masked(&depth, &mask[1..]).is_err());
    assert!(map.remap_nearest_masked(&depth[1..], &mask).is_err());
}
