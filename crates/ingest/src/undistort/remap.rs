//! The bilinear resampling of [`UndistortMap`] (RGB, masks; see [`super`] for the rules): the
//! block path (taps staged into planes, branch-free weighted sums that the compiler vectorises)
//! and a checked per-tap path for small images and other channel counts.

use super::map::Bilinear;
use super::{UndistortError, UndistortMap, BLOCK, FRAC_BITS, HALF_SUM, ONE};

impl UndistortMap {
    /// Bilinear taps of output pixel `b`, the general (checked) form: the top-left source
    /// pixel, the offsets to the right and lower taps (0 where that tap's weight is 0) and the
    /// integer weights of the four taps (top-left, top-right, bottom-left, bottom-right; they
    /// sum to `ONE^2`).
    #[inline(always)]
    fn taps(&self, b: Bilinear) -> (usize, usize, usize, [u32; 4]) {
        let (qx, qy) = (u32::from(b.qx), u32::from(b.qy));
        let dx = usize::from(qx != 0);
        let dy = if qy != 0 { self.width } else { 0 };
        (b.off as usize, dx, dy, weights(qx, qy))
    }

    /// Resamples an interleaved 8-bit image with `channels` channels.
    pub fn remap_u8(&self, src: &[u8], channels: usize) -> Result<Vec<u8>, UndistortError> {
        let expected = self.width * self.height * channels;
        if src.len() != expected {
            return Err(UndistortError::BufferSize { got: src.len(), expected });
        }
        let fast = match channels {
            1 => self.remap_blocks::<1, false>(src, &[]),
            3 => self.remap_blocks::<3, false>(src, &[]),
            _ => None,
        };
        let mut out = match fast {
            Some((out, _)) => out,
            None => {
                let mut out = vec![0u8; expected];
                self.remap_general(src, channels, &mut out);
                out
            }
        };
        self.zero_outside(&mut out, channels);
        Ok(out)
    }

    /// [`UndistortMap::remap_u8`] of an RGB image (3 channels) and
    /// [`UndistortMap::remap_mask`] of its mask in one pass over the map (the same result as
    /// the two calls).
    pub fn remap_rgb_and_mask(
        &self,
        rgb: &[u8],
        mask: &[u8],
    ) -> Result<(Vec<u8>, Vec<u8>), UndistortError> {
        let n = self.width * self.height;
        if rgb.len() != 3 * n {
            return Err(UndistortError::BufferSize { got: rgb.len(), expected: 3 * n });
        }
        if mask.len() != n {
            return Err(UndistortError::BufferSize { got: mask.len(), expected: n });
        }
        let (mut out, mut m) = match self.remap_blocks::<3, true>(rgb, mask) {
            Some(r) => r,
            None => {
                let (mut out, mut m) = (vec![0u8; 3 * n], vec![0u8; n]);
                self.remap_general(rgb, 3, &mut out);
                self.remap_general(mask, 1, &mut m);
                threshold_mask(&mut m);
                (out, m)
            }
        };
        self.zero_outside(&mut out, 3);
        self.zero_outside(&mut m, 1);
        Ok((out, m))
    }

    /// [`UndistortMap::remap_u8`] for any channel count, every tap checked (images narrower
    /// or lower than 2 pixels, other channel counts).
    fn remap_general(&self, src: &[u8], channels: usize, out: &mut [u8]) {
        if channels == 0 {
            return;
        }
        for (px, &b) in out.chunks_exact_mut(channels).zip(&self.bil) {
            let (j, dx, dy, wt) = self.taps(b);
            let taps = [j, j + dx, j + dy, j + dy + dx];
            for (c, o) in px.iter_mut().enumerate() {
                let at = |t: usize| src.get(taps[t] * channels + c).copied().map_or(0, u32::from);
                let v = wt[0] * at(0) + wt[1] * at(1) + wt[2] * at(2) + wt[3] * at(3);
                *o = ((v + HALF_SUM) >> (2 * FRAC_BITS)) as u8;
            }
        }
    }

    /// The block path of [`UndistortMap::remap_u8`] for `C` channels (and, when `M`, of
    /// [`UndistortMap::remap_mask`] of `mask`, in the same pass): the resampled image (and
    /// mask), outside pixels not yet zeroed. Per [`BLOCK`] output pixels the taps of every
    /// pixel are copied into planes (scalar, one range check per pixel: the 8 source bytes
    /// from the top-left tap and the 8 from the bottom-left one hold both taps of the row; the
    /// mask's four taps go into the bytes of one word), the words of each tap are cut out of
    /// those planes, and the weighted sums run over the planes; those are branch-free loops
    /// that the compiler vectorises (eight pixels per AVX2 instruction through
    /// [`geloc_core::simd::dispatch`]). `None` for images narrower or lower than 2 pixels,
    /// whose taps are not all inside.
    fn remap_blocks<const C: usize, const M: bool>(
        &self,
        src: &[u8],
        mask: &[u8],
    ) -> Option<(Vec<u8>, Vec<u8>)> {
        let (w, h) = (self.width, self.height);
        let n = w * h;
        if w < 2 || h < 2 || !(C == 1 || C == 3) || src.len() != C * n {
            return None;
        }
        if M && mask.len() != n {
            return None;
        }
        let w32 = u32::try_from(w).ok()?;
        // `invalid_before[y]`: how many of the mask's rows above row `y` hold an invalid
        // (below 255) pixel. A block whose source rows are all valid resamples to 255
        // everywhere (all its taps are 255 and the weights sum to `ONE^2`): its mask taps are
        // neither gathered nor blended.
        let mut invalid_before: Vec<u32> = Vec::with_capacity(if M { h + 1 } else { 0 });
        if M {
            invalid_before.push(0);
            let mut n_bad = 0u32;
            for row in mask.chunks_exact(w) {
                n_bad += u32::from(!row.iter().fold(true, |ok, &m| ok & (m == 255)));
                invalid_before.push(n_bad);
            }
        }
        let all_valid = |(lo, hi): (u32, u32)| {
            let at = |y: usize| invalid_before.get(y).copied();
            matches!((at(lo as usize), at(hi as usize + 1)), (Some(a), Some(b)) if a == b)
        };
        geloc_core::simd::dispatch(
            #[inline(always)]
            || {
                let mut st = Stage::default();
                // Whole blocks, flattened at the end (no zeroing or copying of the output).
                let nblocks = n.div_ceil(BLOCK);
                let mut out: Vec<[u8; 3 * BLOCK]> = Vec::with_capacity(nblocks);
                let mut mask_out: Vec<[u8; BLOCK]> =
                    Vec::with_capacity(if M { nblocks } else { 0 });
                // The last block is padded with tap 0 (inside: the image is at least 2 x 2).
                let pad = Bilinear { off: 0, qx: 0, qy: 0 };
                for (bi, bils) in self.bil.chunks(BLOCK).enumerate() {
                    let mut block = [pad; BLOCK];
                    let block = match <&[Bilinear; BLOCK]>::try_from(bils) {
                        Ok(full) => full,
                        Err(_) => {
                            block.iter_mut().zip(bils).for_each(|(d, s)| *d = *s);
                            &block
                        }
                    };
                    let mask_taps = M && !self.block_rows.get(bi).copied().is_some_and(all_valid);
                    if mask_taps {
                        st.gather::<C, true>(block, src, mask, w32);
                    } else {
                        st.gather::<C, false>(block, src, mask, w32);
                    }
                    st.split::<C>();
                    st.blend_block::<C>(mask_taps);
                    if M && !mask_taps {
                        st.res[3] = [255; BLOCK];
                    }
                    let mut px = [0u8; 3 * BLOCK];
                    for (k, p) in px.chunks_exact_mut(C).enumerate().take(BLOCK) {
                        for (c, v) in p.iter_mut().enumerate() {
                            *v = st.res[c][k];
                        }
                    }
                    out.push(px);
                    if M {
                        let mut mb = [0u8; BLOCK];
                        for (o, &v) in mb.iter_mut().zip(&st.res[3]) {
                            *o = if v < 255 { 0 } else { 255 };
                        }
                        mask_out.push(mb);
                    }
                }
                // (C < 3: each block's image bytes are the first C * BLOCK of its array.)
                let mut out = if C == 3 {
                    out.into_flattened()
                } else {
                    out.iter().flat_map(|b| b.iter().take(C * BLOCK)).copied().collect()
                };
                out.truncate(C * n);
                let mut mask_out = mask_out.into_flattened();
                mask_out.truncate(if M { n } else { 0 });
                Some((out, mask_out))
            },
        )
    }

    /// Resamples an anonymisation mask: 255 where valid, 0 where any anonymised weight
    /// survives the rounding, and 0 outside the source image.
    pub fn remap_mask(&self, mask: &[u8]) -> Result<Vec<u8>, UndistortError> {
        let mut m = self.remap_u8(mask, 1)?;
        threshold_mask(&mut m);
        Ok(m)
    }
}

/// One block of the block path, planar (index `k` = pixel of the block): the 8 source bytes
/// from the top-left and from the bottom-left tap (`top`, `bot`, little-endian), the words of
/// the four taps cut from them (`tl, tr` top-left and top-right, `bl, br` bottom: channel `c`
/// in byte `c`), the mask's four taps as the bytes of one word (`mw`), the fractions `q` (x in
/// the low, y in the high 16 bits), the four weights and the results per channel (`res[3]`:
/// the mask).
struct Stage {
    top: [u64; BLOCK],
    bot: [u64; BLOCK],
    tl: [u32; BLOCK],
    tr: [u32; BLOCK],
    bl: [u32; BLOCK],
    br: [u32; BLOCK],
    mw: [u32; BLOCK],
    q: [u32; BLOCK],
    wt: [[u32; BLOCK]; 4],
    res: [[u8; BLOCK]; 4],
}

impl Default for Stage {
    fn default() -> Self {
        let (z, z64) = ([0u32; BLOCK], [0u64; BLOCK]);
        Stage {
            top: z64,
            bot: z64,
            tl: z,
            tr: z,
            bl: z,
            br: z,
            mw: z,
            q: z,
            wt: [z; 4],
            res: [[0u8; BLOCK]; 4],
        }
    }
}

/// The little-endian word of (at most) 8 bytes.
#[inline(always)]
fn word8(p: &[u8]) -> u64 {
    let mut b = [0u8; 8];
    b.iter_mut().zip(p).for_each(|(d, s)| *d = *s);
    u64::from_le_bytes(b)
}

/// The 8-byte words from `j` and from `j + row` of `src` where they run past its end (the
/// bytes there are; rare: taps at the end of the image).
#[cold]
fn near_end(src: &[u8], j: usize, row: usize) -> (u64, u64) {
    let at = |i: usize| word8(src.get(i..).unwrap_or_default());
    (at(j), at(j + row))
}

impl Stage {
    /// Copies the taps of the block's pixels `bils` into the planes from `src` (`C` channels,
    /// `w` pixels per row) and `mask` (when `M`). Every tap of a map of an image of at least
    /// 2 x 2 is inside; the 8-byte reads of a tap near the end of `src` take the bytes there
    /// are. (A mask tap that were not inside would keep the previous block's word, and its
    /// pixel is an outside one, zeroed afterwards.)
    #[inline(never)]
    fn gather<const C: usize, const M: bool>(
        &mut self,
        bils: &[Bilinear; BLOCK],
        src: &[u8],
        mask: &[u8],
        w: u32,
    ) {
        // (From u32s: the sums below cannot overflow, and the slices cut from `src` and `mask`
        // have the lengths `row + 8` and `w + 2` that the indexing in them needs.)
        let (wm, row) = (w as usize, C * w as usize);
        for (k, b) in bils.iter().enumerate() {
            self.q[k] = u32::from(b.qx) | (u32::from(b.qy) << 16);
            let off = b.off as usize;
            let j = C * off;
            (self.top[k], self.bot[k]) = match src.get(j..j + row + 8) {
                Some(p) => (word8(&p[..8]), word8(&p[row..row + 8])),
                None => near_end(src, j, row),
            };
            if M {
                if let Some(p) = mask.get(off..off + wm + 2) {
                    // Two 16-bit reads (the compiler does not merge the four byte reads).
                    let (t, b) = (&p[..2], &p[wm..]);
                    let (t, b) =
                        (u16::from_le_bytes([t[0], t[1]]), u16::from_le_bytes([b[0], b[1]]));
                    self.mw[k] = u32::from(t) | (u32::from(b) << 16);
                }
            }
        }
    }

    /// Cuts the words of the four taps out of the staged 8-byte reads (the right tap's
    /// channels start at byte `C`).
    #[inline(always)]
    fn split<const C: usize>(&mut self) {
        let s = 8 * C as u32;
        for k in 0..BLOCK {
            (self.tl[k], self.tr[k]) = (self.top[k] as u32, (self.top[k] >> s) as u32);
            (self.bl[k], self.br[k]) = (self.bot[k] as u32, (self.bot[k] >> s) as u32);
        }
    }

    /// The weighted sums of the staged block, `C` channels (and the mask): branch-free loops
    /// over the planes, which the compiler vectorises.
    #[inline(always)]
    fn blend_block<const C: usize>(&mut self, mask: bool) {
        let q = &self.q;
        let [w0, w1, w2, w3] = &mut self.wt;
        for k in 0..BLOCK {
            [w0[k], w1[k], w2[k], w3[k]] = weights(q[k] & 0xffff, q[k] >> 16);
        }
        let words = [&self.tl, &self.tr, &self.bl, &self.br];
        for c in 0..C {
            let l = 8 * c as u32;
            blend(words, [l; 4], &self.wt, &mut self.res[c]);
        }
        if mask {
            // Masks are valid almost everywhere: a block whose every pixel has four valid
            // (255) taps blends to 255 everywhere (the weights sum to `ONE^2`).
            if self.mw.iter().all(|&m| m == u32::MAX) {
                self.res[3] = [255; BLOCK];
            } else {
                blend([&self.mw; 4], [0, 8, 16, 24], &self.wt, &mut self.res[3]);
            }
        }
    }
}

/// The weighted sums of one plane of a block: tap `i` (top-left, top-right, bottom-left,
/// bottom-right) of pixel `k` is byte `shifts[i] / 8` of `words[i][k]`, its weight
/// `wt[i][k]`.
#[inline(always)]
fn blend(
    words: [&[u32; BLOCK]; 4],
    shifts: [u32; 4],
    wt: &[[u32; BLOCK]; 4],
    out: &mut [u8; BLOCK],
) {
    let [t0, t1, t2, t3] = words;
    let [s0, s1, s2, s3] = shifts;
    let [w0, w1, w2, w3] = wt;
    for k in 0..BLOCK {
        let v = w0[k] * ((t0[k] >> s0) & 255)
            + w1[k] * ((t1[k] >> s1) & 255)
            + w2[k] * ((t2[k] >> s2) & 255)
            + w3[k] * ((t3[k] >> s3) & 255);
        // At most 255 * ONE^2 + HALF_SUM < 2^31; the result is at most 255.
        out[k] = ((v + HALF_SUM) >> (2 * FRAC_BITS)) as u8;
    }
}

/// A resampled mask to 255 (valid) where it is 255 and 0 elsewhere.
fn threshold_mask(m: &mut [u8]) {
    for v in m {
        *v = if *v < 255 { 0 } else { 255 };
    }
}

/// The integer bilinear weights of fractions `qx, qy` (1/2048 px): top-left, top-right,
/// bottom-left, bottom-right, summing to `ONE^2`.
#[inline(always)]
fn weights(qx: u32, qy: u32) -> [u32; 4] {
    [(ONE - qx) * (ONE - qy), qx * (ONE - qy), (ONE - qx) * qy, qx * qy]
}
