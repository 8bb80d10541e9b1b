//! Scenarios and datasets: the runs a configuration asks for, simulated and cut into windows.
//!
//! In the learning data flow this is configuration -> runs -> sampled records -> windows ->
//! feature matrix. Each run has its own operating point (speed and load drawn uniformly from the
//! configured ranges), crack phase (uniform over a revolution), perturbed initial state and,
//! for a configured fraction, white noise at an SNR drawn from a list. Everything random about
//! run i comes from its own ChaCha8 stream (the configuration's seed, stream i), and the runs
//! are simulated in parallel but collected in order, so the same seed gives the same dataset bit
//! for bit whatever the number of threads.
//!
//! The simulator plays the sensors: each [`SensorSpec`](super::SensorSpec) names a bearing
//! housing y signal (acceleration by default), which becomes one request channel. Noise is
//! added per channel and per record (SNR = signal variance over noise variance), after the
//! clean simulation, so evaluation can add several noise levels to one simulated run.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::config::TrainingConfig;
use super::dataset::{assemble, window_features, Dataset, RecordStep, RunSpec};
use super::diagnosis::contract::{quantity_name, si_unit, InputContract};
use super::diagnosis::request::{ChannelRecord, DiagnoseRequest};
use super::diagnosis::speed::drift_seen;
use super::LearnError;
use crate::dynamics::daq::{add_filtered_noise, add_white_noise, variance, AntiAliasFilter};
use crate::dynamics::{
    GearboxSpec, OperatingPoint, ResolvedGearbox, SimulationConfig, SpeedProfile,
};
use crate::features::{ExtractScratch, FeatureExtractor, SampleRate};
use crate::gear::{GearPair, Member, MeshStiffnessTable};

/// Stream of the held-out draw (run streams are 1, 2, ...).
const HOLD_OUT_STREAM: u64 = 0;

fn draw(rng: &mut ChaCha8Rng, range: [f64; 2]) -> f64 {
    if range[1] > range[0] {
        rng.gen_range(range[0]..=range[1])
    } else {
        range[0]
    }
}

/// The runs of a configuration: `runs_per_class` per class, then the depth regressor's extra
/// runs; a seeded `held_out_fraction` of each class's runs (and of the extra runs) is held out.
pub fn plan_runs(config: &TrainingConfig) -> Vec<RunSpec> {
    let mut runs = Vec::new();
    let cycle = &config.variation.record_s_cycle;
    // The n-th run of a class (or of the depth runs) takes the cycle's (n mod len)-th length.
    let record_s = |n: usize| (!cycle.is_empty()).then(|| cycle[n % cycle.len()]);
    let mut push = |class: Option<usize>, depth: Option<f64>, record_s: Option<f64>| {
        let id = runs.len();
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        rng.set_stream(id as u64 + 1);
        let depth = depth.unwrap_or_else(|| draw(&mut rng, config.depth.depth_range_mm));
        let v = &config.variation;
        let operating_point = OperatingPoint {
            input_speed_hz: draw(&mut rng, config.operating.speed_hz),
            load_torque_nm: draw(&mut rng, config.operating.load_nm),
        };
        let crack_phase_rad = if v.random_crack_phase {
            rng.gen_range(0.0..std::f64::consts::TAU)
        } else {
            0.0
        };
        let noisy = !v.snr_db.is_empty() && rng.gen::<f64>() >= v.clean_fraction;
        let snr_db = noisy.then(|| v.snr_db[rng.gen_range(0..v.snr_db.len())]);
        let seed = rng.gen();
        // Drawn last, so the draws above do not depend on it.
        let windows_alone =
            v.windows_alone_fraction > 0.0 && rng.gen::<f64>() < v.windows_alone_fraction;
        // After every other draw, and only when asked for: datasets without drift stay the same.
        let speed_profile = if v.speed_drift[1] > 0.0 {
            SpeedProfile::Sinusoidal {
                relative_amplitude: draw(&mut rng, v.speed_drift),
                period_s: draw(&mut rng, v.speed_drift_period_s),
                phase_rad: rng.gen_range(0.0..std::f64::consts::TAU),
            }
        } else {
            SpeedProfile::Constant
        };
        let anti_alias = if v.varies_anti_alias() {
            let pass_edge = draw(&mut rng, v.anti_alias_pass_edge);
            AntiAliasFilter {
                pass_edge,
                stop_edge: pass_edge + draw(&mut rng, v.anti_alias_transition),
                attenuation_db: draw(&mut rng, v.anti_alias_attenuation_db),
            }
        } else {
            AntiAliasFilter::default()
        };
        // Drawn after every other draw, and only when asked for.
        let filtered_noise =
            v.filtered_noise_fraction > 0.0 && rng.gen::<f64>() < v.filtered_noise_fraction;
        runs.push(RunSpec {
            id,
            class,
            crack_depth_mm: depth,
            operating_point,
            crack_phase_rad,
            snr_db,
            seed,
            held_out: false,
            windows_alone,
            speed_profile,
            anti_alias,
            filtered_noise,
            record_s,
        });
    };
    for (c, spec) in config.classes.iter().enumerate() {
        for n in 0..config.runs_per_class {
            push(
                Some(c),
                Some(spec.crack_depth_mm.unwrap_or(0.0)),
                record_s(n),
            );
        }
    }
    if config.depth.enabled {
        for n in 0..config.depth.extra_runs {
            push(None, None, record_s(n));
        }
    }
    mark_held_out(&mut runs, config);
    runs
}

/// Marks a seeded fraction of each class's runs (and of the extra runs) as held out.
fn mark_held_out(runs: &mut [RunSpec], config: &TrainingConfig) {
    if config.held_out_fraction <= 0.0 {
        return;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    rng.set_stream(HOLD_OUT_STREAM);
    let mut groups: Vec<Option<usize>> = (0..config.classes.len()).map(Some).collect();
    groups.push(None);
    for g in groups {
        let mut ids: Vec<usize> = runs.iter().filter(|r| r.class == g).map(|r| r.id).collect();
        let n = if g.is_some() {
            config.held_out_runs_per_class()
        } else {
            (ids.len() as f64 * config.held_out_fraction).round() as usize
        };
        ids.shuffle(&mut rng);
        for &id in ids.iter().take(n) {
            runs[id].held_out = true;
        }
    }
}

/// The sampled sensor signals of one run (clean; see [`add_noise`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// One vector per sensor, in the configuration's sensor order.
    pub samples: Vec<Vec<f64>>,
}

/// The gearbox of a recipe with a root crack of `crack_depth_mm` on its pinion (0: healthy).
fn cracked(gearbox: &ResolvedGearbox, crack_depth_mm: f64) -> GearboxSpec {
    GearboxSpec {
        pair: gearbox.pair.clone(),
        material: gearbox.material,
        crack_depth_mm,
        ..GearboxSpec::default()
    }
}

/// Mesh stiffness tables, one per distinct crack depth, built once and shared by the runs.
pub struct StiffnessTables(HashMap<u64, MeshStiffnessTable>);

impl StiffnessTables {
    /// Builds the tables the runs need (in parallel); a cancel is honoured between tables (a
    /// job's first seconds are these tables, so a cancel must not wait for all of them).
    pub fn for_runs(
        gearbox: &ResolvedGearbox,
        runs: &[RunSpec],
        cancel: &AtomicBool,
    ) -> Result<Self, LearnError> {
        let mut depths: Vec<f64> = runs.iter().map(|r| r.crack_depth_mm).collect();
        depths.sort_by(f64::total_cmp);
        depths.dedup();
        let tables = depths
            .par_iter()
            .map(|&d| {
                if cancel.load(Ordering::Relaxed) {
                    return Err(LearnError::Cancelled);
                }
                cracked(gearbox, d)
                    .stiffness_table(MeshStiffnessTable::DEFAULT_POINTS_PER_REVOLUTION)
                    .map(|t| (d.to_bits(), t))
                    .map_err(|source| LearnError::Simulation {
                        run: runs
                            .iter()
                            .find(|r| r.crack_depth_mm == d)
                            .map_or(0, |r| r.id),
                        source,
                    })
            })
            .collect::<Result<HashMap<_, _>, _>>()?;
        Ok(Self(tables))
    }

    fn get(&self, depth_mm: f64) -> &MeshStiffnessTable {
        &self.0[&depth_mm.to_bits()]
    }
}

/// The simulator configuration of one run (clean: noise is added afterwards).
pub fn simulation_config(
    config: &TrainingConfig,
    gearbox: &ResolvedGearbox,
    run: &RunSpec,
) -> SimulationConfig {
    SimulationConfig {
        operating_point: run.operating_point,
        speed_profile: run.speed_profile,
        anti_alias: run.anti_alias,
        cracked_tooth_angle_rad: run.crack_phase_rad,
        duration_s: config.windows_of(run) as f64 * config.window_s,
        transient_s: config.transient_s,
        sample_rate_hz: config.sample_rate_hz,
        min_internal_rate_hz: config.min_internal_rate_hz,
        snr_db: None,
        seed: run.seed,
        initial_perturbation: config.variation.initial_perturbation,
        channels: config.sensors.iter().map(|s| s.signal).collect(),
        params: gearbox.params,
        ..SimulationConfig::default()
    }
}

/// Simulates one run's clean record.
pub fn simulate_run(
    config: &TrainingConfig,
    gearbox: &ResolvedGearbox,
    run: &RunSpec,
    tables: &StiffnessTables,
) -> Result<Record, LearnError> {
    let sim = simulation_config(config, gearbox, run);
    let out = cracked(gearbox, run.crack_depth_mm)
        .simulate(tables.get(run.crack_depth_mm), &sim, &mut |_| {})
        .map_err(|source| LearnError::Simulation {
            run: run.id,
            source,
        })?;
    Ok(Record {
        samples: out.samples,
    })
}

/// One run's clean record as [`simulate_runs`] makes it, with no progress to report and no
/// cancellation: the single record a test or a benchmark builds a request from.
pub fn simulate_one(config: &TrainingConfig, run: &RunSpec) -> Result<Record, LearnError> {
    let mut records = simulate_runs(
        config,
        std::slice::from_ref(run),
        &|_| {},
        &AtomicBool::new(false),
    )?;
    Ok(records.remove(0))
}

/// Adds Gaussian noise at `snr_db` to every channel (seeded by the run and the level): white,
/// or through the run's anti-alias filter when the run says so ([`RunSpec::filtered_noise`]).
pub fn add_noise(record: &mut Record, snr_db: f64, run: &RunSpec) {
    let mut rng = ChaCha8Rng::seed_from_u64(run.seed ^ 0x6e6f_6973_655f_7372);
    rng.set_stream(snr_db.to_bits());
    for s in record.samples.iter_mut() {
        if run.filtered_noise {
            add_filtered_noise(s, snr_db, &run.anti_alias, &mut rng);
        } else {
            add_white_noise(s, snr_db, &mut rng);
        }
    }
}

/// Mesh harmonics [`add_gear_sidebands`] puts sidebands beside.
pub const SIDEBAND_HARMONICS: u32 = 6;

/// Gear-shaft orders [`add_gear_sidebands`] puts either side of each.
pub const SIDEBAND_ORDERS: u32 = 3;

/// Adds to every channel of a constant-speed record the lines a real pair's vibration holds
/// beside its mesh harmonics and the simulator's does not: at `j f_m +- k f_g` (the mesh and
/// gear-shaft frequencies at the run's speed) for the first [`SIDEBAND_HARMONICS`] mesh
/// harmonics below 0.45 of the rate and `k` up to [`SIDEBAND_ORDERS`], each line `share` of
/// the channel's power about its mean, at a phase fixed by `j` and `k`. Such sidebands stand on
/// the gear shaft's orders, which the pinion's do not cover: what an outsider's gearbox adds.
pub fn add_gear_sidebands(
    record: &mut Record,
    run: &RunSpec,
    pair: &GearPair,
    sample_rate_hz: f64,
    share: f64,
) {
    let shaft_hz = run.operating_point.input_speed_hz;
    let mesh_hz = f64::from(pair.teeth(Member::Pinion)) * shaft_hz;
    let gear_hz = mesh_hz / f64::from(pair.teeth(Member::Gear));
    let lines: Vec<(f64, f64)> = (1..=SIDEBAND_HARMONICS)
        .filter(|&j| f64::from(j) * mesh_hz < 0.45 * sample_rate_hz)
        .flat_map(|j| {
            (1..=SIDEBAND_ORDERS).flat_map(move |k| {
                [-1.0, 1.0].map(|side| {
                    let hz = f64::from(j) * mesh_hz + side * f64::from(k) * gear_hz;
                    (hz, 0.7 * f64::from(j) + side * f64::from(k))
                })
            })
        })
        .collect();
    for x in &mut record.samples {
        let amplitude = (2.0 * share * variance(x)).sqrt();
        for &(hz, phase) in &lines {
            let step = std::f64::consts::TAU * hz / sample_rate_hz;
            for (t, v) in x.iter_mut().enumerate() {
                *v += amplitude * (step * t as f64 + phase).sin();
            }
        }
    }
}

/// Simulates every run in parallel, in order; `progress` gets the fraction done.
pub fn simulate_runs(
    config: &TrainingConfig,
    runs: &[RunSpec],
    progress: &(dyn Fn(f64) + Sync),
    cancel: &AtomicBool,
) -> Result<Vec<Record>, LearnError> {
    let gearbox = config.resolved_gearbox()?;
    let tables = StiffnessTables::for_runs(&gearbox, runs, cancel)?;
    let done = AtomicUsize::new(0);
    runs.par_iter()
        .map(|run| {
            if cancel.load(Ordering::Relaxed) {
                return Err(LearnError::Cancelled);
            }
            let mut record = simulate_run(config, &gearbox, run, &tables)?;
            if let Some(snr) = run.snr_db {
                add_noise(&mut record, snr, run);
            }
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress(n as f64 / runs.len() as f64);
            Ok(record)
        })
        .collect()
}

/// One record as the `POST /diagnose` request a plant would send to a model with `contract`:
/// the sensors the contract reads (it refuses others), in SI units, at the run's shaft speed.
pub fn record_request(
    config: &TrainingConfig,
    run: &RunSpec,
    record: &Record,
    contract: &InputContract,
) -> DiagnoseRequest {
    let channels = config
        .sensors
        .iter()
        .zip(&record.samples)
        .filter(|(s, _)| contract.channels.iter().any(|c| c.name == s.name))
        .map(|(s, samples)| {
            let quantity = s.quantity().unwrap_or_default();
            ChannelRecord {
                name: s.name.clone(),
                quantity: quantity_name(quantity).to_owned(),
                unit: si_unit(quantity).to_owned(),
                samples: samples.clone(),
            }
        })
        .collect();
    DiagnoseRequest {
        sample_rate_hz: Some(config.sample_rate_hz),
        shaft_speed_hz: Some(run.operating_point.input_speed_hz),
        channels,
    }
}

/// Names of the sensors, in order.
pub fn sensor_names(config: &TrainingConfig) -> Vec<&str> {
    config.sensors.iter().map(|s| s.name.as_str()).collect()
}

/// Feature vectors of every whole window of one run's record, at the run's shaft speed, the
/// record-level step as a request of the record would take it ([`record_step`]).
pub fn record_features(
    config: &TrainingConfig,
    extractor: &FeatureExtractor,
    run: &RunSpec,
    record: &Record,
    scratch: &mut ExtractScratch,
) -> Result<Vec<Vec<f64>>, LearnError> {
    let channels: Vec<&[f64]> = record.samples.iter().map(Vec::as_slice).collect();
    let shaft_speed_hz = run.operating_point.input_speed_hz;
    window_features(
        extractor,
        &sensor_names(config),
        &channels,
        config.window_samples(),
        SampleRate::from_hz(config.sample_rate_hz)?,
        Some(shaft_speed_hz),
        config.features.min_samples,
        record_step(config, run, &channels),
        scratch,
    )
}

/// How `POST /diagnose` would average a run's record: each window alone for a run of lone
/// windows; order-tracked when its speed drifts enough for the request's drift check to see
/// it ([`drift_seen`]); else at one speed. A run at constant speed is not checked, so
/// recipes without drift train as before.
pub fn record_step(config: &TrainingConfig, run: &RunSpec, channels: &[&[f64]]) -> RecordStep {
    if run.windows_alone {
        return RecordStep::WindowsAlone;
    }
    let drifting = config.features.synchronous_average
        && !run.speed_profile.is_constant()
        && drift_seen(
            channels,
            config.sample_rate_hz,
            config.features.pinion_teeth,
            run.operating_point.input_speed_hz,
        );
    if drifting {
        RecordStep::Tracked
    } else {
        RecordStep::Whole
    }
}

/// Extracts every window of every record in parallel into a [`Dataset`].
pub fn extract_dataset(
    config: &TrainingConfig,
    runs: &[RunSpec],
    records: &[Record],
    progress: &(dyn Fn(f64) + Sync),
    cancel: &AtomicBool,
) -> Result<Dataset, LearnError> {
    let extractor = config.features.build()?;
    let names = sensor_names(config);
    let descriptors = extractor.descriptors(&names, true);
    let done = AtomicUsize::new(0);
    let per_run: Vec<Vec<Vec<f64>>> = runs
        .par_iter()
        .zip(records.par_iter())
        .map_init(ExtractScratch::default, |scratch, (run, record)| {
            if cancel.load(Ordering::Relaxed) {
                return Err(LearnError::Cancelled);
            }
            let f = record_features(config, &extractor, run, record, scratch)?;
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress(n as f64 / runs.len() as f64);
            Ok(f)
        })
        .collect::<Result<_, _>>()?;
    assemble(descriptors, runs, per_run)
}
