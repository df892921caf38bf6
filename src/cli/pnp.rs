//! `geloc pnp`: solve every problem of a PNPB file with the weighted RANSAC of
//! geloc-corr3d2d and write one CSV row per problem.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, ValueEnum};
use geloc_corr3d2d::{
    parse_pnpb, solve_batch_timed, with_threads, PnpInput, PnpOutcome, RansacConfig,
};

const AFTER_HELP: &str = "\
Example:
  geloc pnp --input data/pnp_o60_informative.pnpb --mode robust --threads 1 --out robust.csv

Input: PNPB v1 (shared/bench/pnp/README.md). Each problem is solved with the camera-1 points
X1, the observed pixels x2, K2, the weights w and the prior (R_prior, t_prior); its seed is the
record's seed field mixed with --seed, so results do not depend on --threads.

Output CSV columns: index, seed, status (solved | not_applicable_too_few |
not_applicable_no_hypothesis | error), stop (max_iterations | confident | empty), r00..r22
(rotation, row-major), t0..t2 (X2 = R X1 + t), num_inliers, iterations, score, time_us (wall
time of the solve of that problem, excluding file parsing). Rows without a pose carry NaN.

Exit codes: 0 ok (also when some problems are not applicable), 2 bad usage or bad input.";

/// RANSAC mode.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum ModeArg {
    /// Paper algorithm 1 (6-point EPnP, 50 iterations, no refinement).
    Paper,
    /// P3P, local optimisation, guarded refit (default).
    Robust,
}

/// Arguments of `geloc pnp`.
#[derive(Debug, Args)]
#[command(after_help = AFTER_HELP)]
pub struct PnpArgs {
    /// PNPB v1 file of problems.
    #[arg(long)]
    input: PathBuf,
    /// Algorithm.
    #[arg(long, value_enum, default_value_t = ModeArg::Robust)]
    mode: ModeArg,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Base seed mixed into every problem's seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// RANSAC iterations.
    #[arg(long, default_value_t = 50)]
    iterations: usize,
    /// Inlier threshold, pixels.
    #[arg(long, default_value_t = 2.0)]
    threshold: f64,
    /// Robust mode: PROSAC over the weight ranking.
    #[arg(long)]
    prosac: bool,
    /// Robust mode: do not refine and score the prior as a hypothesis (ablation).
    #[arg(long)]
    no_prior_hypothesis: bool,
    /// Output CSV file.
    #[arg(long)]
    out: PathBuf,
}

/// Run `geloc pnp`.
pub fn run(args: PnpArgs) -> anyhow::Result<ExitCode> {
    let bytes =
        std::fs::read(&args.input).with_context(|| format!("reading {}", args.input.display()))?;
    let problems =
        parse_pnpb(&bytes).with_context(|| format!("parsing {}", args.input.display()))?;
    drop(bytes);
    let base = match args.mode {
        ModeArg::Paper => RansacConfig::paper(),
        ModeArg::Robust => RansacConfig::robust(),
    };
    let cfg = RansacConfig {
        max_iterations: args.iterations,
        threshold_px: args.threshold,
        prosac: args.prosac,
        prior_hypothesis: base.prior_hypothesis && !args.no_prior_hypothesis,
        ..base
    };
    let mut priors = Vec::with_capacity(problems.len());
    for (i, p) in problems.iter().enumerate() {
        priors.push(p.prior().with_context(|| format!("problem {i}: prior pose"))?);
    }
    let inputs: Vec<PnpInput<'_>> = problems
        .iter()
        .zip(&priors)
        .map(|(p, prior)| PnpInput {
            points: &p.x1,
            pixels: &p.x2,
            weights: &p.w,
            k: p.k2,
            prior: Some(*prior),
        })
        .collect();
    let seeds: Vec<u64> =
        problems.iter().map(|p| geloc_corr3d2d::problem_seed(args.seed, p.seed)).collect();
    let results = with_threads(args.threads, || solve_batch_timed(&inputs, &seeds, &cfg))??;

    let mut csv = String::from(
        "index,seed,status,stop,r00,r01,r02,r10,r11,r12,r20,r21,r22,t0,t1,t2,num_inliers,\
         iterations,score,time_us\n",
    );
    let (mut solved, mut errors) = (0usize, 0usize);
    for (i, (p, res)) in problems.iter().zip(&results).enumerate() {
        let nan9 = ["NaN"; 9].join(",");
        let nan3 = ["NaN"; 3].join(",");
        let (status, stop, r, t, inl, it, score) = match &res.outcome {
            Ok(PnpOutcome::Solved(s)) => {
                solved += 1;
                let rm = s.pose.rotation();
                let tv = s.pose.translation();
                let r: Vec<String> = (0..3)
                    .flat_map(|a| (0..3).map(move |b| (a, b)))
                    .map(|(a, b)| rm[(a, b)].to_string())
                    .collect();
                let t: Vec<String> = tv.iter().map(|v| v.to_string()).collect();
                (
                    "solved",
                    s.stop.as_str(),
                    r.join(","),
                    t.join(","),
                    s.num_inliers,
                    s.iterations,
                    s.score.to_string(),
                )
            }
            Ok(PnpOutcome::NotApplicable(na)) => {
                (na.as_str(), "", nan9, nan3, 0, 0, "NaN".to_string())
            }
            Err(e) => {
                errors += 1;
                eprintln!("problem {i} (seed {}): {e}", p.seed);
                ("error", "", nan9, nan3, 0, 0, "NaN".to_string())
            }
        };
        writeln!(
            csv,
            "{i},{},{status},{stop},{r},{t},{inl},{it},{score},{:.1}",
            p.seed, res.micros
        )?;
    }
    std::fs::write(&args.out, csv).with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!(
        "{} problems: {solved} solved, {} not applicable, {errors} errors -> {}",
        problems.len(),
        problems.len() - solved - errors,
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
