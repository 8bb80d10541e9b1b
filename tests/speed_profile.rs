//! Speed profiles in the simulator: the nominal angle follows the profile's integral, the drive
//! follows the profile, and the constant profile is the plain constant-speed run.

use std::f64::consts::TAU;

use gearbox_diag::dynamics::{
    Channel, DynamicsError, GearboxSpec, NominalRotation, SimulationConfig, SimulationOutput,
    SpeedProfile,
};
use rustfft::num_complex::Complex;

fn run(config: &SimulationConfig) -> Result<SimulationOutput, DynamicsError> {
    let spec = GearboxSpec::with_crack_mm(0.0);
    let table = spec.stiffness_table(1 << 13).unwrap();
    spec.simulate(&table, config, &mut |_| {})
}

fn config(profile: SpeedProfile, duration_s: f64, channels: Vec<Channel>) -> SimulationConfig {
    SimulationConfig {
        speed_profile: profile,
        duration_s,
        transient_s: 0.1,
        min_internal_rate_hz: 100_000.0,
        stiffness_levels: 64,
        channels,
        ..SimulationConfig::default()
    }
}

/// Frequency of the strongest line within `band` Hz of `near` in x (Hann window, 16x zero
/// padding, parabola through the log power).
fn peak_hz(x: &[f64], sample_rate_hz: f64, near: f64, band: f64) -> f64 {
    let n = x.len();
    let size = (16 * n).next_power_of_two();
    let mean = x.iter().sum::<f64>() / n as f64;
    let mut buf: Vec<Complex<f64>> = x
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let w = 0.5 - 0.5 * (TAU * i as f64 / (n - 1) as f64).cos();
            Complex::new((v - mean) * w, 0.0)
        })
        .collect();
    buf.resize(size, Complex::new(0.0, 0.0));
    rustfft::FftPlanner::new()
        .plan_fft_forward(size)
        .process(&mut buf);
    let bin = sample_rate_hz / size as f64;
    let lo = ((near - band) / bin) as usize;
    let hi = ((near + band) / bin) as usize;
    let k = (lo..=hi)
        .max_by(|&a, &b| buf[a].norm_sqr().total_cmp(&buf[b].norm_sqr()))
        .unwrap();
    let l = |i: usize| buf[i].norm_sqr().ln();
    let d = 0.5 * (l(k - 1) - l(k + 1)) / (l(k - 1) - 2.0 * l(k) + l(k + 1));
    (k as f64 + d) * bin
}

#[test]
fn a_zero_ramp_gives_the_constant_run() {
    // The varying path (per-step angles, inertial forcing) must reduce to the constant one.
    let channels = vec![Channel::PinionYAcceleration, Channel::MeshForce];
    let constant = run(&config(SpeedProfile::Constant, 0.2, channels.clone())).unwrap();
    let ramp = run(&config(
        SpeedProfile::Ramp {
            relative_change: 0.0,
        },
        0.2,
        channels,
    ))
    .unwrap();
    for (a, b) in constant.samples.iter().zip(&ramp.samples) {
        let scale = a.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let worst = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 1e-9 * scale, "worst difference {worst} of {scale}");
    }
    assert!((constant.mean_input_speed_hz - ramp.mean_input_speed_hz).abs() < 1e-9);
}

#[test]
fn a_ramps_mesh_line_moves_as_its_integral_says() {
    let profile = SpeedProfile::Ramp {
        relative_change: 0.06,
    };
    let cfg = config(profile, 1.0, vec![Channel::MeshStiffness]);
    let out = run(&cfg).unwrap();
    let x = out.channel(Channel::MeshStiffness).unwrap();
    let rotation = NominalRotation::new(profile, 30.0, cfg.transient_s, cfg.duration_s);
    let fs = out.sample_rate_hz;
    let segment = 2000; // 0.1 s
    for start in (0..x.len() - segment).step_by(segment) {
        let t_mid = out.start_time_s + (start as f64 + 0.5 * segment as f64) / fs;
        let expected = 19.0 * rotation.speed_hz(t_mid);
        let found = peak_hz(&x[start..start + segment], fs, expected, 20.0);
        assert!(
            (found - expected).abs() < 1e-3 * expected,
            "at {t_mid:.3} s: mesh line at {found:.3} Hz, 19 f(t) = {expected:.3} Hz"
        );
    }
    assert!((out.mean_input_speed_hz - 30.0 * 1.03).abs() < 1e-3 * 30.0);
}

#[test]
fn a_sinusoidal_profiles_mean_speed_is_the_nominal_and_the_drive_follows_it() {
    let profile = SpeedProfile::Sinusoidal {
        relative_amplitude: 0.02,
        period_s: 0.5,
        phase_rad: 0.7,
    };
    let out = run(&config(profile, 1.0, vec![Channel::MotorSpeed])).unwrap();
    assert!(
        (out.mean_input_speed_hz - 30.0).abs() < 1e-4 * 30.0,
        "mean {} Hz",
        out.mean_input_speed_hz
    );
    // The motor speed channel is the deviation from the profile: the regulator (with the
    // acceleration feed-forward) keeps it within 2 % of the profile's own swing of 3.8 rad/s
    // (the mesh vibration alone gives about 1 %).
    let dev = out.channel(Channel::MotorSpeed).unwrap();
    let rms = (dev.iter().map(|v| v * v).sum::<f64>() / dev.len() as f64).sqrt();
    let swing = TAU * 30.0 * 0.02;
    assert!(rms < 0.02 * swing, "motor speed deviation {rms} rad/s rms");
}

#[test]
fn a_drifting_response_converges_as_the_step_halves() {
    let profile = SpeedProfile::Sinusoidal {
        relative_amplitude: 0.02,
        period_s: 0.3,
        phase_rad: 0.0,
    };
    let spec = GearboxSpec::with_crack_mm(3.1);
    let table = spec.stiffness_table(1 << 15).unwrap();
    let at = |rate: f64| {
        let cfg = SimulationConfig {
            speed_profile: profile,
            duration_s: 0.3,
            min_internal_rate_hz: rate,
            channels: vec![
                Channel::PinionYAcceleration,
                Channel::GearYAcceleration,
                Channel::TransmissionError,
            ],
            ..SimulationConfig::default()
        };
        spec.simulate(&table, &cfg, &mut |_| {}).unwrap()
    };
    let (coarse, fine) = (at(200_000.0), at(400_000.0));
    for (a, b) in coarse.samples.iter().zip(&fine.samples) {
        let mean = b.iter().sum::<f64>() / b.len() as f64;
        let diff: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
        let ac: f64 = b.iter().map(|y| (y - mean) * (y - mean)).sum();
        let d = (diff / ac).sqrt();
        assert!(d < 1e-3, "relative RMS change {d:e}");
    }
}

#[test]
fn bad_profiles_are_typed_errors() {
    for profile in [
        SpeedProfile::Ramp {
            relative_change: 0.9,
        },
        SpeedProfile::Sinusoidal {
            relative_amplitude: -0.1,
            period_s: 1.0,
            phase_rad: 0.0,
        },
        SpeedProfile::Sinusoidal {
            relative_amplitude: 0.02,
            period_s: 0.0,
            phase_rad: 0.0,
        },
        SpeedProfile::Sinusoidal {
            relative_amplitude: 0.02,
            period_s: f64::NAN,
            phase_rad: 0.0,
        },
    ] {
        let err = run(&config(profile, 0.1, vec![Channel::PinionY])).unwrap_err();
        assert!(
            matches!(err, DynamicsError::InvalidParameter { .. }),
            "{profile:?}: {err:?}"
        );
    }
    // A profile that takes the mesh above Nyquist is refused like a too-high speed.
    let fast = SimulationConfig {
        sample_rate_hz: 2.0 * 19.0 * 30.0 * 1.01,
        ..config(
            SpeedProfile::Ramp {
                relative_change: 0.05,
            },
            0.1,
            vec![Channel::PinionY],
        )
    };
    assert!(matches!(
        run(&fast).unwrap_err(),
        DynamicsError::SampleRateTooLow { .. }
    ));
}

#[test]
fn a_constant_profile_is_omitted_when_serialised() {
    let json = serde_json::to_string(&SimulationConfig::default()).unwrap();
    assert!(!json.contains("speed_profile"));
    let drifting = SimulationConfig {
        speed_profile: SpeedProfile::Sinusoidal {
            relative_amplitude: 0.02,
            period_s: 1.0,
            phase_rad: 0.0,
        },
        ..SimulationConfig::default()
    };
    let text = serde_json::to_string(&drifting).unwrap();
    let back: SimulationConfig = serde_json::from_str(&text).unwrap();
    assert_eq!(back, drifting);
}
