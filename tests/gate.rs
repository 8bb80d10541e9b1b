//! The retrain gate: champion against challenger on the same fresh runs.

use std::sync::atomic::AtomicBool;

use gearbox_diag::learn::gate::{GatePolicy, GateRuns, GateScore, Tally};
use gearbox_diag::learn::{ClassSpec, TrainingConfig};

fn tally(name: &str, correct: usize, records: usize) -> Tally {
    Tally {
        name: name.into(),
        records,
        correct,
        accuracy: correct as f64 / records as f64,
    }
}

/// A score with the given (correct, records) overall, clean and at 10 dB.
fn score(version: &str, clean: (usize, usize), noisy: (usize, usize), refused: usize) -> GateScore {
    GateScore {
        version: version.into(),
        overall: tally("all", clean.0 + noisy.0, clean.1 + noisy.1),
        by_class: Vec::new(),
        by_snr: vec![
            tally("clean", clean.0, clean.1),
            tally("10 dB", noisy.0, noisy.1),
        ],
        refused,
        // Tallies only: the unpaired comparison.
        record_correct: Vec::new(),
        record_band: Vec::new(),
    }
}

const POLICY: GatePolicy = GatePolicy {
    floor: 0.8,
    margin: 0.05,
};

#[test]
fn a_first_model_meets_only_the_floor() {
    let report = POLICY.judge(10, score("new", (10, 10), (7, 10), 0), None);
    assert!(report.passed, "{report:?}");
    let report = POLICY.judge(10, score("new", (10, 10), (5, 10), 0), None);
    assert!(!report.passed);
    assert_eq!(report.failed.len(), 1);
    assert!(report.failed[0].starts_with("floor"), "{:?}", report.failed);
}

#[test]
fn within_the_margin_passes_and_beyond_it_fails_naming_the_band() {
    let champion = score("old", (10, 10), (9, 10), 0);
    // 0.875 against 0.90 at 10 dB: worse, but by less than the margin.
    let close = POLICY.judge(
        10,
        score("new", (10, 10), (35, 40), 0),
        Some(champion.clone()),
    );
    assert!(close.passed, "{close:?}");
    let worse = POLICY.judge(10, score("new", (10, 10), (8, 10), 0), Some(champion));
    assert!(!worse.passed);
    assert!(
        worse.failed.iter().any(|f| f.contains("10 dB")),
        "{:?}",
        worse.failed
    );
    assert!(worse.failed.iter().all(|f| !f.contains("clean")));
    assert_eq!(worse.champion.as_ref().unwrap().version, "old");
}

#[test]
fn a_champion_that_reads_none_of_the_records_is_not_compared() {
    let blind = score("old", (0, 10), (0, 10), 20);
    let report = POLICY.judge(10, score("new", (9, 10), (8, 10), 0), Some(blind));
    assert!(report.passed, "{report:?}");
    assert!(report.note.unwrap().contains("floor only"));
    // Reading some of them, the refused ones count against it: the new model is better.
    let partly = score("old", (5, 10), (5, 10), 10);
    let report = POLICY.judge(10, score("new", (9, 10), (8, 10), 0), Some(partly));
    assert!(report.passed && report.note.is_none(), "{report:?}");
}

#[test]
fn a_nan_or_empty_score_never_passes() {
    let mut nan = score("new", (10, 10), (10, 10), 0);
    nan.overall.accuracy = f64::NAN;
    assert!(!POLICY.judge(10, nan, None).passed);
    let empty = GateScore {
        overall: Tally {
            name: "all".into(),
            records: 0,
            correct: 0,
            accuracy: 0.0,
        },
        ..score("new", (1, 1), (1, 1), 0)
    };
    assert!(
        !GatePolicy {
            floor: 0.0,
            ..POLICY
        }
        .judge(0, empty, None)
        .passed
    );
    assert!(
        !GatePolicy {
            floor: 0.9,
            ..POLICY
        }
        .judge_held_out("v", f64::NAN)
        .passed
    );
}

/// A tiny recipe: healthy against a deep crack, short records, one noise band. (With fewer
/// runs, group cross-validation ranks worse than chance and the model rightly answers the
/// prior.)
fn tiny() -> TrainingConfig {
    let mut config = TrainingConfig {
        seed: 5,
        classes: vec![ClassSpec::with_depth(0.0), ClassSpec::with_depth(3.1)],
        runs_per_class: 6,
        held_out_fraction: 0.34,
        record_s: 0.1,
        transient_s: 0.05,
        report_pairs: Vec::new(),
        ..TrainingConfig::default()
    };
    config.variation.snr_db = vec![10.0, 10.0];
    config.variation.record_s_cycle.clear();
    config.variation.initial_perturbation = 0.02;
    config.svm.folds = 2;
    config.svm.c_grid = vec![10.0];
    config.svm.gamma_scale_grid = vec![1.0];
    config.svm.windows_per_run = 2;
    config.selection.enabled = false;
    config.depth.enabled = false;
    config
}

#[test]
fn every_gate_record_is_scored_in_every_band_and_scores_repeat() {
    let config = tiny();
    let cancel = AtomicBool::new(false);
    let model = gearbox_diag::learn::train(&config.clone().check().unwrap(), &|_| {}, &cancel)
        .unwrap()
        .model;
    let runs = GateRuns::simulate(&config, 2, &|_| {}, &cancel).unwrap();
    assert_eq!(runs.len(), 4);
    let first = runs.score(&model, &cancel).unwrap();
    // Two runs per class, each clean and at 10 dB (the duplicate level is one band).
    assert_eq!(first.overall.records, 8);
    let bands: Vec<&str> = first.by_snr.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(bands, ["clean", "10 dB"]);
    assert!(first.by_class.iter().all(|t| t.records == 4));
    assert_eq!(first.refused, 0);
    assert_eq!(runs.score(&model, &cancel).unwrap(), first);
    // Healthy against 3.1 mm on clean records is easy.
    assert_eq!(first.by_snr[0].correct, 4, "{first:?}");
}

/// A score with per-record outcomes: `wrong` of `records` in band 0 wrong (the first ones).
fn paired(version: &str, records: usize, wrong: &[usize]) -> GateScore {
    let correct: Vec<bool> = (0..records).map(|r| !wrong.contains(&r)).collect();
    let right = correct.iter().filter(|&&c| c).count();
    GateScore {
        version: version.into(),
        overall: tally("all", right, records),
        by_class: Vec::new(),
        by_snr: vec![tally("5 dB", right, records)],
        refused: 0,
        record_correct: correct,
        record_band: vec![0; records],
    }
}

#[test]
fn paired_records_refuse_only_a_loss_beyond_the_margin_and_beyond_chance() {
    let policy = GatePolicy {
        floor: 0.0,
        margin: 0.02,
    };
    let champion = paired("old", 40, &[]);
    // Three records of forty lost (7.5 points): more than the margin, but within chance.
    let close = policy.judge(40, paired("new", 40, &[1, 2, 3]), Some(champion.clone()));
    assert!(close.passed, "{close:?}");
    // Ten lost: beyond both.
    let worse = policy.judge(
        40,
        paired("new", 40, &(0..10).collect::<Vec<_>>()),
        Some(champion),
    );
    assert!(!worse.passed);
    assert!(
        worse
            .failed
            .iter()
            .any(|f| f.contains("wrong on 10 records")),
        "{:?}",
        worse.failed
    );
    // Losses offset by wins on other records are no loss.
    let old = paired("old", 40, &(20..30).collect::<Vec<_>>());
    let swapped = policy.judge(
        40,
        paired("new", 40, &(0..10).collect::<Vec<_>>()),
        Some(old),
    );
    assert!(swapped.passed, "{swapped:?}");
}
