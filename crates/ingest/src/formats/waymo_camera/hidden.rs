//! The fast path of hidden-point removal: [`remove_hidden_points`] returns exactly what
//! `remove_hidden(depth, &surface_from_projection(lidar, proj))` returns (same depth map,
//! bit for bit, same count), computing the lidar surface only where it can matter.
//!
//! Why it is the same:
//! * The triangles are enumerated with the reference's culling rules (outcodes, range ratio,
//!   bounding-box extent, degenerate area), which are pure predicates of each triangle, and
//!   drawn with its arithmetic (same edge functions, same `1/z` interpolation, same `max`;
//!   see `pass2::draw` for the two exact rewrites), so every pixel drawn holds the reference's
//!   largest `1/z`.
//! * The reference's surface value at a pixel is `(1 / q) as f32` (infinite where `q <= 0`,
//!   no triangle), and a depth is tested against the *largest* surface value of its 3x3
//!   neighbourhood (clipped by the image border). `(1 / q) as f32` is non-increasing in `q`
//!   (both roundings are monotone), so that largest value is the one of the *smallest* `q` of
//!   the neighbourhood, and it is infinite exactly when some neighbour has `q <= 0`. So one
//!   division per depth pixel is needed, and the test is the reference's.
//! * Pass 1 sets up every triangle once and keeps, per tile of `TILE`² pixels, the largest
//!   of the upper bounds of the `1/z` the triangles touching the tile can write (its corners'
//!   largest `1/z`, widened by a rigorous rounding margin, `lanes::setup`). A depth whose own
//!   pixel's bound already keeps it (`pass2::visible_by_bound`: the test is monotone in `q`, and the
//!   smallest `q` of the neighbourhood is at most the pixel's own) is left as it is: most
//!   depths lie on the surface they helped build.
//! * Pass 2 computes the exact surface only in the 3x3 neighbourhoods of the remaining
//!   depths: those pixels form a mask (one bit per pixel, 64 to a word), triangles without a
//!   masked pixel are skipped before set-up, and the others are drawn at masked pixels only.
//!   Pass 1 keeps each drawn triangle as its three point indices and its box (28 bytes, not
//!   its 72 bytes of corners): pass 2 reads the corners' `(u, v, 1/z)` again from the
//!   projection only for triangles with a masked pixel (the same values, so the same result).
//!   The enumeration, `setup` and the per-triangle work are inlined into one loop.
//!
//! The `1/z` buffer, the masks, bounds and triangles live in a [`HiddenScratch`] reused from
//! view to view: only masked pixels are reset, written and read, so no full-image buffer is
//! cleared per view.

//!
//! Files: pass 1 (triangle enumeration, set-up, tile bounds) in `hidden/pass1.rs`, pass 2
//! (the mask, the masked raster and the test) in `hidden/pass2.rs`, tests in
//! `hidden/tests.rs`.

use geloc_core::DepthMap;

use super::CameraProjection;
use crate::formats::waymo_lidar::LidarPoints;

mod lanes;
mod pass1;
mod pass2;
#[cfg(test)]
mod tests;

/// Buffers of [`remove_hidden_points`], kept between calls (any image size).
#[derive(Debug, Clone, Default)]
pub struct HiddenScratch {
    /// Largest `1/z` per pixel, valid at masked pixels only.
    inv: Vec<f64>,
    /// One bit per pixel with a depth, rows of `words` words.
    depth_bits: Vec<u64>,
    /// The depth bits dilated by one pixel horizontally.
    wide: Vec<u64>,
    /// The pixels whose surface is read (`wide` dilated by one row).
    need: Vec<u64>,
    /// Outcodes of two range-image rows and the AND of each quad's four.
    codes: [Vec<u8>; 3],
    /// Per tile of [`TILE`] x [`TILE`] pixels: an upper bound of the surface's `1/z` there.
    tile_bound: Vec<f64>,
    /// The triangles that pass the reference's culling: corners and clipped bounding box.
    tris: Vec<Triangle>,
    /// Per range-image quad with a drawn triangle: its triangles in `tris` and their box.
    quads: Vec<Quad>,
}

/// The one or two drawn triangles of a range-image quad: `tris[first..first + n]` and the
/// union of their boxes (checked against the mask before either triangle's own box).
#[derive(Debug, Clone, Copy)]
struct Quad {
    first: usize,
    n: u8,
    bbox: [u32; 4],
}

/// Tile side (pixels) of the per-tile bounds.
const TILE: usize = 4;

/// What `lanes::setup` finds out about a triangle that [`super::raster`] would draw into: its
/// bounding box `[x0, x1, y0, y1]` (pixels, clipped to the image, inclusive) and an upper
/// bound of every `1/z` it writes.
#[cfg(test)]
#[derive(Debug, Clone, Copy)]
struct Setup {
    bbox: [usize; 4],
    bound: f64,
}

/// A triangle kept for pass 2: its corners' point indices (into the projection, whose
/// `(u, v, 1/z)` are read again only if the triangle has a masked pixel) and its bounding box
/// (as in [`Setup`]). 28 bytes instead of the 72 of its corners.
#[derive(Debug, Clone, Copy)]
struct Triangle {
    idx: [u32; 3],
    bbox: [u32; 4],
}

/// Zeroes the depths of `depth` hidden behind the lidar surface of `lidar` seen through
/// `proj` (the projection of `lidar.points` into the camera of `depth`); returns how many were
/// removed. Equal to `remove_hidden(depth, &surface_from_projection(lidar, proj))` (see the
/// module doc); a `proj` of another size removes nothing.
pub fn remove_hidden_points(
    depth: &mut DepthMap,
    lidar: &LidarPoints,
    proj: &CameraProjection,
    scratch: &mut HiddenScratch,
) -> usize {
    let (w, h) = (depth.width(), depth.height());
    if (w, h) != (proj.width, proj.height) || w == 0 || h == 0 {
        return 0;
    }
    // The image fits the `u32` box coordinates (a depth map holds fewer than 2^32 pixels).
    let (Ok(_), Ok(_)) = (u32::try_from(w), u32::try_from(h)) else { return 0 };
    // Pass 1: the drawn triangles and, per tile, a bound of the `1/z` they can write there.
    pass1::bound_tiles(lidar, proj, w, h, scratch);
    // Pass 2: only the depths the bounds leave undecided need the exact surface around them.
    pass2::mark_needed(depth.data(), w, h, scratch);
    pass2::surface_at_needed(proj, w, h, scratch);
    pass2::remove_behind(depth, scratch)
}
