//! The model file: round trip, atomic save, and clear refusals of damaged files.

use std::path::PathBuf;

use gearbox_diag::learn::model_file::{FORMAT_VERSION, MAX_MODEL_BYTES};
use gearbox_diag::learn::{
    default_model, ChannelRecord, DiagnoseRequest, DiagnosisModel, ModelFileError,
};
use gearbox_diag::model_io::ModelFileIo;

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "gearbox-diag-{tag}-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A deterministic two-window record in the shape the model's contract asks for.
fn record(model: &DiagnosisModel) -> DiagnoseRequest {
    let contract = model.input_contract();
    let n = 2 * contract.window_samples;
    let rate = contract.sample_rate_hz.unwrap_or(20_000.0);
    DiagnoseRequest {
        sample_rate_hz: contract.sample_rate_hz,
        shaft_speed_hz: Some(30.0),
        channels: contract
            .channels
            .iter()
            .enumerate()
            .map(|(c, ch)| ChannelRecord {
                name: ch.name.clone(),
                quantity: "acceleration".into(),
                unit: ch.unit.clone(),
                // Ten mesh harmonics of 30 Hz x 19 teeth, so the speed search confirms the given
                // speed (two lines and a pattern repeating every 1000 samples read as 29.5 Hz, at
                // which a record is refused), and a little aperiodic noise.
                samples: (0..n)
                    .map(|i| {
                        let t = i as f64 / rate;
                        let mesh: f64 = (1..=10)
                            .map(|h| {
                                let h = h as f64;
                                (std::f64::consts::TAU * 570.0 * h * t + h).sin() / h
                            })
                            .sum();
                        let noise = ((i as f64 * 0.7549).sin() * 43_758.545).fract();
                        (c as f64 + 1.0) * mesh + 0.05 * noise
                    })
                    .collect(),
            })
            .collect(),
    }
}

#[test]
fn a_saved_model_reloads_to_identical_predictions() {
    let model = default_model();
    let dir = temp_dir("roundtrip");
    let path = dir.join("m.model");
    model.save_atomic(&path).unwrap();
    let loaded = DiagnosisModel::load(&path).unwrap();
    assert_eq!(loaded.payload(), model.payload());
    assert_eq!(loaded.to_bytes(), model.to_bytes());
    let req = record(&model);
    let (a, b) = (
        model.diagnose(&req).unwrap(),
        loaded.diagnose(&req).unwrap(),
    );
    assert_eq!(a.probabilities, b.probabilities);
    assert_eq!(a.windows, b.windows);
    assert_eq!(a.crack_depth_mm.to_bits(), b.crack_depth_mm.to_bits());
    // Saving over an existing file replaces it and leaves no temporary file behind.
    model.save_atomic(&path).unwrap();
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_tampered_file_is_refused_with_a_checksum_error() {
    let bytes = default_model().to_bytes();
    let newline = bytes.iter().position(|&b| b == b'\n').unwrap();
    // Change one digit of the payload (a support vector coordinate, a coefficient, ...).
    let mut tampered = bytes.clone();
    let pos = newline
        + 1
        + tampered[newline + 1..]
            .iter()
            .position(|b| b.is_ascii_digit())
            .unwrap();
    tampered[pos] = if tampered[pos] == b'9' {
        b'8'
    } else {
        tampered[pos] + 1
    };
    let e = DiagnosisModel::from_bytes(&tampered).unwrap_err();
    assert!(matches!(e, ModelFileError::ChecksumMismatch { .. }), "{e}");
    assert!(e.to_string().contains("modified or corrupted"), "{e}");
}

#[test]
fn a_truncated_file_is_refused_saying_so() {
    let bytes = default_model().to_bytes();
    for cut in [bytes.len() / 2, bytes.len() - 10] {
        let e = DiagnosisModel::from_bytes(&bytes[..cut]).unwrap_err();
        assert!(matches!(e, ModelFileError::Truncated { .. }), "{e}");
        assert!(e.to_string().contains("truncated"), "{e}");
    }
    let e = DiagnosisModel::from_bytes(&bytes[..20]).unwrap_err();
    assert!(matches!(e, ModelFileError::NotAModel(_)), "{e}");
    let e = DiagnosisModel::from_bytes(b"").unwrap_err();
    assert!(matches!(e, ModelFileError::NotAModel(_)), "{e}");
}

#[test]
fn other_format_versions_and_foreign_files_are_refused() {
    let bytes = default_model().to_bytes();
    let text = String::from_utf8(bytes).unwrap();
    let bumped = text.replacen(
        &format!("\"format_version\":{FORMAT_VERSION}"),
        &format!("\"format_version\":{}", FORMAT_VERSION + 1),
        1,
    );
    let e = DiagnosisModel::from_bytes(bumped.as_bytes()).unwrap_err();
    assert_eq!(
        e,
        ModelFileError::UnsupportedVersion {
            found: FORMAT_VERSION + 1,
            supported: FORMAT_VERSION
        }
    );
    let e = DiagnosisModel::from_bytes(b"{\"hello\": 1}\n{}").unwrap_err();
    assert!(matches!(e, ModelFileError::NotAModel(_)), "{e}");
    let e = DiagnosisModel::load(std::path::Path::new("/nonexistent/x.model")).unwrap_err();
    assert!(matches!(e, ModelFileError::Io { .. }), "{e}");
    assert!(MAX_MODEL_BYTES > text.len());
}

#[test]
fn the_default_model_is_complete_and_describes_itself() {
    let model = default_model();
    let meta = model.metadata();
    assert_eq!(meta.format_version, FORMAT_VERSION);
    assert!(meta.classes.iter().any(|c| c.name == "healthy"));
    assert!(!meta.selected_features.is_empty());
    assert!(!model.input_contract().channels.is_empty());
    assert!(model.held_out_accuracy() > 0.5);
    let json = serde_json::to_value(&meta).unwrap();
    for key in [
        "name",
        "version",
        "created",
        "input_contract",
        "feature_config",
        "training",
        "metrics",
    ] {
        assert!(json.get(key).is_some(), "metadata lacks {key}");
    }
    assert!(model.diagnose(&record(&model)).is_ok());
}
