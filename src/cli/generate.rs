//! `gearbox-diag generate`: one shard of a training configuration's runs, simulated and written
//! as Parquet, so the simulation can be spread over processes or machines (a Kubernetes Indexed
//! Job sets `JOB_COMPLETION_INDEX`); `train --dataset` trains from the shards.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use clap::Args;

use super::train::{progress_bar, read_config};
use crate::learn::scenario::{plan_runs, simulate_runs};
use crate::learn::shards::Shard;
use crate::learn::{Progress, Stage};

/// Arguments of `generate`.
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// Training configuration (TOML), the same one `train --dataset` is given.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Which shard, `I/N` (0 <= I < N).
    #[arg(long, conflicts_with = "shards")]
    pub shard: Option<String>,
    /// Shards in all; this one's index is `JOB_COMPLETION_INDEX` (as an Indexed Job sets it).
    #[arg(long)]
    pub shards: Option<usize>,
    /// Folder of the shards (created); the file is `shard-IIIII-of-NNNNN.parquet`.
    #[arg(long)]
    pub out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The shard the arguments (or `JOB_COMPLETION_INDEX`) name.
fn shard_of(args: &GenerateArgs, completion_index: Option<String>) -> Result<Shard, String> {
    match (&args.shard, args.shards) {
        (Some(text), _) => Shard::parse(text).map_err(|e| e.to_string()),
        (None, Some(count)) => {
            let index = completion_index.ok_or(
                "--shards N takes the shard's index from JOB_COMPLETION_INDEX, which is not set \
                 (or give --shard I/N)",
            )?;
            let index: usize = index
                .trim()
                .parse()
                .map_err(|_| format!("JOB_COMPLETION_INDEX={index:?}: expected a number"))?;
            Shard::new(index, count).ok_or_else(|| {
                format!("JOB_COMPLETION_INDEX={index} with --shards {count}: expected 0 to N-1")
            })
        }
        (None, None) => Err("give --shard I/N, or --shards N with JOB_COMPLETION_INDEX set".into()),
    }
}

/// Runs `generate`.
pub fn run(args: &GenerateArgs) -> Result<(), String> {
    let shard = shard_of(args, std::env::var("JOB_COMPLETION_INDEX").ok())?;
    let config = read_config(args.config.as_ref())?;
    if config.recordings.is_some() {
        return Err("this configuration trains on recordings: there is nothing to generate".into());
    }
    let runs = shard.runs(&plan_runs(&config));
    let progress = progress_bar(args.quiet);
    let cancel = AtomicBool::new(false);
    let report = |fraction| {
        progress(Progress {
            stage: Stage::Simulating,
            fraction,
        })
    };
    let records = simulate_runs(&config, &runs, &report, &cancel).map_err(|e| e.to_string())?;
    progress(Progress {
        stage: Stage::Done,
        fraction: 1.0,
    });
    let path = crate::shard_io::write_shard(&args.out, &config, shard, &runs, &records)
        .map_err(|e| e.to_string())?;
    eprintln!("shard {shard}: {} runs -> {}", runs.len(), path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(shard: Option<&str>, shards: Option<usize>) -> GenerateArgs {
        GenerateArgs {
            config: None,
            shard: shard.map(str::to_string),
            shards,
            out: PathBuf::from("x"),
            quiet: true,
        }
    }

    #[test]
    fn the_shard_comes_from_the_flag_or_the_completion_index() {
        assert_eq!(
            shard_of(&args(Some("1/3"), None), None),
            Ok(Shard::new(1, 3).unwrap())
        );
        assert_eq!(
            shard_of(&args(None, Some(4)), Some("3".into())),
            Ok(Shard::new(3, 4).unwrap())
        );
        assert!(shard_of(&args(None, Some(4)), Some("4".into())).is_err());
        assert!(shard_of(&args(None, Some(4)), None)
            .unwrap_err()
            .contains("JOB_COMPLETION_INDEX"));
        assert!(shard_of(&args(None, None), None).is_err());
    }
}
