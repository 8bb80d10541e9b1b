//! `gearbox-diag evaluate --recordings FILE --novelty-train-groups G1,G2,...`: healthy-only
//! detection on labelled recordings; writes novelty.md and novelty.json to `--out`.

use std::fmt::Write as _;
use std::path::Path;
use std::sync::atomic::AtomicBool;

use super::evaluate_groups::config_for;
use crate::learn::evaluate::novelty::{evaluate_novelty, NoveltyProtocol, NoveltyReport};

/// Runs the measurement on the recordings of `path` for each window length (`window_samples`;
/// empty: the configuration's) and writes the report to `out`.
pub fn run(
    protocol: &NoveltyProtocol,
    window_samples: &[usize],
    out: &Path,
    path: &Path,
) -> Result<(), String> {
    if !(protocol.false_alarm_rate > 0.0 && protocol.false_alarm_rate < 1.0) {
        return Err(format!(
            "--false-alarm-rate {}: expected a rate in (0, 1)",
            protocol.false_alarm_rate
        ));
    }
    let (config, manifest) = config_for(path)?;
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let lengths: Vec<usize> = if window_samples.is_empty() {
        vec![config
            .recordings
            .as_ref()
            .map_or(2048, |s| s.window_samples)]
    } else {
        window_samples.to_vec()
    };
    let cancel = AtomicBool::new(false);
    let mut reports = Vec::new();
    for &n in &lengths {
        let mut c = config.clone();
        if let Some(s) = c.recordings.as_mut() {
            s.window_samples = n;
        }
        let report =
            evaluate_novelty(&c, &manifest, protocol, &cancel).map_err(|e| e.to_string())?;
        reports.push(report);
    }
    let command = format!(
        "gearbox-diag evaluate --recordings {} --novelty-train-groups {} --false-alarm-rate {}{} --out {}",
        path.display(),
        protocol.train_groups.join(","),
        protocol.false_alarm_rate,
        if window_samples.is_empty() {
            String::new()
        } else {
            format!(
                " --window-samples {}",
                lengths.iter().map(usize::to_string).collect::<Vec<_>>().join(",")
            )
        },
        out.display()
    );
    let md = markdown(&reports, &command);
    eprint!("{md}");
    write(&out.join("novelty.md"), &md)?;
    let json = serde_json::to_string_pretty(&reports).map_err(|e| e.to_string())?;
    write(&out.join("novelty.json"), &json)
}

fn write(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn markdown(reports: &[NoveltyReport], command: &str) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Healthy-only detection on recordings\n\n`{command}`\n"
    );
    for r in reports {
        let _ = writeln!(
            md,
            "## {} samples per window\n\nTrained on the healthy recordings of {}; tested on {} \
             (healthy and faulty). Threshold: the held-out healthy windows' quantile for a \
             {:.1} % false-alarm rate per window (each training group left out in turn). A \
             recording alarms when its median window score is above the threshold.\n",
            r.window_samples,
            r.train_groups.join(", "),
            r.test_groups.join(", "),
            100.0 * r.false_alarm_rate
        );
        let _ = writeln!(
            md,
            "| features | scorer | threshold from | n | false alarms, held out | false alarms, test windows | faulty windows detected | window AUC | faulty recordings detected | healthy recordings alarmed |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|"
        );
        for o in &r.outcomes {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {:.1} % | {:.1} % | {:.1} % | {:.4} | {} / {} | {} / {} |",
                o.set,
                o.scorer,
                o.calibration,
                o.features,
                100.0 * o.calibration_false_alarm_rate,
                100.0 * o.test_false_alarm_rate,
                100.0 * o.window_detection_rate,
                o.window_auc,
                o.recordings_detected,
                o.faulty_recordings,
                o.healthy_recordings_alarmed,
                o.healthy_recordings
            );
        }
        md.push('\n');
    }
    md
}
