//! What the builder reads: views by key ([`ViewSource`]) and the pairs that use them
//! ([`PairSource`]). The view store and the pair tables implement these; tests use
//! [`crate::synthetic`].

use std::collections::BTreeMap;

use geloc_core::{DepthMap, Intrinsics, WorldFromCam};

use crate::TrainError;

/// One view as the view store holds it (one convention: OpenCV axes, pixel-centre K, z-depth).
#[derive(Debug, Clone)]
pub struct SourceView {
    /// Decoded RGB, `height x width x 3`, row-major u8.
    pub rgb: Vec<u8>,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// z-depth at the same resolution (`None` for datasets without depth, e.g. RealEstate10K).
    pub depth: Option<DepthMap>,
    /// Intrinsics of `rgb` (and `depth`).
    pub k: Intrinsics,
    /// Camera-to-world pose.
    pub world_from_cam: WorldFromCam,
    /// The same pose as the source stores it: 4x4 row-major (written to the shard verbatim).
    pub world_from_cam_rows: [f64; 16],
    /// Whether depth and translation are metric.
    pub metric: bool,
}

/// Random access to views by key `dataset/scene/frame`.
pub trait ViewSource: Sync {
    /// The view with this key.
    fn view(&self, key: &str) -> Result<SourceView, TrainError>;
}

/// One pair: two view keys and the short sides of the buckets the pair serves.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PairEntry {
    /// Key of view a.
    pub a: String,
    /// Key of view b.
    pub b: String,
    /// Bucket short sides (384, 336, 288, 256, 160) the pair serves.
    pub short_sides: Vec<usize>,
}

/// The pairs of one scene: both views of every pair are views of `scene`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScenePairs {
    /// Scene key `dataset/scene`.
    pub scene: String,
    /// The scene's pairs (any order).
    pub pairs: Vec<PairEntry>,
}

/// Scenes one at a time, in bytewise order of their key, each scene once.
pub type SceneIter<'a> = Box<dyn Iterator<Item = Result<ScenePairs, TrainError>> + 'a>;

/// The pairs a build must serve.
pub trait PairSource {
    /// Every pair (any order).
    fn pairs(&self) -> Result<Vec<PairEntry>, TrainError>;

    /// The pairs scene by scene (what the builder reads). The default groups
    /// [`PairSource::pairs`] in memory ([`group_by_scene`]); sources over large inputs
    /// stream, holding one scene at a time ([`crate::pair_table::TablePairs`]).
    fn scenes(&self) -> Result<SceneIter<'_>, TrainError> {
        group_by_scene(self.pairs()?)
    }
}

/// Group pairs by the scene of their first view, scenes in key order.
pub fn group_by_scene(pairs: Vec<PairEntry>) -> Result<SceneIter<'static>, TrainError> {
    let mut scenes: BTreeMap<String, Vec<PairEntry>> = BTreeMap::new();
    for p in pairs {
        let s = scene_of(&p.a)?.to_owned();
        scenes.entry(s).or_default().push(p);
    }
    Ok(Box::new(scenes.into_iter().map(|(scene, pairs)| Ok(ScenePairs { scene, pairs }))))
}

/// A view key split into (dataset, scene, frame): dataset before the first `/`, frame after
/// the last, scene in between (it may contain `/`).
pub fn split_key(key: &str) -> Result<(&str, &str, &str), TrainError> {
    let bad = |d: &str| TrainError::BadKey { key: key.to_owned(), detail: d.to_owned() };
    let (dataset, rest) = key.split_once('/').ok_or_else(|| bad("no '/'"))?;
    let (scene, frame) = rest.rsplit_once('/').ok_or_else(|| bad("needs dataset/scene/frame"))?;
    if dataset.is_empty() || scene.is_empty() || frame.is_empty() {
        return Err(bad("empty dataset, scene or frame"));
    }
    Ok((dataset, scene, frame))
}

/// The scene key `dataset/scene` of a view key.
pub fn scene_of(key: &str) -> Result<&str, TrainError> {
    let (d, s, _) = split_key(key)?;
    Ok(&key[..d.len() + 1 + s.len()])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_split() {
        assert_eq!(
            split_key("co3d/apple/110_13051/000012").unwrap(),
            ("co3d", "apple/110_13051", "000012")
        );
        assert_eq!(scene_of("a/b/c").unwrap(), "a/b");
        assert!(split_key("a/b").is_err());
        assert!(split_key("a//c").is_err());
    }
}
