//! The stride-8 grid: which pixel of a delivered image each 3D point belongs to.
//!
//! For an image of `width x height` pixels (both multiples of [`STRIDE`] for every bucket),
//! the grid has `height / 8` rows and `width / 8` columns. Grid point (r, c) is the integer
//! pixel `(u, v) = (8 c + 4, 8 r + 4)` (pixel-centre convention), so the depth used for the
//! point is read at exactly that pixel, without interpolation, and the point projects back to
//! exactly that pixel with the delivered K. Crops between buckets move by multiples of 8, so
//! grid points of a cropped image are a subset of the original's.

/// Grid stride in pixels.
pub const STRIDE: usize = 8;
/// Offset of the grid pixel inside its 8x8 cell.
pub const OFFSET: usize = 4;

/// Grid dimensions (rows, cols) of an image; pixels beyond the last full cell are not sampled.
pub fn grid_shape(width: usize, height: usize) -> (usize, usize) {
    (height / STRIDE, width / STRIDE)
}

/// The pixel (u, v) of grid point (r, c).
pub fn grid_pixel(r: usize, c: usize) -> (usize, usize) {
    (STRIDE * c + OFFSET, STRIDE * r + OFFSET)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_of_512x384() {
        assert_eq!(grid_shape(512, 384), (48, 64));
        assert_eq!(grid_pixel(0, 0), (4, 4));
        assert_eq!(grid_pixel(47, 63), (508, 380));
    }
}
