//! The built-in layout writers, one module per dataset.
//! Add a writer: a module here, and one line in [`all`].

pub mod arkitscenes;
pub mod blendedmvs;
pub mod co3d;
pub(crate) mod common;
pub mod habitat;
pub mod megadepth;
pub mod realestate10k;
pub mod scannetpp;
pub mod scannetpp_depth_bin;
pub mod scannetpp_dslr;
pub mod scannetpp_opencv;
pub mod staticthings3d;
pub mod waymo;
pub(crate) mod waymo_pb;
pub mod wildrgbd;

use crate::Layout;

/// Every built-in writer (unsorted; [`crate::registry`] sorts).
pub fn all() -> Vec<Box<dyn Layout>> {
    vec![
        Box::new(arkitscenes::ArkitScenes),
        Box::new(co3d::Co3d),
        Box::new(megadepth::MegaDepth),
        Box::new(scannetpp::ScannetPp),
        Box::new(blendedmvs::BlendedMvs),
        Box::new(habitat::Habitat),
        Box::new(realestate10k::RealEstate10K),
        Box::new(staticthings3d::StaticThings3D),
        Box::new(wildrgbd::WildRgbd),
        Box::new(waymo::Waymo),
    ]
}
