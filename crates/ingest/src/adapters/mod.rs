//! Built-in dataset adapters, one file each (see [`crate::adapter`] for the contract).

pub mod arkitscenes;
pub mod arkitscenes_processed;
pub mod blendedmvs;
pub mod co3d;
pub mod co3d_processed;
pub(crate) mod common;
pub mod habitat;
pub mod megadepth;
pub mod megadepth_processed;
pub mod processed;
pub mod realestate10k;
pub mod scannetpp;
pub mod scannetpp_processed;
pub mod staticthings3d;
pub mod waymo;
pub mod waymo_processed;
pub mod wildrgbd;
