//! Section 8 of the evaluation: records diagnosed without their exact shaft speed.
//!
//! A plant knows a nameplate speed, 1-4 % off by motor slip, or none (issue 14). The fresh test
//! records go through [`DiagnosisModel::diagnose`] itself, the path a request takes, so the
//! speed stage ([`crate::learn::diagnosis::speed`]) is what is measured: the speed omitted, or
//! given +1, +3, +5, -5 and +10 % off, beside the true speed, each at clean, 20, 10 and 5 dB.
//! The figure is healthy-vs-cracked accuracy per record; a refused record counts as wrong.
//! The same runs are simulated once more with the speed drifting +-[`DRIFT`] within the record
//! (one sinusoidal period per record, a phase of its own per run) and diagnosed with the mean
//! speed given and omitted.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dynamics::SpeedProfile;
use crate::learn::config::TrainingConfig;
use crate::learn::dataset::RunSpec;
use crate::learn::diagnosis::Verdict;
use crate::learn::model::DiagnosisModel;
use crate::learn::scenario::{add_noise, record_request, simulate_runs, Record};
use crate::learn::LearnError;

/// How the speed of a test record is sent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpeedCondition {
    /// The run's true speed.
    True,
    /// No `shaft_speed_hz`.
    Omitted,
    /// The true speed times (1 + this).
    Off(f64),
}

impl SpeedCondition {
    /// The conditions of section 8, the true speed first.
    pub const ALL: [SpeedCondition; 7] = [
        SpeedCondition::True,
        SpeedCondition::Omitted,
        SpeedCondition::Off(0.01),
        SpeedCondition::Off(0.03),
        SpeedCondition::Off(0.05),
        SpeedCondition::Off(-0.05),
        SpeedCondition::Off(0.10),
    ];

    /// How the report names it.
    pub fn label(self) -> String {
        match self {
            SpeedCondition::True => "true speed".to_owned(),
            SpeedCondition::Omitted => "speed omitted".to_owned(),
            SpeedCondition::Off(f) => format!("given {:+.0} % off", 100.0 * f),
        }
    }

    fn speed_hz(self, true_hz: f64) -> Option<f64> {
        match self {
            SpeedCondition::True => Some(true_hz),
            SpeedCondition::Omitted => None,
            SpeedCondition::Off(f) => Some(true_hz * (1.0 + f)),
        }
    }
}

/// Relative amplitude of the drift rows' speed fluctuation (+-2 %, issue 14).
pub const DRIFT: f64 = 0.02;

/// SNRs of section 8, dB (`None`: clean).
pub const SPEED_ERROR_SNR_DB: [Option<f64>; 4] = [None, Some(20.0), Some(10.0), Some(5.0)];

/// One row of section 8.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeedErrorRow {
    /// How the speed was sent.
    pub condition: SpeedCondition,
    /// Noise, dB (`None`: clean).
    pub snr_db: Option<f64>,
    /// Records diagnosed.
    pub records: usize,
    /// Records with the right healthy-vs-cracked verdict.
    pub correct: usize,
    /// Records refused (counted as wrong).
    pub refused: usize,
    /// Healthy records called cracked.
    pub healthy_called_cracked: usize,
    /// Largest relative error of the speed used, over the records answered.
    pub max_speed_error: f64,
    /// Relative amplitude of the speed's fluctuation within each record (0: constant speed).
    #[serde(default)]
    pub drift: f64,
    /// The refused records by the error's kind (its `DiagnoseError` variant), so a report says
    /// why records were refused, not only how many.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub refusals: BTreeMap<String, usize>,
    /// The records by true crack depth (mm, as text: "0" healthy), so a report says which
    /// depths were missed or refused, not only how many records.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub by_depth: BTreeMap<String, DepthOutcomes>,
}

/// What became of the records of one true crack depth in a row of section 8.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DepthOutcomes {
    /// Records of this depth.
    pub records: usize,
    /// Those called cracked.
    pub called_cracked: usize,
    /// Those refused.
    pub refused: usize,
}

impl SpeedErrorRow {
    /// Healthy-vs-cracked accuracy per record.
    pub fn accuracy(&self) -> f64 {
        self.correct as f64 / self.records.max(1) as f64
    }
}

/// Section 8 on the fresh runs (`config` is the test configuration they were made with): every
/// condition at constant speed, then the mean speed given and omitted with the speed drifting.
pub fn speed_error_rows(
    model: &DiagnosisModel,
    config: &TrainingConfig,
    runs: &[RunSpec],
    records: &[Record],
    cancel: &AtomicBool,
) -> Result<Vec<SpeedErrorRow>, LearnError> {
    let mut rows = rows_at(
        model,
        config,
        runs,
        records,
        &SpeedCondition::ALL,
        0.0,
        cancel,
    )?;
    let drifted = drifted_runs(config, runs);
    let drifted_records = simulate_runs(config, &drifted, &|_| {}, cancel)?;
    let conditions = [SpeedCondition::True, SpeedCondition::Omitted];
    rows.extend(rows_at(
        model,
        config,
        &drifted,
        &drifted_records,
        &conditions,
        DRIFT,
        cancel,
    )?);
    Ok(rows)
}

/// The runs with the speed fluctuating +-[`DRIFT`] over one period per record.
fn drifted_runs(config: &TrainingConfig, runs: &[RunSpec]) -> Vec<RunSpec> {
    let record_s = config.windows_per_record() as f64 * config.window_s;
    runs.iter()
        .map(|r| RunSpec {
            speed_profile: SpeedProfile::Sinusoidal {
                relative_amplitude: DRIFT,
                period_s: record_s,
                phase_rad: (r.seed % 6283) as f64 * 1e-3,
            },
            ..r.clone()
        })
        .collect()
}

/// The rows of `conditions` at every SNR of section 8.
fn rows_at(
    model: &DiagnosisModel,
    config: &TrainingConfig,
    runs: &[RunSpec],
    records: &[Record],
    conditions: &[SpeedCondition],
    drift: f64,
    cancel: &AtomicBool,
) -> Result<Vec<SpeedErrorRow>, LearnError> {
    let mut rows = Vec::new();
    for snr in SPEED_ERROR_SNR_DB {
        let noisy: Vec<Record> = records
            .iter()
            .zip(runs)
            .map(|(r, run)| {
                let mut r = r.clone();
                if let Some(snr) = snr {
                    add_noise(&mut r, snr, run);
                }
                r
            })
            .collect();
        for &condition in conditions {
            if cancel.load(Ordering::Relaxed) {
                return Err(LearnError::Cancelled);
            }
            let mut row = row(model, config, runs, &noisy, condition, snr);
            row.drift = drift;
            rows.push(row);
        }
    }
    Ok(rows)
}

/// The records of one SNR diagnosed under one condition.
fn row(
    model: &DiagnosisModel,
    config: &TrainingConfig,
    runs: &[RunSpec],
    records: &[Record],
    condition: SpeedCondition,
    snr_db: Option<f64>,
) -> SpeedErrorRow {
    let contract = model.input_contract();
    // (truth cracked, verdict cracked or the refusal's kind, relative speed error)
    let outcomes: Vec<(bool, Result<bool, &'static str>, f64)> = runs
        .par_iter()
        .zip(records)
        .map(|(run, record)| {
            let true_hz = run.operating_point.input_speed_hz;
            let mut request = record_request(config, run, record, contract);
            request.shaft_speed_hz = condition.speed_hz(true_hz);
            let truth = run.crack_depth_mm > 0.0;
            match model.diagnose(&request) {
                Ok(r) => {
                    let error = r.shaft_speed.map_or(0.0, |s| (s.hz / true_hz - 1.0).abs());
                    (truth, Ok(r.verdict == Verdict::Cracked), error)
                }
                Err(e) => (truth, Err(e.kind()), 0.0),
            }
        })
        .collect();
    SpeedErrorRow {
        condition,
        snr_db,
        records: outcomes.len(),
        correct: outcomes.iter().filter(|(t, v, _)| *v == Ok(*t)).count(),
        refused: outcomes.iter().filter(|(_, v, _)| v.is_err()).count(),
        healthy_called_cracked: outcomes
            .iter()
            .filter(|(t, v, _)| !t && *v == Ok(true))
            .count(),
        max_speed_error: outcomes.iter().fold(0.0, |m, (_, _, e)| m.max(*e)),
        drift: 0.0,
        by_depth: runs
            .iter()
            .zip(&outcomes)
            .fold(BTreeMap::new(), |mut m, (run, (_, v, _))| {
                let d: &mut DepthOutcomes = m.entry(run.crack_depth_mm.to_string()).or_default();
                d.records += 1;
                d.called_cracked += usize::from(*v == Ok(true));
                d.refused += usize::from(v.is_err());
                m
            }),
        refusals: outcomes.iter().filter_map(|(_, v, _)| v.err()).fold(
            BTreeMap::new(),
            |mut m, kind| {
                *m.entry(kind.to_owned()).or_insert(0) += 1;
                m
            },
        ),
    }
}
