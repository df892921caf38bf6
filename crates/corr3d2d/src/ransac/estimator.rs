//! Estimators: pose hypotheses from a minimal (or small) sample of correspondences.
//!
//! * [`EpnpEstimator`]: EPnP on the sample (paper mode, sample size 6 by default).
//! * [`P3pEstimator`]: Lambda Twist P3P on 3 points, up to 4 hypotheses (robust mode).
//! * [`PlanarSafeEstimator`]: the planar-safe solver on >= 4 points (robust mode with a larger
//!   sample size).

use geloc_core::Intrinsics;
use nalgebra::Vector3;

use crate::pnp::bearing;
use crate::pnp::epnp::epnp;
use crate::pnp::p3p::p3p_into;
use crate::pnp::planar_safe::planar_safe_pnp;
use crate::pose::Pose;

/// Produces pose hypotheses from a sample of correspondence indices.
pub trait Estimator {
    /// Number of correspondences per sample.
    fn sample_size(&self) -> usize;
    /// Hypotheses from `sample` (appended to `out`, which is cleared first).
    fn estimate(&mut self, sample: &[usize], out: &mut Vec<Pose>);
}

/// Shared view of the correspondences.
#[derive(Debug, Clone, Copy)]
pub struct Data<'a> {
    /// Intrinsics of camera 2.
    pub k: &'a Intrinsics,
    /// Camera-1 points.
    pub points: &'a [[f64; 3]],
    /// Camera-2 pixels.
    pub pixels: &'a [[f64; 2]],
}

/// EPnP on `k >= 4` points.
#[derive(Debug)]
pub struct EpnpEstimator<'a> {
    data: Data<'a>,
    k: usize,
    pts: Vec<[f64; 3]>,
    pxs: Vec<[f64; 2]>,
}

impl<'a> EpnpEstimator<'a> {
    /// EPnP on samples of `k` points.
    pub fn new(data: Data<'a>, k: usize) -> Self {
        Self { data, k, pts: Vec::with_capacity(k), pxs: Vec::with_capacity(k) }
    }
}

fn gather(data: &Data<'_>, sample: &[usize], pts: &mut Vec<[f64; 3]>, pxs: &mut Vec<[f64; 2]>) {
    pts.clear();
    pxs.clear();
    for &i in sample {
        if let (Some(p), Some(x)) = (data.points.get(i), data.pixels.get(i)) {
            pts.push(*p);
            pxs.push(*x);
        }
    }
}

impl Estimator for EpnpEstimator<'_> {
    fn sample_size(&self) -> usize {
        self.k
    }
    fn estimate(&mut self, sample: &[usize], out: &mut Vec<Pose>) {
        out.clear();
        gather(&self.data, sample, &mut self.pts, &mut self.pxs);
        if let Some(p) = epnp(self.data.k, &self.pts, &self.pxs) {
            out.push(p);
        }
    }
}

/// Lambda Twist P3P.
#[derive(Debug)]
pub struct P3pEstimator<'a> {
    data: Data<'a>,
}

impl<'a> P3pEstimator<'a> {
    /// P3P on the given correspondences.
    pub fn new(data: Data<'a>) -> Self {
        Self { data }
    }
}

impl Estimator for P3pEstimator<'_> {
    fn sample_size(&self) -> usize {
        3
    }
    fn estimate(&mut self, sample: &[usize], out: &mut Vec<Pose>) {
        out.clear();
        let &[a, b, c] = sample else { return };
        let (d, k) = (&self.data, self.data.k);
        let (Some(pa), Some(pb), Some(pc)) = (d.points.get(a), d.points.get(b), d.points.get(c))
        else {
            return;
        };
        let (Some(xa), Some(xb), Some(xc)) = (d.pixels.get(a), d.pixels.get(b), d.pixels.get(c))
        else {
            return;
        };
        let bs = [bearing(k, xa), bearing(k, xb), bearing(k, xc)];
        let xs = [Vector3::from(*pa), Vector3::from(*pb), Vector3::from(*pc)];
        p3p_into(&bs, &xs, out);
    }
}

/// The planar-safe solver on `k >= 4` points.
#[derive(Debug)]
pub struct PlanarSafeEstimator<'a> {
    data: Data<'a>,
    k: usize,
    pts: Vec<[f64; 3]>,
    pxs: Vec<[f64; 2]>,
}

impl<'a> PlanarSafeEstimator<'a> {
    /// Planar-safe PnP on samples of `k` points.
    pub fn new(data: Data<'a>, k: usize) -> Self {
        Self { data, k, pts: Vec::with_capacity(k), pxs: Vec::with_capacity(k) }
    }
}

impl Estimator for PlanarSafeEstimator<'_> {
    fn sample_size(&self) -> usize {
        self.k
    }
    fn estimate(&mut self, sample: &[usize], out: &mut Vec<Pose>) {
        out.clear();
        gather(&self.data, sample, &mut self.pts, &mut self.pxs);
        if let Some(p) = planar_safe_pnp(self.data.k, &self.pts, &self.pxs) {
            out.push(p);
        }
    }
}
