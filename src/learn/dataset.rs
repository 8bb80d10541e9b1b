//! The dataset: feature windows of runs, whatever made the runs.
//!
//! Simulated runs ([`super::scenario`]) and measured recordings ([`super::recorded`]) both end
//! here: every whole window of a run through the same extractor ([`window_features`]), stacked
//! into one [`Dataset`] ([`assemble`]) whose rows remember their run and window, so folds, grid
//! search, selection, training and evaluation are the same functions for both sources.

use ndarray::Array2;
use serde::{Deserialize, Serialize};

use super::diagnosis::contract::{ContractChannel, InputContract};
use super::LearnError;
use crate::dynamics::daq::AntiAliasFilter;
use crate::dynamics::{OperatingPoint, SpeedProfile};
use crate::features::{ExtractScratch, FeatureExtractor, FeatureSet, SampleRate, Window};

/// One run (simulated, or a recording): everything that makes it different from the others.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// Index of the run in its dataset.
    pub id: usize,
    /// Class index, or `None` for an extra run of the depth regressor.
    pub class: Option<usize>,
    /// Crack depth, mm (0: healthy).
    pub crack_depth_mm: f64,
    /// Speed and load.
    pub operating_point: OperatingPoint,
    /// Pinion angle of the cracked tooth at t = 0, rad.
    pub crack_phase_rad: f64,
    /// Noise level of the record (None: clean).
    pub snr_db: Option<f64>,
    /// Seed of the initial-state perturbation and the noise.
    pub seed: u64,
    /// Held out from training (used for the quality gate).
    pub held_out: bool,
    /// Cut into windows first and each window diagnosed as a record of its own (a request of
    /// one window: nothing to average over but the window itself).
    #[serde(default)]
    pub windows_alone: bool,
    /// How the run's speed varies within it (constant unless the configuration asks for drift).
    #[serde(default, skip_serializing_if = "SpeedProfile::is_constant")]
    pub speed_profile: SpeedProfile,
    /// The DAQ's anti-alias filter for the run (the default unless the configuration varies it).
    #[serde(default, skip_serializing_if = "AntiAliasFilter::is_default")]
    pub anti_alias: AntiAliasFilter,
    /// The run's sensor noise passes its anti-alias filter, as a real sensor's does, instead of
    /// being white to the Nyquist frequency (`variation.filtered_noise_fraction`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub filtered_noise: bool,
    /// Length of this run's record, s (`None`: the configuration's `record_s`; set when the
    /// configuration mixes record lengths, `variation.record_s_cycle`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub record_s: Option<f64>,
}

/// The feature matrix of a set of runs: one row per window.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Name of each column.
    pub feature_names: Vec<String>,
    /// Feature set of each column.
    pub feature_sets: Vec<FeatureSet>,
    /// Features, windows x features.
    pub x: Array2<f64>,
    /// Run (index into `runs`) of each row.
    pub run: Vec<usize>,
    /// Window index within its run of each row.
    pub window: Vec<usize>,
    /// The runs.
    pub runs: Vec<RunSpec>,
    /// For a dataset made from recordings: their channels, rate and groups (`None`: simulated
    /// with the configuration's sensors, every run its own group).
    pub recorded: Option<RecordedInput>,
}

impl Dataset {
    /// Class of a row (None for extra depth runs).
    pub fn class(&self, row: usize) -> Option<usize> {
        self.runs[self.run[row]].class
    }

    /// Crack depth of a row's run, mm.
    pub fn depth_mm(&self, row: usize) -> f64 {
        self.runs[self.run[row]].crack_depth_mm
    }

    /// Cross-validation group of a row: its run, or its recording's manifest group.
    pub fn group(&self, row: usize) -> usize {
        let run = self.run[row];
        self.recorded.as_ref().map_or(run, |r| r.group_of_run[run])
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.run.len()
    }

    /// Whether the dataset has no rows.
    pub fn is_empty(&self) -> bool {
        self.run.is_empty()
    }

    /// Rows that satisfy `keep`, given the row's run.
    pub fn rows_where(&self, keep: impl Fn(&RunSpec, usize) -> bool) -> Vec<usize> {
        (0..self.len())
            .filter(|&r| keep(&self.runs[self.run[r]], self.window[r]))
            .collect()
    }
}

/// What a dataset made from recordings knows about its channels, stored with it so that
/// [`fit_model`](super::train::fit_model) can write the model's input contract.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedInput {
    /// Every channel the windows were cut from (name, quantity, manifest unit), in order.
    pub channels: Vec<ContractChannel>,
    /// The recordings' common sample rate (`None`: unknown, per-sample units).
    pub sample_rate_hz: Option<f64>,
    /// Samples per window.
    pub window_samples: usize,
    /// [min, max] of the recordings' shaft speeds, Hz ([0, 0] when not known).
    pub trained_speed_hz: [f64; 2],
    /// Cross-validation group of each run (recording).
    pub group_of_run: Vec<usize>,
    /// Name of each group (the manifest `group`, or the file of a recording without one).
    pub group_names: Vec<String>,
    /// File of each run (recording), for reports.
    pub files: Vec<String>,
}

impl RecordedInput {
    /// The input contract of a model whose selected features are `selected_names`: the
    /// channels they come from, in the manifest's unit, at the recordings' rate (or none).
    pub fn contract(&self, selected_names: &[String], uses_indicators: bool) -> InputContract {
        let channels = self
            .channels
            .iter()
            .filter(|c| {
                let prefix = format!("{}.", c.name);
                selected_names.iter().any(|n| n.starts_with(&prefix))
            })
            .cloned()
            .collect();
        InputContract {
            channels,
            sample_rate_hz: self.sample_rate_hz,
            window_samples: self.window_samples,
            window_s: self.sample_rate_hz.map(|r| self.window_samples as f64 / r),
            requires_shaft_speed: uses_indicators,
            trained_speed_hz: self.trained_speed_hz,
        }
    }
}

/// How the record-level step (the synchronous average, when the recipe has it) sees a record,
/// as `POST /diagnose` would apply it to the same record sent as a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordStep {
    /// The whole record, averaged at its steady speed.
    Whole,
    /// The whole record, order-tracked first: its speed drifts as the request's drift check
    /// finds it. Averaged at one speed instead, a drifting record's smeared shaft harmonics read
    /// as a crack, and a model trained on such windows learns that drift is a crack.
    Tracked,
    /// Each window alone (a request of one window: nothing to average over but the window).
    WindowsAlone,
}

/// Feature vectors of every whole window of `window_samples` of named channels: simulated runs
/// and measured recordings alike, the record-level step as `step` says.
#[allow(clippy::too_many_arguments)]
pub fn window_features(
    extractor: &FeatureExtractor,
    names: &[&str],
    channels: &[&[f64]],
    window_samples: usize,
    rate: SampleRate,
    shaft_speed_hz: Option<f64>,
    min_samples: usize,
    step: RecordStep,
    scratch: &mut ExtractScratch,
) -> Result<Vec<Vec<f64>>, LearnError> {
    let n = window_samples;
    let windows = channels.first().map_or(0, |c| c.len() / n.max(1));
    let averaging = extractor.config().synchronous_average;
    let mut averaged: Vec<Vec<f64>> = Vec::new();
    let mut noise = Vec::new();
    let windows_alone = step == RecordStep::WindowsAlone;
    if averaging && !windows_alone {
        averaged = channels.iter().map(|c| c.to_vec()).collect();
        let tracked = (step == RecordStep::Tracked)
            .then(|| extractor.prepare_record_tracked(&mut averaged, rate, shaft_speed_hz, &[]))
            .flatten();
        noise = match tracked {
            Some(n) => n,
            // Not order-tracked: averaged at one speed. For a drifting run whose mesh lines
            // cannot be tracked this is the smeared average a request never makes (it refuses
            // the record, `SpeedNotTracked`); such runs are rare and are kept, not dropped.
            None => {
                averaged = channels.iter().map(|c| c.to_vec()).collect();
                extractor
                    .prepare_record(&mut averaged, rate, shaft_speed_hz)
                    .unwrap_or_default()
            }
        };
    }
    (0..windows)
        .map(|w| {
            let range = w * n..(w + 1) * n;
            if averaging && windows_alone {
                averaged = channels.iter().map(|c| c[range.clone()].to_vec()).collect();
                noise = extractor
                    .prepare_record(&mut averaged, rate, shaft_speed_hz)
                    .unwrap_or_default();
            }
            let slices: Vec<(&str, &[f64])> = names
                .iter()
                .zip(channels)
                .enumerate()
                .map(|(i, (&name, &raw))| match averaged.get(i) {
                    Some(a) if windows_alone => (name, a.as_slice()),
                    Some(a) => (name, &a[range.clone()]),
                    None => (name, &raw[range.clone()]),
                })
                .collect();
            let window = Window::new(&slices, rate, min_samples)?;
            let mut out = Vec::new();
            extractor.extract_window_in_record(
                &window,
                shaft_speed_hz,
                &noise,
                scratch,
                &mut out,
            )?;
            Ok(out)
        })
        .collect()
}

/// Stacks per-run window features into a [`Dataset`].
pub fn assemble(
    descriptors: Vec<crate::features::FeatureDescriptor>,
    runs: &[RunSpec],
    per_run: Vec<Vec<Vec<f64>>>,
) -> Result<Dataset, LearnError> {
    let d = descriptors.len();
    let n: usize = per_run.iter().map(Vec::len).sum();
    let mut x = Array2::zeros((n, d));
    let (mut run_of, mut window_of) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut row = 0;
    for (r, windows) in per_run.iter().enumerate() {
        for (w, f) in windows.iter().enumerate() {
            if f.len() != d {
                return Err(LearnError::Data(format!(
                    "run {r} window {w} has {} features, expected {d}",
                    f.len()
                )));
            }
            x.row_mut(row)
                .assign(&ndarray::ArrayView1::from(f.as_slice()));
            run_of.push(r);
            window_of.push(w);
            row += 1;
        }
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(LearnError::Data("a feature value is not finite".into()));
    }
    Ok(Dataset {
        feature_names: descriptors.iter().map(|d| d.name.clone()).collect(),
        feature_sets: descriptors.iter().map(|d| d.set).collect(),
        x,
        run: run_of,
        window: window_of,
        runs: runs.to_vec(),
        recorded: None,
    })
}
