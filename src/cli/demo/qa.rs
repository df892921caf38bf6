//! Stage 6 of `geloc demo`: the checker (geloc-qa) on the training shards of every dataset,
//! over the pairs the plan drew (as pair-table rows, so `table_mismatch` is checked too),
//! then the QA report from the view stores, the pair tables, the plan and the shards, through
//! the same calls as `geloc check --shards S --pairs P` and `geloc report`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use geloc_pairs::table::PairRow;
use geloc_qa::inputs::sample;
use geloc_qa::shards::{check_shard_pairs, PairRequest};
use geloc_qa::{Flag, QaConfig};
use geloc_shard::MANIFEST_NAME;
use geloc_train::TrainSet;

use super::stages::{stage_dir, Drawn};
use crate::cli::{check, report};

/// What the QA stage found.
#[derive(Debug, Clone)]
pub struct QaOutcome {
    /// Per dataset: (pairs checked, pairs with no flag but `no_depth`).
    pub per_dataset: BTreeMap<String, (u64, u64)>,
    /// The report file.
    pub report: PathBuf,
    /// Every gate of the default QA config passed.
    pub gates_passed: bool,
    /// The markdown summary (also in `qa/summary.md`).
    pub summary: String,
}

/// Check the drawn pairs of `datasets` (those with training shards) and write `out/qa/`; the
/// report's view tables cover every dataset of `ingested`. `qa_sample` limits the checked
/// pairs per dataset to a sample seeded with `seed`.
#[allow(clippy::too_many_arguments)]
pub fn run_qa(
    out: &Path,
    ingested: &[&str],
    datasets: &[&str],
    tables: &[PairRow],
    drawn: &BTreeMap<Drawn, Vec<usize>>,
    plan: &Path,
    qa_sample: Option<usize>,
    seed: u64,
) -> anyhow::Result<QaOutcome> {
    let cfg = QaConfig::default();
    let rows: BTreeMap<(&str, &str, &str, &str), &PairRow> =
        tables.iter().map(|r| ((&*r.dataset, &*r.scene, &*r.view_a, &*r.view_b), r)).collect();
    let mut checks = Vec::new();
    let mut notes = Vec::new();
    let mut per_dataset = BTreeMap::new();
    let mut manifests = Vec::new();
    for ds in datasets {
        let manifest = stage_dir(out, "train", ds).join(MANIFEST_NAME);
        let set = TrainSet::open(&manifest)
            .with_context(|| format!("{ds}: opening {}", manifest.display()))?;
        let mut reqs: Vec<PairRequest> = drawn
            .keys()
            .filter(|d| d.dataset == *ds)
            .filter_map(|d| rows.get(&(&*d.dataset, &*d.scene, &*d.view_a, &*d.view_b)))
            .map(|r| PairRequest::Table((*r).clone()))
            .collect();
        if let Some(n) = qa_sample {
            reqs = sample(&reqs, n, seed);
        }
        let run = check_shard_pairs(&set, &reqs, None, &cfg)
            .with_context(|| format!("{ds}: checking {}", manifest.display()))?;
        notes.extend(check::run_notes(&run));
        let ok = |c: &&geloc_qa::PairCheck| c.flags & !Flag::NoDepth.bit() == 0;
        let passed = run.checks.iter().filter(ok).count() as u64;
        per_dataset.insert((*ds).to_owned(), (run.checks.len() as u64, passed));
        checks.extend(run.checks);
        manifests.push(manifest);
    }
    checks.sort_by(|a, b| (&a.view_a, &a.view_b).cmp(&(&b.view_a, &b.view_b)));
    let qa_dir = out.join("qa");
    let (summary, gates_passed) = check::write_outputs(&qa_dir, &checks, &notes, &cfg)?;
    let src = report::Sources {
        stores: ingested.iter().map(|ds| stage_dir(out, "store", ds)).collect(),
        pairs: ingested.iter().map(|ds| out.join("pairs").join(format!("{ds}.parquet"))).collect(),
        plan: Some(plan.to_path_buf()),
        shards: manifests,
        worst: 6,
        title: "geloc demo: data QA report".into(),
    };
    report::build(&qa_dir, checks, &src)?;
    Ok(QaOutcome { per_dataset, report: qa_dir.join("report.html"), gates_passed, summary })
}
