//! `gearbox-diag train`: a training configuration in, a model file and a JSON report out.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Mutex;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use crate::learn::scenario::plan_runs;
use crate::learn::train::{restamped, train_on_records, StageTimings, TrainOutcome};
use crate::learn::{train, CheckedConfig, LearnError, Progress, Stage, TrainingConfig};
use crate::model_io::ModelFileIo;

/// Arguments of `train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Training configuration (TOML; every field optional). Without it the defaults are used.
    /// A `[recordings]` manifest path is relative to this file's folder.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Where to write the model (atomically).
    #[arg(long, default_value = "models/default.model")]
    pub output: PathBuf,
    /// Where to write the training report (JSON); default: next to the model, `.report.json`.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Train from the shards `generate` wrote in this folder (of the same configuration)
    /// instead of simulating here.
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Reads a TOML training configuration, or the defaults without a path.
pub(crate) fn read_config(path: Option<&PathBuf>) -> Result<CheckedConfig, String> {
    let config = match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| format!("cannot read {}: {e}", p.display()))?;
            let text = with_gearbox_file_inlined(&text, p)?;
            let mut config =
                TrainingConfig::from_toml(&text).map_err(|e| format!("{}: {e}", p.display()))?;
            // A recordings manifest is named relative to the configuration file.
            if let Some(source) = config.recordings.as_mut() {
                source.resolve_against(p.parent().unwrap_or(std::path::Path::new("")));
            }
            config
        }
        None => TrainingConfig::default(),
    };
    config.check().map_err(|e| e.to_string())
}

/// The configuration text with `gearbox = "FILE"` (a description file, relative to the
/// configuration's folder) replaced by the file's description; other texts as they are.
fn with_gearbox_file_inlined(text: &str, config_path: &Path) -> Result<String, String> {
    let mut table: toml::Table =
        toml::from_str(text).map_err(|e| format!("{}: {e}", config_path.display()))?;
    let Some(toml::Value::String(file)) = table.get("gearbox") else {
        return Ok(text.to_owned());
    };
    let path = config_path.parent().unwrap_or(Path::new("")).join(file);
    let description = super::read_description(&path)?;
    let value = toml::Value::try_from(&description).map_err(|e| e.to_string())?;
    table.insert("gearbox".to_owned(), value);
    toml::to_string(&table).map_err(|e| e.to_string())
}

/// A progress callback that drives one indicatif bar per stage (or nothing when quiet).
pub(crate) fn progress_bar(quiet: bool) -> impl Fn(Progress) + Sync {
    let state: Mutex<Option<(Stage, ProgressBar)>> = Mutex::new(None);
    move |p: Progress| {
        if quiet {
            return;
        }
        let mut guard = state.lock().unwrap_or_else(|e| e.into_inner());
        let same = matches!(&*guard, Some((s, _)) if *s == p.stage);
        if !same {
            if let Some((_, bar)) = guard.take() {
                bar.finish();
            }
            if p.stage == Stage::Done {
                return;
            }
            let bar = ProgressBar::new(1000);
            bar.set_style(
                ProgressStyle::with_template("{prefix:>12} [{bar:40}] {percent:>3}% {elapsed}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            bar.set_prefix(p.stage.name());
            *guard = Some((p.stage, bar));
        }
        if let Some((_, bar)) = &*guard {
            bar.set_position((p.fraction.clamp(0.0, 1.0) * 1000.0) as u64);
        }
    }
}

/// Trains on the records merged from the shards in `dir`.
fn train_from_shards(
    config: &CheckedConfig,
    dir: &Path,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
) -> Result<Result<TrainOutcome, LearnError>, String> {
    if config.recordings.is_some() {
        return Err("--dataset: this configuration trains on recordings, not on shards".into());
    }
    let started = std::time::Instant::now();
    progress(Progress {
        stage: Stage::Reading,
        fraction: 0.0,
    });
    let plan = plan_runs(config);
    let records = crate::shard_io::read_dataset(dir, config, &plan).map_err(|e| e.to_string())?;
    let timings = StageTimings::default();
    Ok(train_on_records(
        config, &plan, records, progress, cancel, started, timings,
    ))
}

/// The outcome with the model's creation time set from `SOURCE_DATE_EPOCH` (seconds), if set:
/// the same data then gives the same file, byte for byte.
fn stamped(outcome: TrainOutcome, epoch: Option<String>) -> Result<TrainOutcome, String> {
    let Some(epoch) = epoch else {
        return Ok(outcome);
    };
    let created = epoch
        .trim()
        .parse::<i64>()
        .ok()
        .and_then(|s| time::OffsetDateTime::from_unix_timestamp(s).ok())
        .ok_or_else(|| format!("SOURCE_DATE_EPOCH={epoch:?}: expected seconds since 1970"))?;
    let model = restamped(outcome.model, created).map_err(|e| e.to_string())?;
    let mut report = outcome.report;
    report.model.version = model.version().to_string();
    Ok(TrainOutcome { model, report })
}

/// Runs `train`.
pub fn run(args: &TrainArgs) -> Result<(), String> {
    let config = read_config(args.config.as_ref())?;
    let cancel = AtomicBool::new(false);
    let progress = progress_bar(args.quiet);
    let outcome = match &args.dataset {
        None => train(&config, &progress, &cancel),
        Some(dir) => train_from_shards(&config, dir, &progress, &cancel)?,
    }
    .map_err(|e| e.to_string())?;
    let outcome = stamped(outcome, std::env::var("SOURCE_DATE_EPOCH").ok())?;
    progress(Progress {
        stage: Stage::Done,
        fraction: 1.0,
    });
    if let Some(dir) = args.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    outcome
        .model
        .save_atomic(&args.output)
        .map_err(|e| e.to_string())?;
    let report_path = args
        .report
        .clone()
        .unwrap_or_else(|| args.output.with_extension("report.json"));
    let json = serde_json::to_string_pretty(&outcome.report).map_err(|e| e.to_string())?;
    std::fs::write(&report_path, json + "\n")
        .map_err(|e| format!("cannot write {}: {e}", report_path.display()))?;
    let r = &outcome.report;
    if let Some(detector) = outcome.model.healthy_only() {
        print_healthy_only(r, &detector.summary);
        eprintln!(
            "wrote {} and {}",
            args.output.display(),
            report_path.display()
        );
        return Ok(());
    }
    let h = &r.metrics.held_out;
    eprintln!(
        "model {} {}: {} selected of {} features, C = {}, gamma = {:.4} ({} / d)",
        r.model.name,
        r.model.version,
        r.selected.len(),
        r.features_total,
        r.chosen.c,
        r.chosen.gamma_scale / r.selected.len().max(1) as f64,
        r.chosen.gamma_scale
    );
    eprintln!(
        "held-out runs: {} runs, {} windows; all classes {:.2} % per window, {:.2} % per record; \
         healthy vs cracked {:.2} % per window, {:.2} % per record; depth MAE {} mm",
        h.runs,
        h.windows,
        100.0 * h.window_accuracy,
        100.0 * h.record_accuracy,
        100.0 * h.binary_window_accuracy,
        100.0 * h.binary_record_accuracy,
        h.depth_mae_mm.map_or("-".to_owned(), |m| format!("{m:.3}"))
    );
    let t = &r.timings;
    eprintln!(
        "time: simulating/reading {:.1} s, features {:.1} s, grid search {:.1} s, selection {:.1} s, \
         evaluating {:.1} s, total {:.1} s on {} threads",
        t.simulating_s,
        t.features_s,
        t.grid_search_s,
        t.selection_s,
        t.evaluating_s,
        t.total_s,
        r.threads
    );
    eprintln!(
        "wrote {} and {}",
        args.output.display(),
        report_path.display()
    );
    Ok(())
}

/// The summary lines of a healthy-only model.
fn print_healthy_only(
    r: &crate::learn::TrainingReport,
    s: &crate::learn::model_file::HealthyOnlySummary,
) {
    let pct = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{:.2} %", 100.0 * v));
    eprintln!(
        "healthy-only model {} {}: {} features, {} scorer, threshold {:.4} for {:.2} % false \
         alarms per window ({} out-of-fold healthy windows in {} folds: {:.2} % above)",
        r.model.name,
        r.model.version,
        r.selected.len(),
        s.scorer.name(),
        s.threshold,
        100.0 * s.target_false_alarm_rate,
        s.calibration_windows,
        s.calibration_folds,
        100.0 * s.out_of_fold_false_alarm_rate
    );
    let h = &s.held_out;
    eprintln!(
        "held-out healthy: {} records, {} windows; false alarms {} per window, {} per record",
        h.healthy_records,
        h.healthy_windows,
        pct(h.window_false_alarm_rate),
        pct(h.record_false_alarm_rate)
    );
    for f in &h.faulty {
        eprintln!(
            "{} ({} records, never fitted on): detected {:.2} % per window, {:.2} % per record, \
             window AUC {}",
            f.class,
            f.records,
            100.0 * f.window_detection_rate,
            100.0 * f.record_detection_rate,
            f.window_auc.map_or("-".to_owned(), |a| format!("{a:.4}"))
        );
    }
    if let Some(p) = &s.physics {
        let pct = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{:.1} %", 100.0 * v));
        eprintln!(
            "physics second opinion (signatures at {:?} mm): {} alarmed held-out crack records, \
             {} called consistent with a root crack (depth MAE {})",
            p.signature_depths_mm,
            p.crack_records_alarmed,
            pct(p.crack_called_consistent),
            p.crack_depth_mae_mm
                .map_or("-".to_owned(), |m| format!("{m:.2} mm")),
        );
        for o in &p.other_anomalies {
            eprintln!(
                "  {}: {} of {} records alarmed, {} of those called unlike a root crack",
                o.kind,
                o.records_alarmed,
                o.records,
                pct(o.called_unlike)
            );
        }
    }
    eprintln!(
        "time: simulating/reading {:.1} s, features {:.1} s, total {:.1} s",
        r.timings.simulating_s, r.timings.features_s, r.timings.total_s
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recipe_names_its_gearbox_file_relative_to_itself() {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/industrial-23-87.toml");
        let config = read_config(Some(&path)).unwrap();
        let gearbox = config.gearbox.as_ref().expect("the description is inlined");
        assert_eq!(gearbox.name, "industrial-23-87");
        assert_eq!(config.features.pinion_teeth, 23);
        let max_mm = config.resolved_gearbox().unwrap().max_crack_depth_mm;
        let depth = config.classes[1].crack_depth_mm.unwrap();
        assert!((depth - 0.25 * max_mm).abs() < 1e-12);
        // Everything else is the default recipe's.
        assert_eq!(
            config.features.sets,
            TrainingConfig::default().features.sets
        );

        let dir = std::env::temp_dir().join(format!("gearbox-recipe-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let recipe = dir.join("r.toml");
        std::fs::write(&recipe, "gearbox = \"missing.toml\"\n").unwrap();
        let e = read_config(Some(&recipe)).unwrap_err();
        assert!(e.contains("missing.toml"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
