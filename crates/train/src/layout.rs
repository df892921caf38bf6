//! The training-shard geometry: the canonical stored image of a view and the exact crop rule
//! from it to every bucket (documented in docs/TRAINING_SHARDS.md).
//!
//! * Orientation: a view is portrait when DUSt3R's rule says so for its principal-point crop
//!   (`H > 1.1 W`); otherwise landscape (the near-square coin is never flipped, so the build
//!   is deterministic). A bucket request names a short side (384, 336, 288, 256, 160); each
//!   view delivers it in its own orientation ([`oriented`]).
//! * Canonical image: DUSt3R's `_crop_resize_if_necessary`
//!   ([`geloc_core::resolution::plan_crop_resize`]) to the *largest* bucket the view serves.
//!   All buckets of one orientation share the long side 512, so every smaller bucket is a
//!   crop of the canonical image at the same scale.
//! * Crop rule ([`bucket_crop`]): `geloc_core::resolution::grid_aligned_crop`: left = 0 (the
//!   long side is 512 in the canonical image and in every bucket), top (landscape) or left
//!   (portrait) = `floor((S - s) / 2 / 8) * 8` where S, s are the canonical and bucket short
//!   sides. Every offset is a multiple of 8, so grid point (r, c) of the bucket image is grid
//!   point (r + top / 8, c + left / 8) of the canonical grid, and K of the bucket is the
//!   canonical K with `cx -= left`, `cy -= top` (exact in f64).

use geloc_core::resolution::{
    grid_aligned_crop, plan_crop_resize, CropBox, CropResizePlan, Rescale,
};
use geloc_core::{Bucket, Intrinsics};

use crate::TrainError;

/// The five short sides of the buckets, largest first.
pub const SHORT_SIDES: [usize; 5] = [384, 336, 288, 256, 160];

/// How a view whose aspect ratio does not match a bucket is handled.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum CoverPolicy {
    /// Cover-and-crop (DUSt3R's behaviour): every view serves every bucket of its orientation;
    /// the image is rescaled to cover the largest bucket and centre-cropped. The default: it
    /// gives every bucket pairs from every dataset.
    #[default]
    CoverAndCrop,
    /// Not served: a view does not serve a bucket when covering it (DUSt3R's rescale of the
    /// principal-point crop to cover that bucket alone) discards more than `max_discard`
    /// (a fraction in [0, 1)) of the covered image's area.
    NotServed {
        /// Largest fraction of the covered area that may be cropped away.
        max_discard: f64,
    },
}

/// Whether the view of `width x height` pixels with intrinsics `k` is portrait (DUSt3R's rule
/// on the principal-point crop; near-square views are landscape).
pub fn is_portrait(width: usize, height: usize, k: &Intrinsics) -> Result<bool, TrainError> {
    let pp = geloc_core::resolution::principal_point_crop(width, height, k)?;
    Ok(pp.height as f64 > 1.1 * pp.width as f64)
}

/// The bucket with short side `short` in the given orientation.
pub fn oriented(short: usize, portrait: bool) -> Result<Bucket, TrainError> {
    let b = Bucket::LANDSCAPE
        .into_iter()
        .find(|b| b.short_side() == short)
        .ok_or(TrainError::BadBucket { short })?;
    Ok(if portrait { b.transposed() } else { b })
}

/// Bit of short side `short` in a bucket mask (bit 0 = 384 ... bit 4 = 160).
pub fn bucket_bit(short: usize) -> Result<u16, TrainError> {
    SHORT_SIDES
        .iter()
        .position(|&s| s == short)
        .map(|i| 1u16 << i)
        .ok_or(TrainError::BadBucket { short })
}

/// Short sides present in a bucket mask, largest first.
pub fn mask_sides(mask: u16) -> Vec<usize> {
    SHORT_SIDES.iter().enumerate().filter(|(i, _)| mask & (1 << i) != 0).map(|(_, &s)| s).collect()
}

/// Whether a view may serve short side `short` under `policy`.
pub fn serves(
    width: usize,
    height: usize,
    k: &Intrinsics,
    short: usize,
    policy: CoverPolicy,
) -> Result<bool, TrainError> {
    match policy {
        CoverPolicy::CoverAndCrop => Ok(true),
        CoverPolicy::NotServed { max_discard } => {
            let pp = geloc_core::resolution::principal_point_crop(width, height, k)?;
            let b = oriented(short, is_portrait(width, height, k)?)?;
            let r = Rescale::to_cover(pp.width, pp.height, b.width(), b.height())?;
            let covered = (r.out_w * r.out_h) as f64;
            let discard = 1.0 - (b.width() * b.height()) as f64 / covered;
            Ok(discard <= max_discard)
        }
    }
}

/// DUSt3R's crop / rescale plan from the source view to its canonical image (the largest
/// served bucket, short side `short`).
pub fn canonical_plan(
    width: usize,
    height: usize,
    k: &Intrinsics,
    short: usize,
) -> Result<CropResizePlan, TrainError> {
    // `oriented_resolution` inside the plan transposes for portrait views (no near-square coin).
    Ok(plan_crop_resize(width, height, k, (512, short), false, 0)?)
}

/// The crop of a canonical image (`width x height`) to `bucket` (offsets multiples of 8).
pub fn bucket_crop(width: usize, height: usize, bucket: Bucket) -> Result<CropBox, TrainError> {
    Ok(grid_aligned_crop(width, height, bucket)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crops_are_grid_aligned_and_centred() {
        for &canon in &SHORT_SIDES {
            for &s in SHORT_SIDES.iter().filter(|&&s| s <= canon) {
                for portrait in [false, true] {
                    let cb = oriented(canon, portrait).unwrap();
                    let b = oriented(s, portrait).unwrap();
                    let c = bucket_crop(cb.width(), cb.height(), b).unwrap();
                    assert_eq!((c.width, c.height), (b.width(), b.height()));
                    assert_eq!(c.left % 8, 0);
                    assert_eq!(c.top % 8, 0);
                    let margin = (canon - s) as i64;
                    let off = if portrait { c.left } else { c.top } as i64;
                    assert!((2 * off - margin).abs() <= 16, "{canon} {s} {off}");
                }
            }
        }
        assert!(bucket_crop(512, 160, Bucket::L512x384).is_err());
    }

    #[test]
    fn masks_round_trip() {
        let m = bucket_bit(384).unwrap() | bucket_bit(160).unwrap();
        assert_eq!(mask_sides(m), vec![384, 160]);
        assert!(bucket_bit(100).is_err());
    }

    #[test]
    fn not_served_policy_rejects_extreme_crops() {
        let k = Intrinsics::new(500.0, 500.0, 319.5, 239.5).unwrap();
        let p = CoverPolicy::NotServed { max_discard: 0.3 };
        // 4:3 into 512x384: no discard; into 512x160: 1 - 160/384 of the area.
        assert!(serves(640, 480, &k, 384, p).unwrap());
        assert!(!serves(640, 480, &k, 160, p).unwrap());
        assert!(serves(640, 480, &k, 160, CoverPolicy::CoverAndCrop).unwrap());
    }
}
