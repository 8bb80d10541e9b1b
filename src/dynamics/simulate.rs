//! One simulated run: operating point in, DAQ-style sampled channels out.
//!
//! Sits on top of the model, the integrator and the DAQ chain. The mesh stiffness comes from a
//! [`StiffnessProfile`] over the pinion angle (built once per crack configuration in
//! [`crate::gear`]); each internal step uses the exact mean of that profile over the angle the
//! pinion sweeps in the step, so engagement instants need not fall on step boundaries. The
//! nominal angle follows the run's [`SpeedProfile`] (constant by default; see
//! [`super::speed_profile`]). The stiffness is read at the nominal pinion angle: the dynamic deviation is below 1e-3 rad, a phase
//! shift of the stiffness curve that the operating point's crack phase already randomises.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::daq::{add_white_noise, AntiAliasFilter, DaqChain};
use super::integrator::{step_map, step_map_forced, Propagator};
use super::model::{GearboxModel, State, GEAR_Y, MOTOR, N_DOF, PINION_Y};
use super::params::{SpeedRegulator, SystemParams};
use super::speed_profile::{NominalRotation, SpeedProfile};
use super::DynamicsError;
use crate::gear::MeshStiffnessTable;

/// Mesh stiffness as a function of pinion angle (cracked tooth entering contact at angle 0).
pub trait StiffnessProfile: Sync {
    /// Mean stiffness over the pinion angle interval [a, b].
    fn mean_stiffness_between(&self, angle_a_rad: f64, angle_b_rad: f64) -> f64;
    /// Stiffness at one angle.
    fn stiffness_at(&self, angle_rad: f64) -> f64;
    /// Largest stiffness anywhere, to size the propagator grid.
    fn max_stiffness_n_per_m(&self) -> f64;
    /// An antiderivative of k over pinion angle, so that consecutive steps share one lookup.
    fn stiffness_integral(&self, angle_rad: f64) -> f64;
}

/// Pinion angles where the stiffness jumps (a tooth pair enters or leaves contact): every
/// `offsets_rad[i] + m pitch_rad`. Steps that contain one are subdivided.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshEvents {
    /// Angular period of the events (one tooth pitch).
    pub pitch_rad: f64,
    /// Event angles within one period.
    pub offsets_rad: Vec<f64>,
}

impl MeshEvents {
    /// Engagement at multiples of the tooth pitch, disengagement one engagement span later.
    pub fn of_pair(pair: &crate::gear::GearPair) -> Self {
        let pitch = pair.tooth_pitch_angle_rad();
        Self {
            pitch_rad: pitch,
            offsets_rad: vec![0.0, pair.engagement_span_rad().rem_euclid(pitch)],
        }
    }

    /// The first event angle strictly after `angle_rad`.
    pub fn next_after(&self, angle_rad: f64) -> f64 {
        self.offsets_rad
            .iter()
            .map(|&o| {
                let mut e = o + self.pitch_rad * ((angle_rad - o) / self.pitch_rad).ceil();
                if e <= angle_rad {
                    e += self.pitch_rad;
                }
                e
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// Sub-steps taken across a step that contains a stiffness jump. Averaging k over a step that
/// holds a jump is only first-order accurate at that step (the stiff coupling modes see the jump
/// at the wrong instant); splitting those few steps (about 1,100 per second) into 16 makes the
/// response converge at the 1e-4 level as the step halves, at a cost of about 2 %.
const JUMP_SUBSTEPS: usize = 16;

impl StiffnessProfile for MeshStiffnessTable {
    fn mean_stiffness_between(&self, angle_a_rad: f64, angle_b_rad: f64) -> f64 {
        MeshStiffnessTable::mean_stiffness_between(self, angle_a_rad, angle_b_rad)
    }
    fn stiffness_at(&self, angle_rad: f64) -> f64 {
        self.mesh_stiffness_n_per_m(angle_rad)
    }
    fn max_stiffness_n_per_m(&self) -> f64 {
        self.max_n_per_m()
    }
    fn stiffness_integral(&self, angle_rad: f64) -> f64 {
        MeshStiffnessTable::stiffness_integral(self, angle_rad)
    }
}

/// A constant mesh stiffness, for checks against closed-form results.
#[derive(Debug, Clone, Copy)]
pub struct ConstantStiffness(pub f64);

impl StiffnessProfile for ConstantStiffness {
    fn mean_stiffness_between(&self, _: f64, _: f64) -> f64 {
        self.0
    }
    fn stiffness_at(&self, _: f64) -> f64 {
        self.0
    }
    fn max_stiffness_n_per_m(&self) -> f64 {
        self.0
    }
    fn stiffness_integral(&self, angle_rad: f64) -> f64 {
        self.0 * angle_rad
    }
}

/// One output channel of the simulator. Angles and speeds are deviations from nominal rotation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Channel {
    /// Motor angle deviation.
    MotorAngle,
    /// Pinion angle deviation.
    PinionAngle,
    /// Pinion centre y displacement.
    PinionY,
    /// Gear centre y displacement.
    GearY,
    /// Gear angle deviation.
    GearAngle,
    /// Load angle deviation.
    LoadAngle,
    /// Motor speed deviation.
    MotorSpeed,
    /// Pinion speed deviation.
    PinionSpeed,
    /// Pinion centre y velocity.
    PinionYVelocity,
    /// Gear centre y velocity.
    GearYVelocity,
    /// Gear speed deviation.
    GearSpeed,
    /// Load speed deviation.
    LoadSpeed,
    /// Pinion bearing y acceleration (what an accelerometer on its housing sees).
    PinionYAcceleration,
    /// Gear bearing y acceleration.
    GearYAcceleration,
    /// Dynamic transmission error along the line of action (the mesh deflection).
    TransmissionError,
    /// Mesh stiffness in effect (0 while the teeth are separated).
    MeshStiffness,
    /// Mesh force k delta + c delta'.
    MeshForce,
}

impl Channel {
    /// Every channel, in output order.
    pub const ALL: [Channel; 17] = [
        Channel::MotorAngle,
        Channel::PinionAngle,
        Channel::PinionY,
        Channel::GearY,
        Channel::GearAngle,
        Channel::LoadAngle,
        Channel::MotorSpeed,
        Channel::PinionSpeed,
        Channel::PinionYVelocity,
        Channel::GearYVelocity,
        Channel::GearSpeed,
        Channel::LoadSpeed,
        Channel::PinionYAcceleration,
        Channel::GearYAcceleration,
        Channel::TransmissionError,
        Channel::MeshStiffness,
        Channel::MeshForce,
    ];

    /// Stable snake_case name, as in CSV headers and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Channel::MotorAngle => "motor_angle",
            Channel::PinionAngle => "pinion_angle",
            Channel::PinionY => "pinion_y",
            Channel::GearY => "gear_y",
            Channel::GearAngle => "gear_angle",
            Channel::LoadAngle => "load_angle",
            Channel::MotorSpeed => "motor_speed",
            Channel::PinionSpeed => "pinion_speed",
            Channel::PinionYVelocity => "pinion_y_velocity",
            Channel::GearYVelocity => "gear_y_velocity",
            Channel::GearSpeed => "gear_speed",
            Channel::LoadSpeed => "load_speed",
            Channel::PinionYAcceleration => "pinion_y_acceleration",
            Channel::GearYAcceleration => "gear_y_acceleration",
            Channel::TransmissionError => "transmission_error",
            Channel::MeshStiffness => "mesh_stiffness",
            Channel::MeshForce => "mesh_force",
        }
    }

    /// SI unit of the channel.
    pub fn unit(self) -> &'static str {
        match self {
            Channel::MotorAngle
            | Channel::PinionAngle
            | Channel::GearAngle
            | Channel::LoadAngle => "rad",
            Channel::MotorSpeed
            | Channel::PinionSpeed
            | Channel::GearSpeed
            | Channel::LoadSpeed => "rad/s",
            Channel::PinionY | Channel::GearY | Channel::TransmissionError => "m",
            Channel::PinionYVelocity | Channel::GearYVelocity => "m/s",
            Channel::PinionYAcceleration | Channel::GearYAcceleration => "m/s^2",
            Channel::MeshStiffness => "N/m",
            Channel::MeshForce => "N",
        }
    }

    /// Parses a channel name.
    pub fn from_name(name: &str) -> Option<Channel> {
        Channel::ALL.iter().copied().find(|c| c.name() == name)
    }

    fn index(self) -> usize {
        Channel::ALL.iter().position(|&c| c == self).unwrap_or(0)
    }
}

/// Speed and load of one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatingPoint {
    /// Input (pinion) shaft speed.
    pub input_speed_hz: f64,
    /// Load torque on the output shaft.
    pub load_torque_nm: f64,
}

impl Default for OperatingPoint {
    fn default() -> Self {
        Self {
            input_speed_hz: 30.0,
            load_torque_nm: 48.8,
        }
    }
}

/// Everything a run needs besides the stiffness profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulationConfig {
    /// Speed and load.
    pub operating_point: OperatingPoint,
    /// How the input speed varies about the operating point's (default constant).
    #[serde(skip_serializing_if = "SpeedProfile::is_constant")]
    pub speed_profile: SpeedProfile,
    /// Pinion angle of the stiffness profile at t = 0 (0: the cracked tooth is entering contact).
    pub cracked_tooth_angle_rad: f64,
    /// Length of the recorded response.
    pub duration_s: f64,
    /// Start-up transient simulated and discarded before the record starts.
    pub transient_s: f64,
    /// Output sampling rate.
    pub sample_rate_hz: f64,
    /// Lowest internal (fine) rate; the actual one is an even multiple of the output rate.
    pub min_internal_rate_hz: f64,
    /// Grid size of the stiffness-dependent step maps.
    pub stiffness_levels: usize,
    /// The DAQ's last anti-alias stage (default: the chain the shipped models were trained on).
    #[serde(skip_serializing_if = "AntiAliasFilter::is_default")]
    pub anti_alias: AntiAliasFilter,
    /// White Gaussian noise per channel at this SNR (signal variance over noise variance), if any.
    pub snr_db: Option<f64>,
    /// Seed for the initial-state perturbation and the noise.
    pub seed: u64,
    /// Relative random perturbation of the static equilibrium used as initial state (0: none).
    pub initial_perturbation: f64,
    /// Channels to output; empty means all.
    pub channels: Vec<Channel>,
    /// Physical parameters.
    pub params: SystemParams,
    /// Speed regulator.
    pub drive: SpeedRegulator,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        Self {
            operating_point: OperatingPoint::default(),
            speed_profile: SpeedProfile::Constant,
            cracked_tooth_angle_rad: 0.0,
            duration_s: 1.0,
            transient_s: 0.2,
            sample_rate_hz: 20_000.0,
            min_internal_rate_hz: 200_000.0,
            stiffness_levels: 256,
            anti_alias: AntiAliasFilter::default(),
            snr_db: None,
            seed: 0,
            initial_perturbation: 0.0,
            channels: Vec::new(),
            params: SystemParams::table1(),
            drive: SpeedRegulator::default(),
        }
    }
}

/// Cap on output samples of one run (all channels), so a request cannot exhaust memory.
const MAX_OUTPUT_SAMPLES: f64 = 2.0e8;

impl SimulationConfig {
    /// Channels this run outputs, in order.
    pub fn output_channels(&self) -> Vec<Channel> {
        if self.channels.is_empty() {
            Channel::ALL.to_vec()
        } else {
            self.channels.clone()
        }
    }

    /// Fine samples per output sample (even, at least 2).
    pub fn decimation(&self) -> usize {
        let d = (self.min_internal_rate_hz / self.sample_rate_hz)
            .ceil()
            .max(2.0) as usize;
        d + d % 2
    }

    /// Checks every field; `pinion_teeth` gives the mesh frequency for the sampling-rate check.
    pub fn validate(&self, pinion_teeth: usize) -> Result<(), DynamicsError> {
        self.params.validate()?;
        self.drive.validate()?;
        self.speed_profile.validate()?;
        self.anti_alias.validate()?;
        let op = &self.operating_point;
        let check = |name: &'static str, value: f64, ok: bool, expected: &'static str| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(DynamicsError::InvalidParameter {
                    name,
                    value,
                    expected,
                })
            }
        };
        check(
            "speed_hz",
            op.input_speed_hz,
            op.input_speed_hz >= 1.0 && op.input_speed_hz <= 200.0,
            "an input speed from 1 to 200 Hz",
        )?;
        check(
            "load_nm",
            op.load_torque_nm,
            op.load_torque_nm > 0.0 && op.load_torque_nm <= 2000.0,
            "a load torque > 0 and at most 2000 N m (the model has no back-flank contact)",
        )?;
        check(
            "duration_s",
            self.duration_s,
            self.duration_s > 0.0,
            "a duration > 0",
        )?;
        check(
            "transient_s",
            self.transient_s,
            self.transient_s >= 0.0 && self.transient_s <= 60.0,
            "a transient from 0 to 60 s",
        )?;
        check(
            "cracked_tooth_angle_rad",
            self.cracked_tooth_angle_rad,
            true,
            "a finite angle",
        )?;
        check(
            "initial_perturbation",
            self.initial_perturbation,
            (0.0..=1.0).contains(&self.initial_perturbation),
            "a relative perturbation from 0 to 1",
        )?;
        let (low, high) = (
            self.speed_profile.min_speed_factor(),
            self.speed_profile.max_speed_factor(),
        );
        check(
            "speed_profile",
            op.input_speed_hz * low,
            op.input_speed_hz * low >= 1.0 && op.input_speed_hz * high <= 200.0,
            "a profile keeping the speed from 1 to 200 Hz",
        )?;
        let mesh_hz = pinion_teeth as f64 * op.input_speed_hz * high;
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz >= 2.0 * mesh_hz) {
            return Err(DynamicsError::SampleRateTooLow {
                sample_rate_hz: self.sample_rate_hz,
                mesh_frequency_hz: mesh_hz,
            });
        }
        check(
            "sample_rate_hz",
            self.sample_rate_hz,
            self.sample_rate_hz <= 1.0e6,
            "a sample rate of at most 1 MHz",
        )?;
        check(
            "min_internal_rate_hz",
            self.min_internal_rate_hz,
            self.min_internal_rate_hz > 0.0 && self.min_internal_rate_hz <= 1.0e8,
            "an internal rate > 0 and at most 100 MHz",
        )?;
        let samples = self.duration_s * self.sample_rate_hz * self.output_channels().len() as f64;
        check(
            "duration_s",
            self.duration_s,
            samples <= MAX_OUTPUT_SAMPLES && self.duration_s * self.sample_rate_hz >= 1.0,
            "a duration giving 1 to 2e8 output samples in all",
        )?;
        if !(2..=4096).contains(&self.stiffness_levels) {
            return Err(DynamicsError::InvalidParameter {
                name: "stiffness_levels",
                value: self.stiffness_levels as f64,
                expected: "2 to 4096 levels",
            });
        }
        if let Some(snr) = self.snr_db {
            check(
                "snr_db",
                snr,
                (-40.0..=200.0).contains(&snr),
                "an SNR from -40 to 200 dB",
            )?;
        }
        Ok(())
    }
}

/// The sampled response of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimulationOutput {
    /// Output sampling rate.
    pub sample_rate_hz: f64,
    /// Time of the first output sample (t = 0: the stiffness profile is at `cracked_tooth_angle_rad`).
    pub start_time_s: f64,
    /// Internal step of the exponential integrator.
    pub internal_step_s: f64,
    /// Channels, in the order of `samples`.
    pub channels: Vec<Channel>,
    /// One vector of samples per channel.
    pub samples: Vec<Vec<f64>>,
    /// Internal steps after the transient in which the teeth were separated (no mesh force).
    pub separated_steps: usize,
    /// Internal steps after the transient.
    pub recorded_steps: usize,
    /// Mean input shaft speed over the record.
    pub mean_input_speed_hz: f64,
}

impl SimulationOutput {
    /// Samples of one channel, if it was output.
    pub fn channel(&self, channel: Channel) -> Option<&[f64]> {
        self.channels
            .iter()
            .position(|&c| c == channel)
            .map(|i| self.samples[i].as_slice())
    }
}

/// Runs one simulation. `progress` receives the fraction done, about a hundred times.
#[allow(clippy::too_many_arguments)]
pub fn simulate(
    config: &SimulationConfig,
    pinion_base_radius_m: f64,
    gear_base_radius_m: f64,
    pinion_teeth: usize,
    stiffness: &dyn StiffnessProfile,
    events: Option<&MeshEvents>,
    progress: &mut dyn FnMut(f64),
) -> Result<SimulationOutput, DynamicsError> {
    config.validate(pinion_teeth)?;
    let op = config.operating_point;
    let model = GearboxModel::new(
        config.params,
        pinion_base_radius_m,
        gear_base_radius_m,
        op.load_torque_nm,
        config.drive,
    )?;
    let decimation = config.decimation();
    let step_s = 1.0 / (config.sample_rate_hz * decimation as f64);
    let rotation = NominalRotation::new(
        config.speed_profile,
        op.input_speed_hz,
        config.transient_s,
        config.duration_s,
    );
    // A varying profile adds the nominal rotation's inertial forcing, scaled per step by the
    // mean nominal acceleration; a constant one keeps today's step maps untouched.
    let alpha_forcing = model.nominal_acceleration_forcing();
    let propagator_of = |h: f64| {
        let p = Propagator::new(
            &model,
            h,
            stiffness.max_stiffness_n_per_m() * (1.0 + 1e-9),
            config.stiffness_levels,
        );
        if rotation.is_constant() {
            p
        } else {
            p.with_forcing(&model, &alpha_forcing)
        }
    };
    let propagator = propagator_of(step_s);
    let sub_propagator = events.map(|_| propagator_of(step_s / JUMP_SUBSTEPS as f64));
    let omega = 2.0 * std::f64::consts::PI * op.input_speed_hz;
    // The stiffness repeats every pinion revolution: reduce the phase so that a huge finite one
    // (1e16 rad) keeps the angle's precision and the event search advances.
    let theta0 = config
        .cracked_tooth_angle_rad
        .rem_euclid(std::f64::consts::TAU);

    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut x = model.equilibrium(stiffness.stiffness_at(theta0))?;
    if config.initial_perturbation > 0.0 {
        for i in 0..N_DOF {
            let z: f64 = StandardNormal.sample(&mut rng);
            x[i] *= 1.0 + config.initial_perturbation * z;
        }
    }

    let channels = config.output_channels();
    let selected: Vec<usize> = channels.iter().map(|c| c.index()).collect();
    let mut chain = DaqChain::with_filter(decimation, channels.len(), config.anti_alias);
    let delay = chain.delay_fine_samples() as f64;
    // Output j leaves the chain after fine sample m = D (j + 1) - 1 (fine sample m is centred on
    // the grid instant t_start + (m + 1) h) and represents the instant `delay` fine samples
    // earlier. Choose the start time so that output `skip`
    // lands exactly on t = transient_s whatever the decimation: runs at different internal steps
    // then sample the same instants.
    let d = decimation as f64;
    let offset = |skip: usize| (d * (skip as f64 + 1.0) - delay) * step_s;
    // The run starts at t = 0 from the initial state; the regular grid starts at t_start in
    // [0, D h), reached by one exact step of its own, so runs at different internal steps start
    // from the same state at the same instant and differ only by discretisation.
    let mut skip_out = 0usize;
    while offset(skip_out + 1) <= config.transient_s {
        skip_out += 1;
    }
    let t_start = config.transient_s - offset(skip_out);
    if t_start > 0.0 {
        let k = stiffness.mean_stiffness_between(theta0, rotation.angle_rad(theta0, t_start));
        let map = if rotation.is_constant() {
            step_map(&model, k, t_start)
        } else {
            let alpha = rotation.mean_acceleration_rad_per_s2(0.0, t_start);
            step_map_forced(
                &model,
                k,
                t_start,
                &(model.forcing() + alpha_forcing * alpha),
            )
        };
        let mut z = nalgebra::SVector::<f64, { super::model::N_STATE + 1 }>::zeros();
        z.fixed_rows_mut::<{ super::model::N_STATE }>(0)
            .copy_from(&x);
        z[super::model::N_STATE] = 1.0;
        x = map * z;
    }
    let n_out = (config.duration_s * config.sample_rate_hz).round().max(1.0) as usize;
    let total_steps = (skip_out + n_out) * decimation + 1;
    let record_first_step = skip_out * decimation;

    let mut samples: Vec<Vec<f64>> = vec![Vec::with_capacity(n_out); channels.len()];
    let mut fine = [0.0; 17];
    let mut sampler = FineSampler::new(&x, &config.params, model.mesh_direction(), step_s);
    let mut picked = vec![0.0; channels.len()];
    let mut outputs = 0usize;
    let mut separated = 0usize;
    let mut motor_angle_at_record = 0.0;
    let report_every = (total_steps / 100).max(1);

    let mut next_event = events.map_or(f64::INFINITY, |ev| {
        ev.next_after(rotation.angle_rad(theta0, t_start) - 1e-12)
    });
    let inv_step_angle = 1.0 / (omega * step_s);
    let mut angle_b_prev = rotation.angle_rad(theta0, t_start);
    let mut alpha = 0.0;
    let mut integral_a = stiffness.stiffness_integral(angle_b_prev);
    for n in 0..total_steps {
        if n % report_every == 0 {
            progress(n as f64 / total_steps as f64);
        }
        if n == record_first_step {
            motor_angle_at_record = x[MOTOR];
        }
        let angle_a = angle_b_prev;
        let t_b = t_start + (n + 1) as f64 * step_s;
        let angle_b = rotation.angle_rad(theta0, t_b);
        let integral_b = stiffness.stiffness_integral(angle_b);
        let mean_k = if rotation.is_constant() {
            (integral_b - integral_a) * inv_step_angle
        } else {
            alpha = rotation.mean_acceleration_rad_per_s2(t_b - step_s, t_b);
            (integral_b - integral_a) / (angle_b - angle_a)
        };
        (angle_b_prev, integral_a) = (angle_b, integral_b);
        let delta = model.mesh_deflection_m(&x);
        // Contact is decided at the start of the step: a first-order switch, exact between events.
        let k = if delta > 0.0 {
            mean_k
        } else {
            if n >= record_first_step {
                separated += 1;
            }
            0.0
        };
        let x_next = match (events, &sub_propagator) {
            (Some(ev), Some(sub)) if k > 0.0 && angle_b > next_event => {
                while next_event <= angle_b {
                    next_event = ev.next_after(next_event);
                }
                let mut y = x;
                let sub_angle = (angle_b - angle_a) / JUMP_SUBSTEPS as f64;
                for j in 0..JUMP_SUBSTEPS {
                    let a = angle_a + j as f64 * sub_angle;
                    y = sub.step_forced(
                        &y,
                        stiffness.mean_stiffness_between(a, a + sub_angle),
                        alpha,
                    );
                }
                y
            }
            _ => propagator.step_forced(&x, k, alpha),
        };
        if sampler.advance(&x_next, k, &mut fine) {
            for (p, &i) in picked.iter_mut().zip(&selected) {
                *p = fine[i];
            }
            if let Some(out) = chain.push(&picked) {
                if outputs >= skip_out {
                    for (s, v) in samples.iter_mut().zip(out) {
                        s.push(*v);
                    }
                }
                outputs += 1;
            }
        }
        x = x_next;
    }
    progress(1.0);

    let record_steps = total_steps - record_first_step;
    let record_s = record_steps as f64 * step_s;
    let t_record = t_start + record_first_step as f64 * step_s;
    let mean_speed = rotation.mean_speed_hz(t_record, t_record + record_s)
        + (x[MOTOR] - motor_angle_at_record) / record_s / (2.0 * std::f64::consts::PI);

    if let Some(snr) = config.snr_db {
        let mut noise_rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x05ee_d0fa_015e);
        for s in samples.iter_mut() {
            add_white_noise(s, snr, &mut noise_rng);
        }
    }
    Ok(SimulationOutput {
        sample_rate_hz: config.sample_rate_hz,
        start_time_s: config.transient_s,
        internal_step_s: step_s,
        channels,
        samples,
        separated_steps: separated,
        recorded_steps: record_steps,
        mean_input_speed_hz: mean_speed,
    })
}

/// Turns the grid states into fine samples seen through a triangular (B-spline of order 2)
/// window of half-width h centred on each grid instant.
///
/// A plain point sample of the fine solution would alias its content near multiples of the
/// internal rate (accelerations jump whenever a tooth pair enters or leaves contact); a box
/// average still aliases at first order. The triangular window attenuates those bands as
/// sinc^2, and for the quantities that jump it is exact from grid positions alone:
/// the triangular mean of q'' is the second difference of q over h^2, that of q' the difference of
/// the step means of q over h. Positions are smooth, so their means come from the cubic Hermite
/// interpolant. The mesh force follows from the pinion-bearing equation m1 y1'' = F - ky1 y1 -
/// cy1 y1' (exact, in contact or not); the stiffness channel is the mean over the two steps.
struct FineSampler {
    prev: State,
    cur: State,
    prev_step_mean: [f64; N_DOF],
    prev_k: f64,
    started: bool,
    g: [f64; N_DOF],
    h: f64,
    inv_h: f64,
    pinion: (f64, f64, f64),
}

impl FineSampler {
    fn new(x0: &State, p: &SystemParams, g: [f64; N_DOF], h: f64) -> Self {
        Self {
            prev: *x0,
            cur: *x0,
            prev_step_mean: [0.0; N_DOF],
            prev_k: 0.0,
            started: false,
            g,
            h,
            inv_h: 1.0 / h,
            pinion: (
                p.pinion_mass_kg,
                p.pinion_bearing_stiffness_n_per_m,
                p.pinion_bearing_damping_ns_per_m,
            ),
        }
    }

    /// Takes the state at the end of the step just made (with stiffness k over it); returns true
    /// and fills `out` (in `Channel::ALL` order) once a sample centred on the previous grid
    /// instant is complete.
    #[inline]
    fn advance(&mut self, next: &State, k: f64, out: &mut [f64; 17]) -> bool {
        let (h, inv_h) = (self.h, self.inv_h);
        let (x0, x1) = (&self.cur, next);
        let mut step_mean = [0.0; N_DOF];
        for (i, m) in step_mean.iter_mut().enumerate() {
            *m = 0.5 * (x0[i] + x1[i]) + h * (x0[N_DOF + i] - x1[N_DOF + i]) * (1.0 / 12.0);
        }
        let emitted = self.started;
        if self.started {
            let xm = &self.prev;
            let mut delta = 0.0;
            for i in 0..N_DOF {
                let pos = x0[i] + h * (x1[N_DOF + i] - xm[N_DOF + i]) * (1.0 / 24.0);
                out[i] = pos;
                out[N_DOF + i] = (step_mean[i] - self.prev_step_mean[i]) * inv_h;
                delta += self.g[i] * pos;
            }
            let acc = |i: usize| (x1[i] - 2.0 * x0[i] + xm[i]) * inv_h * inv_h;
            out[12] = acc(PINION_Y);
            out[13] = acc(GEAR_Y);
            out[14] = delta;
            out[15] = 0.5 * (self.prev_k + k);
            let (m1, ky1, cy1) = self.pinion;
            out[16] = m1 * out[12] + ky1 * out[PINION_Y] + cy1 * out[N_DOF + PINION_Y];
        }
        self.started = true;
        self.prev = self.cur;
        self.cur = *next;
        self.prev_step_mean = step_mean;
        self.prev_k = k;
        emitted
    }
}
