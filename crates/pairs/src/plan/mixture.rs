//! The mixture: which pair sources an epoch draws from and how many pairs of each.
//!
//! A [`Mixture`] is a tree with DUSt3R's operators ([`MixNode`]): `N @ x` (resize to N draws,
//! a new permutation every epoch, tiled when N exceeds the pairs available), `k * x` (every
//! element k times in a row), `a + b` (concatenation). It comes from a TOML spec
//! ([`Mixture::from_toml`], format below) or from DUSt3R's string grammar
//! ([`crate::plan::grammar::parse_dust3r`]); both give the same tree for the same mix.
//!
//! TOML format (see `manifests/geloc3r.toml`):
//! ```toml
//! name = "geloc3r"          # free text
//! seed = 0                  # plan seed (default 0)
//! buckets = ["512x384", "512x336", "512x288", "512x256", "512x160"]  # default: all five
//! # epoch_pairs = 500000    # only with `weight`: total draws split by weight
//! # dust3r = "50_000 @ Co3d(split='train') + ..."   # instead of [[dataset]] tables
//!
//! [[dataset]]
//! name = "co3d"             # canonical key, see DATASETS
//! split = "train"           # pair-table split (default "train"; "all" = every split)
//! n = 50000                 # exactly one of: n (N @ ds), repeat (k * ds), weight
//! ```

use std::collections::BTreeMap;

use geloc_core::Bucket;
use serde::Deserialize;

use crate::PairsError;

/// The canonical dataset keys and the DUSt3R / ReLoc3R class names that map to them.
pub const DATASETS: [(&str, &[&str]); 10] = [
    ("co3d", &["Co3d", "Co3dV2", "CO3D"]),
    ("scannetpp", &["ScanNetpp", "ScanNetPP"]),
    ("arkitscenes", &["ARKitScenes"]),
    ("megadepth", &["MegaDepth"]),
    ("waymo", &["Waymo"]),
    ("staticthings3d", &["StaticThings3D"]),
    ("habitat", &["Habitat"]),
    ("blendedmvs", &["BlendedMVS"]),
    ("realestate10k", &["RealEstate", "RealEstate10K"]),
    ("wildrgbd", &["WildRGBD", "WildRGB_D"]),
];

/// The canonical key of a dataset given its key or a DUSt3R class name.
pub fn canonical_dataset(name: &str) -> Option<&'static str> {
    DATASETS
        .iter()
        .find(|(key, aliases)| *key == name.to_ascii_lowercase() || aliases.contains(&name))
        .map(|(key, _)| *key)
}

/// A leaf of the mixture: the pairs of one dataset split.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct SourceRef {
    /// Canonical dataset key (see [`DATASETS`]).
    pub dataset: String,
    /// Split name ("train", "val", "test" or "all").
    pub split: String,
    /// Other loader arguments, as canonical literal text (kept for the plan hash; the plan
    /// itself does not interpret them).
    pub params: BTreeMap<String, String>,
}

/// A node of the mixture tree.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MixNode {
    /// All pairs of a source, in table order.
    Source(SourceRef),
    /// `n @ inner`: n draws from a per-epoch permutation of `inner`, tiled when needed.
    Resized {
        /// Draws per epoch.
        n: u64,
        /// What is drawn from.
        inner: Box<MixNode>,
    },
    /// `k * inner`: element `i` is `inner[i / k]`.
    Repeat {
        /// Repeat factor.
        k: u64,
        /// What is repeated.
        inner: Box<MixNode>,
    },
    /// `a + b + ...`: concatenation.
    Cat(Vec<MixNode>),
}

impl MixNode {
    /// Canonical text of the node (DUSt3R-like; used for hashing and display).
    pub fn canonical(&self) -> String {
        match self {
            MixNode::Source(s) => {
                let mut args = vec![format!("split='{}'", s.split)];
                args.extend(s.params.iter().map(|(k, v)| format!("{k}={v}")));
                format!("{}({})", s.dataset, args.join(", "))
            }
            MixNode::Resized { n, inner } => format!("{n} @ {}", inner.canonical_atom()),
            MixNode::Repeat { k, inner } => format!("{k} * {}", inner.canonical_atom()),
            MixNode::Cat(items) => {
                items.iter().map(MixNode::canonical).collect::<Vec<_>>().join(" + ")
            }
        }
    }

    fn canonical_atom(&self) -> String {
        match self {
            MixNode::Source(_) => self.canonical(),
            _ => format!("({})", self.canonical()),
        }
    }

    /// Every source under this node, in tree order (duplicates kept).
    pub fn sources(&self) -> Vec<&SourceRef> {
        let mut out = Vec::new();
        self.collect_sources(&mut out);
        out
    }

    fn collect_sources<'a>(&'a self, out: &mut Vec<&'a SourceRef>) {
        match self {
            MixNode::Source(s) => out.push(s),
            MixNode::Resized { inner, .. } | MixNode::Repeat { inner, .. } => {
                inner.collect_sources(out)
            }
            MixNode::Cat(items) => items.iter().for_each(|c| c.collect_sources(out)),
        }
    }
}

/// A mixture spec: the tree, the plan seed and the resolution buckets.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mixture {
    /// Free-text name.
    pub name: String,
    /// Plan seed.
    pub seed: u64,
    /// Landscape buckets the plan may choose (portrait views use the transposed form).
    pub buckets: Vec<Bucket>,
    /// The draw tree.
    pub root: MixNode,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TomlSpec {
    #[serde(default)]
    name: String,
    #[serde(default)]
    seed: u64,
    buckets: Option<Vec<String>>,
    epoch_pairs: Option<u64>,
    dust3r: Option<String>,
    #[serde(default)]
    dataset: Vec<TomlDataset>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TomlDataset {
    name: String,
    split: Option<String>,
    n: Option<u64>,
    repeat: Option<u64>,
    weight: Option<f64>,
    #[serde(default)]
    params: BTreeMap<String, toml::Value>,
}

/// Parse a bucket name `512xH` (landscape; the portrait form `Hx512` is accepted too and
/// normalised to landscape).
pub fn parse_bucket(s: &str) -> Option<Bucket> {
    let (w, h) = s.trim().split_once('x')?;
    let (w, h) = (w.trim().parse().ok()?, h.trim().parse().ok()?);
    let b = Bucket::from_size(w, h)?;
    Some(if b.is_portrait() { b.transposed() } else { b })
}

fn spec_err(source_name: &str, field: impl Into<String>, reason: impl Into<String>) -> PairsError {
    PairsError::Spec {
        source_name: source_name.to_string(),
        field: field.into(),
        reason: reason.into(),
    }
}

/// Split `total` draws by weights with the largest-remainder method (ties to the earlier
/// component), so the counts add up to `total` exactly.
pub fn split_by_weight(total: u64, weights: &[f64]) -> Vec<u64> {
    let sum: f64 = weights.iter().sum();
    if weights.is_empty() || sum <= 0.0 {
        return vec![0; weights.len()];
    }
    let exact: Vec<f64> = weights.iter().map(|w| total as f64 * w / sum).collect();
    let mut counts: Vec<u64> = exact.iter().map(|e| e.floor() as u64).collect();
    let mut rest = total.saturating_sub(counts.iter().sum());
    let mut order: Vec<usize> = (0..weights.len()).collect();
    order.sort_by(|&a, &b| {
        let (fa, fb) = (exact[a] - exact[a].floor(), exact[b] - exact[b].floor());
        fb.total_cmp(&fa).then(a.cmp(&b))
    });
    for &i in order.iter().cycle().take(weights.len() * 2) {
        if rest == 0 {
            break;
        }
        counts[i] += 1;
        rest -= 1;
    }
    counts
}

impl Mixture {
    /// Parse a TOML spec; `source_name` names it in errors.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, PairsError> {
        let spec: TomlSpec =
            toml::from_str(text).map_err(|e| spec_err(source_name, "toml", e.to_string()))?;
        let buckets = match &spec.buckets {
            None => Bucket::LANDSCAPE.to_vec(),
            Some(names) => {
                let mut out = Vec::new();
                for (i, n) in names.iter().enumerate() {
                    let b = parse_bucket(n).ok_or_else(|| {
                        spec_err(
                            source_name,
                            format!("buckets[{i}]"),
                            format!(
                                "{n:?} is not one of 512x384, 512x336, 512x288, 512x256, 512x160"
                            ),
                        )
                    })?;
                    if !out.contains(&b) {
                        out.push(b);
                    }
                }
                out
            }
        };
        if buckets.is_empty() {
            return Err(spec_err(source_name, "buckets", "must not be empty"));
        }
        let root = match (&spec.dust3r, spec.dataset.is_empty()) {
            (Some(_), false) => {
                return Err(spec_err(source_name, "dust3r", "give either dust3r or [[dataset]]"))
            }
            (Some(s), true) => {
                let m = crate::plan::grammar::parse_dust3r(s)?;
                if spec.buckets.is_none() {
                    return Ok(Mixture { name: spec.name, seed: spec.seed, ..m });
                }
                m.root
            }
            (None, true) => return Err(spec_err(source_name, "dataset", "no [[dataset]] given")),
            (None, false) => Self::tree_from_tables(&spec, source_name)?,
        };
        Ok(Mixture { name: spec.name, seed: spec.seed, buckets, root })
    }

    fn tree_from_tables(spec: &TomlSpec, source_name: &str) -> Result<MixNode, PairsError> {
        let weighted = spec.dataset.iter().any(|d| d.weight.is_some());
        let weights: Vec<f64> = spec.dataset.iter().map(|d| d.weight.unwrap_or(0.0)).collect();
        let by_weight = match (weighted, spec.epoch_pairs) {
            (true, Some(total)) => split_by_weight(total, &weights),
            (true, None) => {
                return Err(spec_err(source_name, "epoch_pairs", "required when weights are used"))
            }
            (false, _) => vec![0; spec.dataset.len()],
        };
        let mut items = Vec::new();
        for (i, d) in spec.dataset.iter().enumerate() {
            let field = |f: &str| format!("dataset[{i}].{f}");
            let dataset = canonical_dataset(&d.name).ok_or_else(|| {
                let keys: Vec<&str> = DATASETS.iter().map(|(k, _)| *k).collect();
                spec_err(
                    source_name,
                    field("name"),
                    format!("unknown dataset {:?}; expected one of {}", d.name, keys.join(", ")),
                )
            })?;
            let mut params = BTreeMap::new();
            for (k, v) in &d.params {
                params.insert(k.clone(), v.to_string());
            }
            let split = d.split.clone().unwrap_or_else(|| "train".to_string());
            let leaf = MixNode::Source(SourceRef { dataset: dataset.to_string(), split, params });
            let given = [d.n.is_some(), d.repeat.is_some(), d.weight.is_some()];
            if given.iter().filter(|&&g| g).count() != 1 {
                return Err(spec_err(
                    source_name,
                    field("n"),
                    "give exactly one of n, repeat, weight",
                ));
            }
            let node = match (d.n, d.repeat, d.weight) {
                (Some(n), _, _) => MixNode::Resized { n, inner: Box::new(leaf) },
                (_, Some(k), _) => MixNode::Repeat { k, inner: Box::new(leaf) },
                (_, _, Some(w)) => {
                    if !(w.is_finite() && w >= 0.0) {
                        return Err(spec_err(
                            source_name,
                            field("weight"),
                            "must be finite and >= 0",
                        ));
                    }
                    MixNode::Resized { n: by_weight[i], inner: Box::new(leaf) }
                }
                _ => return Err(spec_err(source_name, field("n"), "missing")),
            };
            items.push(node);
        }
        Ok(if items.len() == 1 { items.remove(0) } else { MixNode::Cat(items) })
    }

    /// Canonical text of the whole spec (tree, seed, buckets); the plan hash covers it.
    pub fn canonical(&self) -> String {
        let b: Vec<String> = self.buckets.iter().map(|b| b.to_string()).collect();
        format!("seed={}; buckets=[{}]; {}", self.seed, b.join(","), self.root.canonical())
    }
}
