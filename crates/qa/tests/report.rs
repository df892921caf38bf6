#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The report: self-contained HTML whose numbers equal the parquet tables beside it, and that
//! renders in headless Chromium (screenshot not blank).

use std::path::Path;
use std::process::Command;

use geloc_qa::report::{
    auc_rows, gallery_lines, scene_stats, worst_pairs, write_report, GalleryItem, ReportInput,
};
use geloc_qa::synthetic::{synth_set, Fault};
use geloc_qa::tables::{Col, Table};
use geloc_qa::{check_pair, Flag, QaConfig};
use geloc_synth::Rig;

fn build(dir: &Path) -> ReportInput {
    let s =
        synth_set("synth", "s0", Rig::Orbit, 6, 192, 144, 7, true, Fault::CorruptDepth(2)).unwrap();
    let cfg = QaConfig::default();
    let checks: Vec<_> = s
        .chain(1)
        .into_iter()
        .map(|(i, j)| check_pair(&s.views[i], &s.views[j], 144, None, &cfg).unwrap())
        .collect();
    let gallery = worst_pairs(&checks, 2)
        .into_iter()
        .map(|k| {
            let (i, j) = s.chain(1)[k];
            GalleryItem {
                check: checks[k].clone(),
                image_a: (192, 144, s.rgb[i].clone()),
                image_b: (192, 144, s.rgb[j].clone()),
                lines: gallery_lines(&s.views[i], &s.views[j], 30),
            }
        })
        .collect();
    let input = ReportInput {
        title: "test report".into(),
        scenes: scene_stats(&s.views),
        checks,
        gallery,
        ..Default::default()
    };
    write_report(dir, &input).unwrap();
    input
}

#[test]
fn html_is_offline_and_numbers_equal_the_tables() {
    let dir = tempfile::tempdir().unwrap();
    let input = build(dir.path());
    let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    // Self-contained: no scripts, no external resources.
    assert!(!html.contains("<script"));
    let without_ns = html.replace("http://www.w3.org/2000/svg", "");
    assert!(!without_ns.contains("http://") && !without_ns.contains("https://"));
    assert_eq!(html.matches("data:image/jpeg;base64,").count(), 4);
    // Flag counts.
    let flags = Table::read(&dir.path().join("flags.parquet")).unwrap();
    let (Some(Col::Str(names)), Some(Col::I64(counts))) = (flags.col("flag"), flags.col("pairs"))
    else {
        panic!("flags table columns")
    };
    for (f, (name, n)) in Flag::ALL.iter().zip(names.iter().zip(counts)) {
        assert_eq!(f.name(), name);
        let expected = input.checks.iter().filter(|c| c.has(*f)).count() as i64;
        assert_eq!(*n, expected);
        assert!(html.contains(&format!("<td class=l>{name}</td><td")), "{name}");
    }
    assert!(counts[2] > 0, "the corrupted depth map must be flagged");
    // AUC values as shown.
    let auc = Table::read(&dir.path().join("auc.parquet")).unwrap();
    let Some(Col::F64(a5)) = auc.col("auc5") else { panic!("auc5") };
    let rows = auc_rows(&input.checks).unwrap();
    for (k, (mode, v)) in rows.iter().enumerate() {
        assert_eq!(a5[k], v[0]);
        assert!(html.contains(&format!("<td class=l>{mode}</td><td>{:.4}</td>", v[0])));
    }
    // Scenes table.
    let scenes = Table::read(&dir.path().join("scenes.parquet")).unwrap();
    assert_eq!(scenes.col("views"), Some(&Col::I64(vec![6])));
    // Overlap bins sum to the pair count.
    let bins = Table::read(&dir.path().join("overlap_bins.parquet")).unwrap();
    let Some(Col::I64(b)) = bins.col("pairs") else { panic!("bins") };
    assert_eq!(b.iter().sum::<i64>(), input.checks.len() as i64);
}

#[test]
fn report_renders_in_headless_chromium() {
    let chromium = ["chromium", "chromium-browser"]
        .into_iter()
        .find(|c| Command::new(c).arg("--version").output().is_ok_and(|o| o.status.success()));
    let Some(chromium) = chromium else {
        assert!(
            std::env::var_os("GELOC_REQUIRE_CHROMIUM").is_none(),
            "GELOC_REQUIRE_CHROMIUM is set but chromium is not installed"
        );
        eprintln!("chromium not installed: skipping the screenshot check");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    build(dir.path());
    let png = dir.path().join("shot.png");
    let out = Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--hide-scrollbars",
            "--window-size=1200,2400",
        ])
        .arg(format!("--screenshot={}", png.display()))
        .arg(format!("file://{}", dir.path().join("report.html").display()))
        .output()
        .unwrap();
    assert!(png.exists(), "no screenshot: {}", String::from_utf8_lossy(&out.stderr));
    let img = image::open(&png).unwrap().to_rgb8();
    let non_white = img.pixels().filter(|p| p.0.iter().any(|&c| c < 200)).count();
    let total = (img.width() * img.height()) as usize;
    // Text, plots and the gallery images cover a real part of the page.
    assert!(non_white * 100 > total, "screenshot nearly blank: {non_white} of {total}");
}
