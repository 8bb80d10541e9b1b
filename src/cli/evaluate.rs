//! `gearbox-diag evaluate`: a model against fresh runs; writes a Markdown report, its JSON and
//! PNG plots (confusion matrices, accuracy vs SNR, depth estimates) to a folder.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use clap::Args;

use crate::learn::evaluate::novelty::NoveltyProtocol;
use plotters::prelude::*;

use super::markdown::matrix_md;
use super::train::progress_bar;
use crate::learn::evaluate::protocol::{
    evaluate_model, evaluate_speed_errors, AcquisitionRanges, EvaluationConfig, EvaluationReport,
    PairMatrix, TestSetReport,
};
use crate::learn::evaluate::speed_errors::{SpeedCondition, SpeedErrorRow, SPEED_ERROR_SNR_DB};
use crate::learn::metrics::ConfusionMatrix;
use crate::learn::{default_model, DiagnosisModel};
use crate::model_io::ModelFileIo;

/// Arguments of `evaluate`.
#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// Model file (default: the model compiled into the binary).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Folder for report.md, report.json and the PNG plots (created if missing).
    #[arg(long, default_value = "evaluation")]
    pub out: PathBuf,
    /// Evaluation settings (TOML; every field optional).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Test runs per class (overrides the settings).
    #[arg(long)]
    pub runs_per_class: Option<usize>,
    /// Seed of the test runs (overrides the settings).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Skip the per-feature-set models (the slowest part).
    #[arg(long)]
    pub no_set_models: bool,
    /// Skip section 1, the split comparison on the model's training runs (quadratic in their
    /// windows: the slowest part for a recipe of long records).
    #[arg(long)]
    pub no_split_comparison: bool,
    /// Only section 8 (the speed omitted or given off), on freshly simulated runs: writes
    /// report.md and report.json to `--out`.
    #[arg(long)]
    pub speed_errors_only: bool,
    /// Leave one load out on labelled recordings instead: a training configuration with a
    /// `[recordings]` section (its settings are used) or a manifest (default settings). Writes
    /// report.md and report.json to `--out`; `--model` and the other options are not used.
    #[arg(long)]
    pub recordings: Option<PathBuf>,
    /// Window lengths to compare with `--recordings`, comma separated (default: the
    /// configuration's `recordings.window_samples`).
    #[arg(long, value_delimiter = ',')]
    pub window_samples: Vec<usize>,
    /// With `--recordings`: measure healthy-only detection instead, trained on the healthy
    /// recordings of these groups (comma separated, e.g. load_0,load_20,load_50,load_80) and
    /// tested on every other group.
    #[arg(long, value_delimiter = ',', requires = "recordings")]
    pub novelty_train_groups: Vec<String>,
    /// Target false-alarm rate per window of the healthy-only evaluation.
    #[arg(long, default_value_t = 0.01)]
    pub false_alarm_rate: f64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `evaluate`.
pub fn run(args: &EvaluateArgs) -> Result<(), String> {
    if let (Some(path), false) = (&args.recordings, args.novelty_train_groups.is_empty()) {
        let protocol = NoveltyProtocol {
            train_groups: args.novelty_train_groups.clone(),
            false_alarm_rate: args.false_alarm_rate,
        };
        return super::evaluate_novelty::run(&protocol, &args.window_samples, &args.out, path);
    }
    if let Some(path) = &args.recordings {
        return run_on_recordings(args, path);
    }
    let model = match &args.model {
        Some(p) => DiagnosisModel::load(p).map_err(|e| e.to_string())?,
        None => default_model(),
    };
    if model.healthy_only().is_some() {
        return Err(format!(
            "{} is a healthy-only model: `evaluate` scores classifiers; its threshold and its \
             false-alarm and detection rates were measured at training (the training report, \
             `GET /model`), and `evaluate --recordings ... --novelty-train-groups ...` compares \
             healthy-only scorers",
            model.name()
        ));
    }
    let mut eval: EvaluationConfig = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| format!("cannot read {}: {e}", p.display()))?;
            toml::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?
        }
        None => EvaluationConfig::default(),
    };
    if let Some(n) = args.runs_per_class {
        eval.runs_per_class = n;
    }
    if let Some(s) = args.seed {
        eval.seed = s;
    }
    if args.no_set_models {
        eval.per_set_models = false;
    }
    if args.no_split_comparison {
        eval.split_comparison = false;
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let cancel = AtomicBool::new(false);
    if args.speed_errors_only {
        return run_speed_errors_only(args, &model, &eval, &cancel);
    }
    let report = evaluate_model(&model, &eval, &progress_bar(args.quiet), &cancel)
        .map_err(|e| e.to_string())?;
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    write(&args.out.join("report.json"), &json)?;
    plot_confusion(
        &args.out.join("confusion_all.png"),
        &report.clean.metrics.confusion,
        "All classes, clean fresh runs, per window",
    )?;
    for (i, p) in report.clean.pairs_window.iter().enumerate() {
        plot_confusion(
            &args.out.join(format!("confusion_pair{}.png", i + 1)),
            &pair_as_confusion(p),
            &format!(
                "{} vs {}, clean fresh runs, per window",
                p.pair[0], p.pair[1]
            ),
        )?;
    }
    plot_snr(&args.out.join("accuracy_vs_snr.png"), &report)?;
    plot_depth(&args.out.join("depth.png"), &report)?;
    let md = markdown(&report, &model, args);
    write(&args.out.join("report.md"), &md)?;
    eprintln!(
        "wrote {} (report.md, report.json, PNGs) in {:.0} s",
        args.out.display(),
        report.seconds
    );
    Ok(())
}

/// `evaluate --speed-errors-only`: section 8 alone, with the command line echoed.
fn run_speed_errors_only(
    args: &EvaluateArgs,
    model: &DiagnosisModel,
    eval: &EvaluationConfig,
    cancel: &AtomicBool,
) -> Result<(), String> {
    let t0 = std::time::Instant::now();
    let rows = evaluate_speed_errors(model, eval, cancel).map_err(|e| e.to_string())?;
    let json = serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())?;
    write(&args.out.join("report.json"), &json)?;
    let mut s = format!(
        "# Speed not given exactly: {} {}\n\nMade with `gearbox-diag {}` in {:.0} s: {} test \
         runs per class, seed {}, records of {} s.\n",
        model.name(),
        model.version(),
        std::env::args().skip(1).collect::<Vec<_>>().join(" "),
        t0.elapsed().as_secs_f64(),
        eval.runs_per_class,
        eval.seed,
        eval.record_s
    );
    if let Some(a) = &eval.acquisition {
        let _ = writeln!(s, "\n{}", acquisition_line(a));
    }
    speed_errors_table(&mut s, &rows);
    write(&args.out.join("report.md"), &s)?;
    eprintln!("wrote {} (report.md, report.json)", args.out.display());
    Ok(())
}

/// Section 8's table: one row per condition, one column per SNR.
fn speed_errors_table(s: &mut String, rows: &[SpeedErrorRow]) {
    let _ = writeln!(
        s,
        "\nHealthy-vs-cracked accuracy per record through `DiagnosisModel::diagnose` (the path of \
         a request), the speed sent as the row says; a refused record (422) counts as wrong. In \
         brackets: records refused, healthy records called cracked. Last column: the largest \
         relative error of the speed used, over every SNR.\n"
    );
    let snr_name = |snr: Option<f64>| snr.map_or("clean".to_owned(), |d| format!("{d} dB"));
    let header: Vec<String> = SPEED_ERROR_SNR_DB.iter().map(|&d| snr_name(d)).collect();
    let _ = writeln!(
        s,
        "| speed sent | {} | speed error |\n|---|{}---|",
        header.join(" | "),
        "---|".repeat(header.len())
    );
    let mut groups: Vec<(f64, SpeedCondition)> = Vec::new();
    for r in rows {
        if !groups.contains(&(r.drift, r.condition)) {
            groups.push((r.drift, r.condition));
        }
    }
    for (drift, condition) in groups {
        let of: Vec<&SpeedErrorRow> = rows
            .iter()
            .filter(|r| r.condition == condition && r.drift == drift)
            .collect();
        let cells: Vec<String> = SPEED_ERROR_SNR_DB
            .iter()
            .map(|&snr| match of.iter().find(|r| r.snr_db == snr) {
                Some(r) => format!(
                    "{} ({}, {})",
                    pct(r.accuracy()),
                    r.refused,
                    r.healthy_called_cracked
                ),
                None => "-".to_owned(),
            })
            .collect();
        let error = of.iter().fold(0.0_f64, |m, r| m.max(r.max_speed_error));
        let label = match (drift > 0.0, condition) {
            (false, c) => c.label(),
            (true, SpeedCondition::True) => {
                format!(
                    "drift +-{:.0} % within the record, mean speed given",
                    100.0 * drift
                )
            }
            (true, c) => format!(
                "drift +-{:.0} % within the record, {}",
                100.0 * drift,
                c.label()
            ),
        };
        let _ = writeln!(s, "| {label} | {} | {error:.1e} |", cells.join(" | "));
    }
}

/// Section 8: the speed omitted or given off.
fn speed_errors_md(s: &mut String, r: &EvaluationReport) {
    if r.speed_errors.is_empty() {
        return;
    }
    let _ = writeln!(s, "\n## 8. Speed not given exactly");
    speed_errors_table(s, &r.speed_errors);
}

/// `evaluate --recordings`: leave one group out, with the command line echoed in the report.
fn run_on_recordings(args: &EvaluateArgs, path: &Path) -> Result<(), String> {
    let lengths = if args.window_samples.is_empty() {
        String::new()
    } else {
        format!(
            " --window-samples {}",
            args.window_samples
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(",")
        )
    };
    let command = format!(
        "gearbox-diag evaluate --recordings {}{lengths} --out {}",
        path.display(),
        args.out.display()
    );
    super::evaluate_groups::run(path, &args.window_samples, &args.out, args.quiet, &command)
}

fn write(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn pct(x: f64) -> String {
    format!("{:.1} %", 100.0 * x)
}

fn pair_as_confusion(p: &PairMatrix) -> ConfusionMatrix {
    ConfusionMatrix {
        labels: vec![p.pair[0].clone(), format!("{} (cracked)", p.pair[1])],
        counts: p.counts.iter().map(|r| r.to_vec()).collect(),
    }
}

fn pair_md(p: &PairMatrix) -> String {
    format!(
        "| {} vs {} | verdict healthy | verdict cracked |\n|---|---:|---:|\n| {} | {} | {} |\n| {} | {} | {} |\n",
        p.pair[0], p.pair[1], p.pair[0], p.counts[0][0], p.counts[0][1], p.pair[1], p.counts[1][0], p.counts[1][1]
    )
}

fn set_row(s: &TestSetReport) -> String {
    let m = &s.metrics;
    let pairs: Vec<String> = s
        .pairs_window
        .iter()
        .zip(&s.pairs_record)
        .map(|(w, r)| format!("{} / {}", pct(w.accuracy()), pct(r.accuracy())))
        .collect();
    format!(
        "| {} | {} / {} | {} / {} | {} | {} |",
        s.name,
        pct(m.window_accuracy),
        pct(m.record_accuracy),
        pct(m.binary_window_accuracy),
        pct(m.binary_record_accuracy),
        pairs.join(" | "),
        pct(s.flagged_fraction)
    )
}

fn set_header(report: &EvaluationReport) -> String {
    let pairs: Vec<String> = report
        .clean
        .pairs_window
        .iter()
        .map(|p| format!("{} vs {} (window / record)", p.pair[0], p.pair[1]))
        .collect();
    format!(
        "| test set | all classes (window / record) | healthy vs cracked (window / record) | {} | windows flagged outside training range |\n|---|---:|---:|{}---:|\n",
        pairs.join(" | "),
        "---:|".repeat(pairs.len())
    )
}

/// The Markdown report: the setting, then one section per part of the protocol.
fn markdown(r: &EvaluationReport, model: &DiagnosisModel, args: &EvaluateArgs) -> String {
    let mut s = String::new();
    intro_md(&mut s, r, model, args);
    splits_md(&mut s, r);
    clean_md(&mut s, r);
    snr_md(&mut s, r);
    outside_md(&mut s, r);
    depth_md(&mut s, r);
    ranking_md(&mut s, r);
    set_fisher_md(&mut s, r);
    set_models_md(&mut s, r);
    speed_md(&mut s, r);
    speed_errors_md(&mut s, r);
    s
}

/// Title, command, the model and the fresh runs.
fn intro_md(s: &mut String, r: &EvaluationReport, model: &DiagnosisModel, args: &EvaluateArgs) {
    let p = model.payload();
    let t = &p.training;
    let _ = writeln!(
        s,
        "# Evaluation of model `{}` version `{}`\n",
        r.model, r.version
    );
    let _ = writeln!(
        s,
        "Command: `gearbox-diag evaluate{}{}{}{} --out {}{}`\n",
        args.model
            .as_ref()
            .map(|m| format!(" --model {}", m.display()))
            .unwrap_or_default(),
        args.config
            .as_ref()
            .map(|c| format!(" --config {}", c.display()))
            .unwrap_or_default(),
        args.seed
            .map(|n| format!(" --seed {n}"))
            .unwrap_or_default(),
        args.runs_per_class
            .map(|n| format!(" --runs-per-class {n}"))
            .unwrap_or_default(),
        args.out.display(),
        if args.no_set_models {
            " --no-set-models"
        } else {
            ""
        }
    );
    let _ = writeln!(
        s,
        "Model: {} classes ({}), {} selected features of {} ({}), C = {}, gamma = {:.4} ({} / d), {} support vectors, trained on {} runs / {} windows (seed {}).\n",
        p.classes.len(),
        p.classes.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", "),
        p.selected_features.len(),
        r.ranking.len(),
        p.selected_features.join(", "),
        t.hyper.c,
        t.hyper.gamma,
        t.gamma_scale,
        t.support_vectors,
        t.train_runs,
        t.train_windows,
        t.config.seed
    );
    if let Some(g) = model.metadata().gearbox {
        let pair = &g.pair;
        let _ = writeln!(
            s,
            "Gearbox: `{}`, {}/{} teeth, module {} mm, {:.1} degrees, face {} mm, contact ratio {:.3}, deepest root crack {:.2} mm (class depths: {}).\n",
            g.name,
            pair.pinion_teeth,
            pair.gear_teeth,
            pair.module_m * 1e3,
            pair.pressure_angle_rad.to_degrees(),
            pair.face_width_m * 1e3,
            g.contact_ratio,
            g.max_crack_depth_mm,
            p.classes
                .iter()
                .map(|c| format!("{:.2} mm", c.crack_depth_mm.unwrap_or(0.0)))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let _ = writeln!(
        s,
        "Fresh test runs: {} per class, seed {}, records of {} s ({} windows of {} s), speed and load drawn from the training ranges {:?} Hz and {:?} N m unless said otherwise. \"window\" figures score every 0.05 s window alone, \"record\" figures combine a record's windows (normalised geometric mean of the probabilities, as `POST /diagnose` does).\n",
        r.config.runs_per_class,
        r.config.seed,
        r.config.record_s,
        (r.config.record_s / t.config.window_s).round(),
        t.config.window_s,
        t.config.operating.speed_hz,
        t.config.operating.load_nm
    );
    if let Some(a) = &r.config.acquisition {
        let _ = writeln!(s, "{}\n", acquisition_line(a));
    }
}

/// The test records' acquisition chain, when the evaluation sets its own.
fn acquisition_line(a: &AcquisitionRanges) -> String {
    let rate = a.sample_rate_hz.map_or(String::new(), |r| {
        format!(" Sampled at {r} Hz and resampled to the model's rate by the service.")
    });
    format!(
        "Acquisition chain of the test records (not the recipe's): anti-alias passband edge {:?}, \
         transition {:?} of the sample rate, stopband attenuation {:?} dB (at most 8 dB: no \
         filter, a plain DAQ), drawn per run.{rate}",
        a.pass_edge, a.transition, a.attenuation_db
    )
}

/// Section 1: the paper's split vs a fair split.
fn splits_md(s: &mut String, r: &EvaluationReport) {
    let _ = writeln!(s, "## 1. The paper's split vs a fair split\n");
    if r.splits.is_empty() {
        let _ = writeln!(
            s,
            "Skipped (`--no-split-comparison`, or `split_comparison = false` in the evaluation \
             settings).\n"
        );
        return;
    }
    let _ = writeln!(s, "{}-fold cross-validation with the model's features; C and gamma are searched again on the training grid under each protocol (as a paper tunes on its own protocol); vote of the one-vs-one SVMs.\n", r.config.folds);
    let pairs: Vec<String> = r
        .splits
        .first()
        .map(|row| {
            row.pairs
                .iter()
                .map(|p| format!("{} vs {}", p.pair[0], p.pair[1]))
                .collect()
        })
        .unwrap_or_default();
    let _ = writeln!(
        s,
        "| protocol | runs | windows | all classes | {} |\n|---|---:|---:|---:|{}",
        pairs.join(" | "),
        "---:|".repeat(pairs.len())
    );
    for row in &r.splits {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            row.protocol,
            row.runs,
            row.windows,
            pct(row.accuracy),
            row.pairs
                .iter()
                .map(|p| pct(p.accuracy()))
                .collect::<Vec<_>>()
                .join(" | ")
        );
    }
}

/// Section 2: fresh runs, clean, with their confusion matrices.
fn clean_md(s: &mut String, r: &EvaluationReport) {
    let _ = writeln!(s, "\n## 2. Fresh runs, clean\n");
    s.push_str(&set_header(r));
    let _ = writeln!(s, "{}\n", set_row(&r.clean));
    let _ = writeln!(
        s,
        "All classes, per window (![](confusion_all.png)):\n\n{}",
        matrix_md(&r.clean.metrics.confusion)
    );
    let _ = writeln!(
        s,
        "All classes, per record:\n\n{}",
        matrix_md(&r.clean.record_confusion)
    );
    for (i, p) in r.clean.pairs_window.iter().enumerate() {
        let _ = writeln!(
            s,
            "Per window (![](confusion_pair{}.png)):\n\n{}",
            i + 1,
            pair_md(p)
        );
    }
}

/// Section 3: accuracy against SNR, and windows sent alone.
fn snr_md(s: &mut String, r: &EvaluationReport) {
    let _ = writeln!(
        s,
        "## 3. Accuracy against SNR\n\n![](accuracy_vs_snr.png)\n"
    );
    s.push_str(&set_header(r));
    let _ = writeln!(s, "{}", set_row(&r.clean));
    for (_, n) in &r.noise {
        let _ = writeln!(s, "{}", set_row(n));
    }
    if !r.alone.is_empty() {
        let _ = writeln!(
            s,
            "\nThe same runs cut into 0.05 s windows and diagnosed one window per request (nothing \
             to average over beyond the window itself; \"record\" equals \"window\" here):\n"
        );
        s.push_str(&set_header(r));
        for a in &r.alone {
            let _ = writeln!(s, "{}", set_row(a));
        }
    }
}

/// Section 4: operating points outside the training ranges.
fn outside_md(s: &mut String, r: &EvaluationReport) {
    let _ = writeln!(
        s,
        "\n## 4. Operating points outside the training ranges (clean)\n"
    );
    s.push_str(&set_header(r));
    for o in &r.outside {
        let _ = writeln!(s, "{}", set_row(o));
    }
}

/// Section 5: crack depth errors.
fn depth_md(s: &mut String, r: &EvaluationReport) {
    let d = &r.depth;
    let _ = writeln!(
        s,
        "\n## 5. Crack depth\n\n{} clean runs at depths uniform in [{}, {}] mm (![](depth.png)). Regressor MAE: {:.3} mm per window, {:.3} mm per record (median of its windows). As served (depth 0 when the record's verdict is healthy): {:.3} mm; {} of these runs are called cracked.\n",
        d.runs,
        d.range_mm[0],
        d.range_mm[1],
        d.window_mae_mm,
        d.record_mae_mm,
        d.served_record_mae_mm,
        pct(d.detected_fraction)
    );
}

/// Section 6: the best 20 features by Fisher score.
fn ranking_md(s: &mut String, r: &EvaluationReport) {
    let _ = writeln!(s, "## 6. Feature sets\n\nFisher score (between-class over within-class variance, all classes, training windows), best 20:\n\n| rank | feature | set | Fisher |\n|---:|---|---|---:|");
    for (i, f) in r.ranking.iter().take(20).enumerate() {
        let _ = writeln!(
            s,
            "| {} | `{}` | {:?} | {:.3} |",
            i + 1,
            f.name,
            f.set,
            f.fisher
        );
    }
}

/// Section 6: features per set, best and median Fisher score.
fn set_fisher_md(s: &mut String, r: &EvaluationReport) {
    let _ = writeln!(s, "\nPer set: number of features, best and median Fisher score.\n\n| set | features | best | median |\n|---|---:|---:|---:|");
    for set in [
        crate::features::FeatureSet::Pst,
        crate::features::FeatureSet::Statistic,
        crate::features::FeatureSet::Indicator,
    ] {
        let mut v: Vec<f64> = r
            .ranking
            .iter()
            .filter(|f| f.set == set)
            .map(|f| f.fisher)
            .collect();
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            continue;
        }
        let _ = writeln!(
            s,
            "| {:?} | {} | {:.3} | {:.3} |",
            set,
            v.len(),
            v[v.len() - 1],
            v[v.len() / 2]
        );
    }
}

/// Section 6: one model per feature set.
fn set_models_md(s: &mut String, r: &EvaluationReport) {
    if !r.set_models.is_empty() {
        let _ = writeln!(s, "\nOne model per set (forward selection, grid and fit as in training, on the same training runs), scored on the fresh runs:\n\n| set | selected | CV by run | clean all classes (window / record) | clean healthy vs cracked | 10 dB all classes | 10 dB healthy vs cracked |\n|---|---|---:|---:|---:|---:|---:|");
        for m in &r.set_models {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} / {} | {} / {} | {} / {} | {} / {} |",
                m.set.map_or("all".to_owned(), |x| format!("{x:?}")),
                m.selected.join(", "),
                pct(m.cv_accuracy),
                pct(m.clean.metrics.window_accuracy),
                pct(m.clean.metrics.record_accuracy),
                pct(m.clean.metrics.binary_window_accuracy),
                pct(m.clean.metrics.binary_record_accuracy),
                pct(m.snr_10db.metrics.window_accuracy),
                pct(m.snr_10db.metrics.record_accuracy),
                pct(m.snr_10db.metrics.binary_window_accuracy),
                pct(m.snr_10db.metrics.binary_record_accuracy),
            );
        }
    }
}

/// Section 7: diagnosis speed and the whole evaluation time.
fn speed_md(s: &mut String, r: &EvaluationReport) {
    let _ = writeln!(
        s,
        "\n## 7. Speed\n\nThrough `DiagnosisModel::diagnose` on the clean test records ({} windows): {:.1} us per window for validation and features, {:.1} us per window for prediction. Whole evaluation: {:.0} s.",
        r.speed.windows, r.speed.feature_us_per_window, r.speed.predict_us_per_window, r.seconds
    );
    if r.speed.refused > 0 {
        let _ = writeln!(
            s,
            "\n{} clean test records were refused (not timed): see section 8 for why.",
            r.speed.refused
        );
    }
}

type PlotResult = Result<(), String>;

fn err<E: std::fmt::Display>(e: E) -> String {
    format!("plot: {e}")
}

/// A confusion matrix as a heat map with counts.
fn plot_confusion(path: &Path, m: &ConfusionMatrix, title: &str) -> PlotResult {
    let k = m.labels.len();
    let root =
        BitMapBackend::new(path, (200 + 110 * k as u32, 160 + 90 * k as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(60)
        .y_label_area_size(130)
        .build_cartesian_2d(0..k, 0..k)
        .map_err(err)?;
    let labels = m.labels.clone();
    let labels_y = m.labels.clone();
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(k)
        .y_labels(k)
        .x_label_formatter(&|i| labels.get(*i).cloned().unwrap_or_default())
        .y_label_formatter(&|i| {
            labels_y
                .get(k - 1 - *i.min(&(k - 1)))
                .cloned()
                .unwrap_or_default()
        })
        .x_desc("predicted")
        .y_desc("truth")
        .draw()
        .map_err(err)?;
    for (t, row) in m.counts.iter().enumerate() {
        let n: usize = row.iter().sum::<usize>().max(1);
        for (p, &c) in row.iter().enumerate() {
            let frac = c as f64 / n as f64;
            let shade = (255.0 * (1.0 - 0.8 * frac)) as u8;
            let y = k - 1 - t;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(p, y), (p + 1, y + 1)],
                    RGBColor(shade, shade, 255).filled(),
                )))
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    c.to_string(),
                    (p, y),
                    ("sans-serif", 20).into_font().color(&BLACK),
                )))
                .map_err(err)?;
        }
    }
    root.present().map_err(err)
}

/// Accuracy (all classes and healthy vs cracked, per window and per record) against SNR.
fn plot_snr(path: &Path, r: &EvaluationReport) -> PlotResult {
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let snrs: Vec<f64> = r.noise.iter().map(|(s, _)| *s).collect();
    let (lo, hi) = snrs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let (lo, hi) = if lo.is_finite() {
        (lo - 2.0, hi + 2.0)
    } else {
        (0.0, 40.0)
    };
    let mut chart = ChartBuilder::on(&root)
        .caption("Accuracy on fresh runs against SNR", ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(lo..hi, 0.0..100.0)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("SNR (dB)")
        .y_desc("accuracy (%)")
        .draw()
        .map_err(err)?;
    type Pick = fn(&TestSetReport) -> f64;
    let series: [(&str, Pick, RGBColor); 4] = [
        (
            "all classes, window",
            |t| t.metrics.window_accuracy,
            RGBColor(31, 119, 180),
        ),
        (
            "all classes, record",
            |t| t.metrics.record_accuracy,
            RGBColor(174, 199, 232),
        ),
        (
            "healthy vs cracked, window",
            |t| t.metrics.binary_window_accuracy,
            RGBColor(214, 39, 40),
        ),
        (
            "healthy vs cracked, record",
            |t| t.metrics.binary_record_accuracy,
            RGBColor(255, 152, 150),
        ),
    ];
    for (label, f, colour) in series {
        let points: Vec<(f64, f64)> = r.noise.iter().map(|(s, t)| (*s, 100.0 * f(t))).collect();
        chart
            .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))
            .map_err(err)?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(
                points
                    .into_iter()
                    .map(|p| Circle::new(p, 4, colour.filled())),
            )
            .map_err(err)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)
}

/// Estimated against true depth, one point per record.
fn plot_depth(path: &Path, r: &EvaluationReport) -> PlotResult {
    let root = BitMapBackend::new(path, (700, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let top = r
        .depth
        .points
        .iter()
        .fold(r.depth.range_mm[1], |m, &(a, b)| m.max(a).max(b))
        + 0.2;
    let mut chart = ChartBuilder::on(&root)
        .caption("Crack depth: record estimate vs truth", ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..top, 0.0..top)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("true depth (mm)")
        .y_desc("estimated depth (mm)")
        .draw()
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            vec![(0.0, 0.0), (top, top)],
            BLACK.stroke_width(1),
        ))
        .map_err(err)?;
    chart
        .draw_series(
            r.depth
                .points
                .iter()
                .map(|&p| Circle::new(p, 4, RGBColor(31, 119, 180).filled())),
        )
        .map_err(err)?;
    root.present().map_err(err)
}
