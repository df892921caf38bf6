//! Z-depth maps: f32 distance along the optical axis, 0 = invalid.
//!
//! Values that are NaN, infinite or negative never leave ingest: the constructors in
//! this module *zero* them (mark invalid) and report how many were zeroed, so callers
//! can count them. Row-major, `data[v * width + u]`.

use crate::CoreError;

/// A z-depth map (row-major f32, 0 = invalid).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

/// Outcome of building a depth map from raw values.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sanitized {
    /// Values that were NaN or infinite and were set to 0.
    pub non_finite: usize,
    /// Values that were negative and were set to 0.
    pub negative: usize,
}

impl DepthMap {
    /// From f32 values; NaN, infinities and negatives are zeroed and counted.
    pub fn from_f32(
        width: usize,
        height: usize,
        data: Vec<f32>,
    ) -> Result<(Self, Sanitized), CoreError> {
        Self::from_f32_at_most(width, height, data, f32::INFINITY)
    }

    /// [`DepthMap::from_f32`], and in the same pass also zeroes (uncounted) the finite values
    /// above `max`: e.g. StaticThings3D's background, as DUSt3R masks it. `max = inf` is
    /// `from_f32`.
    pub fn from_f32_at_most(
        width: usize,
        height: usize,
        mut data: Vec<f32>,
        max: f32,
    ) -> Result<(Self, Sanitized), CoreError> {
        check_len(width, height, data.len())?;
        // Branch-free, with per-block u32 counters, so that the loop vectorises (AVX2 where
        // the CPU has it: `simd::dispatch`, same results).
        let s = crate::simd::dispatch(
            #[inline(always)]
            || {
                let mut s = Sanitized::default();
                // Reading a copy of each block keeps the stores plain (`simd::update_blocks`).
                crate::simd::update_blocks(
                    &mut data,
                    #[inline(always)]
                    |_, block, old| {
                        let (mut nf, mut ng) = (0u32, 0u32);
                        for (v, &x) in block.iter_mut().zip(old) {
                            let finite = x.is_finite();
                            let neg = x < 0.0; // false for NaN and -0
                            nf += u32::from(!finite);
                            ng += u32::from(finite & neg);
                            // False for NaN: those are dropped as non-finite.
                            let above = x > max;
                            *v = if finite & !neg & !above { x } else { 0.0 };
                        }
                        s.non_finite += nf as usize;
                        s.negative += ng as usize;
                    },
                );
                s
            },
        );
        Ok((Self { width, height, data }, s))
    }

    /// From u16 values times `scale` (e.g. 0.001 for millimetres); 0 stays invalid.
    pub fn from_u16(
        width: usize,
        height: usize,
        data: &[u16],
        scale: f64,
    ) -> Result<Self, CoreError> {
        check_len(width, height, data.len())?;
        if !scale.is_finite() || scale <= 0.0 {
            return Err(CoreError::InvalidGeometry(format!(
                "depth scale must be positive, got {scale}"
            )));
        }
        let data = crate::simd::dispatch(
            #[inline(always)]
            || data.iter().map(|&d| (f64::from(d) * scale) as f32).collect(),
        );
        Ok(Self { width, height, data })
    }

    /// From IEEE float16 bit patterns (CO3D's raw `depths/*.png`: the 16-bit PNG samples are
    /// the bits of an f16 depth) times `scale_adjustment`. Policy as in [`DepthMap::from_f32`]:
    /// NaN and infinite values (f16 exponent all ones, and products that overflow f32) and
    /// negative values are set to 0 (invalid) and counted; 0 and -0 stay invalid uncounted.
    pub fn from_f16_bits(
        width: usize,
        height: usize,
        bits: &[u16],
        scale_adjustment: f64,
    ) -> Result<(Self, Sanitized), CoreError> {
        check_len(width, height, bits.len())?;
        if !scale_adjustment.is_finite() || scale_adjustment <= 0.0 {
            return Err(CoreError::InvalidGeometry(format!(
                "CO3D depth scale_adjustment must be positive and finite, got {scale_adjustment}"
            )));
        }
        let mut data = Vec::with_capacity(bits.len());
        let s = if bits.len() >= F16_TABLE_MIN_LEN && F16_TABLE_SCALES.contains(&scale_adjustment) {
            F16_TABLE.with(|t| {
                let mut t = t.borrow_mut();
                let key = scale_adjustment.to_bits();
                if t.as_ref().is_none_or(|(k, _)| *k != key) {
                    *t = Some((key, f16_scale_table(scale_adjustment)));
                }
                t.as_ref().map(|(_, table)| {
                    crate::simd::dispatch(
                        #[inline(always)]
                        || f16_from_table(bits, table, &mut data),
                    )
                })
            })
        } else {
            None
        };
        let s = s.unwrap_or_else(|| {
            crate::simd::dispatch(
                #[inline(always)]
                || f16_direct(bits, scale_adjustment, &mut data),
            )
        });
        Ok((Self { width, height, data }, s))
    }

    /// Built from values the caller has already sanitised (finite, >= 0); crate-internal.
    pub(crate) fn from_clean(width: usize, height: usize, data: Vec<f32>) -> Self {
        debug_assert_eq!(data.len(), width * height);
        Self { width, height, data }
    }

    /// The `width x height` window whose top-left pixel is (left, top); errors when the
    /// window does not lie inside the map.
    pub fn crop(
        &self,
        left: usize,
        top: usize,
        width: usize,
        height: usize,
    ) -> Result<Self, CoreError> {
        let fits = left.checked_add(width).is_some_and(|r| r <= self.width)
            && top.checked_add(height).is_some_and(|b| b <= self.height);
        if !fits {
            return Err(CoreError::InvalidGeometry(format!(
                "depth crop {width}x{height} at ({left}, {top}) outside a {}x{} map",
                self.width, self.height
            )));
        }
        let mut data = Vec::with_capacity(width * height);
        for v in top..top + height {
            let row = v * self.width;
            data.extend_from_slice(&self.data[row + left..row + left + width]);
        }
        Ok(Self { width, height, data })
    }

    /// An all-invalid map.
    pub fn zeros(width: usize, height: usize) -> Self {
        Self { width, height, data: vec![0.0; width * height] }
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Row-major values.
    pub fn data(&self) -> &[f32] {
        &self.data
    }
    /// Mutable row-major values (callers keep the invariant: finite, >= 0).
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }
    /// Depth at integer pixel (u, v); `None` outside the map or where invalid.
    pub fn get(&self, u: usize, v: usize) -> Option<f32> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let d = self.data[v * self.width + u];
        (d > 0.0).then_some(d)
    }
    /// Number of valid (> 0) pixels.
    pub fn valid_count(&self) -> usize {
        self.data.iter().filter(|&&d| d > 0.0).count()
    }
}

/// Block length of the conversion loops (fixed-size inner loops with local counters
/// vectorise).
const BLOCK: usize = 64;

/// Maps at least this large convert through a per-scale table of all 65,536 f16 patterns
/// (building it costs about as much as converting that many pixels directly; a lookup is
/// much cheaper than the direct conversion).
const F16_TABLE_MIN_LEN: usize = 1 << 16;

/// Scales for which no finite non-zero f16 (|v| in [2^-24, 65504]) times the scale
/// overflows f32 or rounds to zero: a value is then zeroed exactly when its bit pattern is
/// NaN / infinite or negative non-zero, so the table path counts from the bits alone.
const F16_TABLE_SCALES: std::ops::RangeInclusive<f64> = 1e-20..=1e20;

/// The table of the last scale converted on this thread (CO3D frames of a sequence usually
/// share one `scale_adjustment`).
type F16Table = Box<[f32; 1 << 16]>;
thread_local! {
    static F16_TABLE: std::cell::RefCell<Option<(u64, F16Table)>> =
        const { std::cell::RefCell::new(None) };
}

/// `f16(b) * scale` cleaned up, for every bit pattern `b` (index).
fn f16_scale_table(scale: f64) -> F16Table {
    let all: Vec<u16> = (0..=u16::MAX).collect();
    let mut out = Vec::with_capacity(all.len());
    f16_direct(&all, scale, &mut out);
    match F16Table::try_from(out.into_boxed_slice()) {
        Ok(t) => t,
        // Unreachable (65,536 values in, 65,536 out); a zero table would be wrong, so
        // convert again value by value into a fresh array.
        Err(v) => Box::new(std::array::from_fn(|i| v.get(i).copied().unwrap_or(0.0))),
    }
}

/// Appends the table's values for `bits` to `out`; counts from the bit patterns (valid
/// for [`F16_TABLE_SCALES`] only).
#[inline(always)]
fn f16_from_table(bits: &[u16], table: &[f32; 1 << 16], out: &mut Vec<f32>) -> Sanitized {
    out.extend(bits.iter().map(|&b| table[usize::from(b)]));
    let (mut non_finite, mut negative) = (0usize, 0usize);
    // u32 counters per block (no overflow), so that the loop vectorises.
    for block in bits.chunks(1 << 16) {
        let (mut nf, mut ng) = (0u32, 0u32);
        for &b in block {
            let special = b & 0x7c00 == 0x7c00;
            nf += u32::from(special);
            ng += u32::from(!special & (b > 0x8000));
        }
        non_finite += nf as usize;
        negative += ng as usize;
    }
    Sanitized { non_finite, negative }
}

/// Appends `f16(b) * scale` for `bits` to `out`: exact f16 -> f32 by integer arithmetic,
/// the product in f64, the clean-up without branches (the same values and counts as the
/// scalar path through [`DepthMap::from_f32`]; tested for all 65,536 bit patterns).
#[inline(always)]
fn f16_direct(bits: &[u16], scale: f64, out: &mut Vec<f32>) -> Sanitized {
    let (mut non_finite, mut negative) = (0usize, 0usize);
    for block in bits.chunks(BLOCK) {
        let mut vals = [0.0f32; BLOCK];
        let (mut nf, mut ng) = (0u32, 0u32);
        for (o, &b) in vals.iter_mut().zip(block) {
            let (x, special) = f16_bits_to_f32(b);
            let x = (f64::from(x) * scale) as f32;
            let finite = x.is_finite() & !special;
            let neg = x < 0.0; // false for NaN and -0
            nf += u32::from(!finite);
            ng += u32::from(finite & neg);
            *o = if finite & !neg { x } else { 0.0 };
        }
        out.extend_from_slice(&vals[..block.len()]);
        non_finite += nf as usize;
        negative += ng as usize;
    }
    Sanitized { non_finite, negative }
}

/// The value of an IEEE float16 bit pattern as f32 (exact) and whether it is infinite or NaN
/// (exponent all ones; the returned value is then meaningless). Branch-free integer
/// arithmetic, so that slice loops over it vectorise.
#[inline(always)]
fn f16_bits_to_f32(b: u16) -> (f32, bool) {
    let h = u32::from(b);
    let a = h & 0x7fff;
    let sign = (h & 0x8000) << 16;
    // Normal numbers: move the exponent and mantissa into place and rebias the exponent
    // (127 - 15 = 112).
    let normal = (a << 13) + (112 << 23);
    // Zero and subnormals (a < 0x400 is the mantissa): mantissa * 2^-24, exact in f32.
    let sub = (a as f32 * (1.0 / 16_777_216.0)).to_bits();
    let mag = if a < 0x400 { sub } else { normal };
    (f32::from_bits(mag | sign), a >= 0x7c00)
}

fn check_len(width: usize, height: usize, got: usize) -> Result<(), CoreError> {
    let expected = width.checked_mul(height).ok_or_else(|| {
        CoreError::InvalidGeometry(format!("depth size {width}x{height} overflows"))
    })?;
    if expected != got {
        return Err(CoreError::SizeMismatch { what: "depth map", expected, got });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f16_bulk_conversion_matches_the_scalar_path_for_every_bit_pattern() {
        let bits: Vec<u16> = (0..=u16::MAX).collect();
        // 1e35 overflows f32 for large finite f16 values (counted as non-finite); 1e-40
        // makes f32 subnormals and underflows to (signed) zero.
        for scale in [1.0, 0.37, 1e-3, 2.5, 1e35, 1e-40] {
            let scalar: Vec<f32> = bits
                .iter()
                .map(|&b| (f64::from(half::f16::from_bits(b).to_f32()) * scale) as f32)
                .collect();
            let (want, want_s) = DepthMap::from_f32(256, 256, scalar).unwrap();
            let (got, got_s) = DepthMap::from_f16_bits(256, 256, &bits, scale).unwrap();
            assert_eq!(got_s, want_s, "scale {scale}");
            let differ =
                got.data().iter().zip(want.data()).position(|(a, b)| a.to_bits() != b.to_bits());
            assert_eq!(differ, None, "scale {scale}: first differing bit pattern");
            if scale > 1e-30 {
                assert!(want_s.non_finite >= 2046 && want_s.negative >= 27000, "{want_s:?}");
            }
        }
    }

    #[test]
    fn f16_table_path_equals_the_direct_path() {
        let all: Vec<u16> = (0..=u16::MAX).collect();
        // In-range scales (table path for maps this large) at both ends of the range.
        for scale in [1.0, 0.37, 1e-3, 7.5, 1e-20, 1e20] {
            assert!(F16_TABLE_SCALES.contains(&scale));
            let mut direct = Vec::new();
            let ds = f16_direct(&all, scale, &mut direct);
            let mut table = Vec::new();
            let ts = f16_from_table(&all, &f16_scale_table(scale), &mut table);
            assert_eq!(ts, ds, "scale {scale}");
            assert!(direct.iter().zip(&table).all(|(a, b)| a.to_bits() == b.to_bits()));
            // A map larger than the table threshold, in an odd order and with a remainder
            // block, through the public constructor (table, cached for the second call).
            let bits: Vec<u16> = (0..F16_TABLE_MIN_LEN as u32 * 2 + 37)
                .map(|i| (u64::from(i) * 40_503 % 65_536) as u16)
                .collect();
            for _ in 0..2 {
                let (d, s) = DepthMap::from_f16_bits(bits.len(), 1, &bits, scale).unwrap();
                let mut want = Vec::new();
                assert_eq!(s, f16_direct(&bits, scale, &mut want));
                assert!(d.data().iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()));
            }
        }
    }

    #[test]
    fn from_f32_keeps_and_zeroes_like_the_plain_rule() {
        // Every class of value, in a length with a remainder block.
        let vals = [1.5f32, -0.0, 0.0, -2.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e-45];
        let data: Vec<f32> = (0..1001).map(|i| vals[i % vals.len()] * (1 + i % 3) as f32).collect();
        let (d, s) = DepthMap::from_f32(1001, 1, data.clone()).unwrap();
        let mut want = Sanitized::default();
        for (got, v) in d.data().iter().zip(&data) {
            let keep = if !v.is_finite() {
                want.non_finite += 1;
                false
            } else if *v < 0.0 {
                want.negative += 1;
                false
            } else {
                true
            };
            assert_eq!(got.to_bits(), if keep { v.to_bits() } else { 0 });
        }
        assert_eq!(s, want);
    }

    #[test]
    fn at_most_also_zeroes_values_above_the_cap_uncounted() {
        let vals = [1.5f32, -0.0, 0.0, -2.0, f32::NAN, f32::INFINITY, 7.0, 7.000001, 1e-45];
        let data: Vec<f32> = (0..1003).map(|i| vals[i % vals.len()] * (1 + i % 2) as f32).collect();
        let (plain, s_plain) = DepthMap::from_f32(1003, 1, data.clone()).unwrap();
        let (d, s) = DepthMap::from_f32_at_most(1003, 1, data, 7.0).unwrap();
        // The same counts as from_f32 (the cap is not a sanitising fault)...
        assert_eq!(s, s_plain);
        // ... and the plain rule `if v > 7 { 0 }` applied after it, bit for bit.
        for (got, p) in d.data().iter().zip(plain.data()) {
            let want = if *p > 7.0 { 0.0 } else { *p };
            assert_eq!(got.to_bits(), want.to_bits());
        }
        assert!(d.data().contains(&7.0) && !d.data().iter().any(|v| *v > 7.0));
        // An infinite cap is from_f32.
        let (inf, _) =
            DepthMap::from_f32_at_most(1003, 1, plain.data().to_vec(), f32::INFINITY).unwrap();
        assert_eq!(inf, plain);
    }

    #[test]
    fn sanitizes_and_counts() {
        let (d, s) = DepthMap::from_f32(2, 2, vec![1.0, f32::NAN, -2.0, f32::INFINITY]).unwrap();
        assert_eq!(d.data(), &[1.0, 0.0, 0.0, 0.0]);
        assert_eq!(s, Sanitized { non_finite: 2, negative: 1 });
        assert_eq!(d.valid_count(), 1);
        assert!(DepthMap::from_f32(3, 2, vec![0.0; 5]).is_err());
    }

    #[test]
    fn f16_bits_co3d() {
        // f16 bit patterns worked by hand: 0x3C00 = 1.0, 0x4000 = 2.0, 0x3E00 = 1.5,
        // 0x7C00 = +inf, 0x7E00 = NaN, 0xBC00 = -1.0, 0x0000 = 0 (invalid, not counted).
        let bits = [0x3C00, 0x4000, 0x3E00, 0x7C00, 0x7E00, 0xBC00, 0x0000, 0x3C00];
        let (d, s) = DepthMap::from_f16_bits(4, 2, &bits, 2.0).unwrap();
        assert_eq!(d.data(), &[2.0, 4.0, 3.0, 0.0, 0.0, 0.0, 0.0, 2.0]);
        assert_eq!(s, Sanitized { non_finite: 2, negative: 1 });
        // 65504 (largest f16, 0x7BFF) times a scale that overflows f32 is counted as non-finite.
        let (d, s) = DepthMap::from_f16_bits(1, 1, &[0x7BFF], 1e300).unwrap();
        assert_eq!((d.data()[0], s.non_finite), (0.0, 1));
        assert!(DepthMap::from_f16_bits(1, 1, &[0x3C00], 0.0).is_err());
        assert!(DepthMap::from_f16_bits(2, 1, &[0x3C00], 1.0).is_err());
    }

    #[test]
    fn crop_window() {
        let (d, _) = DepthMap::from_f32(3, 2, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
        assert_eq!(d.crop(1, 0, 2, 2).unwrap().data(), &[2.0, 3.0, 5.0, 6.0]);
        assert!(d.crop(2, 0, 2, 1).is_err());
    }

    #[test]
    fn u16_millimetres() {
        let d = DepthMap::from_u16(2, 1, &[0, 1500], 0.001).unwrap();
        assert_eq!(d.get(0, 0), None);
        assert!((d.get(1, 0).unwrap() - 1.5).abs() < 1e-7);
    }
}
