//! The epoch plan: a pure function of (mixture, pair tables, seed, epoch, global batch).
//!
//! * **Draws.** The mixture tree has a length per epoch; element `i` of `n @ x` is
//!   `x[π(i mod len(x))]` with π a keyed [`Feistel`] permutation of `[0, len(x))` whose key
//!   is (seed, epoch, node index): a new permutation every epoch, tiled when n > len(x)
//!   (DUSt3R's `ResizedDataset`, except that DUSt3R seeds with `epoch + 777` only, so its
//!   equal-length components share one permutation). `k * x` maps `i` to `x[i / k]`,
//!   `a + b` concatenates.
//! * **Global order.** Position `p` of the epoch is draw `σ(p)`, σ a Feistel permutation of
//!   `[0, T)` keyed by (seed, epoch); T = total draws. The epoch has
//!   `steps = floor(T / global_batch)` batches (DUSt3R drops the remainder the same way).
//!   Any position is computed in O(tree depth); nothing is materialised.
//! * **Batch bucket.** Batch `b` (positions `[b B, (b + 1) B)`) gets one bucket, chosen by
//!   `hash(seed, epoch, b) mod |S|` among S = the plan's buckets that every pair of the batch
//!   serves (AND of the bucket masks). If S is empty the bucket served by the most pairs of
//!   the batch is taken (among buckets every source serves; ties to the larger bucket) and
//!   each pair that does not serve it is replaced by the next pair of the same source, in
//!   table order, that does (counted in [`Batch::substituted`]). Pairs that serve no bucket
//!   of the plan are left out of their source when the plan is built.
//! * **Ranks.** With W ranks (W must divide B), rank r takes positions
//!   `[b B + r B / W, b B + (r + 1) B / W)` of every batch b: every rank has `steps` batches,
//!   and the plan for W ranks is the plan for any other W' regrouped.
//! * **Resume.** [`ResumeState`] = (plan hash, epoch, step). The hash covers the mixture, the
//!   seed, the global batch and every source's size and table fingerprint, not the epoch.

use std::collections::BTreeMap;

use geloc_core::Bucket;
use serde::{Deserialize, Serialize};
use xxhash_rust::xxh3::xxh3_64;

use crate::plan::feistel::{derive_key, Feistel};
use crate::plan::mixture::{MixNode, Mixture, SourceRef};
use crate::PairsError;

/// Bit `i` of a bucket mask stands for `Bucket::LANDSCAPE[i]` (a portrait view serving
/// `P384x512` sets bit 0 like a landscape view serving `L512x384`).
pub fn bucket_bit(b: Bucket) -> u8 {
    let l = if b.is_portrait() { b.transposed() } else { b };
    let i = Bucket::LANDSCAPE.iter().position(|&x| x == l).unwrap_or(0);
    1u8 << i
}

/// The pairs one source offers to the plan.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourcePairs {
    /// Bucket mask of every pair, in table order (see [`bucket_bit`]).
    pub masks: Vec<u8>,
    /// Fingerprint of the table content (goes into the plan hash).
    pub fingerprint: u64,
}

impl SourcePairs {
    /// `n` synthetic pairs that serve every bucket (for plans without pair tables).
    pub fn synthetic(n: usize) -> Self {
        Self { masks: vec![0x1f; n], fingerprint: xxh3_64(format!("synthetic:{n}").as_bytes()) }
    }
}

/// Pair sources by (dataset, split).
pub type Catalog = BTreeMap<(String, String), SourcePairs>;

/// One drawn pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlanItem {
    /// Position in the epoch order, `0 .. steps * global_batch`.
    pub position: u64,
    /// Index of the source in [`EpochPlan::sources`].
    pub source: usize,
    /// Row of the pair in the source's table order.
    pub pair: u64,
}

/// One global batch (or one rank's slice of it).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Batch {
    /// Step (batch index within the epoch).
    pub step: u64,
    /// Resolution bucket of every pair of the batch (landscape form).
    pub bucket: Bucket,
    /// Pairs replaced because they did not serve the bucket (whole global batch).
    pub substituted: u32,
    /// The pairs.
    pub items: Vec<PlanItem>,
}

/// Where to continue: the plan it belongs to, the epoch and the next step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResumeState {
    /// [`EpochPlan::hash`] as 16 hex digits.
    pub plan_hash: u64,
    /// Epoch.
    pub epoch: u64,
    /// Next step to run.
    pub step: u64,
}

#[derive(Debug, Clone)]
enum Node {
    Leaf { source: usize, len: u64 },
    Resized { n: u64, perm: Feistel, inner: Box<Node> },
    Repeat { k: u64, len: u64, inner: Box<Node> },
    Cat { starts: Vec<u64>, len: u64, items: Vec<Node> },
}

impl Node {
    fn len(&self) -> u64 {
        match self {
            Node::Leaf { len, .. } | Node::Repeat { len, .. } | Node::Cat { len, .. } => *len,
            Node::Resized { n, .. } => *n,
        }
    }

    /// (source, index into the source's usable rows) of element `i < len`.
    fn get(&self, i: u64) -> (usize, u64) {
        match self {
            Node::Leaf { source, .. } => (*source, i),
            Node::Resized { perm, inner, .. } => inner.get(perm.apply(i % perm.len().max(1))),
            Node::Repeat { k, inner, .. } => inner.get(i / k),
            Node::Cat { starts, items, .. } => {
                let j = starts.partition_point(|&s| s <= i).saturating_sub(1);
                items[j].get(i - starts[j])
            }
        }
    }
}

#[derive(Debug, Clone)]
struct Source {
    key: SourceRef,
    masks: Vec<u8>,
    /// Usable rows (serve at least one plan bucket), in table order.
    rows: Vec<u64>,
    union: u8,
}

/// An epoch plan (see the module docs).
#[derive(Debug, Clone)]
pub struct EpochPlan {
    mixture: Mixture,
    epoch: u64,
    global_batch: u64,
    plan_mask: u8,
    fallback_mask: u8,
    sources: Vec<Source>,
    root: Node,
    sigma: Feistel,
    steps: u64,
    hash: u64,
}

/// Per-source numbers of a plan.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceSummary {
    /// Dataset key.
    pub dataset: String,
    /// Split.
    pub split: String,
    /// Rows in the pair table.
    pub table_rows: u64,
    /// Rows usable by this plan (serving at least one of its buckets).
    pub usable: u64,
    /// Draws from this source in the (untruncated) epoch.
    pub draws: u64,
}

impl EpochPlan {
    /// Build the plan of `epoch` for `global_batch` pairs per step.
    pub fn new(
        mixture: &Mixture,
        catalog: &Catalog,
        epoch: u64,
        global_batch: u64,
    ) -> Result<Self, PairsError> {
        if global_batch == 0 {
            return Err(PairsError::Plan("global batch must be > 0".into()));
        }
        let plan_mask = mixture.buckets.iter().fold(0u8, |m, &b| m | bucket_bit(b));
        let mut sources: Vec<Source> = Vec::new();
        let mut counter = 0u64;
        let root = Self::compile(
            &mixture.root,
            mixture,
            catalog,
            epoch,
            plan_mask,
            &mut sources,
            &mut counter,
        )?;
        let fallback_mask = sources.iter().fold(plan_mask, |m, s| m & s.union);
        if !sources.is_empty() && fallback_mask == 0 {
            return Err(PairsError::Plan(
                "the sources serve disjoint sets of buckets; no bucket can hold every batch".into(),
            ));
        }
        let total = root.len();
        let steps = total / global_batch;
        let mut h = format!("{}; global_batch={global_batch}", mixture.canonical());
        for s in &sources {
            h.push_str(&format!("; {}/{}:{}", s.key.dataset, s.key.split, s.masks.len()));
        }
        for ((d, sp), p) in catalog {
            if sources.iter().any(|s| &s.key.dataset == d && &s.key.split == sp) {
                h.push_str(&format!("; fp {d}/{sp}={:016x}", p.fingerprint));
            }
        }
        Ok(Self {
            mixture: mixture.clone(),
            epoch,
            global_batch,
            plan_mask,
            fallback_mask,
            sources,
            sigma: Feistel::new(total, derive_key(&[mixture.seed, epoch, u64::MAX])),
            root,
            steps,
            hash: xxh3_64(h.as_bytes()),
        })
    }

    fn compile(
        node: &MixNode,
        mixture: &Mixture,
        catalog: &Catalog,
        epoch: u64,
        plan_mask: u8,
        sources: &mut Vec<Source>,
        counter: &mut u64,
    ) -> Result<Node, PairsError> {
        *counter += 1;
        let id = *counter;
        let rec = |n: &MixNode, sources: &mut Vec<Source>, counter: &mut u64| {
            Self::compile(n, mixture, catalog, epoch, plan_mask, sources, counter)
        };
        Ok(match node {
            MixNode::Source(s) => {
                let masks = lookup(catalog, s)?;
                let rows: Vec<u64> = (0..masks.len() as u64)
                    .filter(|&i| masks[i as usize] & plan_mask != 0)
                    .collect();
                let union = masks.iter().fold(0u8, |m, &x| m | x) & plan_mask;
                let len = rows.len() as u64;
                sources.push(Source { key: s.clone(), masks, rows, union });
                Node::Leaf { source: sources.len() - 1, len }
            }
            MixNode::Resized { n, inner } => {
                let inner = rec(inner, sources, counter)?;
                if *n > 0 && inner.len() == 0 {
                    return Err(PairsError::Plan(format!(
                        "`{}` draws {n} pairs from a source with no usable pairs",
                        node.canonical()
                    )));
                }
                let perm = Feistel::new(inner.len(), derive_key(&[mixture.seed, epoch, id]));
                Node::Resized { n: *n, perm, inner: Box::new(inner) }
            }
            MixNode::Repeat { k, inner } => {
                let inner = rec(inner, sources, counter)?;
                let len = inner.len().checked_mul(*k).ok_or_else(|| {
                    PairsError::Plan(format!("`{}` overflows 2^64 draws", node.canonical()))
                })?;
                Node::Repeat { k: (*k).max(1), len, inner: Box::new(inner) }
            }
            MixNode::Cat(items) => {
                let mut nodes = Vec::with_capacity(items.len());
                let (mut starts, mut len) = (Vec::with_capacity(items.len()), 0u64);
                for it in items {
                    let n = rec(it, sources, counter)?;
                    starts.push(len);
                    len = len.checked_add(n.len()).ok_or_else(|| {
                        PairsError::Plan("the mixture overflows 2^64 draws".into())
                    })?;
                    nodes.push(n);
                }
                Node::Cat { starts, len, items: nodes }
            }
        })
    }

    /// The plan hash (see [`ResumeState`]).
    pub fn hash(&self) -> u64 {
        self.hash
    }
    /// The epoch.
    pub fn epoch(&self) -> u64 {
        self.epoch
    }
    /// Batches per epoch (the same for every rank).
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Pairs per global batch.
    pub fn global_batch(&self) -> u64 {
        self.global_batch
    }
    /// Total draws of the epoch before truncation to whole batches.
    pub fn total_draws(&self) -> u64 {
        self.root.len()
    }
    /// The mixture.
    pub fn mixture(&self) -> &Mixture {
        &self.mixture
    }
    /// The sources in tree order: (dataset, split).
    pub fn sources(&self) -> Vec<(&str, &str)> {
        self.sources.iter().map(|s| (s.key.dataset.as_str(), s.key.split.as_str())).collect()
    }

    /// Resume state for the start of `step`.
    pub fn resume_state(&self, step: u64) -> ResumeState {
        ResumeState { plan_hash: self.hash, epoch: self.epoch, step }
    }

    /// Check that `state` belongs to this plan (hash and epoch) and its step is in range.
    pub fn check_resume(&self, state: &ResumeState) -> Result<(), PairsError> {
        if state.plan_hash != self.hash || state.epoch != self.epoch {
            return Err(PairsError::Plan(format!(
                "resume state (plan {:016x}, epoch {}) does not match this plan ({:016x}, epoch {})",
                state.plan_hash, state.epoch, self.hash, self.epoch
            )));
        }
        if state.step > self.steps {
            return Err(self.range("step", state.step, self.steps + 1));
        }
        Ok(())
    }

    fn range(&self, what: &'static str, value: u64, end: u64) -> PairsError {
        PairsError::OutOfRange { what, value, reason: format!("must be < {end}") }
    }

    /// The pair at epoch position `position` before any bucket substitution, in O(depth).
    pub fn item(&self, position: u64) -> Result<PlanItem, PairsError> {
        if position >= self.steps * self.global_batch {
            return Err(self.range("position", position, self.steps * self.global_batch));
        }
        let (source, k) = self.root.get(self.sigma.apply(position));
        let pair = self.sources[source].rows[k as usize];
        Ok(PlanItem { position, source, pair })
    }

    /// Per-source numbers.
    pub fn summary(&self) -> Vec<SourceSummary> {
        let mut draws = vec![0u64; self.sources.len()];
        count_draws(&self.root, 1, &mut draws);
        self.sources
            .iter()
            .zip(draws)
            .map(|(s, d)| SourceSummary {
                dataset: s.key.dataset.clone(),
                split: s.key.split.clone(),
                table_rows: s.masks.len() as u64,
                usable: s.rows.len() as u64,
                draws: d,
            })
            .collect()
    }

    /// Global batch `step`, with its bucket.
    pub fn batch(&self, step: u64) -> Result<Batch, PairsError> {
        if step >= self.steps {
            return Err(self.range("step", step, self.steps));
        }
        let b = self.global_batch;
        let mut items: Vec<PlanItem> =
            (step * b..(step + 1) * b).map(|p| self.item(p)).collect::<Result<_, _>>()?;
        let mask = |it: &PlanItem| self.sources[it.source].masks[it.pair as usize] & self.plan_mask;
        let common = items.iter().fold(self.plan_mask, |m, it| m & mask(it));
        let pick = derive_key(&[self.mixture.seed, self.epoch, step, 0xb0c]);
        if common != 0 {
            let bits: Vec<usize> = (0..5).filter(|i| common & (1 << i) != 0).collect();
            let bucket = Bucket::LANDSCAPE[bits[(pick % bits.len() as u64) as usize]];
            return Ok(Batch { step, bucket, substituted: 0, items });
        }
        // Fallback: the bucket most pairs serve, among those every source can serve.
        let best = (0..5)
            .filter(|i| self.fallback_mask & (1 << i) != 0)
            .max_by_key(|&i| (items.iter().filter(|it| mask(it) & (1 << i) != 0).count(), 5 - i))
            .unwrap_or(0);
        let bit = 1u8 << best;
        let mut substituted = 0;
        for it in &mut items {
            if mask(it) & bit != 0 {
                continue;
            }
            let src = &self.sources[it.source];
            let n = src.masks.len() as u64;
            let next =
                (1..n).map(|d| (it.pair + d) % n).find(|&r| src.masks[r as usize] & bit != 0);
            if let Some(r) = next {
                it.pair = r;
                substituted += 1;
            }
        }
        Ok(Batch { step, bucket: Bucket::LANDSCAPE[best], substituted, items })
    }

    /// Rank `rank`'s slice of batch `step` for `world` ranks (`world` divides the batch).
    pub fn rank_batch(&self, step: u64, rank: u64, world: u64) -> Result<Batch, PairsError> {
        if world == 0 || self.global_batch % world != 0 {
            return Err(PairsError::OutOfRange {
                what: "world",
                value: world,
                reason: format!("must divide the global batch {}", self.global_batch),
            });
        }
        if rank >= world {
            return Err(self.range("rank", rank, world));
        }
        let per = self.global_batch / world;
        let mut b = self.batch(step)?;
        b.items = b.items.split_off((rank * per) as usize);
        b.items.truncate(per as usize);
        Ok(b)
    }
}

fn count_draws(node: &Node, times: u64, out: &mut [u64]) {
    match node {
        Node::Leaf { source, len } => out[*source] += times.saturating_mul(*len),
        Node::Resized { n, inner, .. } => {
            // n draws spread evenly over inner's elements: scale inner's counts by n / len.
            let len = inner.len().max(1);
            let mut sub = vec![0u64; out.len()];
            count_draws(inner, 1, &mut sub);
            for (o, s) in out.iter_mut().zip(sub) {
                *o += times
                    .saturating_mul(((u128::from(s) * u128::from(*n)) / u128::from(len)) as u64);
            }
        }
        Node::Repeat { k, inner, .. } => count_draws(inner, times.saturating_mul(*k), out),
        Node::Cat { items, .. } => items.iter().for_each(|i| count_draws(i, times, out)),
    }
}

fn lookup(catalog: &Catalog, s: &SourceRef) -> Result<Vec<u8>, PairsError> {
    if s.split == "all" {
        let parts: Vec<&SourcePairs> =
            catalog.iter().filter(|((d, _), _)| *d == s.dataset).map(|(_, p)| p).collect();
        if parts.is_empty() {
            return Err(missing(catalog, s));
        }
        return Ok(parts.iter().flat_map(|p| p.masks.iter().copied()).collect());
    }
    catalog
        .get(&(s.dataset.clone(), s.split.clone()))
        .map(|p| p.masks.clone())
        .ok_or_else(|| missing(catalog, s))
}

fn missing(catalog: &Catalog, s: &SourceRef) -> PairsError {
    let have: Vec<String> = catalog.keys().map(|(d, sp)| format!("{d}/{sp}")).collect();
    PairsError::Plan(format!(
        "no pair table for {}/{} (have: {})",
        s.dataset,
        s.split,
        if have.is_empty() { "none".to_string() } else { have.join(", ") }
    ))
}
