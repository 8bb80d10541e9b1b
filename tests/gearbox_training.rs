//! A training recipe for a plant's own gearbox: the description sets the tooth count the
//! features look for, bounds the class depths (given in mm or as a fraction of the pair's
//! deepest crack), and every run is simulated with its pair; a model trained on it carries the
//! gearbox into `GET /model` and diagnoses records of that gearbox.

use std::f64::consts::TAU;
use std::sync::atomic::AtomicBool;

use gearbox_diag::dynamics::GearboxDescription;
use gearbox_diag::learn::scenario::{plan_runs, record_request, simulate_runs};
use gearbox_diag::learn::{train, ClassSpec, LearnError, TrainingConfig};

fn industrial() -> GearboxDescription {
    let path = format!(
        "{}/gearboxes/industrial-23-87.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Two classes, few short runs, at the industrial pair's speed and load.
fn tiny_industrial() -> TrainingConfig {
    let mut c = TrainingConfig {
        name: "tiny-23-87".into(),
        gearbox: Some(industrial()),
        classes: vec![
            ClassSpec::with_depth(0.0),
            ClassSpec {
                name: "crack_half".into(),
                crack_depth_mm: None,
                crack_depth_fraction: Some(0.5),
            },
        ],
        runs_per_class: 6,
        held_out_fraction: 0.34,
        record_s: 0.1,
        transient_s: 0.1,
        report_pairs: vec![],
        ..TrainingConfig::default()
    };
    c.operating.speed_hz = [23.5, 26.0];
    c.operating.load_nm = [250.0, 350.0];
    c.variation.snr_db = vec![];
    c.variation.record_s_cycle.clear();
    c.svm.folds = 4;
    c.svm.c_grid = vec![1.0, 10.0];
    c.svm.gamma_scale_grid = vec![1.0];
    c.selection.folds = 2;
    c.selection.candidates = 6;
    c.selection.max_features = 2;
    c.depth.enabled = false;
    c.depth.extra_runs = 0;
    c
}

/// |sum x[t] exp(-i 2 pi f t / fs)| / n: the amplitude of the line at f (half of it).
fn line(x: &[f64], fs: f64, f: f64) -> f64 {
    let (mut re, mut im) = (0.0, 0.0);
    for (t, v) in x.iter().enumerate() {
        let phase = TAU * f * t as f64 / fs;
        re += v * phase.cos();
        im -= v * phase.sin();
    }
    (re * re + im * im).sqrt() / x.len() as f64
}

#[test]
fn the_gearbox_sets_the_tooth_count_and_the_depths_in_its_own_scale() {
    let max_mm = industrial().resolve().unwrap().max_crack_depth_mm;
    let default_max_mm = GearboxDescription::default()
        .resolve()
        .unwrap()
        .max_crack_depth_mm;
    assert!(
        max_mm > default_max_mm,
        "a module-4 pinion takes a deeper crack ({max_mm} vs {default_max_mm} mm)"
    );
    let checked = tiny_industrial().check().unwrap();
    assert_eq!(checked.features.pinion_teeth, 23);
    let depth = checked.classes[1].crack_depth_mm.unwrap();
    assert!((depth - 0.5 * max_mm).abs() < 1e-12, "{depth} vs {max_mm}");
    assert_eq!(checked.classes[1].crack_depth_fraction, None);

    // A depth this pair takes but the paper's does not.
    let mut deep = tiny_industrial();
    deep.classes[1] = ClassSpec::with_depth(0.5 * (default_max_mm + max_mm));
    assert!(deep.clone().check().is_ok());
    deep.gearbox = None;
    deep.operating = TrainingConfig::default().operating;
    let refused = deep.check().unwrap_err().to_string();
    assert!(refused.contains("crack depth"), "{refused}");

    for (fraction, word) in [(1.0, "outside [0, 1)"), (-0.1, "outside [0, 1)")] {
        let mut c = tiny_industrial();
        c.classes[1].crack_depth_fraction = Some(fraction);
        let e = c.check().unwrap_err().to_string();
        assert!(e.contains(word), "{fraction}: {e}");
    }
    let mut both = tiny_industrial();
    both.classes[1].crack_depth_mm = Some(1.0);
    assert!(both.check().unwrap_err().to_string().contains("give one"));
}

#[test]
fn a_refused_description_refuses_the_recipe_with_its_reason() {
    let mut c = tiny_industrial();
    let mut undercut = industrial();
    undercut.pair.pinion_teeth = 12;
    c.gearbox = Some(undercut);
    let e = c.check().unwrap_err();
    assert!(matches!(e, LearnError::Config(_)));
    let text = e.to_string();
    assert!(
        text.contains("`gearbox`") && text.contains("undercut"),
        "{text}"
    );

    let mut c = tiny_industrial();
    let mut huge = industrial();
    huge.pair.pinion_teeth = 5_000;
    c.gearbox = Some(huge);
    let text = c.check().unwrap_err().to_string();
    assert!(text.contains("pair.pinion_teeth"), "{text}");
}

#[test]
fn runs_of_a_described_gearbox_mesh_at_its_own_tooth_count() {
    let config = tiny_industrial().check().unwrap();
    let runs = plan_runs(&config);
    let healthy = runs.iter().find(|r| r.crack_depth_mm == 0.0).unwrap();
    let records = simulate_runs(
        &config,
        std::slice::from_ref(healthy),
        &|_| {},
        &AtomicBool::new(false),
    )
    .unwrap();
    let x = &records[0].samples[0];
    let shaft_hz = healthy.operating_point.input_speed_hz;
    let fs = config.sample_rate_hz;
    let own = line(x, fs, 23.0 * shaft_hz);
    let paper = line(x, fs, 19.0 * shaft_hz);
    assert!(
        own > 10.0 * paper,
        "mesh line at 23 x {shaft_hz} Hz: {own}, at 19 x: {paper}"
    );
}

#[test]
fn a_model_of_the_described_gearbox_carries_it_and_diagnoses_its_records() {
    let config = tiny_industrial().check().unwrap();
    let outcome = train(&config, &|_| {}, &AtomicBool::new(false)).unwrap();
    let model = outcome.model;
    assert_eq!(model.payload().feature_config.pinion_teeth, 23);
    let metadata = model.metadata();
    let gearbox = metadata
        .gearbox
        .expect("a simulated model shows its gearbox");
    assert_eq!(gearbox.mesh_order, 23);
    assert_eq!(gearbox.name, "industrial-23-87");

    // Its held-out runs, diagnosed as a plant would send them, with and without the speed.
    let runs = plan_runs(&config);
    let held_out: Vec<_> = runs.iter().filter(|r| r.held_out).cloned().collect();
    let records = simulate_runs(&config, &held_out, &|_| {}, &AtomicBool::new(false)).unwrap();
    assert!(held_out.len() >= 4, "{} held-out runs", held_out.len());
    let mut right = 0;
    for (run, record) in held_out.iter().zip(&records) {
        let mut request = record_request(&config, run, record, model.input_contract());
        let given = model.diagnose(&request).unwrap();
        request.shaft_speed_hz = None;
        let estimated = model.diagnose(&request).unwrap();
        assert_eq!(given.class, estimated.class, "run {}", run.id);
        let truth = &config.classes[run.class.unwrap()].name;
        right += usize::from(&given.class == truth);
    }
    assert!(
        right * 4 >= held_out.len() * 3,
        "{right} of {} held-out runs",
        held_out.len()
    );
}
