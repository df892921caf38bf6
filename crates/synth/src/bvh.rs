//! A bounding-volume hierarchy (axis-aligned boxes) over scene primitives.
//!
//! Only a culling structure: [`Bvh::nearest`] returns exactly what a brute-force loop over all
//! primitives returns, the hit with the smallest `t` and, on an exact tie, the smallest object
//! index. Built by median split along the longest axis of the centroid bounds; sorting breaks
//! ties by index, so the tree (and every traversal) is deterministic.

use nalgebra::{Point3, Vector3};

use crate::primitives::{Hit, Ray, Shape};

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: Point3<f64>,
    /// Maximum corner.
    pub max: Point3<f64>,
}

impl Aabb {
    /// Bounds of a primitive (slightly padded).
    pub fn of(shape: &Shape) -> Self {
        let (c, e) = match *shape {
            Shape::Quad { origin, u_axis, v_axis, half_u, half_v } => {
                (origin, u_axis.abs() * half_u + v_axis.abs() * half_v)
            }
            Shape::Cuboid { center, rotation, half } => (center, rotation.abs() * half),
            Shape::Sphere { center, radius } => (center, Vector3::repeat(radius)),
        };
        let pad = e.map(|x| x * 1e-9 + 1e-9);
        Aabb { min: c - e - pad, max: c + e + pad }
    }

    fn union(&self, o: &Aabb) -> Aabb {
        Aabb { min: self.min.inf(&o.min), max: self.max.sup(&o.max) }
    }

    fn centroid(&self) -> Point3<f64> {
        nalgebra::center(&self.min, &self.max)
    }

    /// Entry parameter of the ray into the box if it overlaps (t_min, t_max).
    fn enter(&self, o: &Point3<f64>, inv: &Vector3<f64>, t_min: f64, t_max: f64) -> Option<f64> {
        let (mut lo, mut hi) = (t_min, t_max);
        for k in 0..3 {
            let t1 = (self.min[k] - o[k]) * inv[k];
            let t2 = (self.max[k] - o[k]) * inv[k];
            let (a, b) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
            // NaN (0 * inf on a slab boundary) leaves the interval unchanged.
            if a > lo {
                lo = a;
            }
            if b < hi {
                hi = b;
            }
            if lo > hi {
                return None;
            }
        }
        Some(lo)
    }
}

#[derive(Debug, Clone)]
enum Node {
    Leaf { bounds: Aabb, start: usize, end: usize },
    Inner { bounds: Aabb, left: usize, right: usize },
}

impl Node {
    fn bounds(&self) -> &Aabb {
        match self {
            Node::Leaf { bounds, .. } | Node::Inner { bounds, .. } => bounds,
        }
    }
}

/// The hierarchy over a slice of shapes (indices refer to that slice).
#[derive(Debug, Clone)]
pub struct Bvh {
    nodes: Vec<Node>,
    order: Vec<usize>,
}

const LEAF_SIZE: usize = 2;

impl Bvh {
    /// Build over `shapes`.
    pub fn build(shapes: &[Shape]) -> Self {
        let boxes: Vec<Aabb> = shapes.iter().map(Aabb::of).collect();
        let mut bvh = Bvh { nodes: Vec::new(), order: (0..shapes.len()).collect() };
        if !shapes.is_empty() {
            bvh.split(&boxes, 0, shapes.len());
        }
        bvh
    }

    fn split(&mut self, boxes: &[Aabb], start: usize, end: usize) -> usize {
        let idx = &mut self.order[start..end];
        let bounds = idx.iter().skip(1).fold(boxes[idx[0]], |b, &i| b.union(&boxes[i]));
        let id = self.nodes.len();
        if end - start <= LEAF_SIZE {
            self.nodes.push(Node::Leaf { bounds, start, end });
            return id;
        }
        let (cmin, cmax) = idx.iter().fold(
            (
                Point3::from(Vector3::repeat(f64::INFINITY)),
                Point3::from(Vector3::repeat(f64::NEG_INFINITY)),
            ),
            |(lo, hi), &i| {
                let c = boxes[i].centroid();
                (lo.inf(&c), hi.sup(&c))
            },
        );
        let ext = cmax - cmin;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        idx.sort_by(|&a, &b| {
            boxes[a].centroid()[axis].total_cmp(&boxes[b].centroid()[axis]).then(a.cmp(&b))
        });
        self.nodes.push(Node::Leaf { bounds, start, end }); // placeholder, replaced below
        let mid = start + (end - start) / 2;
        let left = self.split(boxes, start, mid);
        let right = self.split(boxes, mid, end);
        self.nodes[id] = Node::Inner { bounds, left, right };
        id
    }

    /// Nearest hit with `t > t_min` over `shapes` (the slice the tree was built on):
    /// smallest `t`, ties to the smallest index.
    pub fn nearest(&self, shapes: &[Shape], ray: &Ray, t_min: f64) -> Option<(Hit, usize)> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = ray.dir.map(|d| 1.0 / d);
        let mut best: Option<(Hit, usize)> = None;
        let mut stack: Vec<usize> = Vec::with_capacity(32);
        stack.push(0);
        while let Some(n) = stack.pop() {
            let t_max = best.as_ref().map_or(f64::INFINITY, |(h, _)| h.t);
            match &self.nodes[n] {
                Node::Leaf { bounds, start, end } => {
                    if bounds.enter(&ray.origin, &inv, t_min, t_max).is_none() {
                        continue;
                    }
                    for &k in &self.order[*start..*end] {
                        if let Some(h) = shapes[k].intersect(ray, t_min) {
                            let better = best
                                .as_ref()
                                .is_none_or(|(b, bk)| h.t < b.t || (h.t == b.t && k < *bk));
                            if better {
                                best = Some((h, k));
                            }
                        }
                    }
                }
                Node::Inner { bounds, left, right } => {
                    if bounds.enter(&ray.origin, &inv, t_min, t_max).is_none() {
                        continue;
                    }
                    let tl = self.nodes[*left].bounds().enter(&ray.origin, &inv, t_min, t_max);
                    let tr = self.nodes[*right].bounds().enter(&ray.origin, &inv, t_min, t_max);
                    // Push the farther child first so the nearer one is visited first.
                    match (tl, tr) {
                        (Some(a), Some(b)) if a <= b => stack.extend([*right, *left]),
                        (Some(_), Some(_)) => stack.extend([*left, *right]),
                        (Some(_), None) => stack.push(*left),
                        (None, Some(_)) => stack.push(*right),
                        (None, None) => {}
                    }
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Matrix3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn brute(shapes: &[Shape], ray: &Ray) -> Option<(Hit, usize)> {
        let mut best: Option<(Hit, usize)> = None;
        for (k, s) in shapes.iter().enumerate() {
            if let Some(h) = s.intersect(ray, 1e-6) {
                if best.as_ref().is_none_or(|(b, _)| h.t < b.t) {
                    best = Some((h, k));
                }
            }
        }
        best
    }

    #[test]
    fn matches_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let p = |rng: &mut ChaCha8Rng, s: f64| {
            Point3::new(rng.gen_range(-s..s), rng.gen_range(-s..s), rng.gen_range(-s..s))
        };
        let mut shapes =
            vec![Shape::quad(Point3::origin(), Vector3::x() * 30.0, Vector3::y() * 30.0)];
        for i in 0..60 {
            let c = p(&mut rng, 10.0);
            shapes.push(match i % 3 {
                0 => Shape::Sphere { center: c, radius: rng.gen_range(0.2..2.0) },
                1 => Shape::yawed_box(c, Vector3::new(0.5, 1.0, 0.3), rng.gen_range(0.0..3.0)),
                _ => Shape::Cuboid {
                    center: c,
                    rotation: Matrix3::identity(),
                    half: Vector3::repeat(0.7),
                },
            });
        }
        let bvh = Bvh::build(&shapes);
        let mut hits = 0;
        for _ in 0..5000 {
            let ray = Ray { origin: p(&mut rng, 15.0), dir: p(&mut rng, 1.0).coords };
            let (a, b) = (bvh.nearest(&shapes, &ray, 1e-6), brute(&shapes, &ray));
            assert_eq!(a, b);
            hits += usize::from(a.is_some());
        }
        assert!(hits > 1000, "only {hits} rays hit");
    }
}
