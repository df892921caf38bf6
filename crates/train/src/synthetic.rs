//! Synthetic [`ViewSource`] / [`PairSource`] over `geloc-synth` scenes (exact ground truth),
//! for tests, benchmarks and demos.

use geloc_synth::Scene;

use crate::source::{PairEntry, PairSource, SourceView, ViewSource};
use crate::TrainError;

/// One synthetic scene registered under `dataset/scene`.
#[derive(Debug)]
pub struct SynthScene {
    /// Dataset name.
    pub dataset: String,
    /// Scene name.
    pub scene: String,
    /// The scene (frames render on demand).
    pub data: Scene,
    /// Whether views carry depth (false imitates RealEstate10K).
    pub has_depth: bool,
    /// Metric flag reported for the views.
    pub metric: bool,
}

/// Views of synthetic scenes, keyed `dataset/scene/NNNNNN` (frame index, 6 digits).
#[derive(Debug, Default)]
pub struct SynthSource {
    /// The scenes.
    pub scenes: Vec<SynthScene>,
}

/// The key of frame `i` of a scene.
pub fn synth_key(dataset: &str, scene: &str, i: usize) -> String {
    format!("{dataset}/{scene}/{i:06}")
}

impl SynthSource {
    /// The scene and frame index of a key.
    pub fn locate(&self, key: &str) -> Option<(&SynthScene, usize)> {
        let (d, s, f) = crate::source::split_key(key).ok()?;
        let sc = self.scenes.iter().find(|x| x.dataset == d && x.scene == s)?;
        let i: usize = f.parse().ok()?;
        (i < sc.data.len()).then_some((sc, i))
    }

    /// Pairs (i, i + step) within every scene, each serving `short_sides`.
    pub fn chain_pairs(&self, step: usize, short_sides: &[usize]) -> SynthPairs {
        let mut pairs = Vec::new();
        for sc in &self.scenes {
            for i in 0..sc.data.len().saturating_sub(step) {
                pairs.push(PairEntry {
                    a: synth_key(&sc.dataset, &sc.scene, i),
                    b: synth_key(&sc.dataset, &sc.scene, i + step),
                    short_sides: short_sides.to_vec(),
                });
            }
        }
        SynthPairs(pairs)
    }
}

impl ViewSource for SynthSource {
    fn view(&self, key: &str) -> Result<SourceView, TrainError> {
        let (sc, i) = self
            .locate(key)
            .ok_or_else(|| TrainError::Source { key: key.into(), detail: "no such view".into() })?;
        let f = sc
            .data
            .render_frame(i)
            .map_err(|e| TrainError::Source { key: key.into(), detail: e.to_string() })?;
        let m = f.world_from_cam.matrix4();
        let mut rows = [0f64; 16];
        for (j, r) in rows.iter_mut().enumerate() {
            *r = m[(j / 4, j % 4)];
        }
        Ok(SourceView {
            rgb: f.rgb,
            width: f.width,
            height: f.height,
            depth: sc.has_depth.then_some(f.depth),
            k: f.intrinsics,
            world_from_cam: f.world_from_cam,
            world_from_cam_rows: rows,
            metric: sc.metric,
        })
    }
}

/// A fixed list of pairs.
#[derive(Debug, Clone, Default)]
pub struct SynthPairs(pub Vec<PairEntry>);

impl PairSource for SynthPairs {
    fn pairs(&self) -> Result<Vec<PairEntry>, TrainError> {
        Ok(self.0.clone())
    }
}
