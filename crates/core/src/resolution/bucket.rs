//! The resolution buckets: 512 x {384, 336, 288, 256, 160} landscape and their portrait forms.
//!
//! These are DUSt3R's / ReLoc3R's 512 training resolutions (datasets.md §1.6; DUSt3R README,
//! ReLoc3R `scripts/train.sh`). Every side is a multiple of 16, so a centred crop from one
//! bucket to a smaller one moves by a multiple of 8 and keeps the stride-8 grid aligned
//! ([`crate::resolution::grid_aligned_crop`]).

use std::fmt;

use serde::{Deserialize, Serialize};

/// A delivered image size: `L512xH` is 512 wide and H high, `PHx512` is H wide and 512 high.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Bucket {
    /// 512 x 384 (aspect 4:3).
    L512x384,
    /// 512 x 336.
    L512x336,
    /// 512 x 288 (16:9).
    L512x288,
    /// 512 x 256 (2:1).
    L512x256,
    /// 512 x 160.
    L512x160,
    /// 384 x 512 (portrait 512 x 384).
    P384x512,
    /// 336 x 512.
    P336x512,
    /// 288 x 512.
    P288x512,
    /// 256 x 512.
    P256x512,
    /// 160 x 512.
    P160x512,
}

impl Bucket {
    /// The five landscape buckets, tallest first.
    pub const LANDSCAPE: [Bucket; 5] =
        [Bucket::L512x384, Bucket::L512x336, Bucket::L512x288, Bucket::L512x256, Bucket::L512x160];
    /// The five portrait buckets, widest first.
    pub const PORTRAIT: [Bucket; 5] =
        [Bucket::P384x512, Bucket::P336x512, Bucket::P288x512, Bucket::P256x512, Bucket::P160x512];
    /// All ten buckets.
    pub const ALL: [Bucket; 10] = [
        Bucket::L512x384,
        Bucket::L512x336,
        Bucket::L512x288,
        Bucket::L512x256,
        Bucket::L512x160,
        Bucket::P384x512,
        Bucket::P336x512,
        Bucket::P288x512,
        Bucket::P256x512,
        Bucket::P160x512,
    ];

    /// The short side (384, 336, 288, 256 or 160).
    pub fn short_side(self) -> usize {
        match self {
            Bucket::L512x384 | Bucket::P384x512 => 384,
            Bucket::L512x336 | Bucket::P336x512 => 336,
            Bucket::L512x288 | Bucket::P288x512 => 288,
            Bucket::L512x256 | Bucket::P256x512 => 256,
            Bucket::L512x160 | Bucket::P160x512 => 160,
        }
    }

    /// Whether the bucket is taller than wide.
    pub fn is_portrait(self) -> bool {
        Self::PORTRAIT.contains(&self)
    }

    /// Width in pixels.
    pub fn width(self) -> usize {
        if self.is_portrait() {
            self.short_side()
        } else {
            512
        }
    }

    /// Height in pixels.
    pub fn height(self) -> usize {
        if self.is_portrait() {
            512
        } else {
            self.short_side()
        }
    }

    /// Width / height.
    pub fn aspect(self) -> f64 {
        self.width() as f64 / self.height() as f64
    }

    /// The same bucket with width and height swapped.
    pub fn transposed(self) -> Bucket {
        let i = Self::ALL.iter().position(|&b| b == self).unwrap_or(0);
        Self::ALL[(i + 5) % 10]
    }

    /// The bucket of exactly `width x height`, if any.
    pub fn from_size(width: usize, height: usize) -> Option<Bucket> {
        Self::ALL.into_iter().find(|b| b.width() == width && b.height() == height)
    }

    /// The bucket whose aspect ratio is nearest to `width / height` (distance |ln a - ln b|),
    /// among portrait buckets if `height > width`, else landscape ones (a square image is
    /// landscape and gets 512x384). Ties (exactly half-way in log aspect) go to the taller
    /// landscape / wider portrait bucket, i.e. the one that keeps more pixels.
    pub fn for_aspect(width: usize, height: usize) -> Bucket {
        let a = (width.max(1) as f64 / height.max(1) as f64).ln();
        let set = if height > width { Self::PORTRAIT } else { Self::LANDSCAPE };
        let mut best = set[0];
        for b in set {
            if (b.aspect().ln() - a).abs() < (best.aspect().ln() - a).abs() {
                best = b;
            }
        }
        best
    }

    /// Whether an image of `width x height` is at least as large as the bucket on both axes
    /// (so a grid-aligned crop to it exists).
    pub fn fits_in(self, width: usize, height: usize) -> bool {
        width >= self.width() && height >= self.height()
    }
}

impl fmt::Display for Bucket {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{}", self.width(), self.height())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_aspects() {
        let sizes: Vec<(usize, usize)> =
            Bucket::LANDSCAPE.iter().map(|b| (b.width(), b.height())).collect();
        assert_eq!(sizes, [(512, 384), (512, 336), (512, 288), (512, 256), (512, 160)]);
        assert_eq!((Bucket::P160x512.width(), Bucket::P160x512.height()), (160, 512));
        assert_eq!(Bucket::L512x288.transposed(), Bucket::P288x512);
        assert_eq!(Bucket::P256x512.transposed(), Bucket::L512x256);
        assert_eq!(Bucket::L512x256.aspect(), 2.0);
        assert_eq!(Bucket::from_size(336, 512), Some(Bucket::P336x512));
        assert_eq!(Bucket::from_size(512, 512), None);
        assert_eq!(Bucket::L512x336.to_string(), "512x336");
        for b in Bucket::ALL {
            assert!(b.width() % 16 == 0 && b.height() % 16 == 0);
        }
    }

    #[test]
    fn choose_by_aspect() {
        assert_eq!(Bucket::for_aspect(640, 480), Bucket::L512x384); // 4:3
        assert_eq!(Bucket::for_aspect(1920, 1080), Bucket::L512x288); // 16:9
        assert_eq!(Bucket::for_aspect(960, 540), Bucket::L512x288);
        assert_eq!(Bucket::for_aspect(512, 512), Bucket::L512x384); // square -> landscape
        assert_eq!(Bucket::for_aspect(1920, 886), Bucket::L512x256); // Waymo side camera
        assert_eq!(Bucket::for_aspect(3000, 900), Bucket::L512x160); // 3.33 -> 3.2
        assert_eq!(Bucket::for_aspect(480, 640), Bucket::P384x512);
        assert_eq!(Bucket::for_aspect(1080, 1920), Bucket::P288x512);
        // 512x320 (1.6) is between 512x336 (1.524) and 512x288 (1.778) in log aspect:
        // |ln 1.6 - ln 1.524| = 0.0488 < |ln 1.6 - ln 1.778| = 0.1054.
        assert_eq!(Bucket::for_aspect(512, 320), Bucket::L512x336);
    }
}
