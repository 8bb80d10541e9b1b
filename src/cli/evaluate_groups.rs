//! `gearbox-diag evaluate --recordings <file>`: leave one group (load) out on labelled
//! recordings, per feature set and window length; writes report.md and report.json.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use super::markdown::matrix_md;
use super::train::{progress_bar, read_config};
use crate::learn::evaluate::groups::{leave_one_group_out, GroupOutReport, SetOutcome};
use crate::learn::{RecordingsSource, TrainingConfig};
use crate::recordings::Manifest;

/// The training configuration for a `--recordings` file: a training configuration with a
/// `[recordings]` section as it is, or a manifest with the default settings.
pub(crate) fn config_for(path: &Path) -> Result<(TrainingConfig, Manifest), String> {
    let config = match Manifest::load(path) {
        Ok(_) => TrainingConfig {
            recordings: Some(RecordingsSource {
                manifest: path.to_path_buf(),
                ..RecordingsSource::default()
            }),
            ..TrainingConfig::default()
        },
        Err(_) => {
            let config = read_config(Some(&path.to_path_buf()))?;
            if config.recordings.is_none() {
                return Err(format!(
                    "{}: neither a recordings manifest nor a training configuration with a \
                     [recordings] section",
                    path.display()
                ));
            }
            config.into_inner()
        }
    };
    let source = config.recordings.as_ref().expect("set above");
    let manifest = Manifest::load(&source.manifest).map_err(|e| e.to_string())?;
    Ok((config, manifest))
}

/// Runs the evaluation for each window length and writes the report.
pub fn run(
    path: &Path,
    window_samples: &[usize],
    out: &Path,
    quiet: bool,
    command: &str,
) -> Result<(), String> {
    let (config, manifest) = config_for(path)?;
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let cancel = AtomicBool::new(false);
    let lengths: Vec<usize> = if window_samples.is_empty() {
        vec![config
            .recordings
            .as_ref()
            .map_or(2048, |s| s.window_samples)]
    } else {
        window_samples.to_vec()
    };
    let mut reports = Vec::new();
    for &n in &lengths {
        let mut c = config.clone();
        if let Some(s) = c.recordings.as_mut() {
            s.window_samples = n;
        }
        let report = leave_one_group_out(&c, &manifest, &progress_bar(quiet), &cancel)
            .map_err(|e| e.to_string())?;
        eprintln!(
            "{n} samples per window: {}",
            report
                .sets
                .iter()
                .map(|s| format!(
                    "{} {:.2} % per window (worst group {:.2} %), {:.1} % per recording",
                    s.set,
                    100.0 * s.window_accuracy,
                    100.0 * s.worst_window_accuracy,
                    100.0 * s.record_combined_accuracy
                ))
                .collect::<Vec<_>>()
                .join("; ")
        );
        reports.push(report);
    }
    let json = serde_json::to_string_pretty(&reports).map_err(|e| e.to_string())?;
    write(&out.join("report.json"), &(json + "\n"))?;
    write(
        &out.join("report.md"),
        &markdown(&reports, path, &config, command),
    )?;
    eprintln!("wrote {} (report.md, report.json)", out.display());
    Ok(())
}

fn write(path: &PathBuf, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn pct(x: f64) -> String {
    format!("{:.2} %", 100.0 * x)
}

/// The Markdown report: a summary table, then per window length and set the folds and matrices.
pub(crate) fn markdown(
    reports: &[GroupOutReport],
    path: &Path,
    config: &TrainingConfig,
    command: &str,
) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Leave one load out on recordings: `{}`\n",
        path.display()
    );
    let _ = writeln!(s, "Command: `{command}`\n");
    let Some(first) = reports.first() else {
        return s;
    };
    intro_md(&mut s, first, config);
    summary_md(&mut s, reports);
    for r in reports {
        let _ = writeln!(
            s,
            "\n## {} samples per window ({} windows, {:.0} s)\n",
            r.window_samples, r.windows, r.seconds
        );
        for set in &r.sets {
            set_md(&mut s, set);
        }
    }
    s
}

/// What was done, on which recordings and with which settings.
fn intro_md(s: &mut String, first: &GroupOutReport, config: &TrainingConfig) {
    let _ = writeln!(
        s,
        "{} recordings, classes {}, groups {}. Sample rate: {}. For each group, a model is \
         trained on the other groups with the same pipeline as `gearbox-diag train` (Fisher \
         candidates, C x gamma grid by group k-fold over the training groups, forward selection, \
         Platt) and tested on every window of the group's recordings. Per recording: the \
         majority of window verdicts, and the service's rule (normalised geometric mean of the \
         window probabilities). Settings: svm.windows_per_run = {}, selection.max_features = {}, \
         channels {}.\n",
        first.recordings,
        first.classes.join(", "),
        first.groups.join(", "),
        first
            .sample_rate_hz
            .map_or("unknown (per-sample units)".to_owned(), |r| format!(
                "{r} Hz"
            )),
        config.svm.windows_per_run,
        config.selection.max_features,
        config
            .recordings
            .as_ref()
            .filter(|r| !r.channels.is_empty())
            .map_or("all".to_owned(), |r| r.channels.join(", ")),
    );
}

/// One row per window length and feature set.
fn summary_md(s: &mut String, reports: &[GroupOutReport]) {
    s.push_str("## Summary\n\n");
    s.push_str(
        "| window (samples) | feature set | features | per window (all folds) | worst group, \
         per window | per recording, majority | per recording, combined |\n\
         |---:|---|---:|---:|---:|---:|---:|\n",
    );
    for r in reports {
        for set in &r.sets {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} |",
                r.window_samples,
                set.set,
                set.features,
                pct(set.window_accuracy),
                pct(set.worst_window_accuracy),
                pct(set.record_majority_accuracy),
                pct(set.record_combined_accuracy)
            );
        }
    }
}

/// One feature set at one window length: the folds, the matrices, the misclassified recordings.
fn set_md(s: &mut String, set: &SetOutcome) {
    let _ = writeln!(s, "### {} ({} features)\n", set.set, set.features);
    s.push_str(
        "| test group | windows | per window | per recording (majority / combined) | \
         CV on training groups | selected features |\n|---|---:|---:|---:|---:|---|\n",
    );
    for f in &set.folds {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} / {} | {} | {} |",
            f.group,
            f.windows,
            pct(f.window_accuracy),
            pct(f.record_majority_accuracy),
            pct(f.record_combined_accuracy),
            pct(f.cv_accuracy),
            f.selected.join(", ")
        );
    }
    let _ = writeln!(
        s,
        "\nPer window, all folds:\n\n{}\nPer recording (combined), all folds:\n\n{}",
        matrix_md(&set.window_confusion),
        matrix_md(&set.record_confusion)
    );
    misclassified_md(s, set);
}

/// The recordings with at least one misclassified window, if any.
fn misclassified_md(s: &mut String, set: &SetOutcome) {
    let wrong: Vec<String> = set
        .folds
        .iter()
        .flat_map(|f| &f.recordings)
        .filter(|v| v.windows_right < v.windows)
        .map(|v| {
            format!(
                "`{}` ({}): {} of {} windows right",
                Path::new(&v.file)
                    .file_name()
                    .map_or(v.file.clone(), |n| n.to_string_lossy().into_owned()),
                v.label,
                v.windows_right,
                v.windows
            )
        })
        .collect();
    if !wrong.is_empty() {
        let _ = writeln!(
            s,
            "Recordings with misclassified windows: {}.\n",
            wrong.join("; ")
        );
    }
}
