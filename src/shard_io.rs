//! Dataset shards on disk: the simulated runs of one [`Shard`] as a Parquet file, for
//! `gearbox-diag generate` to write and `gearbox-diag train --dataset` to read back.
//!
//! One row per run: `run_id`, `class` (name; null for a depth-regressor run), `class_index`,
//! `crack_depth_mm`, `speed_hz`, `load_nm`, `snr_db` (null: clean), `seed`, `held_out`,
//! `run_spec` (the whole run as JSON, so it can be checked against the plan exactly), then one
//! `list<double>` column per sensor, named as the configuration names it, in SI units at
//! `sample_rate_hz`. The file's schema metadata holds the shard (`I/N`), the sample rate, the
//! sensors and the SHA-256 of the training configuration it was generated from. Python reads it
//! with `pandas.read_parquet` or `polars.read_parquet`. Written atomically (temporary file,
//! rename), so a killed generator leaves no half shard.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{Float64Builder, ListBuilder};
use arrow_array::{
    Array, ArrayRef, BooleanArray, Float64Array, Int64Array, ListArray, RecordBatch, StringArray,
    UInt64Array,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use sha2::{Digest, Sha256};

use crate::atomic_file::write_atomic;
use crate::learn::dataset::RunSpec;
use crate::learn::scenario::{sensor_names, Record};
use crate::learn::shards::{self, Shard, ShardError};
use crate::learn::{CheckedConfig, TrainingConfig};

/// Why a shard cannot be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ShardFileError {
    /// The file system.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// Not a shard this build wrote, or damaged.
    #[error("{path}: not a gearbox-diag shard: {reason}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// A shard of another training configuration.
    #[error("{path} was generated from another training configuration (its SHA-256 {found}, this one's {expected}); generate the shards again or train with the configuration they came from")]
    OtherConfig {
        /// The file.
        path: String,
        /// The configuration hash in the file.
        found: String,
        /// This configuration's.
        expected: String,
    },
    /// The shards do not add up to the plan.
    #[error("the shards in {dir}: {source}")]
    Merge {
        /// The folder.
        dir: String,
        /// What is wrong.
        source: ShardError,
    },
}

/// The SHA-256 of a configuration as it trains (its JSON), which a shard carries.
pub fn config_sha256(config: &TrainingConfig) -> String {
    let bytes = serde_json::to_vec(config).expect("a training configuration always serialises");
    hex::encode(Sha256::digest(bytes))
}

/// The file name of shard `shard` in its folder.
pub fn file_name(shard: Shard) -> String {
    format!("shard-{:05}-of-{:05}.parquet", shard.index, shard.count)
}

const META_SHARD: &str = "gearbox_diag.shard";
const META_CONFIG: &str = "gearbox_diag.config_sha256";
const META_RATE: &str = "gearbox_diag.sample_rate_hz";
const META_SENSORS: &str = "gearbox_diag.sensors";

fn format_error(path: &Path, reason: impl std::fmt::Display) -> ShardFileError {
    ShardFileError::Format {
        path: path.display().to_string(),
        reason: reason.to_string(),
    }
}

/// Writes `runs` (with their `records`, in the same order) as shard `shard` of `config` into
/// `dir`; returns the file's path.
pub fn write_shard(
    dir: &Path,
    config: &CheckedConfig,
    shard: Shard,
    runs: &[RunSpec],
    records: &[Record],
) -> Result<PathBuf, ShardFileError> {
    let path = dir.join(file_name(shard));
    let sensors = sensor_names(config);
    let metadata = HashMap::from([
        (META_SHARD.to_string(), shard.to_string()),
        (META_CONFIG.to_string(), config_sha256(config)),
        (META_RATE.to_string(), config.sample_rate_hz.to_string()),
        (META_SENSORS.to_string(), sensors.join(",")),
    ]);
    let batch =
        to_batch(config, &sensors, runs, records, metadata).map_err(|e| format_error(&path, e))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build();
    let mut writer = ArrowWriter::try_new(Vec::new(), batch.schema(), Some(props))
        .map_err(|e| format_error(&path, e))?;
    writer.write(&batch).map_err(|e| format_error(&path, e))?;
    let bytes = writer.into_inner().map_err(|e| format_error(&path, e))?;
    std::fs::create_dir_all(dir).map_err(|source| ShardFileError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    write_atomic(&path, &bytes).map_err(|source| ShardFileError::Io {
        path: path.display().to_string(),
        source,
    })?;
    Ok(path)
}

fn to_batch(
    config: &TrainingConfig,
    sensors: &[&str],
    runs: &[RunSpec],
    records: &[Record],
    metadata: HashMap<String, String>,
) -> Result<RecordBatch, String> {
    let class_name = |r: &RunSpec| {
        r.class
            .and_then(|c| config.classes.get(c))
            .map(|c| c.name.clone())
    };
    let mut fields = vec![
        Field::new("run_id", DataType::UInt64, false),
        Field::new("class", DataType::Utf8, true),
        Field::new("class_index", DataType::Int64, true),
        Field::new("crack_depth_mm", DataType::Float64, false),
        Field::new("speed_hz", DataType::Float64, false),
        Field::new("load_nm", DataType::Float64, false),
        Field::new("snr_db", DataType::Float64, true),
        Field::new("seed", DataType::UInt64, false),
        Field::new("held_out", DataType::Boolean, false),
        Field::new("run_spec", DataType::Utf8, false),
    ];
    let mut columns: Vec<ArrayRef> = vec![
        Arc::new(UInt64Array::from_iter_values(
            runs.iter().map(|r| r.id as u64),
        )),
        Arc::new(StringArray::from_iter(runs.iter().map(class_name))),
        Arc::new(Int64Array::from_iter(
            runs.iter().map(|r| r.class.map(|c| c as i64)),
        )),
        Arc::new(Float64Array::from_iter_values(
            runs.iter().map(|r| r.crack_depth_mm),
        )),
        Arc::new(Float64Array::from_iter_values(
            runs.iter().map(|r| r.operating_point.input_speed_hz),
        )),
        Arc::new(Float64Array::from_iter_values(
            runs.iter().map(|r| r.operating_point.load_torque_nm),
        )),
        Arc::new(Float64Array::from_iter(runs.iter().map(|r| r.snr_db))),
        Arc::new(UInt64Array::from_iter_values(runs.iter().map(|r| r.seed))),
        Arc::new(BooleanArray::from_iter(
            runs.iter().map(|r| Some(r.held_out)),
        )),
        Arc::new(StringArray::from_iter_values(
            runs.iter()
                .map(|r| serde_json::to_string(r).map_err(|e| e.to_string()))
                .collect::<Result<Vec<_>, _>>()?,
        )),
    ];
    for (k, name) in sensors.iter().enumerate() {
        let mut list = ListBuilder::new(Float64Builder::new()).with_field(Arc::new(Field::new(
            "item",
            DataType::Float64,
            false,
        )));
        for record in records {
            let samples = record
                .samples
                .get(k)
                .ok_or_else(|| format!("a record without sensor `{name}`"))?;
            list.values().append_slice(samples);
            list.append(true);
        }
        fields.push(Field::new(
            *name,
            DataType::List(Arc::new(Field::new("item", DataType::Float64, false))),
            false,
        ));
        columns.push(Arc::new(list.finish()));
    }
    let schema = Arc::new(Schema::new(fields).with_metadata(metadata));
    RecordBatch::try_new(schema, columns).map_err(|e| e.to_string())
}

/// One shard read back: which it is and its runs with their records.
#[derive(Debug)]
pub struct ShardFile {
    /// Which shard.
    pub shard: Shard,
    /// Its runs and their records, in file order.
    pub runs: Vec<(RunSpec, Record)>,
}

/// Reads one shard and checks it was generated from `config`.
pub fn read_shard(path: &Path, config: &CheckedConfig) -> Result<ShardFile, ShardFileError> {
    let file = std::fs::File::open(path).map_err(|source| ShardFileError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let builder =
        ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| format_error(path, e))?;
    let meta = builder.schema().metadata().clone();
    let get = |key: &str| {
        meta.get(key)
            .cloned()
            .ok_or_else(|| format_error(path, format!("no `{key}` in its metadata")))
    };
    let found = get(META_CONFIG)?;
    let expected = config_sha256(config);
    if found != expected {
        return Err(ShardFileError::OtherConfig {
            path: path.display().to_string(),
            found,
            expected,
        });
    }
    let shard = Shard::parse(&get(META_SHARD)?).map_err(|e| format_error(path, e))?;
    let sensors = sensor_names(config);
    let reader = builder.build().map_err(|e| format_error(path, e))?;
    let mut runs = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| format_error(path, e))?;
        runs.extend(from_batch(&batch, &sensors).map_err(|e| format_error(path, e))?);
    }
    Ok(ShardFile { shard, runs })
}

fn from_batch(batch: &RecordBatch, sensors: &[&str]) -> Result<Vec<(RunSpec, Record)>, String> {
    let column = |name: &str| {
        batch
            .column_by_name(name)
            .ok_or_else(|| format!("no column `{name}`"))
    };
    let specs = column("run_spec")?
        .as_any()
        .downcast_ref::<StringArray>()
        .ok_or("column `run_spec` is not text")?;
    let channels: Vec<&ListArray> = sensors
        .iter()
        .map(|name| {
            column(name)?
                .as_any()
                .downcast_ref::<ListArray>()
                .ok_or_else(|| format!("column `{name}` is not a list of numbers"))
        })
        .collect::<Result<_, _>>()?;
    (0..batch.num_rows())
        .map(|row| {
            let spec: RunSpec = serde_json::from_str(specs.value(row))
                .map_err(|e| format!("row {row}: run_spec: {e}"))?;
            let samples = channels
                .iter()
                .map(|list| {
                    let values = list.value(row);
                    let values = values
                        .as_any()
                        .downcast_ref::<Float64Array>()
                        .ok_or_else(|| format!("row {row}: samples are not doubles"))?;
                    if values.null_count() > 0 {
                        return Err(format!("row {row}: a missing sample"));
                    }
                    Ok(values.values().to_vec())
                })
                .collect::<Result<Vec<_>, String>>()?;
            Ok((spec, Record { samples }))
        })
        .collect()
}

/// Reads every shard in `dir` and merges them into the records of `plan`, in its order.
pub fn read_dataset(
    dir: &Path,
    config: &CheckedConfig,
    plan: &[RunSpec],
) -> Result<Vec<Record>, ShardFileError> {
    let entries = std::fs::read_dir(dir).map_err(|source| ShardFileError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let mut paths: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("parquet"))
        .collect();
    paths.sort();
    let merge_error = |source| ShardFileError::Merge {
        dir: dir.display().to_string(),
        source,
    };
    let mut all = Vec::new();
    for path in &paths {
        all.extend(read_shard(path, config)?.runs);
    }
    shards::merge(plan, all).map_err(merge_error)
}
