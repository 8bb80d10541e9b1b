//! Scratch probe (not to be committed): healthy records 5-20 % below the trained speeds.
use std::sync::atomic::AtomicBool;

use gearbox_diag::learn::scenario::{plan_runs, record_request, simulate_runs};

#[test]
fn probe() {
    let model = gearbox_diag::learn::default_model();
    let mut c = model.payload().training.config.clone();
    c.variation.speed_drift = [0.0, 0.0];
    c.seed = 7100001;
    c.runs_per_class = 40;
    c.record_s = 1.0;
    c.variation.record_s_cycle = Vec::new();
    c.held_out_fraction = 0.0;
    c.variation.snr_db = Vec::new();
    c.variation.windows_alone_fraction = 0.0;
    c.depth.enabled = false;
    let lo: f64 = std::env::var("LO")
        .map(|s| s.parse().unwrap())
        .unwrap_or(20.0);
    let hi: f64 = std::env::var("HI")
        .map(|s| s.parse().unwrap())
        .unwrap_or(23.75);
    c.operating.speed_hz = [lo, hi];
    let runs: Vec<_> = plan_runs(&c)
        .into_iter()
        .filter(|r| r.crack_depth_mm == 0.0)
        .collect();
    let records = simulate_runs(&c, &runs, &|_| {}, &AtomicBool::new(false)).unwrap();
    for (run, rec) in runs.iter().zip(&records) {
        let req = record_request(&c, run, rec, model.input_contract());
        let out = match model.diagnose(&req) {
            Ok(r) => format!(
                "{} p_healthy {:.2} W{:?}",
                r.class,
                r.probabilities["healthy"],
                r.warnings
                    .iter()
                    .map(|w| w.chars().take(160).collect::<String>())
                    .collect::<Vec<_>>()
            ),
            Err(e) => format!("ERR {}", e.kind()),
        };
        println!(
            "PROBE speed {:.2} load {:.1}: {out}",
            run.operating_point.input_speed_hz, run.operating_point.load_torque_nm
        );
    }
}
