//! `gearbox-diag stiffness` and `gearbox-diag simulate`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use serde_json::json;

use super::{open_output, Format, Params};
use crate::dynamics::{
    Channel, GearboxSpec, OperatingPoint, SimulationConfig, SimulationOutput, SpeedProfile,
};
use crate::gear::MeshStiffnessTable;

/// Arguments of `simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Root crack depth on one pinion tooth (0: healthy).
    #[arg(long, default_value_t = 0.0)]
    pub crack_depth_mm: f64,
    /// Crack angle.
    #[arg(long, default_value_t = 45.0)]
    pub crack_angle_deg: f64,
    /// Pinion angle of the cracked tooth at t = 0 (0: entering contact).
    #[arg(long, default_value_t = 0.0)]
    pub crack_phase_rad: f64,
    /// Input shaft speed.
    #[arg(long, default_value_t = 30.0)]
    pub speed_hz: f64,
    /// Load torque on the output shaft.
    #[arg(long, default_value_t = 48.8)]
    pub load_nm: f64,
    /// Ramp the speed linearly over the record by this relative change (0.03: to 3 % above).
    #[arg(long, conflicts_with = "speed_fluctuation")]
    pub speed_ramp: Option<f64>,
    /// Fluctuate the speed sinusoidally with this relative amplitude (0.02: +-2 %).
    #[arg(long)]
    pub speed_fluctuation: Option<f64>,
    /// Period of the speed fluctuation.
    #[arg(long, default_value_t = 1.0)]
    pub speed_fluctuation_period_s: f64,
    /// Phase of the speed fluctuation at t = 0 (the start of the transient).
    #[arg(long, default_value_t = 0.0)]
    pub speed_fluctuation_phase_rad: f64,
    /// Length of the record.
    #[arg(long, default_value_t = 1.0)]
    pub duration_s: f64,
    /// Start-up transient simulated and discarded first.
    #[arg(long, default_value_t = 0.2)]
    pub transient_s: f64,
    /// Output sampling rate.
    #[arg(long, default_value_t = 20000.0)]
    pub sample_rate_hz: f64,
    /// Lowest internal rate of the integrator before filtering and decimation.
    #[arg(long, default_value_t = 200000.0)]
    pub internal_rate_hz: f64,
    /// Add white Gaussian noise to every channel at this SNR (signal variance / noise variance).
    #[arg(long)]
    pub snr_db: Option<f64>,
    /// Seed for noise and initial-state perturbation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Relative random perturbation of the initial static equilibrium.
    #[arg(long, default_value_t = 0.0)]
    pub initial_perturbation: f64,
    /// Channels to write, comma separated (default: all).
    #[arg(long, value_delimiter = ',')]
    pub channels: Vec<String>,
    /// Physical parameter set.
    #[arg(long, value_enum, default_value_t = Params::Table1, conflicts_with = "gearbox")]
    pub params: Params,
    /// The gearbox to simulate, a description file (TOML or JSON; see gearboxes/); default:
    /// the paper's (Table 1, or --params).
    #[arg(long)]
    pub gearbox: Option<PathBuf>,
    /// Output file (default: standard output).
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Csv)]
    pub format: Format,
    /// Write PNG pictures (stiffness of healthy/1.3/3.1 mm, pinion velocity, phase portrait) here.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// Prints `pinion_angle_rad,mesh_stiffness_n_per_m` over one revolution.
pub fn stiffness_csv(
    crack_depth_mm: f64,
    crack_angle_deg: f64,
    points: usize,
    gearbox: Option<&Path>,
) -> Result<(), String> {
    if !(1..=10_000_000).contains(&points) {
        return Err(format!("--points {points}: expected 1 to 10000000"));
    }
    let resolved = super::load_gearbox(gearbox)?;
    let spec = GearboxSpec {
        pair: resolved.pair,
        material: resolved.material,
        crack_depth_mm,
        crack_angle_deg,
    };
    let table = spec
        .stiffness_table(MeshStiffnessTable::DEFAULT_POINTS_PER_REVOLUTION)
        .map_err(|e| e.to_string())?;
    let mut out = open_output(None)?;
    let io = |e: std::io::Error| e.to_string();
    writeln!(out, "pinion_angle_rad,mesh_stiffness_n_per_m").map_err(io)?;
    for i in 0..points {
        let angle = i as f64 * std::f64::consts::TAU / points as f64;
        writeln!(
            out,
            "{angle:.9},{:.6e}",
            table.mesh_stiffness_n_per_m(angle)
        )
        .map_err(io)?;
    }
    out.flush().map_err(io)
}

/// Column name with its unit, in the crate's naming style (`pinion_y_acceleration_m_per_s2`).
pub fn column_name(channel: Channel) -> String {
    let unit = match channel.unit() {
        "rad" => "rad",
        "rad/s" => "rad_per_s",
        "m" => "m",
        "m/s" => "m_per_s",
        "m/s^2" => "m_per_s2",
        "N/m" => "n_per_m",
        "N" => "n",
        other => other,
    };
    format!("{}_{unit}", channel.name())
}

/// Channel name in the `/diagnose` request: bearing y signals are named by their location
/// (`pinion_y`, `gear_y`) with the quantity alongside, as a plant names its sensors.
pub fn location(channel: Channel) -> &'static str {
    match channel {
        Channel::PinionY | Channel::PinionYVelocity | Channel::PinionYAcceleration => "pinion_y",
        Channel::GearY | Channel::GearYVelocity | Channel::GearYAcceleration => "gear_y",
        other => other.name(),
    }
}

/// Physical quantity of a channel, as the `/diagnose` request names it.
pub fn quantity(channel: Channel) -> &'static str {
    match channel.unit() {
        "rad" => "angle",
        "rad/s" => "angular_velocity",
        "m" => "displacement",
        "m/s" => "velocity",
        "m/s^2" => "acceleration",
        "N/m" => "stiffness",
        _ => "force",
    }
}

fn parse_channels(names: &[String]) -> Result<Vec<Channel>, String> {
    names
        .iter()
        .map(|n| {
            Channel::from_name(n.trim()).ok_or_else(|| {
                let all: Vec<&str> = Channel::ALL.iter().map(|c| c.name()).collect();
                format!("unknown channel {n:?}; known: {}", all.join(", "))
            })
        })
        .collect()
}

/// The speed profile the flags ask for (constant without `--speed-ramp` or
/// `--speed-fluctuation`; the simulator checks the ranges).
fn speed_profile(args: &SimulateArgs) -> SpeedProfile {
    match (args.speed_ramp, args.speed_fluctuation) {
        (Some(relative_change), _) => SpeedProfile::Ramp { relative_change },
        (None, Some(relative_amplitude)) => SpeedProfile::Sinusoidal {
            relative_amplitude,
            period_s: args.speed_fluctuation_period_s,
            phase_rad: args.speed_fluctuation_phase_rad,
        },
        (None, None) => SpeedProfile::Constant,
    }
}

/// Runs `simulate`.
pub fn run(args: &SimulateArgs) -> Result<(), String> {
    let resolved = super::load_gearbox(args.gearbox.as_deref())?;
    let spec = GearboxSpec {
        pair: resolved.pair,
        material: resolved.material,
        crack_depth_mm: args.crack_depth_mm,
        crack_angle_deg: args.crack_angle_deg,
    };
    let params = match (&args.gearbox, args.params) {
        (Some(_), _) => resolved.params,
        (None, Params::Table1) => crate::dynamics::SystemParams::table1(),
        (None, Params::PlausibleDamping) => crate::dynamics::SystemParams::plausible_damping(),
    };
    let config = SimulationConfig {
        operating_point: OperatingPoint {
            input_speed_hz: args.speed_hz,
            load_torque_nm: args.load_nm,
        },
        speed_profile: speed_profile(args),
        cracked_tooth_angle_rad: args.crack_phase_rad,
        duration_s: args.duration_s,
        transient_s: args.transient_s,
        sample_rate_hz: args.sample_rate_hz,
        min_internal_rate_hz: args.internal_rate_hz,
        snr_db: args.snr_db,
        seed: args.seed,
        initial_perturbation: args.initial_perturbation,
        channels: parse_channels(&args.channels)?,
        params,
        ..SimulationConfig::default()
    };
    config
        .validate(spec.pair.pinion_teeth as usize)
        .map_err(|e| e.to_string())?;
    let table = spec
        .stiffness_table(MeshStiffnessTable::DEFAULT_POINTS_PER_REVOLUTION)
        .map_err(|e| e.to_string())?;
    let started = Instant::now();
    let mut last_report = Instant::now();
    let long = args.duration_s + args.transient_s > 2.0;
    let output = spec
        .simulate(&table, &config, &mut |fraction| {
            if long && last_report.elapsed().as_secs_f64() > 1.0 {
                eprintln!("simulate: {:3.0} %", fraction * 100.0);
                last_report = Instant::now();
            }
        })
        .map_err(|e| e.to_string())?;
    if long {
        eprintln!("simulate: done in {:.2} s", started.elapsed().as_secs_f64());
    }
    if output.separated_steps > 0 {
        eprintln!(
            "simulate: warning: the teeth separated (no mesh force) in {} of {} internal steps",
            output.separated_steps, output.recorded_steps
        );
    }
    write_output(&output, args)?;
    if let Some(dir) = &args.plot {
        super::plot::write_simulation_plots(dir, &output, &spec)?;
    }
    Ok(())
}

fn write_output(output: &SimulationOutput, args: &SimulateArgs) -> Result<(), String> {
    let mut out = open_output(args.output.as_ref())?;
    let io = |e: std::io::Error| e.to_string();
    match args.format {
        Format::Csv => {
            let header: Vec<String> = std::iter::once("time_s".to_string())
                .chain(output.channels.iter().map(|&c| column_name(c)))
                .collect();
            writeln!(out, "{}", header.join(",")).map_err(io)?;
            let n = output.samples.first().map_or(0, Vec::len);
            let mut line = String::new();
            for i in 0..n {
                line.clear();
                let t = output.start_time_s + i as f64 / output.sample_rate_hz;
                line.push_str(&format!("{t:.8}"));
                for s in &output.samples {
                    line.push_str(&format!(",{:.9e}", s[i]));
                }
                writeln!(out, "{line}").map_err(io)?;
            }
        }
        Format::Json => {
            let channels: Vec<_> = output
                .channels
                .iter()
                .zip(&output.samples)
                .map(|(&c, s)| {
                    json!({"name": location(c), "quantity": quantity(c), "unit": c.unit(), "samples": s})
                })
                .collect();
            let doc = json!({
                "sample_rate_hz": output.sample_rate_hz,
                "shaft_speed_hz": args.speed_hz,
                "channels": channels,
            });
            // Exactly the request shape, so `simulate --format json | diagnose` works; the run's
            // metadata goes to stderr.
            eprintln!(
                "simulate: start {} s, internal step {:e} s, mean input speed {:.4} Hz, {} of {} internal steps separated",
                output.start_time_s,
                output.internal_step_s,
                output.mean_input_speed_hz,
                output.separated_steps,
                output.recorded_steps
            );
            serde_json::to_writer(&mut out, &doc).map_err(|e| e.to_string())?;
            writeln!(out).map_err(io)?;
        }
    }
    out.flush().map_err(io)
}
