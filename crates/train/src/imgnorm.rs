//! DUSt3R's image normalisation (`ImgNorm`: `ToTensor` then `Normalize(0.5, 0.5)`, i.e.
//! `x / 255 * 2 - 1`, computed in float32 as `x * float32(1 / 127.5) - 1`) from decoded RGB
//! bytes `[H, W, 3]` into float32 planes `[3, H, W]`, the layout of DUSt3R / ReLoc3R view
//! dicts. Values are bit-identical to numpy's
//! `x.astype(np.float32) * np.float32(1 / 127.5) - np.float32(1)` (one rounding after the
//! multiply, one after the subtraction; Rust never fuses them).
//!
//! Speed: the bytes are de-interleaved into per-channel runs in L1-sized chunks, then each run
//! is converted by a loop the compiler vectorises; on x86-64 CPUs with AVX2 (checked at run
//! time) the same code is compiled with AVX2 enabled, about 1.8x faster than a 256-entry
//! lookup table per byte (measured on this project's benchmark machine).

/// `float32(1 / 127.5)`, the scale of [`to_chw`].
pub const SCALE: f32 = (1.0f64 / 127.5) as f32;

/// Pixels per de-interleave chunk (3 x 1 KiB of bytes: stays in L1).
const CHUNK: usize = 1024;

/// RGB `[H, W, 3]` bytes into normalised float32 planes `[3, H, W]`. `out` must hold
/// `rgb.len()` values (extra values are left untouched; a shorter `out` converts only the
/// pixels that fit).
pub fn to_chw(rgb: &[u8], out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: `to_chw_avx2` is safe code compiled with AVX2 enabled; the CPU has AVX2
        // (checked just above), which is the only requirement of calling it.
        #[allow(unsafe_code)]
        unsafe {
            to_chw_avx2(rgb, out)
        };
        return;
    }
    to_chw_generic(rgb, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn to_chw_avx2(rgb: &[u8], out: &mut [f32]) {
    to_chw_generic(rgb, out);
}

#[inline(always)]
fn to_chw_generic(rgb: &[u8], out: &mut [f32]) {
    let hw = (rgb.len() / 3).min(out.len() / 3);
    let (r, gb) = out.split_at_mut(hw);
    let (g, b) = gb.split_at_mut(hw);
    let mut planes = [[0u8; CHUNK]; 3];
    let chunks = rgb[..3 * hw]
        .chunks(3 * CHUNK)
        .zip(r.chunks_mut(CHUNK))
        .zip(g.chunks_mut(CHUNK))
        .zip(b.chunks_mut(CHUNK));
    for (((px, r), g), b) in chunks {
        let n = px.len() / 3;
        let [p0, p1, p2] = &mut planes;
        for (((p, x0), x1), x2) in
            px.chunks_exact(3).zip(p0.iter_mut()).zip(p1.iter_mut()).zip(p2.iter_mut())
        {
            *x0 = p[0];
            *x1 = p[1];
            *x2 = p[2];
        }
        convert(&p0[..n], r);
        convert(&p1[..n], g);
        convert(&p2[..n], b);
    }
}

#[inline(always)]
fn convert(src: &[u8], dst: &mut [f32]) {
    for (d, &x) in dst.iter_mut().zip(src) {
        *d = f32::from(x) * SCALE - 1.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference: a plain per-pixel loop of the formula.
    fn reference(rgb: &[u8]) -> Vec<f32> {
        let hw = rgb.len() / 3;
        let mut out = vec![0f32; rgb.len()];
        for p in 0..hw {
            for c in 0..3 {
                out[c * hw + p] = f32::from(rgb[3 * p + c]) * SCALE - 1.0;
            }
        }
        out
    }

    #[test]
    fn every_byte_value_and_odd_sizes_match_the_formula() {
        // Sizes around the chunk boundary and a real bucket (512 x 160).
        for hw in [1, 5, CHUNK - 1, CHUNK, CHUNK + 1, 3 * CHUNK + 7, 512 * 160] {
            let rgb: Vec<u8> = (0..3 * hw).map(|i| (i * 7 + i / 3) as u8).collect();
            let mut out = vec![f32::NAN; 3 * hw];
            to_chw(&rgb, &mut out);
            let want = reference(&rgb);
            assert!(out.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "hw {hw}");
            let mut portable = vec![f32::NAN; 3 * hw];
            to_chw_generic(&rgb, &mut portable);
            assert!(portable.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
        // The extremes map to exactly -1 and 1, as numpy gives.
        let mut out = [0f32; 6];
        to_chw(&[0, 255, 0, 255, 0, 255], &mut out);
        assert_eq!(out, [-1.0, 1.0, 1.0, -1.0, -1.0, 1.0]);
    }

    #[test]
    fn a_short_output_converts_only_what_fits() {
        let rgb = [10u8, 20, 30, 40, 50, 60];
        let mut out = [7f32; 3];
        to_chw(&rgb, &mut out);
        let want = reference(&rgb[..3]);
        assert_eq!(out, [want[0], want[1], want[2]]);
    }
}
