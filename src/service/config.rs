//! Server configuration: one clap struct, every flag also readable from an environment variable.
//!
//! `gearbox-diag serve --help` lists them. The clap attributes are the one source of each
//! default: `Default` parses no arguments, and a test checks that the tables in README.md and
//! docs/api.md list the same flags, variables and defaults. [`ServeConfig::check`]
//! turns it into [`Limits`], which cannot hold a zero timeout or a gate outside 0..=1.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use clap::{CommandFactory, FromArgMatches, Parser, ValueEnum};

use super::connections::ConnectionLimits;
use crate::learn::gate::GatePolicy;

/// Log line format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line (for log shippers).
    Json,
}

/// Options of `gearbox-diag serve`.
#[derive(Debug, Clone, Parser)]
#[command(name = "serve")]
pub struct ServeConfig {
    /// Address to listen on (use 0.0.0.0:8080 in a container).
    #[arg(long, env = "GEARBOX_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// Once listening, write the bound address (`host:port` and a newline) to this file, so a
    /// health probe finds the port however it was set (the image sets /tmp/gearbox-diag.addr).
    #[arg(long, env = "GEARBOX_ADDR_FILE")]
    pub addr_file: Option<PathBuf>,
    /// Model directory: the registry of `default` (`active` + `versions/`), the other names under
    /// `named/<name>/`, bundled `<name>.model` files and uploaded `datasets/`.
    #[arg(long, env = "GEARBOX_MODEL_DIR", default_value = "models")]
    pub model_dir: PathBuf,
    /// Largest accepted request body.
    #[arg(long, env = "GEARBOX_BODY_LIMIT_BYTES", default_value_t = 16 * 1024 * 1024)]
    pub body_limit_bytes: usize,
    /// Bytes of request bodies held in memory at once over all requests; a body waits (before it
    /// is read) until it fits. At least --body-limit-bytes.
    #[arg(long, env = "GEARBOX_BODY_BUFFER_BYTES", default_value_t = 128 * 1024 * 1024)]
    pub body_buffer_bytes: usize,
    /// Largest multipart upload of recordings (POST /admin/datasets), streamed to disk.
    #[arg(long, env = "GEARBOX_UPLOAD_LIMIT_BYTES", default_value_t = 256 * 1024 * 1024)]
    pub upload_limit_bytes: usize,
    /// Largest JSON upload of recordings (held in memory while it is checked).
    #[arg(long, env = "GEARBOX_UPLOAD_JSON_LIMIT_BYTES", default_value_t = 32 * 1024 * 1024)]
    pub upload_json_limit_bytes: usize,
    /// A request that takes longer is answered 503.
    #[arg(long, env = "GEARBOX_REQUEST_TIMEOUT_S", default_value_t = 30.0)]
    pub request_timeout_s: f64,
    /// Requests in flight at once over all routes; more are answered 503 at once.
    #[arg(long, env = "GEARBOX_MAX_IN_FLIGHT", default_value_t = 1024)]
    pub max_in_flight: usize,
    /// Connections served at once; more are accepted only for /health and /ready.
    #[arg(long, env = "GEARBOX_MAX_CONNECTIONS", default_value_t = 512)]
    pub max_connections: usize,
    /// Connections accepted beyond --max-connections for /health and /ready only (the oldest is
    /// closed when all are taken).
    #[arg(long, env = "GEARBOX_RESERVED_CONNECTIONS", default_value_t = 32)]
    pub reserved_connections: usize,
    /// Time a client has to send a request's headers; also how long an idle keep-alive
    /// connection stays open.
    #[arg(long, env = "GEARBOX_HEADER_READ_TIMEOUT_S", default_value_t = 10.0)]
    pub header_read_timeout_s: f64,
    /// A request body that sends nothing for this long is answered 408.
    #[arg(long, env = "GEARBOX_BODY_IDLE_TIMEOUT_S", default_value_t = 5.0)]
    pub body_idle_timeout_s: f64,
    /// A request body not complete after this long is answered 408.
    #[arg(long, env = "GEARBOX_BODY_READ_TIMEOUT_S", default_value_t = 20.0)]
    pub body_read_timeout_s: f64,
    /// Threads running diagnoses and simulations (0: one per CPU core).
    #[arg(long, env = "GEARBOX_WORKERS", default_value_t = 0)]
    pub workers: usize,
    /// Diagnose/simulate requests allowed to wait for a worker; more are answered 429.
    #[arg(long, env = "GEARBOX_QUEUE", default_value_t = 256)]
    pub queue: usize,
    /// Longest record `/simulate` produces.
    #[arg(long, env = "GEARBOX_SIMULATE_MAX_DURATION_S", default_value_t = 10.0)]
    pub simulate_max_duration_s: f64,
    /// Bearer token of the admin API; the admin routes are off when it is unset or empty.
    #[arg(long, env = "GEARBOX_ADMIN_TOKEN", hide_env_values = true)]
    pub admin_token: Option<String>,
    /// A retrained model is activated only if its record accuracy on the gate's fresh runs is
    /// at least this (the floor, also for a first model of a name).
    #[arg(long, env = "GEARBOX_QUALITY_GATE", default_value_t = 0.9)]
    pub quality_gate: f64,
    /// ... and if it is not worse than the active model on the same runs by more than this,
    /// overall and in any SNR band (0.02: two points).
    #[arg(long, env = "GEARBOX_GATE_MARGIN", default_value_t = 0.02)]
    pub gate_margin: f64,
    /// Threads a retrain job may use (it runs beside the diagnosis workers).
    #[arg(long, env = "GEARBOX_TRAIN_THREADS", default_value_t = 1)]
    pub train_threads: usize,
    /// After SIGTERM, answer /ready with 503 this long before refusing connections (load balancers
    /// stop routing here meanwhile).
    #[arg(long, env = "GEARBOX_DRAIN_DELAY_S", default_value_t = 0.0)]
    pub drain_delay_s: f64,
    /// After SIGTERM, wait at most this long for in-flight requests.
    #[arg(long, env = "GEARBOX_SHUTDOWN_TIMEOUT_S", default_value_t = 30.0)]
    pub shutdown_timeout_s: f64,
    /// How often the model store's `active` pointers are read, so an activation made through
    /// another replica on the same store is served here too (0: never; one replica).
    #[arg(long, env = "GEARBOX_STORE_POLL_S", default_value_t = 1.0)]
    pub store_poll_s: f64,
    /// A retrain job's lease in the store lapses this long after its last renewal (every third
    /// of it); a replica that dies mid-job has its job read as failed after that.
    #[arg(long, env = "GEARBOX_JOB_LEASE_S", default_value_t = 10.0)]
    pub job_lease_s: f64,
    /// This replica's name in the store's retrain lease, unique among the replicas of a store
    /// (default: host name and process id).
    #[arg(long, env = "GEARBOX_REPLICA_ID")]
    pub replica_id: Option<String>,
    /// Log line format (the level comes from RUST_LOG, default info).
    #[arg(long, env = "GEARBOX_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
}

impl Default for ServeConfig {
    /// The defaults of the clap definitions above (their one source), ignoring the environment
    /// (for tests and embedding).
    fn default() -> Self {
        let command = Self::command().mut_args(|arg| arg.env(None::<&'static str>));
        let matches = command
            .try_get_matches_from(["serve"])
            .expect("every flag of `serve` has a default or is optional");
        Self::from_arg_matches(&matches).expect("the defaults are values of their flags")
    }
}

/// The checked limits the running server uses.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Largest accepted body.
    pub body_limit_bytes: usize,
    /// Bytes of bodies buffered at once.
    pub body_buffer_bytes: usize,
    /// Largest multipart upload.
    pub upload_limit_bytes: usize,
    /// Largest JSON upload.
    pub upload_json_limit_bytes: usize,
    /// Per-request timeout.
    pub request_timeout: Duration,
    /// Requests in flight over all routes.
    pub max_in_flight: usize,
    /// Connections served at once, the reserve for probes beyond, and the header timeout.
    pub connections: ConnectionLimits,
    /// Longest pause within a request body.
    pub body_idle_timeout: Duration,
    /// Longest time to read a whole request body.
    pub body_read_timeout: Duration,
    /// Diagnosis/simulation worker threads.
    pub workers: usize,
    /// Requests allowed to wait for a worker.
    pub queue: usize,
    /// Longest simulated record.
    pub simulate_max_duration_s: f64,
    /// The retrain gate: floor and margin against the active model.
    pub gate: GatePolicy,
    /// Threads of a retrain job.
    pub train_threads: usize,
    /// How long /ready says 503 before the listener closes.
    pub drain_delay: Duration,
    /// How long shutdown waits for in-flight requests.
    pub shutdown_timeout: Duration,
    /// Period of the store's pointer poll (`None`: off).
    pub store_poll: Option<Duration>,
    /// A retrain lease's lifetime after a renewal.
    pub job_lease: Duration,
    /// This replica's name.
    pub replica_id: String,
}

impl ServeConfig {
    /// Checks every limit; the message names the flag.
    pub fn check(&self) -> Result<Limits, String> {
        let seconds = |flag: &str, value: f64, allow_zero: bool| {
            if value.is_finite() && (value > 0.0 || (allow_zero && value == 0.0)) && value < 1e6 {
                Ok(Duration::from_secs_f64(value))
            } else {
                Err(format!(
                    "--{flag} {value}: expected a number of seconds > 0"
                ))
            }
        };
        let at_least_one = |flag: &str, value: usize| {
            if value >= 1 {
                Ok(value)
            } else {
                Err(format!("--{flag} {value}: expected at least 1"))
            }
        };
        if !(0.0..=1.0).contains(&self.quality_gate) {
            return Err(format!(
                "--quality-gate {}: expected an accuracy from 0 to 1",
                self.quality_gate
            ));
        }
        if !(0.0..=1.0).contains(&self.gate_margin) {
            return Err(format!(
                "--gate-margin {}: expected an accuracy difference from 0 to 1",
                self.gate_margin
            ));
        }
        if !(self.simulate_max_duration_s.is_finite()
            && self.simulate_max_duration_s > 0.0
            && self.simulate_max_duration_s <= 60.0)
        {
            return Err(format!(
                "--simulate-max-duration-s {}: expected 0 to 60 s",
                self.simulate_max_duration_s
            ));
        }
        if self.body_buffer_bytes < self.body_limit_bytes {
            return Err(format!(
                "--body-buffer-bytes {}: expected at least --body-limit-bytes ({})",
                self.body_buffer_bytes, self.body_limit_bytes
            ));
        }
        let workers = if self.workers == 0 {
            std::thread::available_parallelism().map_or(2, usize::from)
        } else {
            self.workers
        };
        Ok(Limits {
            body_limit_bytes: at_least_one("body-limit-bytes", self.body_limit_bytes)?,
            body_buffer_bytes: self.body_buffer_bytes,
            upload_limit_bytes: at_least_one("upload-limit-bytes", self.upload_limit_bytes)?,
            upload_json_limit_bytes: at_least_one(
                "upload-json-limit-bytes",
                self.upload_json_limit_bytes,
            )?,
            request_timeout: seconds("request-timeout-s", self.request_timeout_s, false)?,
            max_in_flight: at_least_one("max-in-flight", self.max_in_flight)?,
            connections: ConnectionLimits {
                max_connections: at_least_one("max-connections", self.max_connections)?,
                reserved_connections: self.reserved_connections,
                header_read_timeout: seconds(
                    "header-read-timeout-s",
                    self.header_read_timeout_s,
                    false,
                )?,
            },
            body_idle_timeout: seconds("body-idle-timeout-s", self.body_idle_timeout_s, false)?,
            body_read_timeout: seconds("body-read-timeout-s", self.body_read_timeout_s, false)?,
            workers,
            queue: self.queue,
            simulate_max_duration_s: self.simulate_max_duration_s,
            gate: GatePolicy {
                floor: self.quality_gate,
                margin: self.gate_margin,
            },
            train_threads: at_least_one("train-threads", self.train_threads)?,
            drain_delay: seconds("drain-delay-s", self.drain_delay_s, true)?,
            shutdown_timeout: seconds("shutdown-timeout-s", self.shutdown_timeout_s, false)?,
            store_poll: Some(seconds("store-poll-s", self.store_poll_s, true)?)
                .filter(|d| !d.is_zero()),
            job_lease: seconds("job-lease-s", self.job_lease_s, false)?,
            replica_id: self.replica_name()?,
        })
    }

    /// `--replica-id`, checked, or the host name and process id.
    fn replica_name(&self) -> Result<String, String> {
        let name = match self.replica_id.as_deref().filter(|n| !n.is_empty()) {
            Some(name) => name.to_string(),
            None => {
                let host = std::fs::read_to_string("/etc/hostname")
                    .ok()
                    .map(|h| h.trim().to_string())
                    .filter(|h| !h.is_empty())
                    .unwrap_or_else(|| "replica".into());
                format!("{host}-{}", std::process::id())
            }
        };
        if name.len() <= 128 && name.chars().all(|c| c.is_ascii_graphic()) {
            Ok(name)
        } else {
            Err(format!(
                "--replica-id {name:?}: expected at most 128 printable ASCII characters"
            ))
        }
    }

    /// The admin token, if the admin API is on (an empty token counts as none).
    pub fn admin_token(&self) -> Option<&str> {
        self.admin_token.as_deref().filter(|t| !t.is_empty())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (flag, env variable, default) of every row of the configuration table in `markdown`: the
    /// rows whose first cell is a `--flag`. The default is the cell's first word without
    /// backticks; "unset" means none.
    fn table_rows(markdown: &str) -> Vec<(String, String, Option<String>)> {
        markdown
            .lines()
            .filter_map(|line| {
                let cells: Vec<&str> = line.trim().strip_prefix('|')?.split('|').collect();
                let cell = |i: usize| cells.get(i).map(|c| c.trim().trim_matches('`').to_string());
                let flag = cell(0)?;
                // `--flag` cells only: a `|---|` separator row starts with dashes too.
                let name = flag.strip_prefix("--")?;
                if !name.starts_with(|c: char| c.is_ascii_alphabetic()) {
                    return None;
                }
                let default = cell(2)?
                    .split_whitespace()
                    .next()
                    .map(|word| word.trim_matches('`').to_string())
                    .filter(|word| word != "unset");
                Some((flag, cell(1)?, default))
            })
            .collect()
    }

    fn clap_rows() -> Vec<(String, String, Option<String>)> {
        ServeConfig::command()
            .get_arguments()
            .filter_map(|arg| {
                let flag = format!("--{}", arg.get_long()?);
                let env = arg.get_env()?.to_string_lossy().into_owned();
                let default = arg
                    .get_default_values()
                    .first()
                    .map(|v| v.to_string_lossy().into_owned());
                Some((flag, env, default))
            })
            .collect()
    }

    #[test]
    fn the_readme_and_api_guide_list_the_flags_env_variables_and_defaults_of_clap() {
        let expected = clap_rows();
        // Every flag has a variable, so none can be left out of the rows compared below.
        let flags = ServeConfig::command()
            .get_arguments()
            .filter(|arg| arg.get_long().is_some())
            .count();
        assert_eq!(expected.len(), flags, "{expected:?}");
        for doc in ["README.md", "docs/api.md"] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(doc);
            let text = std::fs::read_to_string(&path).unwrap();
            assert_eq!(
                table_rows(&text),
                expected,
                "the configuration table of {doc}"
            );
        }
    }

    #[test]
    fn default_is_what_clap_parses_from_no_arguments() {
        let config = ServeConfig::default();
        assert_eq!(config.addr, SocketAddr::from(([127, 0, 0, 1], 8080)));
        assert_eq!(config.body_limit_bytes, 16 * 1024 * 1024);
        assert_eq!(config.quality_gate, 0.9);
        assert_eq!(config.log_format, LogFormat::Text);
        assert!(config.admin_token.is_none());
        assert!(config.check().is_ok());
    }
}
