//! Command-line front end: argument parsing (clap) and the commands that write files.
//!
//! This is the I/O edge for scripts: numbers in, CSV/JSON/PNG out. The numeric work lives in the
//! modules below it; each command here only validates arguments, calls them and writes results.

mod diagnose;
mod evaluate;
mod evaluate_groups;
mod evaluate_novelty;
mod generate;
mod markdown;
mod plot;
mod serve;
mod simulate;
mod train;

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::dynamics::{GearboxDescription, ResolvedGearbox};

use clap::{Parser, Subcommand, ValueEnum};

pub use plot::{plot_phase_portrait, plot_stiffness_curves, plot_time_series};

/// Spur-gear tooth-root crack diagnosis: physics model, features, SVM, HTTP service.
#[derive(Debug, Parser)]
#[command(name = "gearbox-diag", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Output format of `simulate`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// One header row `time_s,<channel>_<unit>,...`, one row per sample.
    Csv,
    /// The request shape of `POST /diagnose`, with simulation metadata.
    Json,
}

/// Parameter set for the physics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Params {
    /// Table 1 as printed (default).
    Table1,
    /// Table 1 with coupling and bearing damping at 5 % of critical.
    PlausibleDamping,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the mesh stiffness over one pinion revolution as CSV (cracked tooth enters contact at 0).
    #[command(allow_negative_numbers = true)]
    Stiffness {
        /// Root crack depth on one pinion tooth (0: healthy).
        #[arg(long, default_value_t = 0.0)]
        crack_depth_mm: f64,
        /// Crack angle.
        #[arg(long, default_value_t = 45.0)]
        crack_angle_deg: f64,
        /// Samples over the revolution.
        #[arg(long, default_value_t = 1000)]
        points: usize,
        /// The gearbox, a description file (TOML or JSON; see gearboxes/); default: Table 1.
        #[arg(long)]
        gearbox: Option<PathBuf>,
    },
    /// Check a gearbox description (TOML or JSON) and print it resolved: the pair, every 6-DOF
    /// parameter with where it came from (given, derived, assumed from Table 1), the contact
    /// ratio and the deepest crack it takes.
    Gearbox {
        /// The description file.
        file: PathBuf,
    },
    /// Simulate the gearbox and write every output channel (CSV or JSON), optionally with plots.
    #[command(allow_negative_numbers = true)]
    Simulate(simulate::SimulateArgs),
    /// Train a diagnosis model from a configuration (simulate, features, SVMs) and save it.
    Train(train::TrainArgs),
    /// Simulate one shard of a configuration's runs and write it as Parquet (for
    /// `train --dataset`; a Kubernetes Indexed Job runs one shard per pod).
    Generate(generate::GenerateArgs),
    /// Diagnose a request JSON (the body of POST /diagnose) and print the response JSON.
    Diagnose(diagnose::DiagnoseArgs),
    /// Evaluate a model on fresh runs (fair vs paper split, noise, operating points, depth, feature sets),
    /// or leave one load out on labelled recordings (`--recordings`).
    Evaluate(evaluate::EvaluateArgs),
    /// Serve the HTTP API (diagnosis, simulation, model registry, retraining).
    Serve(crate::service::ServeConfig),
}

/// Runs one parsed command.
pub fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Command::Stiffness {
            crack_depth_mm,
            crack_angle_deg,
            points,
            gearbox,
        } => simulate::stiffness_csv(crack_depth_mm, crack_angle_deg, points, gearbox.as_deref()),
        Command::Gearbox { file } => print_gearbox(&file),
        Command::Simulate(args) => simulate::run(&args),
        Command::Serve(config) => serve::run(config),
        Command::Train(args) => train::run(&args),
        Command::Generate(args) => generate::run(&args),
        Command::Diagnose(args) => diagnose::run(&args),
        Command::Evaluate(args) => evaluate::run(&args),
    }
}

/// The gearbox a command works on: the description in `file` (`.json` as JSON, anything else as
/// TOML), checked, or the paper's (Table 1) without one.
pub(crate) fn load_gearbox(file: Option<&Path>) -> Result<ResolvedGearbox, String> {
    let description = match file {
        None => GearboxDescription::default(),
        Some(path) => read_description(path)?,
    };
    description.resolve().map_err(|e| e.to_string())
}

/// A gearbox description file, parsed but not yet checked (`.json` as JSON, else TOML).
pub(crate) fn read_description(path: &Path) -> Result<GearboxDescription, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let parsed = if path.extension().is_some_and(|e| e == "json") {
        serde_json::from_str(&text).map_err(|e| e.to_string())
    } else {
        toml::from_str(&text).map_err(|e| e.to_string())
    };
    parsed.map_err(|e| format!("{}: {e}", path.display()))
}

/// Runs `gearbox FILE`: the resolved description as JSON on standard output.
fn print_gearbox(file: &Path) -> Result<(), String> {
    let resolved = load_gearbox(Some(file))?;
    let mut out = open_output(None)?;
    serde_json::to_writer_pretty(&mut out, &resolved).map_err(|e| e.to_string())?;
    writeln!(out).map_err(|e| e.to_string())?;
    out.flush().map_err(|e| e.to_string())
}

/// Where a command writes: a file, or standard output for `None` or `-`.
pub(crate) fn open_output(path: Option<&PathBuf>) -> Result<Box<dyn std::io::Write>, String> {
    match path {
        Some(p) if p.as_os_str() != "-" => {
            let f = std::fs::File::create(p)
                .map_err(|e| format!("cannot create {}: {e}", p.display()))?;
            Ok(Box::new(std::io::BufWriter::new(f)))
        }
        _ => Ok(Box::new(std::io::BufWriter::new(std::io::stdout().lock()))),
    }
}
