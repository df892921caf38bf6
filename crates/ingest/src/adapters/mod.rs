//! Built-in dataset adapters, one file each (see [`crate::adapter`] for the contract).

pub mod realestate10k;
