//! The QA report: one self-contained, offline HTML file (inline SVG plots, images embedded as
//! base64 JPEG, no scripts, no network) plus one parquet table per plot next to it, and a
//! markdown summary for the terminal.
//!
//! Sections: per dataset and scene, views ingested and skipped (with reasons), depth validity
//! and range, metric or not; pairs per overlap bin and per bucket; flags; histograms and
//! cumulative curves of the checker's errors; AUC@5/10/20 of the recovered poses (error =
//! max(rotation, translation) degrees, failures count as infinite); the worst pairs with both
//! images and their ground-truth correspondences drawn over them.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

use geloc_core::metrics::auc_5_10_20;

use crate::check::{flag_fractions, Flag, PairCheck};
use crate::stats::{dataset_stats, overlap_bin, overlap_labels, CountRow, DatasetStat};
use crate::svg;
use crate::tables::{Col, Table};
use crate::{GridView, QaError};

pub use crate::stats::{scene_stats, SceneStat, OVERLAP_BINS};

/// One pair of the worst-pairs gallery: the check, both RGB images and correspondence lines
/// (pixel in a, pixel in b).
#[derive(Debug, Clone)]
pub struct GalleryItem {
    /// The check row.
    pub check: PairCheck,
    /// (width, height, RGB) of view a.
    pub image_a: (usize, usize, Vec<u8>),
    /// (width, height, RGB) of view b.
    pub image_b: (usize, usize, Vec<u8>),
    /// Correspondences: grid pixel in a, projected pixel in b.
    pub lines: Vec<([f64; 2], [f64; 2])>,
}

/// Up to `max` ground-truth correspondences a -> b (every k-th valid grid point that projects
/// inside b under the stored poses), for drawing.
pub fn gallery_lines(a: &GridView, b: &GridView, max: usize) -> Vec<([f64; 2], [f64; 2])> {
    let pose = geloc_core::transform::cam2_from_cam1(&a.world_from_cam, &b.world_from_cam);
    let mut all = Vec::new();
    for (i, (p, &ok)) in a.points.iter().zip(&a.valid).enumerate() {
        if !ok || a.cols == 0 {
            continue;
        }
        let (u, v) = geloc_core::grid::grid_pixel(i / a.cols, i % a.cols);
        let q = pose.apply(&nalgebra::Point3::new(p[0], p[1], p[2]));
        if let Some(px) = b.k.project(&q) {
            if geloc_corr3d2d::correspond::inside_image(px.x, px.y, b.width, b.height) {
                all.push(([u as f64, v as f64], [px.x, px.y]));
            }
        }
    }
    let step = all.len().div_ceil(max.max(1)).max(1);
    all.into_iter().step_by(step).collect()
}

/// The error used for AUC and ranking: max(rotation, translation), infinite when unsolved.
pub fn robust_error(c: &PairCheck) -> f64 {
    let r = &c.recovery;
    if !r.robust_solved {
        return f64::INFINITY;
    }
    let t = if r.robust_trans_err_deg.is_nan() { 0.0 } else { r.robust_trans_err_deg };
    r.robust_rot_err_deg.max(t)
}

fn paper_error(c: &PairCheck) -> f64 {
    let r = &c.recovery;
    if !r.paper_solved {
        return f64::INFINITY;
    }
    let t = if r.paper_trans_err_deg.is_nan() { 0.0 } else { r.paper_trans_err_deg };
    r.paper_rot_err_deg.max(t)
}

/// Indices of the `n` worst pairs: most flags first, then largest robust error, then keys.
pub fn worst_pairs(checks: &[PairCheck], n: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..checks.len()).collect();
    idx.sort_by(|&i, &j| {
        let (a, b) = (&checks[i], &checks[j]);
        b.flags
            .count_ones()
            .cmp(&a.flags.count_ones())
            .then(robust_error(b).total_cmp(&robust_error(a)))
            .then(a.view_a.cmp(&b.view_a))
            .then(a.view_b.cmp(&b.view_b))
    });
    idx.truncate(n);
    idx
}

fn jpeg_data_uri(w: usize, h: usize, rgb: &[u8]) -> Result<String, QaError> {
    let mut buf = Vec::new();
    let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, 80);
    let (w32, h32) = (
        u32::try_from(w)
            .map_err(|_| QaError::BadView { key: "gallery".into(), detail: "width".into() })?,
        u32::try_from(h)
            .map_err(|_| QaError::BadView { key: "gallery".into(), detail: "height".into() })?,
    );
    enc.encode(rgb, w32, h32, image::ExtendedColorType::Rgb8).map_err(|e| QaError::BadView {
        key: "gallery".into(),
        detail: format!("JPEG encoding of a {w}x{h} image: {e}"),
    })?;
    Ok(format!("data:image/jpeg;base64,{}", svg::base64(&buf)))
}

fn f(x: f64) -> String {
    if x.is_nan() {
        "–".into()
    } else {
        svg::fmt_num(x)
    }
}

/// Everything the report is built from.
#[derive(Debug, Clone, Default)]
pub struct ReportInput {
    /// Title.
    pub title: String,
    /// Per-scene view statistics (from view stores and ingest logs, or from the shards).
    pub scenes: Vec<SceneStat>,
    /// Pair tables: pairs per dataset and overlap bin ([`crate::stats::table_counts`]).
    pub table_overlap: Vec<CountRow>,
    /// Pair tables: pairs per dataset and bucket.
    pub table_buckets: Vec<CountRow>,
    /// Epoch plan: draws per dataset and bucket ([`crate::stats::plan_counts`]).
    pub plan_buckets: Vec<CountRow>,
    /// Checker rows.
    pub checks: Vec<PairCheck>,
    /// Worst-pairs gallery.
    pub gallery: Vec<GalleryItem>,
}

/// The numbers of the report's AUC table: (mode, AUC@5, AUC@10, AUC@20).
pub fn auc_rows(checks: &[PairCheck]) -> Result<Vec<(String, [f64; 3])>, QaError> {
    let used: Vec<&PairCheck> = checks.iter().filter(|c| c.recovery.n > 0).collect();
    let paper: Vec<f64> = used.iter().map(|c| paper_error(c)).collect();
    let robust: Vec<f64> = used.iter().map(|c| robust_error(c)).collect();
    Ok(vec![("paper".into(), auc_5_10_20(&paper)?), ("robust".into(), auc_5_10_20(&robust)?)])
}

/// Write `report.html` and the parquet tables into `dir`; returns the markdown summary.
pub fn write_report(dir: &Path, input: &ReportInput) -> Result<String, QaError> {
    std::fs::create_dir_all(dir).map_err(|source| QaError::Io { path: dir.into(), source })?;
    let checks = &input.checks;
    let mut html = String::new();
    let _ = write!(
        html,
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>{t}</title><style>\
         body{{font-family:sans-serif;margin:24px;max-width:1100px;color:#222}}\
         table{{border-collapse:collapse;margin:8px 0;font-size:13px}}\
         td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}\
         th{{background:#f0f0f0}} td.l,th.l{{text-align:left}}\
         .plots svg{{margin:4px;border:1px solid #ddd}} .bad{{color:#b00;font-weight:bold}}\
         .pair{{margin:12px 0;padding:8px;border:1px solid #ddd}}\
         .imgs{{display:flex;gap:8px}} .imgs div{{position:relative}}\
         .imgs svg{{position:absolute;left:0;top:0}}</style></head><body><h1>{t}</h1>\
         <p>{} pairs checked. Tables beside this file: datasets, scenes, skips, \
         table_overlap_bins, table_buckets, plan_buckets, overlap_bins, buckets, flags, \
         error_hist, auc, worst and checks (.parquet).</p>",
        checks.len(),
        t = input.title.replace('<', "&lt;"),
    );

    views_sections(&mut html, dir, &input.scenes)?;
    count_section(
        &mut html,
        dir,
        "Pair tables: pairs per overlap bin (min of both ways)",
        "overlap",
        "pairs",
        "table_overlap_bins",
        "bin",
        &input.table_overlap,
    )?;
    count_section(
        &mut html,
        dir,
        "Pair tables: pairs per bucket (a pair counts for each \
        bucket it serves)",
        "bucket",
        "pairs",
        "table_buckets",
        "bucket",
        &input.table_buckets,
    )?;
    count_section(
        &mut html,
        dir,
        "Epoch plan: draws per bucket",
        "bucket",
        "draws",
        "plan_buckets",
        "bucket",
        &input.plan_buckets,
    )?;

    // Overlap bins and buckets.
    let mut bins = vec![0u64; OVERLAP_BINS.len()];
    for c in checks {
        if let Some(i) = overlap_bin(c.overlap_ab.min(c.overlap_ba)) {
            bins[i] += 1;
        }
    }
    let bin_labels = overlap_labels();
    let mut buckets: BTreeMap<u32, u64> = BTreeMap::new();
    for c in checks {
        *buckets.entry(c.bucket).or_default() += 1;
    }
    html.push_str("<h2>Checked pairs</h2><div class=plots>");
    html.push_str(&svg::bars(
        "checked pairs per overlap bin (min of both ways)",
        "overlap",
        &bin_labels.iter().cloned().zip(bins.iter().copied()).collect::<Vec<_>>(),
    ));
    let bucket_items: Vec<(String, u64)> =
        buckets.iter().rev().map(|(b, n)| (format!("512x{b}"), *n)).collect();
    html.push_str(&svg::bars("checked pairs per bucket", "bucket", &bucket_items));
    html.push_str("</div>");
    Table {
        name: "overlap_bins".into(),
        columns: vec![
            ("bin".into(), Col::Str(bin_labels.clone())),
            ("pairs".into(), Col::I64(bins.iter().map(|&b| b as i64).collect())),
        ],
    }
    .write(dir)?;
    Table {
        name: "buckets".into(),
        columns: vec![
            ("bucket".into(), Col::Str(bucket_items.iter().map(|b| b.0.clone()).collect())),
            ("pairs".into(), Col::I64(bucket_items.iter().map(|b| b.1 as i64).collect())),
        ],
    }
    .write(dir)?;

    // Flags.
    let gcr = checks.iter().filter(|c| c.gcr_applies).count();
    let fr = flag_fractions(checks);
    html.push_str(
        "<h2>Flags</h2><table><tr><th class=l>flag</th><th>pairs</th><th>fraction</th></tr>",
    );
    let mut flag_counts = Vec::new();
    for (fl, frac) in &fr {
        let n = checks.iter().filter(|c| c.has(*fl)).count();
        flag_counts.push(n as i64);
        let cls = if n > 0 { " class=bad" } else { "" };
        let _ = write!(
            html,
            "<tr><td class=l>{}</td><td{cls}>{n}</td><td>{}</td></tr>",
            fl.name(),
            f(*frac)
        );
    }
    let _ = write!(
        html,
        "</table><p>GCR terms apply (more than 50 valid correspondences): {gcr} of {} pairs.</p>",
        checks.len()
    );
    Table {
        name: "flags".into(),
        columns: vec![
            ("flag".into(), Col::Str(Flag::ALL.iter().map(|f| f.name().to_owned()).collect())),
            ("pairs".into(), Col::I64(flag_counts)),
            ("fraction".into(), Col::F64(fr.iter().map(|x| x.1).collect())),
        ],
    }
    .write(dir)?;

    // Error plots.
    let rot_r: Vec<f64> = checks.iter().map(|c| c.recovery.robust_rot_err_deg).collect();
    let rot_p: Vec<f64> = checks.iter().map(|c| c.recovery.paper_rot_err_deg).collect();
    let tr_r: Vec<f64> = checks.iter().map(|c| c.recovery.robust_trans_err_deg).collect();
    let tr_p: Vec<f64> = checks.iter().map(|c| c.recovery.paper_trans_err_deg).collect();
    let derr: Vec<f64> = checks.iter().map(|c| c.median_rel_depth_err * 100.0).collect();
    let cons: Vec<f64> = checks.iter().map(|c| c.depth_consistency).collect();
    const NB: usize = 20;
    let hists: [(&str, &str, &[f64], f64); 4] = [
        ("robust rotation error", "degrees", &rot_r, 2.0),
        ("robust translation error", "degrees", &tr_r, 10.0),
        ("median relative depth error", "percent", &derr, 1.0),
        ("depth consistency ratio", "ratio", &cons, 1.0),
    ];
    html.push_str("<h2>Checker errors</h2><div class=plots>");
    let mut hname = Vec::new();
    let mut hbin = Vec::new();
    let mut hcount = Vec::new();
    for (title, unit, vals, xmax) in hists {
        let counts = svg::histogram_counts(vals, NB, xmax);
        html.push_str(&svg::histogram(title, unit, &counts, xmax));
        for (i, c) in counts.iter().enumerate() {
            hname.push(title.to_owned());
            hbin.push(i as f64 * xmax / NB as f64);
            hcount.push(*c as i64);
        }
    }
    html.push_str(&svg::cumulative(
        "rotation error, cumulative",
        "degrees",
        &[("paper", &rot_p), ("robust", &rot_r)],
        5.0,
    ));
    html.push_str(&svg::cumulative(
        "translation error, cumulative",
        "degrees",
        &[("paper", &tr_p), ("robust", &tr_r)],
        20.0,
    ));
    html.push_str("</div>");
    Table {
        name: "error_hist".into(),
        columns: vec![
            ("plot".into(), Col::Str(hname)),
            ("bin_lo".into(), Col::F64(hbin)),
            ("pairs".into(), Col::I64(hcount)),
        ],
    }
    .write(dir)?;

    // AUC.
    let auc = auc_rows(checks)?;
    html.push_str(
        "<h2>Recovered poses: AUC (max of rotation and translation error)</h2>\
        <table><tr><th class=l>mode</th><th>AUC@5</th><th>AUC@10</th><th>AUC@20</th></tr>",
    );
    for (m, a) in &auc {
        let _ = write!(
            html,
            "<tr><td class=l>{m}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td></tr>",
            a[0], a[1], a[2]
        );
    }
    html.push_str("</table>");
    Table {
        name: "auc".into(),
        columns: vec![
            ("mode".into(), Col::Str(auc.iter().map(|a| a.0.clone()).collect())),
            ("auc5".into(), Col::F64(auc.iter().map(|a| a.1[0]).collect())),
            ("auc10".into(), Col::F64(auc.iter().map(|a| a.1[1]).collect())),
            ("auc20".into(), Col::F64(auc.iter().map(|a| a.1[2]).collect())),
        ],
    }
    .write(dir)?;

    // Gallery.
    html.push_str("<h2>Worst pairs</h2>");
    for g in &input.gallery {
        let c = &g.check;
        let _ = write!(
            html,
            "<div class=pair><b>{} → {}</b> flags: <span class=bad>{}</span>; overlap {} / {}; \
             consistency {}; valid correspondences {}; robust rotation error {}°",
            c.view_a,
            c.view_b,
            if c.flags == 0 { "none".to_owned() } else { c.flag_names() },
            f(c.overlap_ab),
            f(c.overlap_ba),
            f(c.depth_consistency),
            c.valid_corr,
            f(c.recovery.robust_rot_err_deg)
        );
        let (wa, ha, rgb_a) = &g.image_a;
        let (wb, hb, rgb_b) = &g.image_b;
        let gap = 8usize;
        let (tw, th) = (wa + gap + wb, (*ha).max(*hb));
        let _ = write!(
            html,
            "<div style=\"position:relative;width:{tw}px;height:{th}px\">\
             <img src=\"{}\" width=\"{wa}\" height=\"{ha}\" style=\"position:absolute;left:0;top:0\">\
             <img src=\"{}\" width=\"{wb}\" height=\"{hb}\" \
             style=\"position:absolute;left:{}px;top:0\">\
             <svg width=\"{tw}\" height=\"{th}\" viewBox=\"0 0 {tw} {th}\" \
             style=\"position:absolute;left:0;top:0\">",
            jpeg_data_uri(*wa, *ha, rgb_a)?,
            jpeg_data_uri(*wb, *hb, rgb_b)?,
            wa + gap
        );
        for (k, (pa, pb)) in g.lines.iter().enumerate() {
            let colour = ["#ff0", "#0ff", "#f0f", "#0f0"][k % 4];
            let _ = write!(
                html,
                "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{colour}\" \
                 stroke-width=\"1\" stroke-opacity=\"0.8\"/>",
                pa[0],
                pa[1],
                pb[0] + (wa + gap) as f64,
                pb[1]
            );
        }
        html.push_str("</svg></div>");
        html.push_str("</div>");
    }
    Table {
        name: "worst".into(),
        columns: vec![
            (
                "view_a".into(),
                Col::Str(input.gallery.iter().map(|g| g.check.view_a.clone()).collect()),
            ),
            (
                "view_b".into(),
                Col::Str(input.gallery.iter().map(|g| g.check.view_b.clone()).collect()),
            ),
            (
                "flags".into(),
                Col::Str(input.gallery.iter().map(|g| g.check.flag_names()).collect()),
            ),
            (
                "robust_error_deg".into(),
                Col::F64(input.gallery.iter().map(|g| robust_error(&g.check)).collect()),
            ),
        ],
    }
    .write(dir)?;
    crate::table::write_checks(&dir.join("checks.parquet"), checks)?;
    html.push_str("</body></html>\n");
    let path = dir.join("report.html");
    std::fs::write(&path, html).map_err(|source| QaError::Io { path, source })?;
    markdown_summary(checks)
}

/// The markdown summary printed by `geloc check` and `geloc report`: flag counts, GCR
/// applicability and AUC of the recovered poses.
pub fn markdown_summary(checks: &[PairCheck]) -> Result<String, QaError> {
    let mut md = String::new();
    let _ = writeln!(md, "{} pairs checked.\n", checks.len());
    let _ = writeln!(md, "| flag | pairs | fraction |\n|---|---|---|");
    for (fl, frac) in flag_fractions(checks) {
        let n = checks.iter().filter(|c| c.has(fl)).count();
        let _ = writeln!(md, "| {} | {n} | {} |", fl.name(), f(frac));
    }
    let gcr = checks.iter().filter(|c| c.gcr_applies).count();
    let _ = writeln!(
        md,
        "\nGCR terms apply (> 50 valid correspondences): {gcr} of {} pairs.\n",
        checks.len()
    );
    let _ = writeln!(md, "| mode | AUC@5 | AUC@10 | AUC@20 |\n|---|---|---|---|");
    for (m, a) in auc_rows(checks)? {
        let _ = writeln!(md, "| {m} | {:.4} | {:.4} | {:.4} |", a[0], a[1], a[2]);
    }
    Ok(md)
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The views-per-dataset and views-per-scene tables (HTML and `datasets`, `scenes`, `skips`
/// parquet).
fn views_sections(html: &mut String, dir: &Path, sc: &[SceneStat]) -> Result<(), QaError> {
    let ds = dataset_stats(sc);
    html.push_str(
        "<h2>Views per dataset</h2><table><tr><th class=l>dataset</th><th>scenes</th>\
         <th>scenes skipped</th><th>views</th><th>frames skipped</th>\
         <th class=l>skipped (reason: n)</th><th>views with depth</th><th>valid depth</th>\
         <th>depth min</th><th>depth max</th><th>metric</th></tr>",
    );
    for d in &ds {
        let t = &d.totals;
        let _ = write!(
            html,
            "<tr><td class=l>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td class=l>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&t.dataset),
            d.scenes,
            d.scenes_skipped,
            t.views,
            t.skipped_total(),
            esc(&t.skip_text()),
            t.views_with_depth,
            f(t.depth_valid_frac()),
            f(t.depth_min),
            f(t.depth_max),
            if t.metric { "yes" } else { "no" }
        );
    }
    html.push_str("</table>");
    let tot = |g: &dyn Fn(&DatasetStat) -> i64| Col::I64(ds.iter().map(g).collect());
    Table {
        name: "datasets".into(),
        columns: vec![
            ("dataset".into(), Col::Str(ds.iter().map(|d| d.totals.dataset.clone()).collect())),
            ("scenes".into(), tot(&|d| d.scenes as i64)),
            ("scenes_skipped".into(), tot(&|d| d.scenes_skipped as i64)),
            ("views".into(), tot(&|d| d.totals.views as i64)),
            ("frames_skipped".into(), tot(&|d| d.totals.skipped_total() as i64)),
            ("skip_reasons".into(), Col::Str(ds.iter().map(|d| d.totals.skip_text()).collect())),
            ("views_with_depth".into(), tot(&|d| d.totals.views_with_depth as i64)),
            (
                "depth_valid_frac".into(),
                Col::F64(ds.iter().map(|d| d.totals.depth_valid_frac()).collect()),
            ),
            ("depth_min".into(), Col::F64(ds.iter().map(|d| d.totals.depth_min).collect())),
            ("depth_max".into(), Col::F64(ds.iter().map(|d| d.totals.depth_max).collect())),
            ("metric".into(), tot(&|d| i64::from(d.totals.metric))),
        ],
    }
    .write(dir)?;

    html.push_str(
        "<h2>Views per scene</h2><table><tr><th class=l>dataset</th>\
        <th class=l>scene</th><th class=l>split</th><th>views</th>\
        <th class=l>skipped (reason: n)</th><th>valid depth</th><th>depth min</th>\
        <th>depth max</th><th>metric</th></tr>",
    );
    for s in sc {
        let skipped = if s.scene_skipped {
            format!("scene skipped; {}", s.skip_text())
        } else {
            s.skip_text()
        };
        let _ = write!(
            html,
            "<tr><td class=l>{}</td><td class=l>{}</td><td class=l>{}</td><td>{}</td>\
             <td class=l>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&s.dataset),
            esc(&s.scene),
            esc(&s.split),
            s.views,
            esc(&skipped),
            f(s.depth_valid_frac()),
            f(s.depth_min),
            f(s.depth_max),
            if s.metric { "yes" } else { "no" }
        );
    }
    html.push_str("</table>");
    let per = |g: &dyn Fn(&SceneStat) -> i64| Col::I64(sc.iter().map(g).collect());
    Table {
        name: "scenes".into(),
        columns: vec![
            ("dataset".into(), Col::Str(sc.iter().map(|s| s.dataset.clone()).collect())),
            ("scene".into(), Col::Str(sc.iter().map(|s| s.scene.clone()).collect())),
            ("split".into(), Col::Str(sc.iter().map(|s| s.split.clone()).collect())),
            ("views".into(), per(&|s| s.views as i64)),
            ("skipped".into(), per(&|s| s.skipped_total() as i64)),
            ("skip_reasons".into(), Col::Str(sc.iter().map(|s| s.skip_text()).collect())),
            ("scene_skipped".into(), per(&|s| i64::from(s.scene_skipped))),
            ("views_with_depth".into(), per(&|s| s.views_with_depth as i64)),
            (
                "depth_valid_frac".into(),
                Col::F64(sc.iter().map(|s| s.depth_valid_frac()).collect()),
            ),
            ("depth_min".into(), Col::F64(sc.iter().map(|s| s.depth_min).collect())),
            ("depth_max".into(), Col::F64(sc.iter().map(|s| s.depth_max).collect())),
            ("metric".into(), per(&|s| i64::from(s.metric))),
        ],
    }
    .write(dir)?;
    let skips: Vec<(&SceneStat, &(String, u64))> =
        sc.iter().flat_map(|s| s.skipped.iter().map(move |r| (s, r))).collect();
    Table {
        name: "skips".into(),
        columns: vec![
            ("dataset".into(), Col::Str(skips.iter().map(|x| x.0.dataset.clone()).collect())),
            ("scene".into(), Col::Str(skips.iter().map(|x| x.0.scene.clone()).collect())),
            ("reason".into(), Col::Str(skips.iter().map(|x| x.1 .0.clone()).collect())),
            ("frames".into(), Col::I64(skips.iter().map(|x| x.1 .1 as i64).collect())),
        ],
    }
    .write(dir)
}

/// A per-dataset count table (datasets x labels, with a total row), a bar plot of the totals,
/// and the parquet table `<name>.parquet` (dataset, `<label_col>`, `<count_name>`; long form).
/// Nothing in the HTML (an empty table) when `rows` is empty.
#[allow(clippy::too_many_arguments)]
fn count_section(
    html: &mut String,
    dir: &Path,
    title: &str,
    xlabel: &str,
    count_name: &str,
    name: &str,
    label_col: &str,
    rows: &[CountRow],
) -> Result<(), QaError> {
    Table {
        name: name.into(),
        columns: vec![
            ("dataset".into(), Col::Str(rows.iter().map(|r| r.dataset.clone()).collect())),
            (label_col.into(), Col::Str(rows.iter().map(|r| r.label.clone()).collect())),
            (count_name.into(), Col::I64(rows.iter().map(|r| r.count as i64).collect())),
        ],
    }
    .write(dir)?;
    if rows.is_empty() {
        return Ok(());
    }
    // Labels in first-seen order (the producers emit them in bin / bucket order).
    let mut labels: Vec<&str> = Vec::new();
    for r in rows {
        if !labels.contains(&r.label.as_str()) {
            labels.push(&r.label);
        }
    }
    let mut by_ds: BTreeMap<&str, BTreeMap<&str, u64>> = BTreeMap::new();
    for r in rows {
        *by_ds.entry(&r.dataset).or_default().entry(&r.label).or_default() += r.count;
    }
    let _ = write!(html, "<h2>{}</h2><table><tr><th class=l>dataset</th>", esc(title));
    for l in &labels {
        let _ = write!(html, "<th>{}</th>", esc(l));
    }
    html.push_str("</tr>");
    let mut totals = vec![0u64; labels.len()];
    for (d, m) in &by_ds {
        let _ = write!(html, "<tr><td class=l>{}</td>", esc(d));
        for (i, l) in labels.iter().enumerate() {
            let n = m.get(l).copied().unwrap_or(0);
            totals[i] += n;
            let _ = write!(html, "<td>{n}</td>");
        }
        html.push_str("</tr>");
    }
    html.push_str("<tr><th class=l>total</th>");
    for n in &totals {
        let _ = write!(html, "<th>{n}</th>");
    }
    html.push_str("</tr></table><div class=plots>");
    let items: Vec<(String, u64)> =
        labels.iter().map(|l| (*l).to_owned()).zip(totals.iter().copied()).collect();
    html.push_str(&svg::bars(&format!("{count_name}, all datasets"), xlabel, &items));
    html.push_str("</div>");
    Ok(())
}
