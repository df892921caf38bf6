//! Built-in dataset adapters, one file each (see [`crate::adapter`] for the contract).

pub mod arkitscenes;
pub mod blendedmvs;
pub mod co3d;
pub(crate) mod common;
pub mod habitat;
pub mod megadepth;
pub mod realestate10k;
pub mod scannetpp;
pub mod staticthings3d;
pub mod waymo;
pub mod wildrgbd;
