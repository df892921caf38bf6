//! Built-in dataset adapters, one file each (see [`crate::adapter`] for the contract).

pub mod arkitscenes;
pub mod blendedmvs;
pub mod co3d;
pub mod habitat;
pub mod megadepth;
pub(crate) mod part1_util;
pub(crate) mod part2_util;
pub mod realestate10k;
pub mod scannetpp;
pub mod staticthings3d;
pub mod wildrgbd;
