//! Training from labelled recordings: a manifest of measured CSV files in, a [`Dataset`] out.
//!
//! The other source of a dataset beside the simulator ([`super::scenario`]); everything after
//! the dataset is the same code ([`fit_model`](crate::learn::train::fit_model): Fisher candidates, the C x gamma grid by group
//! k-fold, forward selection, Platt scaling, the held-out quality gate). Here:
//!
//! 1. `reading`: every manifest entry is parsed ([`crate::recordings`], errors name file and
//!    line) and its columns mapped;
//! 2. `features`: each recording is cut into non-overlapping windows of
//!    [`RecordingsSource::window_samples`] samples (the tail is dropped) and every window goes
//!    through the same [`FeatureExtractor`] as simulated data;
//! 3. the runs of the dataset are the recordings and its cross-validation groups are the
//!    manifest `group`s (a recording without one is its own group), so one load never sits in
//!    both the training and the test side of a fold; the held-out groups
//!    ([`RecordingsSource::held_out_groups`]) are scored only at the end, for the quality gate.
//!
//! Classes are the labels, the healthy label first, then the others in manifest order. A
//! measured fault usually has no crack depth (a broken tooth): such a class has
//! `crack_depth_mm: None`, the depth regressor is off unless every faulty label has a depth in
//! [`RecordingsSource::crack_depth_mm`], and the model answers depth 0 for it.
//!
//! Sample rate: when the manifest gives none, the model works in per-sample units (dt = 1 in
//! the phase-space integration; statistics are rate-free) and its input contract says so
//! (`sample_rate_hz: None`). Gear indicators need a rate in Hz, a shaft speed in Hz and the
//! pinion's tooth count; they are used only when every recording has a rate and a shaft speed,
//! and are left out otherwise. Per-sample indicators (a shaft frequency in cycles per sample)
//! were not built: the tooth count of a measured gearbox is rarely known (the SpectraQuest
//! README can only infer 32/80 teeth), and a wrong count puts the mesh "harmonics" on the wrong
//! bins, which would make the indicators measure noise while looking plausible.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::config::RecordingsSource;
use super::config::{ClassSpec, TrainingConfig};
use super::dataset::{assemble, window_features, Dataset, RecordStep, RecordedInput, RunSpec};
use super::diagnosis::contract::ContractChannel;
use super::diagnosis::plausibility::{self, Glitch};
use super::{LearnError, Progress, Stage};
use crate::dynamics::OperatingPoint;
use crate::features::phase_space::{PhaseSpaceMethod, Quantity};
use crate::features::{ExtractScratch, FeatureExtractor, SampleRate};
use crate::recordings::{map_channels, LabelledRecording, Manifest, Recording};

/// Stream of the seeded draw of held-out groups.
const HOLD_OUT_STREAM: u64 = 0x4845_4c44;

/// Reads and maps every recording of a manifest in parallel, in manifest order.
pub fn read_recordings(
    manifest: &Manifest,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
) -> Result<Vec<LabelledRecording>, LearnError> {
    let done = AtomicUsize::new(0);
    let n = manifest.recordings.len();
    manifest
        .recordings
        .par_iter()
        .map(|entry| {
            if cancel.load(Ordering::Relaxed) {
                return Err(LearnError::Cancelled);
            }
            let rec = Recording::from_file(&manifest.base_dir.join(&entry.file))?;
            let mapped = map_channels(entry, rec)?;
            let k = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress(Progress {
                stage: Stage::Reading,
                fraction: k as f64 / n as f64,
            });
            Ok(mapped)
        })
        .collect()
}

/// The dataset of a set of recordings, and the configuration [`fit_model`](crate::learn::train::fit_model) is to use with it
/// (classes from the labels, the depth regressor off unless every fault has a depth).
pub fn recorded_dataset(
    config: &TrainingConfig,
    source: &RecordingsSource,
    manifest: &Manifest,
    recordings: &[LabelledRecording],
    progress: &(dyn Fn(f64) + Sync),
    cancel: &AtomicBool,
) -> Result<(TrainingConfig, Dataset), LearnError> {
    let first = recordings
        .first()
        .ok_or_else(|| LearnError::Data("the manifest lists no recording".into()))?;
    let classes = label_classes(source, recordings, config.healthy_only.is_some())?;
    let names: Vec<String> = if source.channels.is_empty() {
        first.channel_names.clone()
    } else {
        source.channels.clone()
    };
    let columns = channel_columns(manifest, &names, recordings)?;
    let quantity = recorded_quantity(config, manifest)?;
    let rate_hz = common_rate(manifest, recordings)?;
    check_glitches(manifest, recordings, &names, &columns, rate_hz)?;
    let rate = SampleRate::from_option(rate_hz)?;
    let extractor = config.features.build()?;
    let windowing = Windowing {
        extractor: &extractor,
        names: names.iter().map(String::as_str).collect(),
        window_samples: source.window_samples,
        rate,
        with_indicators: recordings.iter().all(|r| {
            extractor.indicators_applicable(r.entry.sample_rate_hz, r.entry.shaft_speed_hz)
        }),
        min_samples: config.features.min_samples,
    };
    let (group_names, group_of_run) = groups_of(manifest, recordings);
    let held_out = held_out_groups(config, source, &group_names)?;
    let runs = run_specs(recordings, &classes, &held_out, &group_of_run);
    let per_run = windowing.features(manifest, recordings, &columns, progress, cancel)?;
    let descriptors = extractor.descriptors(&windowing.names, windowing.with_indicators);
    let mut dataset = assemble(descriptors, &runs, per_run)?;
    dataset.recorded = Some(RecordedInput {
        channels: names
            .iter()
            .map(|name| ContractChannel {
                name: name.clone(),
                quantity,
                unit: manifest.unit.clone(),
            })
            .collect(),
        sample_rate_hz: rate_hz,
        window_samples: source.window_samples,
        trained_speed_hz: trained_speed_hz(recordings),
        group_of_run,
        group_names,
        files: recordings.iter().map(|r| file_of(manifest, r)).collect(),
    });
    Ok((effective_config(config, classes), dataset))
}

/// The path of a recording as reports and errors name it.
fn file_of(manifest: &Manifest, r: &LabelledRecording) -> String {
    manifest.base_dir.join(&r.entry.file).display().to_string()
}

/// Classes: the healthy label first, then the faults in manifest order.
fn label_classes(
    source: &RecordingsSource,
    recordings: &[LabelledRecording],
    healthy_only: bool,
) -> Result<Vec<ClassSpec>, LearnError> {
    let mut labels: Vec<&str> = vec![source.healthy_label.as_str()];
    for r in recordings {
        if !labels.contains(&r.label.as_str()) {
            labels.push(&r.label);
        }
    }
    if !recordings.iter().any(|r| r.label == source.healthy_label) {
        return Err(LearnError::Data(format!(
            "no recording is labelled `{}` (recordings.healthy_label)",
            source.healthy_label
        )));
    }
    if labels.len() < 2 && !healthy_only {
        return Err(LearnError::Data(
            "every recording has the healthy label; at least one fault label is needed (or \
             train a healthy-only model: `healthy_only`)"
                .into(),
        ));
    }
    Ok(labels
        .iter()
        .enumerate()
        .map(|(i, &name)| ClassSpec {
            name: name.to_owned(),
            crack_depth_mm: if i == 0 {
                Some(0.0)
            } else {
                source.crack_depth_mm.get(name).copied()
            },
            crack_depth_fraction: None,
        })
        .collect())
}

/// The column of each named channel in each recording.
fn channel_columns(
    manifest: &Manifest,
    names: &[String],
    recordings: &[LabelledRecording],
) -> Result<Vec<Vec<usize>>, LearnError> {
    recordings
        .iter()
        .map(|r| {
            names
                .iter()
                .map(|n| {
                    r.channel_names.iter().position(|c| c == n).ok_or_else(|| {
                        LearnError::Data(format!(
                            "{}: no channel `{n}` (channels: {})",
                            file_of(manifest, r),
                            r.channel_names.join(", ")
                        ))
                    })
                })
                .collect()
        })
        .collect()
}

/// Refuses a recording with a dead channel, a held stretch or clipping in a channel the model
/// reads, by the checks a request meets ([`plausibility::held_or_clipped`]): a model trained on
/// a dropout would learn it as the label's vibration, and a healthy label's dropouts would be
/// answered healthy ever after.
fn check_glitches(
    manifest: &Manifest,
    recordings: &[LabelledRecording],
    names: &[String],
    columns: &[Vec<usize>],
    rate_hz: Option<f64>,
) -> Result<(), LearnError> {
    for (r, cols) in recordings.iter().zip(columns) {
        for (name, &col) in names.iter().zip(cols) {
            let samples = &r.channels[col];
            let what = match plausibility::held_or_clipped(samples, rate_hz) {
                None | Some(Glitch::LightlyClipped(_)) => continue,
                Some(Glitch::Dead { value }) => {
                    format!(
                        "every one of its {} samples is {value} (a dead channel)",
                        samples.len()
                    )
                }
                Some(Glitch::Held(h)) => format!(
                    "{} consecutive samples from index {} hold {} (a dropout or a stuck \
                     converter); train on the part before or after it, as recordings of their own",
                    h.len, h.index, h.value
                ),
                Some(Glitch::Clipped(c)) => format!(
                    "{} samples ({:.2}%) sit exactly at its extreme values {} and {} (clipped, \
                     more than {}% of them); record it again with a lower gain",
                    c.at_max + c.at_min,
                    100.0 * c.fraction,
                    c.min,
                    c.max,
                    100.0 * plausibility::MAX_CLIPPED_FRACTION
                ),
            };
            return Err(LearnError::Data(format!(
                "{}: channel `{name}`: {what}",
                file_of(manifest, r)
            )));
        }
    }
    Ok(())
}

/// The manifest's quantity, which must be the one the phase-space features expect.
fn recorded_quantity(config: &TrainingConfig, manifest: &Manifest) -> Result<Quantity, LearnError> {
    let quantity = match manifest.quantity.trim().to_ascii_lowercase().as_str() {
        "acceleration" => Quantity::Acceleration,
        "velocity" => Quantity::Velocity,
        "displacement" => Quantity::Displacement,
        other => {
            return Err(LearnError::Config(format!(
                "manifest quantity `{other}` is not acceleration, velocity or displacement"
            )))
        }
    };
    let measured = match config.features.phase_space {
        PhaseSpaceMethod::Kinematic { measured, .. } | PhaseSpaceMethod::Delay { measured, .. } => {
            measured
        }
    };
    if measured != quantity {
        return Err(LearnError::Config(format!(
            "the recordings measure {quantity:?} but features.phase_space expects {measured:?}"
        )));
    }
    Ok(quantity)
}

/// The sample rate every recording shares (`None`: none gives one).
fn common_rate(
    manifest: &Manifest,
    recordings: &[LabelledRecording],
) -> Result<Option<f64>, LearnError> {
    let Some(first) = recordings.first() else {
        return Ok(None);
    };
    let rate_hz = first.entry.sample_rate_hz;
    if let Some(r) = recordings
        .iter()
        .find(|r| r.entry.sample_rate_hz != rate_hz)
    {
        return Err(LearnError::Data(format!(
            "{}: sample rate {:?} Hz differs from {:?} Hz of {}; give every recording the same \
             rate, or none (per-sample units)",
            file_of(manifest, r),
            r.entry.sample_rate_hz,
            rate_hz,
            file_of(manifest, first)
        )));
    }
    Ok(rate_hz)
}

/// [min, max] of the recordings' shaft speeds, Hz ([0, 0] unless every recording gives one).
fn trained_speed_hz(recordings: &[LabelledRecording]) -> [f64; 2] {
    let speeds: Vec<f64> = recordings
        .iter()
        .filter_map(|r| r.entry.shaft_speed_hz)
        .collect();
    if speeds.len() == recordings.len() {
        [
            speeds.iter().copied().fold(f64::INFINITY, f64::min),
            speeds.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        ]
    } else {
        [0.0, 0.0]
    }
}

/// The group names in manifest order (a recording without a group is its own, named by its
/// file), and the group of each recording.
fn groups_of(manifest: &Manifest, recordings: &[LabelledRecording]) -> (Vec<String>, Vec<usize>) {
    let mut group_names: Vec<String> = Vec::new();
    let group_of_run: Vec<usize> = recordings
        .iter()
        .map(|r| {
            let name = r
                .entry
                .group
                .clone()
                .unwrap_or_else(|| file_of(manifest, r));
            match group_names.iter().position(|g| *g == name) {
                Some(g) => g,
                None => {
                    group_names.push(name);
                    group_names.len() - 1
                }
            }
        })
        .collect();
    (group_names, group_of_run)
}

/// One run per recording: its class, depth, shaft speed and whether its group is held out.
fn run_specs(
    recordings: &[LabelledRecording],
    classes: &[ClassSpec],
    held_out: &[usize],
    group_of_run: &[usize],
) -> Vec<RunSpec> {
    recordings
        .iter()
        .enumerate()
        .map(|(id, r)| {
            let class = classes.iter().position(|c| c.name == r.label);
            let depth = class.and_then(|c| classes[c].crack_depth_mm);
            RunSpec {
                id,
                class,
                crack_depth_mm: depth.unwrap_or(0.0),
                operating_point: OperatingPoint {
                    input_speed_hz: r.entry.shaft_speed_hz.unwrap_or(0.0),
                    load_torque_nm: 0.0,
                },
                crack_phase_rad: 0.0,
                snr_db: None,
                seed: 0,
                held_out: held_out.contains(&group_of_run[id]),
                windows_alone: false,
                speed_profile: Default::default(),
                anti_alias: Default::default(),
                filtered_noise: false,
                record_s: None,
            }
        })
        .collect()
}

/// How every recording is cut into windows and turned into features.
struct Windowing<'a> {
    extractor: &'a FeatureExtractor,
    names: Vec<&'a str>,
    window_samples: usize,
    rate: SampleRate,
    with_indicators: bool,
    min_samples: usize,
}

impl Windowing<'_> {
    /// The feature rows of every window of every recording, in parallel, in manifest order.
    fn features(
        &self,
        manifest: &Manifest,
        recordings: &[LabelledRecording],
        columns: &[Vec<usize>],
        progress: &(dyn Fn(f64) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Vec<Vec<Vec<f64>>>, LearnError> {
        let n = self.window_samples;
        let done = AtomicUsize::new(0);
        recordings
            .par_iter()
            .zip(columns.par_iter())
            .map_init(ExtractScratch::default, |scratch, (r, cols)| {
                if cancel.load(Ordering::Relaxed) {
                    return Err(LearnError::Cancelled);
                }
                let len = r.channels.first().map_or(0, Vec::len);
                if len < n {
                    return Err(LearnError::Data(format!(
                        "{}: {len} samples, shorter than one window of {n}",
                        file_of(manifest, r)
                    )));
                }
                let shaft = self
                    .with_indicators
                    .then_some(r.entry.shaft_speed_hz)
                    .flatten();
                let channels: Vec<&[f64]> =
                    cols.iter().map(|&c| r.channels[c].as_slice()).collect();
                let windows = window_features(
                    self.extractor,
                    &self.names,
                    &channels,
                    n,
                    self.rate,
                    shaft,
                    self.min_samples,
                    RecordStep::Whole,
                    scratch,
                )?;
                let k = done.fetch_add(1, Ordering::Relaxed) + 1;
                progress(k as f64 / recordings.len() as f64);
                Ok(windows)
            })
            .collect()
    }
}

/// The configuration [`fit_model`] uses on recordings: the label classes, no report pairs, and
/// the depth regressor only when every fault has a depth.
fn effective_config(config: &TrainingConfig, classes: Vec<ClassSpec>) -> TrainingConfig {
    let mut effective = config.clone();
    let all_depths = classes[1..].iter().all(|c| c.crack_depth_mm.is_some());
    effective.depth.enabled = config.depth.enabled && all_depths;
    effective.classes = classes;
    effective.report_pairs = Vec::new();
    effective
}

/// Indices of the held-out groups: the named ones, or a seeded `held_out_fraction` of all.
fn held_out_groups(
    config: &TrainingConfig,
    source: &RecordingsSource,
    group_names: &[String],
) -> Result<Vec<usize>, LearnError> {
    if !source.held_out_groups.is_empty() {
        return source
            .held_out_groups
            .iter()
            .map(|g| {
                group_names.iter().position(|n| n == g).ok_or_else(|| {
                    LearnError::Config(format!(
                        "`recordings.held_out_groups`: no recording has group `{g}` (groups: {})",
                        group_names.join(", ")
                    ))
                })
            })
            .collect();
    }
    if config.held_out_fraction <= 0.0 {
        return Ok(Vec::new());
    }
    let n = ((group_names.len() as f64 * config.held_out_fraction).round() as usize)
        .max(1)
        .min(group_names.len().saturating_sub(2));
    let mut ids: Vec<usize> = (0..group_names.len()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    rng.set_stream(HOLD_OUT_STREAM);
    ids.shuffle(&mut rng);
    ids.truncate(n);
    ids.sort_unstable();
    Ok(ids)
}
