//! Epoch plans: the mixture spec ([`mixture`], TOML), DUSt3R's mixture strings ([`grammar`],
//! parsed, never evaluated), the stateless permutation ([`feistel`]) and the plan itself
//! ([`epoch`]): a pure function of (mixture, pair tables, seed, epoch, global batch).

pub mod epoch;
pub mod feistel;
pub mod grammar;
pub mod mixture;

pub use epoch::{
    bucket_bit, Batch, Catalog, EpochPlan, PlanItem, ResumeState, SourcePairs, SourceSummary,
};
pub use feistel::Feistel;
pub use grammar::parse_dust3r;
pub use mixture::{canonical_dataset, parse_bucket, MixNode, Mixture, SourceRef, DATASETS};
