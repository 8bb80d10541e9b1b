//! Generation apart from training: the runs cut into shards, each simulated alone and written as
//! Parquet, merged back into the records one process simulates, and the model trained from them
//! identical to the one-process model, byte for byte, at the same creation time.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use gearbox_diag::learn::scenario::{plan_runs, simulate_runs};
use gearbox_diag::learn::shards::Shard;
use gearbox_diag::learn::train::{restamped, train_on_records, StageTimings};
use gearbox_diag::learn::{train, CheckedConfig, ClassSpec, TrainingConfig};
use gearbox_diag::shard_io::{read_dataset, read_shard, write_shard, ShardFileError};

fn tiny(seed: u64) -> CheckedConfig {
    let mut c = TrainingConfig {
        name: "tiny-shards".into(),
        seed,
        classes: vec![ClassSpec::with_depth(0.0), ClassSpec::with_depth(3.1)],
        runs_per_class: 6,
        held_out_fraction: 0.34,
        record_s: 0.1,
        transient_s: 0.05,
        report_pairs: vec![],
        ..TrainingConfig::default()
    };
    c.variation.snr_db = vec![20.0];
    c.variation.record_s_cycle.clear();
    c.variation.clean_fraction = 0.5;
    c.svm.folds = 2;
    c.svm.c_grid = vec![10.0];
    c.svm.gamma_scale_grid = vec![1.0];
    c.selection.enabled = false;
    c.depth.enabled = false;
    c.depth.extra_runs = 0;
    c.check().unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("shards")
        .join(format!("{name}-{}", uuid::Uuid::new_v4().simple()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Simulates and writes every shard of `count`, as `generate` does, one per "process".
fn generate(config: &CheckedConfig, count: usize, dir: &Path) {
    let plan = plan_runs(config);
    for index in 0..count {
        let shard = Shard::new(index, count).unwrap();
        let runs = shard.runs(&plan);
        let records = simulate_runs(config, &runs, &|_| {}, &AtomicBool::new(false)).unwrap();
        write_shard(dir, config, shard, &runs, &records).unwrap();
    }
}

#[test]
fn three_shards_merged_train_the_same_model_file_as_one_process() {
    let config = tiny(2026);
    let dir = scratch("same");
    generate(&config, 3, &dir);
    let plan = plan_runs(&config);
    let merged = read_dataset(&dir, &config, &plan).unwrap();
    let in_process = simulate_runs(&config, &plan, &|_| {}, &AtomicBool::new(false)).unwrap();
    // Parquet doubles round-trip exactly.
    assert_eq!(merged, in_process);

    let cancel = AtomicBool::new(false);
    let from_shards = train_on_records(
        &config,
        &plan,
        merged,
        &|_| {},
        &cancel,
        Instant::now(),
        StageTimings::default(),
    )
    .unwrap();
    let one_process = train(&config, &|_| {}, &cancel).unwrap();
    let at = time::OffsetDateTime::from_unix_timestamp(1_800_000_000).unwrap();
    let a = restamped(from_shards.model, at).unwrap().to_bytes();
    let b = restamped(one_process.model, at).unwrap().to_bytes();
    assert!(
        a == b,
        "the model files differ ({} and {} bytes)",
        a.len(),
        b.len()
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_missing_shard_or_another_configuration_is_refused_by_name() {
    let config = tiny(2026);
    let dir = scratch("refused");
    generate(&config, 3, &dir);
    let plan = plan_runs(&config);
    // Shards of another seed: the file says which configuration made it.
    let other = tiny(7);
    match read_dataset(&dir, &other, &plan_runs(&other)) {
        Err(ShardFileError::OtherConfig { path, .. }) => assert!(path.ends_with(".parquet")),
        other => panic!("{other:?}"),
    }
    let first = dir.join("shard-00001-of-00003.parquet");
    let shard = read_shard(&first, &config).unwrap();
    assert_eq!(shard.shard, Shard::new(1, 3).unwrap());
    assert!(shard.runs.iter().all(|(r, _)| r.id % 3 == 1));
    std::fs::remove_file(&first).unwrap();
    let error = read_dataset(&dir, &config, &plan).unwrap_err().to_string();
    assert!(error.contains("run 1 is in none of the shards"), "{error}");
    // A file that is not Parquet is named, not a panic.
    std::fs::write(&first, b"PAR1 but not really").unwrap();
    match read_dataset(&dir, &config, &plan) {
        Err(ShardFileError::Format { path, .. }) => assert!(path.contains("00001")),
        other => panic!("{other:?}"),
    }
    std::fs::remove_dir_all(dir).unwrap();
}
