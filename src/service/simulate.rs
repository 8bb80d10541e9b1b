//! `GET|POST /simulate`: a synthetic record in exactly the request shape of `POST /diagnose`.
//!
//! The simulator (see [`crate::dynamics`]) plays the plant: bearing-housing sensors on the pinion
//! and gear shafts, at given speed, load, crack depth, noise and seed. By default it produces the
//! channels, quantity and sample rate the active model's input contract asks for, so
//! `curl .../simulate | curl --json @- .../diagnose` works against whatever model is active.
//!
//! Samples are rounded to 7 significant digits, as a 24-bit acquisition would deliver them.
//!
//! A simulation is CPU work of up to about half a second (capped through the internal step
//! count), so it runs on its own small worker pool, apart from diagnoses.

use std::sync::{Arc, Mutex};

use axum::body::Body;
use axum::extract::{Query, State};
use axum::http::HeaderMap;
use axum::routing::{get, MethodRouter};
use axum::Json;
use serde::{Deserialize, Deserializer};

use super::models::ModelQuery;
use super::{body, AppError, AppState};
use crate::dynamics::description::DescriptionError;
use crate::dynamics::{
    Channel, DynamicsError, GearboxDescription, GearboxSpec, OperatingPoint, ResolvedGearbox,
    SimulationConfig, SpeedProfile,
};
use crate::features::phase_space::Quantity;
use crate::gear::MeshStiffnessTable;
use crate::learn::diagnosis::contract::{quantity_name, InputContract};
use crate::learn::{ChannelRecord, DiagnoseRequest, MAX_SAMPLES_PER_CHANNEL};

/// Most internal integrator steps one request may cost (about 0.5 s of CPU).
const MAX_INTERNAL_STEPS: f64 = 3.0e6;

/// Longest start-up transient, s.
const MAX_TRANSIENT_S: f64 = 2.0;

/// Largest accepted |crack_phase_rad| (see `simulate`).
const MAX_PHASE_RAD: f64 = 1000.0;

/// Sensor locations the simulator can play.
const LOCATIONS: [&str; 2] = ["pinion_y", "gear_y"];

/// A simulation request the simulator cannot take (every one a 422).
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    /// `duration_s` outside (0, --simulate-max-duration-s].
    #[error("duration_s {duration_s}: expected more than 0 and at most {max_duration_s} s")]
    Duration {
        /// Asked for.
        duration_s: f64,
        /// The server's cap.
        max_duration_s: f64,
    },
    /// `transient_s` outside [0, 2].
    #[error("transient_s {0}: expected 0 to {MAX_TRANSIENT_S} s", MAX_TRANSIENT_S = MAX_TRANSIENT_S)]
    Transient(f64),
    /// `crack_phase_rad` too large to step through (see `check_request`).
    #[error("crack_phase_rad {0}: expected -{max} to {max} rad", max = MAX_PHASE_RAD)]
    Phase(f64),
    /// More integrator steps than one request may cost.
    #[error(
        "this record needs {0:.3e} integrator steps, at most {max:.0e} are allowed per request; \
         shorten duration_s or transient_s, or lower sample_rate_hz",
        max = MAX_INTERNAL_STEPS
    )]
    TooManySteps(f64),
    /// More samples per channel than `/diagnose` accepts.
    #[error("{0} samples per channel; /diagnose accepts at most {max}", max = MAX_SAMPLES_PER_CHANNEL)]
    TooManySamples(usize),
    /// `channels` is an empty list.
    #[error("channels is empty; name one or more of {}", LOCATIONS.join(", "))]
    NoChannels,
    /// A channel the simulator has no sensor for.
    #[error("unknown channel `{0}`; the simulator has {all}", all = LOCATIONS.join(", "))]
    UnknownChannel(String),
    /// A channel named twice.
    #[error("channel `{0}` is named twice")]
    DuplicateChannel(String),
    /// The simulator refused the configuration or failed.
    #[error(transparent)]
    Dynamics(#[from] DynamicsError),
    /// The response is not finite everywhere (parameters far outside any real gearbox).
    #[error(
        "the simulated response is not finite: the gearbox's parameters (bodies) are far outside \
         any real gearbox; check their units"
    )]
    NotFinite,
    /// The request's gearbox description was refused.
    #[error(transparent)]
    Gearbox(#[from] DescriptionError),
}

/// Stiffness tables kept (each is 32,775 doubles for Table 1, about 256 KiB).
const CACHED_TABLES: usize = 8;

/// The operating conditions to simulate; every field is optional.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulateRequest {
    /// Input (pinion) shaft speed, Hz.
    pub speed_hz: f64,
    /// Load torque on the output shaft, N m.
    pub load_nm: f64,
    /// How the speed varies about `speed_hz` within the run (constant if absent); JSON only.
    pub speed_profile: Option<SpeedProfile>,
    /// Root crack depth on one pinion tooth, mm (0: healthy).
    pub crack_depth_mm: f64,
    /// Pinion angle of the cracked tooth at t = 0, rad.
    pub crack_phase_rad: f64,
    /// White noise at this SNR, dB (none if absent).
    pub snr_db: Option<f64>,
    /// Seed of the noise and the initial-state perturbation.
    pub seed: u64,
    /// Record length, s (default: one window of the active model).
    pub duration_s: Option<f64>,
    /// Start-up transient simulated and discarded first, s.
    pub transient_s: f64,
    /// Output sample rate, Hz (default: the active model's).
    pub sample_rate_hz: Option<f64>,
    /// Sensor locations, `pinion_y` and/or `gear_y` (default: the active model's channels);
    /// a JSON array, or comma-separated in a query string.
    #[serde(deserialize_with = "names")]
    pub channels: Option<Vec<String>>,
    /// What the sensors measure (default: what the active model needs).
    pub quantity: Option<Quantity>,
    /// The gearbox to simulate (default: the model's, else Table 1's); JSON only.
    pub gearbox: Option<GearboxDescription>,
    /// The served model whose contract and gearbox fill in what the request leaves out
    /// (default: `default`); also `?model=` on a POST.
    pub model: Option<String>,
}

impl Default for SimulateRequest {
    fn default() -> Self {
        Self {
            speed_hz: 30.0,
            load_nm: 48.8,
            speed_profile: None,
            crack_depth_mm: 0.0,
            crack_phase_rad: 0.0,
            snr_db: None,
            seed: 0,
            duration_s: None,
            transient_s: 0.2,
            sample_rate_hz: None,
            channels: None,
            quantity: None,
            gearbox: None,
            model: None,
        }
    }
}

/// Channel names as a JSON array or one comma-separated string (query strings have no arrays).
fn names<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Vec<String>>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Names {
        List(Vec<String>),
        Csv(String),
    }
    Ok(Option::<Names>::deserialize(d)?.map(|n| match n {
        Names::List(list) => list,
        Names::Csv(text) => text
            .split(',')
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
            .collect(),
    }))
}

/// Mesh stiffness tables of recently simulated gearboxes and crack depths (building one takes
/// ~70 ms).
#[derive(Debug, Default)]
pub struct StiffnessCache {
    tables: Mutex<Vec<(String, Arc<MeshStiffnessTable>)>>,
}

impl StiffnessCache {
    fn get(&self, spec: &GearboxSpec) -> Result<Arc<MeshStiffnessTable>, DynamicsError> {
        // The spec's whole content (pair, material, crack) is the key: a table is only reused
        // for the same gearbox.
        let key = serde_json::to_string(spec).unwrap_or_default();
        let lock = || self.tables.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((_, table)) = lock().iter().find(|(k, _)| *k == key) {
            return Ok(table.clone());
        }
        // Built outside the lock: two requests may build the same table, neither waits.
        let table =
            Arc::new(spec.stiffness_table(MeshStiffnessTable::DEFAULT_POINTS_PER_REVOLUTION)?);
        let mut tables = lock();
        tables.retain(|(k, _)| *k != key);
        tables.insert(0, (key, table.clone()));
        tables.truncate(CACHED_TABLES);
        Ok(table)
    }
}

/// The routes of this module.
pub fn routes() -> Vec<(&'static str, MethodRouter<Arc<AppState>>)> {
    vec![("/simulate", get(simulate_get).post(simulate_post))]
}

async fn simulate_get(
    State(state): State<Arc<AppState>>,
    Query(request): Query<SimulateRequest>,
) -> Result<Json<DiagnoseRequest>, AppError> {
    run(state, request).await
}

async fn simulate_post(
    State(state): State<Arc<AppState>>,
    Query(query): Query<ModelQuery>,
    headers: HeaderMap,
    request_body: Body,
) -> Result<Json<DiagnoseRequest>, AppError> {
    let limit = body::PARAMETERS_LIMIT_BYTES.min(state.limits.body_limit_bytes);
    let bytes = body::read(request_body, limit).await?;
    let request = if bytes.iter().all(u8::is_ascii_whitespace) {
        SimulateRequest::default()
    } else {
        // serde reads a struct from a JSON array too (fields by position): `[]` would be a
        // default simulation. Only an object is a request.
        let value: serde_json::Value = body::parse_json(&headers, &bytes)?;
        if !value.is_object() {
            return Err(AppError::InvalidShape(serde::de::Error::custom(
                "the body must be a JSON object of simulation parameters (or empty)",
            )));
        }
        serde_json::from_value(value).map_err(AppError::from_json)?
    };
    let request = SimulateRequest {
        model: request.model.or(query.model),
        ..request
    };
    run(state, request).await
}

async fn run(
    state: Arc<AppState>,
    request: SimulateRequest,
) -> Result<Json<DiagnoseRequest>, AppError> {
    let active = state.requested_model(request.model.as_deref())?;
    let contract = active.model.input_contract().clone();
    // The request's gearbox, else the one the active model was trained for.
    let description = match &request.gearbox {
        Some(description) => Some(description.clone()),
        None => active.model.payload().training.config.gearbox.clone(),
    };
    let gearbox = description
        .unwrap_or_default()
        .resolve()
        .map_err(SimulateError::from)?;
    let params = match (
        &request.gearbox,
        &active.model.payload().training.config.gearbox,
    ) {
        (None, None) => None,
        _ => Some(gearbox.params),
    };
    let max_duration_s = state.limits.simulate_max_duration_s;
    let worker_state = state.clone();
    let record = state
        .simulation
        .run("simulation workers", move || {
            let target = Target {
                gearbox: &gearbox,
                params,
                contract: &contract,
            };
            simulate(&worker_state.stiffness, &request, &target, max_duration_s)
        })
        .await??;
    Ok(Json(record))
}

/// What a simulation plays: the gearbox, its 6-DOF parameters where they are not the
/// simulator's defaults, and the contract that fills in the sensors and the sampling.
struct Target<'a> {
    gearbox: &'a ResolvedGearbox,
    params: Option<crate::dynamics::SystemParams>,
    contract: &'a InputContract,
}

/// Checks the request, simulates, and packs the sensors into a /diagnose record.
fn simulate(
    cache: &StiffnessCache,
    request: &SimulateRequest,
    target: &Target,
    max_duration_s: f64,
) -> Result<DiagnoseRequest, SimulateError> {
    let contract = target.contract;
    let (names, quantity) = sensors(request, contract)?;
    let channels: Vec<Channel> = names
        .iter()
        .map(|name| simulator_channel(name, quantity))
        .collect();
    let mut config = simulation_config(request, contract, channels.clone(), max_duration_s)?;
    if let Some(params) = target.params {
        config.params = params;
    }
    let spec = GearboxSpec {
        pair: target.gearbox.pair.clone(),
        material: target.gearbox.material,
        crack_depth_mm: request.crack_depth_mm,
        ..GearboxSpec::default()
    };
    config.validate(spec.pair.pinion_teeth as usize)?;
    check_cost(&config)?;
    let table = cache.get(&spec)?;
    let output = spec.simulate(&table, &config, &mut |_| {})?;
    if !output.samples.iter().flatten().all(|x| x.is_finite()) {
        return Err(SimulateError::NotFinite);
    }
    let channels = names
        .iter()
        .zip(&channels)
        .map(|(name, &channel)| ChannelRecord {
            name: name.clone(),
            quantity: quantity_name(quantity).to_string(),
            unit: channel.unit().to_string(),
            samples: output
                .channel(channel)
                .unwrap_or_default()
                .iter()
                .map(|&x| sensor_precision(x))
                .collect(),
        })
        .collect();
    Ok(DiagnoseRequest {
        sample_rate_hz: Some(output.sample_rate_hz),
        shaft_speed_hz: Some(request.speed_hz),
        channels,
    })
}

/// The simulator's configuration for a request, with the request's own ranges checked (the
/// contract fills in what the request leaves out).
fn simulation_config(
    request: &SimulateRequest,
    contract: &InputContract,
    channels: Vec<Channel>,
    max_duration_s: f64,
) -> Result<SimulationConfig, SimulateError> {
    let sample_rate_hz = request
        .sample_rate_hz
        .or(contract.sample_rate_hz)
        .unwrap_or(20_000.0);
    let duration_s = request.duration_s.or(contract.window_s).unwrap_or(0.05);
    check_request(request, duration_s, max_duration_s)?;
    Ok(SimulationConfig {
        operating_point: OperatingPoint {
            input_speed_hz: request.speed_hz,
            load_torque_nm: request.load_nm,
        },
        speed_profile: request.speed_profile.unwrap_or_default(),
        cracked_tooth_angle_rad: request.crack_phase_rad,
        duration_s,
        transient_s: request.transient_s,
        sample_rate_hz,
        snr_db: request.snr_db,
        seed: request.seed,
        channels,
        ..SimulationConfig::default()
    })
}

/// The ranges only this route sets: the record's length, the transient and the crack phase.
fn check_request(
    request: &SimulateRequest,
    duration_s: f64,
    max_duration_s: f64,
) -> Result<(), SimulateError> {
    if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= max_duration_s) {
        return Err(SimulateError::Duration {
            duration_s,
            max_duration_s,
        });
    }
    if !(request.transient_s.is_finite() && (0.0..=MAX_TRANSIENT_S).contains(&request.transient_s))
    {
        return Err(SimulateError::Transient(request.transient_s));
    }
    // A finite but huge angle leaves no precision for the steps of the mesh angle (at 5.7e16
    // rad one ulp is 8 rad), and the integrator's search for the next stiffness jump then never
    // advances; a thousand radians is 160 revolutions, more than any phase needs.
    if !(request.crack_phase_rad.is_finite() && request.crack_phase_rad.abs() <= MAX_PHASE_RAD) {
        return Err(SimulateError::Phase(request.crack_phase_rad));
    }
    Ok(())
}

/// Caps the CPU a request costs and the record's size (what /diagnose would accept).
fn check_cost(config: &SimulationConfig) -> Result<(), SimulateError> {
    let (duration_s, sample_rate_hz) = (config.duration_s, config.sample_rate_hz);
    let steps = (duration_s + config.transient_s) * sample_rate_hz * config.decimation() as f64;
    if steps > MAX_INTERNAL_STEPS {
        return Err(SimulateError::TooManySteps(steps));
    }
    let samples = (duration_s * sample_rate_hz) as usize;
    if MAX_SAMPLES_PER_CHANNEL < samples {
        return Err(SimulateError::TooManySamples(samples));
    }
    Ok(())
}

/// `x` to 7 significant digits, about what a 24-bit acquisition resolves.
///
/// The simulator's full 17 digits are noise a real sensor never delivers, and they double the
/// size of the JSON (and the time to parse it) for nothing.
fn sensor_precision(x: f64) -> f64 {
    format!("{x:.6e}").parse().unwrap_or(x)
}

/// The sensor locations and quantity to simulate: the request's, else the contract's.
fn sensors(
    request: &SimulateRequest,
    contract: &InputContract,
) -> Result<(Vec<String>, Quantity), SimulateError> {
    let from_contract: Vec<&str> = contract
        .channels
        .iter()
        .map(|c| c.name.as_str())
        .filter(|n| LOCATIONS.contains(n))
        .collect();
    let contract_quantity = contract.channels.first().map(|c| c.quantity);
    let names: Vec<String> = match &request.channels {
        Some(names) => names.clone(),
        None if !from_contract.is_empty() => from_contract.iter().map(|n| n.to_string()).collect(),
        None => LOCATIONS.iter().map(|n| n.to_string()).collect(),
    };
    if names.is_empty() {
        return Err(SimulateError::NoChannels);
    }
    for (i, name) in names.iter().enumerate() {
        if !LOCATIONS.contains(&name.as_str()) {
            return Err(SimulateError::UnknownChannel(name.clone()));
        }
        if names[..i].contains(name) {
            return Err(SimulateError::DuplicateChannel(name.clone()));
        }
    }
    let quantity = request
        .quantity
        .or(contract_quantity)
        .unwrap_or(Quantity::Acceleration);
    Ok((names, quantity))
}

/// The simulator output that plays a sensor at `location` measuring `quantity`.
fn simulator_channel(location: &str, quantity: Quantity) -> Channel {
    match (location, quantity) {
        ("pinion_y", Quantity::Displacement) => Channel::PinionY,
        ("pinion_y", Quantity::Velocity) => Channel::PinionYVelocity,
        ("pinion_y", Quantity::Acceleration) => Channel::PinionYAcceleration,
        (_, Quantity::Displacement) => Channel::GearY,
        (_, Quantity::Velocity) => Channel::GearYVelocity,
        (_, Quantity::Acceleration) => Channel::GearYAcceleration,
    }
}
