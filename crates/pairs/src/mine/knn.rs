//! k-nearest-neighbour queries over camera embeddings with a static kd-tree.
//!
//! Build O(n log² n), query O(log n + k log k) on average; results are sorted by
//! (distance, index), so they are deterministic whatever the tree shape.

/// Dimension of the camera embedding: centre (3) and viewing direction (3).
pub const DIM: usize = 6;

/// A static kd-tree over points of [`DIM`] dimensions.
#[derive(Debug, Clone)]
pub struct KdTree {
    points: Vec<[f64; DIM]>,
    /// Implicit tree: `order[lo..hi]` is a subtree, its median `order[(lo + hi) / 2]` the
    /// node, split on `axis[(lo + hi) / 2]`.
    order: Vec<usize>,
    axis: Vec<u8>,
}

impl KdTree {
    /// Build over `points` (indices are positions in the slice).
    pub fn new(points: Vec<[f64; DIM]>) -> Self {
        let n = points.len();
        let mut t = Self { points, order: (0..n).collect(), axis: vec![0; n] };
        t.build(0, n);
        t
    }

    fn build(&mut self, lo: usize, hi: usize) {
        if hi - lo <= 1 {
            return;
        }
        // Axis of largest spread.
        let mut best = (0usize, -1.0f64);
        for a in 0..DIM {
            let (mut mn, mut mx) = (f64::INFINITY, f64::NEG_INFINITY);
            for &i in &self.order[lo..hi] {
                mn = mn.min(self.points[i][a]);
                mx = mx.max(self.points[i][a]);
            }
            if mx - mn > best.1 {
                best = (a, mx - mn);
            }
        }
        let a = best.0;
        let mid = (lo + hi) / 2;
        let pts = &self.points;
        self.order[lo..hi].select_nth_unstable_by(mid - lo, |&x, &y| {
            pts[x][a].total_cmp(&pts[y][a]).then(x.cmp(&y))
        });
        self.axis[mid] = a as u8;
        self.build(lo, mid);
        self.build(mid + 1, hi);
    }

    /// The `k` nearest points to `q` (excluding index `skip`), sorted by (distance, index).
    pub fn nearest(&self, q: &[f64; DIM], k: usize, skip: usize) -> Vec<(f64, usize)> {
        let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
        if k > 0 {
            self.search(0, self.order.len(), q, k, skip, &mut best);
        }
        best
    }

    fn search(
        &self,
        lo: usize,
        hi: usize,
        q: &[f64; DIM],
        k: usize,
        skip: usize,
        best: &mut Vec<(f64, usize)>,
    ) {
        if lo >= hi {
            return;
        }
        let mid = (lo + hi) / 2;
        let i = self.order[mid];
        if i != skip {
            let d = dist2(&self.points[i], q);
            let worse = |b: &Vec<(f64, usize)>| {
                b.len() == k && b.last().is_some_and(|&(bd, bi)| (bd, bi) < (d, i))
            };
            if !worse(best) {
                let pos = best.partition_point(|&(bd, bi)| (bd, bi) < (d, i));
                best.insert(pos, (d, i));
                best.truncate(k);
            }
        }
        if hi - lo == 1 {
            return;
        }
        let a = usize::from(self.axis[mid]);
        let diff = q[a] - self.points[i][a];
        let (near, far) =
            if diff < 0.0 { ((lo, mid), (mid + 1, hi)) } else { ((mid + 1, hi), (lo, mid)) };
        self.search(near.0, near.1, q, k, skip, best);
        let bound = best.last().map_or(f64::INFINITY, |b| b.0);
        if best.len() < k || diff * diff <= bound {
            self.search(far.0, far.1, q, k, skip, best);
        }
    }
}

fn dist2(a: &[f64; DIM], b: &[f64; DIM]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force() {
        // Deterministic pseudo-random points (LCG), with duplicates.
        let mut s = 12345u64;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 33) % 1000) as f64 / 100.0
        };
        let mut pts: Vec<[f64; DIM]> = (0..400).map(|_| std::array::from_fn(|_| next())).collect();
        pts[10] = pts[20];
        let t = KdTree::new(pts.clone());
        for qi in [0usize, 10, 20, 199, 399] {
            for k in [1usize, 5, 17, 500] {
                let got = t.nearest(&pts[qi], k, qi);
                let mut all: Vec<(f64, usize)> = (0..pts.len())
                    .filter(|&j| j != qi)
                    .map(|j| (dist2(&pts[j], &pts[qi]), j))
                    .collect();
                all.sort_by(|a, b| a.partial_cmp(b).unwrap());
                all.truncate(k);
                assert_eq!(got, all, "q={qi} k={k}");
            }
        }
    }
}
