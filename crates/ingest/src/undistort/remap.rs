//! The bilinear resampling of [`UndistortMap`] (RGB, masks; see [`super`] for the rules): the
//! block path (taps staged into planes, branch-free weighted sums that the compiler vectorises)
//! and a checked per-tap path for small images and other channel counts.

use super::map::Bilinear;
use super::{UndistortError, UndistortMap, FRAC_BITS, HALF_SUM, ONE};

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
        let mut out = vec![0u8; expected];
        let fast = match channels {
            1 => self.remap_blocks::<1, false>(src, &mut out, &[], &mut []),
            3 => self.remap_blocks::<3, false>(src, &mut out, &[], &mut []),
            _ => false,
        };
        if !fast {
            self.remap_general(src, channels, &mut out);
        }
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
        let (mut out, mut m) = (vec![0u8; 3 * n], vec![0u8; n]);
        if !self.remap_blocks::<3, true>(rgb, &mut out, mask, &mut m) {
            self.remap_general(rgb, 3, &mut out);
            self.remap_general(mask, 1, &mut m);
            threshold_mask(&mut m);
        }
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
    /// [`UndistortMap::remap_mask`] of `mask` into `mask_out` in the same pass; outside pixels
    /// are left to the caller):
    /// per [`BLOCK`] output pixels, the four taps of every channel are copied into planes
    /// (scalar: the taps are two pairs of adjacent source pixels, all inside the image), and
    /// the weighted sums run over the planes, a branch-free loop that the compiler vectorises
    /// (eight pixels per AVX2 instruction through [`geloc_core::simd::dispatch`]). `false`
    /// (nothing written) for images narrower or lower than 2 pixels, whose taps are not all
    /// inside.
    fn remap_blocks<const C: usize, const M: bool>(
        &self,
        src: &[u8],
        out: &mut [u8],
        mask: &[u8],
        mask_out: &mut [u8],
    ) -> bool {
        let (w, h) = (self.width, self.height);
        let n = w * h;
        let row = C * w;
        if w < 2 || h < 2 || !(C == 1 || C == 3) || src.len() != C * n || out.len() != C * n {
            return false;
        }
        if M && (mask.len() != n || mask_out.len() != n) {
            return false;
        }
        // With the image at least 2 x 2, every stored tap satisfies `off + w + 1 < n`, so
        // these clamps never change an offset; they only let each copy need no other check.
        let (Some(lim), Some(mlim)) = ((C * n).checked_sub(row + 2 * C), n.checked_sub(w + 2))
        else {
            return false;
        };
        // The sources of the top and the bottom taps, cut so that an offset `<= lim` (`mlim`)
        // has its 2 C (2) bytes in both.
        let (Some(top), Some(bot)) = (src.get(..lim + 2 * C), src.get(row..row + lim + 2 * C))
        else {
            return false;
        };
        let (mtop, mbot) = if M {
            match (mask.get(..mlim + 2), mask.get(w..w + mlim + 2)) {
                (Some(t), Some(b)) => (t, b),
                _ => return false,
            }
        } else {
            (&[][..], &[][..])
        };
        geloc_core::simd::dispatch(
            #[inline(always)]
            || {
                let mut st = Stage::default();
                let out_blocks = out.chunks_mut(BLOCK * C);
                let mut mask_blocks = mask_out.chunks_mut(BLOCK);
                for (bils, o) in self.bil.chunks(BLOCK).zip(out_blocks) {
                    for (k, b) in (0..BLOCK).zip(bils) {
                        st.q[k] = u32::from(b.qx) | (u32::from(b.qy) << 16);
                        let j = (C * b.off as usize).min(lim);
                        let (t, d) = (top.get(j..j + 2 * C), bot.get(j..j + 2 * C));
                        if let (Some(t), Some(d)) = (t, d) {
                            [st.tl[k], st.tr[k]] = tap_words(t);
                            [st.bl[k], st.br[k]] = tap_words(d);
                        }
                        if M {
                            let j = (b.off as usize).min(mlim);
                            let (t, d) = (mtop.get(j..j + 2), mbot.get(j..j + 2));
                            if let (Some(&[t0, t1]), Some(&[d0, d1])) = (t, d) {
                                st.mw[k] = u32::from_le_bytes([t0, t1, d0, d1]);
                            }
                        }
                    }
                    st.blend_block::<C>(M);
                    for (k, px) in (0..BLOCK).zip(o.chunks_exact_mut(C)) {
                        for (c, v) in px.iter_mut().enumerate() {
                            *v = st.res[c][k];
                        }
                    }
                    if let Some(mo) = mask_blocks.next().filter(|_| M) {
                        for (o, &v) in mo.iter_mut().zip(&st.res[3]) {
                            *o = if v < 255 { 0 } else { 255 };
                        }
                    }
                }
            },
        );
        true
    }

    /// Resamples an anonymisation mask: 255 where valid, 0 where any anonymised weight
    /// survives the rounding, and 0 outside the source image.
    pub fn remap_mask(&self, mask: &[u8]) -> Result<Vec<u8>, UndistortError> {
        let mut m = self.remap_u8(mask, 1)?;
        threshold_mask(&mut m);
        Ok(m)
    }
}

/// Output pixels per block of [`UndistortMap::remap_u8`]'s block path.
const BLOCK: usize = 64;

/// One block of the block path, planar (index `k` = pixel of the block): the source words
/// of the four taps ([`tap_words`]: `tl, tr` top-left and top-right, `bl, br` bottom), the
/// mask's four taps as the bytes of one word (`mw`), the fractions `q` (x in the low, y in
/// the high 16 bits) and the results per channel
/// (`res[3]`: the mask).
struct Stage {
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
        let z = [0u32; BLOCK];
        Stage { tl: z, tr: z, bl: z, br: z, mw: z, q: z, wt: [z; 4], res: [[0u8; BLOCK]; 4] }
    }
}

impl Stage {
    /// The weighted sums of the staged block, `C` channels (and the mask): branch-free loops
    /// over the planes, which the compiler vectorises.
    #[inline(always)]
    fn blend_block<const C: usize>(&mut self, mask: bool) {
        let q = &self.q;
        let [w0, w1, w2, w3] = &mut self.wt;
        for k in 0..BLOCK {
            [w0[k], w1[k], w2[k], w3[k]] = weights(q[k] & 0xffff, q[k] >> 16);
        }
        let rb = 8 * right_byte(C);
        for c in 0..C {
            let words = [&self.tl, &self.tr, &self.bl, &self.br];
            let l = 8 * c as u32;
            blend(words, [l, l + rb, l, l + rb], &self.wt, &mut self.res[c]);
        }
        if mask {
            let words = [&self.mw; 4];
            blend(words, [0, 8, 16, 24], &self.wt, &mut self.res[3]);
        }
    }
}

/// The source words of a pair of adjacent taps (`p`: their `2 C` bytes, C = 1 or 3): channel
/// `c` of the left tap is byte `c` of the first word, of the right tap byte
/// [`right_byte`]`(C) + c` of the second (for C = 3 the words are bytes 0..4 and 2..6, two
/// loads).
#[inline(always)]
fn tap_words(p: &[u8]) -> [u32; 2] {
    if p.len() == 6 {
        if let (Some(a), Some(b)) = (p.first_chunk::<4>(), p.last_chunk::<4>()) {
            return [u32::from_le_bytes(*a), u32::from_le_bytes(*b)];
        }
    }
    match *p {
        [a, b] => [u32::from(a), u32::from(b)],
        _ => [0, 0],
    }
}

/// Byte of channel 0 of the right tap in its [`tap_words`] word.
#[inline(always)]
const fn right_byte(channels: usize) -> u32 {
    if channels == 3 {
        1
    } else {
        0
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
