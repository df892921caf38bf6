//! The views of one scene as mining sees them: [`SceneViews`].
//!
//! The view store reader (ingest) implements [`SceneViews`] for one scene at a time;
//! [`InMemoryScene`] is the plain implementation used by tests, benchmarks and small stores.
//! Conventions are geloc's (DESIGN.md): OpenCV camera axes, `world_from_cam` poses,
//! pixel-centre intrinsics, z-depth with 0 = invalid.

use std::borrow::Cow;

use geloc_core::{Bucket, DepthMap, Intrinsics, WorldFromCam};

use crate::plan::bucket_bit;
use crate::PairsError;

/// Geometry and identity of one view (everything except the depth map).
#[derive(Debug, Clone, PartialEq)]
pub struct ViewMeta {
    /// Stable, sortable view id (unique within the dataset).
    pub id: String,
    /// Pixel-centre intrinsics of the stored image.
    pub k: Intrinsics,
    /// Camera-to-world pose.
    pub world_from_cam: WorldFromCam,
    /// Stored image width, pixels.
    pub width: usize,
    /// Stored image height, pixels.
    pub height: usize,
}

impl ViewMeta {
    /// Bucket mask of the view (see [`crate::plan::bucket_bit`]): bucket b is served when the
    /// stored image is at least as large as b in the view's own orientation (portrait views,
    /// `height > width`, use the portrait form), so a grid-aligned crop to b exists.
    pub fn bucket_mask(&self) -> u8 {
        view_bucket_mask(self.width, self.height)
    }
}

/// Bucket mask of a `width x height` stored view (see [`ViewMeta::bucket_mask`]).
pub fn view_bucket_mask(width: usize, height: usize) -> u8 {
    let set = if height > width { Bucket::PORTRAIT } else { Bucket::LANDSCAPE };
    set.iter().filter(|b| b.fits_in(width, height)).fold(0u8, |m, &b| m | bucket_bit(b))
}

/// Access to the views of one scene.
pub trait SceneViews: Sync {
    /// Canonical dataset key (see [`crate::plan::DATASETS`]).
    fn dataset(&self) -> &str;
    /// Scene name (unique within the dataset).
    fn scene(&self) -> &str;
    /// Number of views.
    fn len(&self) -> usize;
    /// Whether the scene has no views.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// View `i`'s identity and geometry.
    fn meta(&self, i: usize) -> Result<Cow<'_, ViewMeta>, PairsError>;
    /// View `i`'s depth map at the stored resolution, or `None` when the dataset has no depth.
    fn depth(&self, i: usize) -> Result<Option<Cow<'_, DepthMap>>, PairsError>;
}

/// One view held in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct MemoryView {
    /// Identity and geometry.
    pub meta: ViewMeta,
    /// Depth (same size as the image) or `None`.
    pub depth: Option<DepthMap>,
}

/// A scene held in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct InMemoryScene {
    /// Dataset key.
    pub dataset: String,
    /// Scene name.
    pub scene: String,
    /// The views.
    pub views: Vec<MemoryView>,
}

impl InMemoryScene {
    fn get(&self, i: usize) -> Result<&MemoryView, PairsError> {
        self.views.get(i).ok_or_else(|| PairsError::Mining {
            scene: self.scene.clone(),
            reason: format!("view index {i} out of range (scene has {})", self.views.len()),
        })
    }
}

impl SceneViews for InMemoryScene {
    fn dataset(&self) -> &str {
        &self.dataset
    }
    fn scene(&self) -> &str {
        &self.scene
    }
    fn len(&self) -> usize {
        self.views.len()
    }
    fn meta(&self, i: usize) -> Result<Cow<'_, ViewMeta>, PairsError> {
        Ok(Cow::Borrowed(&self.get(i)?.meta))
    }
    fn depth(&self, i: usize) -> Result<Option<Cow<'_, DepthMap>>, PairsError> {
        Ok(self.get(i)?.depth.as_ref().map(Cow::Borrowed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bucket_masks_follow_stored_size() {
        assert_eq!(view_bucket_mask(512, 384), 0b11111);
        assert_eq!(view_bucket_mask(512, 288), 0b11100);
        assert_eq!(view_bucket_mask(288, 512), 0b11100);
        assert_eq!(view_bucket_mask(682, 384), 0b11111);
        assert_eq!(view_bucket_mask(512, 160), 0b10000);
        assert_eq!(view_bucket_mask(320, 240), 0);
        assert_eq!(view_bucket_mask(384, 384), 0, "square 384: not 512 wide either way");
        assert_eq!(view_bucket_mask(512, 512), 0b11111);
    }
}
