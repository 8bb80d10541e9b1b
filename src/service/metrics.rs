//! Prometheus metrics, kept in plain counters and written in the text exposition format by hand
//! (<https://prometheus.io/docs/instrumenting/exposition_formats/>); a dozen series do not need a
//! metrics crate.
//!
//! Label values come from closed sets (route templates, not raw paths; verdicts; job states), so a
//! client cannot grow the number of series.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use axum::extract::{MatchedPath, Request, State};
use axum::middleware::Next;
use axum::response::Response;

use crate::learn::diagnosis::noise::NOISY_AVERAGED_SNR_DB;

/// Upper bounds of the latency buckets, seconds.
const LATENCY_BUCKETS_S: [f64; 14] = [
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0,
];

#[derive(Debug, Default, Clone)]
struct Histogram {
    buckets: [u64; LATENCY_BUCKETS_S.len()],
    count: u64,
    sum_s: f64,
}

impl Histogram {
    fn observe(&mut self, seconds: f64) {
        for (bucket, bound) in self.buckets.iter_mut().zip(LATENCY_BUCKETS_S) {
            if seconds <= bound {
                *bucket += 1;
            }
        }
        self.count += 1;
        self.sum_s += seconds;
    }
}

/// (route template, method, status)
type RequestKey = (String, &'static str, u16);

/// The service's counters. A std `Mutex` per family: each update holds it for a map lookup and an
/// add, far shorter than any await, so an async mutex would only add cost.
#[derive(Debug)]
pub struct Metrics {
    requests: Mutex<BTreeMap<RequestKey, Histogram>>,
    diagnoses: Mutex<BTreeMap<String, u64>>,
    windows: Mutex<u64>,
    noisy: Mutex<u64>,
    jobs: Mutex<BTreeMap<&'static str, u64>>,
    started: Instant,
}

/// Values read from the state at scrape time.
#[derive(Debug)]
pub struct Gauges {
    /// Name and version of the active model.
    pub model: (String, String),
    /// Where the active model came from (`registry` or `embedded`).
    pub model_source: &'static str,
    /// 1 while a retrain job runs.
    pub job_running: bool,
    /// Requests in flight.
    pub in_flight: usize,
    /// Diagnose/simulate requests waiting for or holding a worker.
    pub compute_queued: usize,
    /// 0 while draining or before a model is loaded.
    pub ready: bool,
}

impl Default for Metrics {
    fn default() -> Self {
        Self {
            requests: Mutex::default(),
            diagnoses: Mutex::default(),
            windows: Mutex::default(),
            noisy: Mutex::default(),
            jobs: Mutex::default(),
            started: Instant::now(),
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A panic while holding a metrics lock leaves consistent counters; keep counting.
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl Metrics {
    /// Counts one finished request.
    pub fn observe_request(&self, route: &str, method: &'static str, status: u16, took: Duration) {
        lock(&self.requests)
            .entry((route.to_string(), method, status))
            .or_default()
            .observe(took.as_secs_f64());
    }

    /// Counts one diagnosed record by verdict, its windows, and whether it was warned as noisy.
    pub fn observe_diagnosis(&self, verdict: &str, windows: usize, noisy: bool) {
        *lock(&self.diagnoses)
            .entry(verdict.to_string())
            .or_default() += 1;
        *lock(&self.windows) += windows as u64;
        *lock(&self.noisy) += u64::from(noisy);
    }

    /// Counts a record refused as too noisy to tell healthy from a shallow crack.
    pub fn observe_noisy_refusal(&self) {
        *lock(&self.noisy) += 1;
    }

    /// Counts a retrain job reaching a final state.
    pub fn observe_job(&self, state: &'static str) {
        *lock(&self.jobs).entry(state).or_default() += 1;
    }

    /// The exposition text.
    pub fn render(&self, gauges: &Gauges) -> String {
        let mut out = String::with_capacity(4096);
        let _ = self.write(&mut out, gauges);
        out
    }

    fn write(&self, out: &mut String, g: &Gauges) -> std::fmt::Result {
        let requests = lock(&self.requests).clone();
        write_request_counts(out, &requests)?;
        write_request_durations(out, &requests)?;
        self.write_diagnoses(out)?;
        self.write_jobs(out, g)?;
        self.write_state(out, g)
    }

    /// Diagnosed records by verdict (both verdicts always present) and windows classified.
    fn write_diagnoses(&self, out: &mut String) -> std::fmt::Result {
        writeln!(
            out,
            "# HELP gearbox_diagnoses_total Diagnosed records by verdict."
        )?;
        writeln!(out, "# TYPE gearbox_diagnoses_total counter")?;
        for verdict in ["healthy", "cracked", "anomalous"] {
            lock(&self.diagnoses)
                .entry(verdict.to_string())
                .or_default();
        }
        for (verdict, n) in lock(&self.diagnoses).iter() {
            writeln!(
                out,
                "gearbox_diagnoses_total{{verdict=\"{}\"}} {n}",
                escape(verdict)
            )?;
        }
        writeln!(
            out,
            "# HELP gearbox_diagnosed_windows_total Windows the model classified."
        )?;
        writeln!(out, "# TYPE gearbox_diagnosed_windows_total counter")?;
        writeln!(
            out,
            "gearbox_diagnosed_windows_total {}",
            *lock(&self.windows)
        )?;
        writeln!(
            out,
            "# HELP gearbox_noisy_records_total Records found noisy (SNR after averaging below \
             {NOISY_AVERAGED_SNR_DB} dB), answered with a warning or refused as too-noisy: a \
             rising share points at a failing sensor or mounting."
        )?;
        writeln!(out, "# TYPE gearbox_noisy_records_total counter")?;
        writeln!(out, "gearbox_noisy_records_total {}", *lock(&self.noisy))?;
        Ok(())
    }

    /// Retrain jobs by final state, and whether one runs.
    fn write_jobs(&self, out: &mut String, g: &Gauges) -> std::fmt::Result {
        writeln!(
            out,
            "# HELP gearbox_retrain_jobs_total Retrain jobs by final state."
        )?;
        writeln!(out, "# TYPE gearbox_retrain_jobs_total counter")?;
        let jobs = lock(&self.jobs).clone();
        for state in super::jobs::FINAL_STATES {
            writeln!(
                out,
                "gearbox_retrain_jobs_total{{state=\"{state}\"}} {}",
                jobs.get(state).copied().unwrap_or(0)
            )?;
        }
        writeln!(
            out,
            "# HELP gearbox_retrain_job_running 1 while a retrain job runs."
        )?;
        writeln!(out, "# TYPE gearbox_retrain_job_running gauge")?;
        writeln!(
            out,
            "gearbox_retrain_job_running {}",
            u8::from(g.job_running)
        )?;
        Ok(())
    }

    /// The gauges read from the state at scrape time, and the uptime.
    fn write_state(&self, out: &mut String, g: &Gauges) -> std::fmt::Result {
        writeln!(
            out,
            "# HELP gearbox_model_info The active model (value 1; name, version and source as labels)."
        )?;
        writeln!(out, "# TYPE gearbox_model_info gauge")?;
        writeln!(
            out,
            "gearbox_model_info{{name=\"{}\",version=\"{}\",source=\"{}\"}} 1",
            escape(&g.model.0),
            escape(&g.model.1),
            g.model_source
        )?;
        writeln!(
            out,
            "# HELP gearbox_ready 1 when the server takes traffic, 0 while draining."
        )?;
        writeln!(out, "# TYPE gearbox_ready gauge")?;
        writeln!(out, "gearbox_ready {}", u8::from(g.ready))?;
        writeln!(out, "# HELP gearbox_http_in_flight Requests being served.")?;
        writeln!(out, "# TYPE gearbox_http_in_flight gauge")?;
        writeln!(out, "gearbox_http_in_flight {}", g.in_flight)?;
        writeln!(
            out,
            "# HELP gearbox_compute_queued Diagnose/simulate requests waiting for or holding a worker."
        )?;
        writeln!(out, "# TYPE gearbox_compute_queued gauge")?;
        writeln!(out, "gearbox_compute_queued {}", g.compute_queued)?;
        writeln!(
            out,
            "# HELP gearbox_uptime_seconds Time since the server started."
        )?;
        writeln!(out, "# TYPE gearbox_uptime_seconds gauge")?;
        writeln!(
            out,
            "gearbox_uptime_seconds {:.3}",
            self.started.elapsed().as_secs_f64()
        )
    }
}

/// Requests by route template, method and status.
fn write_request_counts(
    out: &mut String,
    requests: &BTreeMap<RequestKey, Histogram>,
) -> std::fmt::Result {
    writeln!(
        out,
        "# HELP gearbox_http_requests_total HTTP requests by route template, method and status."
    )?;
    writeln!(out, "# TYPE gearbox_http_requests_total counter")?;
    for ((route, method, status), h) in requests {
        writeln!(
                out,
                "gearbox_http_requests_total{{route=\"{}\",method=\"{method}\",status=\"{status}\"}} {}",
                escape(route),
                h.count
            )?;
    }
    Ok(())
}

/// The latency histogram of every route, method and status.
fn write_request_durations(
    out: &mut String,
    requests: &BTreeMap<RequestKey, Histogram>,
) -> std::fmt::Result {
    writeln!(out, "# HELP gearbox_http_request_duration_seconds Time from request to response head, by route, method and status.")?;
    writeln!(
        out,
        "# TYPE gearbox_http_request_duration_seconds histogram"
    )?;
    for ((route, method, status), h) in requests {
        let labels = format!(
            "route=\"{}\",method=\"{method}\",status=\"{status}\"",
            escape(route)
        );
        for (bound, n) in LATENCY_BUCKETS_S.iter().zip(h.buckets) {
            writeln!(
                out,
                "gearbox_http_request_duration_seconds_bucket{{{labels},le=\"{bound}\"}} {n}"
            )?;
        }
        writeln!(
            out,
            "gearbox_http_request_duration_seconds_bucket{{{labels},le=\"+Inf\"}} {}",
            h.count
        )?;
        writeln!(
            out,
            "gearbox_http_request_duration_seconds_sum{{{labels}}} {}",
            h.sum_s
        )?;
        writeln!(
            out,
            "gearbox_http_request_duration_seconds_count{{{labels}}} {}",
            h.count
        )?;
    }
    Ok(())
}

/// Label values escape backslash, quote and newline.
fn escape(value: &str) -> String {
    value
        .replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

fn method_label(method: &axum::http::Method) -> &'static str {
    use axum::http::Method;
    match *method {
        Method::GET => "GET",
        Method::POST => "POST",
        Method::PUT => "PUT",
        Method::DELETE => "DELETE",
        Method::HEAD => "HEAD",
        Method::OPTIONS => "OPTIONS",
        Method::PATCH => "PATCH",
        _ => "other",
    }
}

/// Middleware: counts each request under its route template (`unmatched` for 404s).
pub async fn track(
    State(state): State<std::sync::Arc<super::AppState>>,
    request: Request,
    next: Next,
) -> Response {
    let started = Instant::now();
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "unmatched".to_string(), |p| p.as_str().to_string());
    let method = method_label(request.method());
    let response = next.run(request).await;
    state.metrics.observe_request(
        &route,
        method,
        response.status().as_u16(),
        started.elapsed(),
    );
    response
}
