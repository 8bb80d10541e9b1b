//! A healthy gear's response repeats every tooth: its spectrum holds mesh harmonics only.
//!
//! The record spans the pair's whole period (48 pinion revolutions of the 19/48 pair, after
//! which every pinion tooth meets the same gear tooth again), so every shaft order of either shaft
//! falls exactly on a DFT bin and nothing leaks between lines. Any line that is not a multiple of
//! the mesh frequency is tooth-to-tooth variation the healthy model must not have.

use gearbox_diag::dynamics::{Channel, GearboxSpec, SimulationConfig};
use gearbox_diag::gear::MeshStiffnessTable;
use rustfft::{num_complex::Complex, FftPlanner};

const SPEED_HZ: f64 = 30.0;
const SAMPLE_RATE_HZ: f64 = 20_000.0;

/// Line amplitudes (peak, m/s^2) of a record that holds a whole number of the pair's periods.
fn line_amplitudes(samples: &[f64]) -> Vec<f64> {
    let n = samples.len();
    let mut buf: Vec<Complex<f64>> = samples.iter().map(|&v| Complex::new(v, 0.0)).collect();
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    buf[..n / 2]
        .iter()
        .map(|c| 2.0 * c.norm() / n as f64)
        .collect()
}

/// Mesh and non-mesh lines of one channel.
struct MeshSpectrum {
    largest_mesh_line: f64,
    /// Largest non-mesh line and its frequency, Hz.
    largest_other_line: (f64, f64),
    /// Root-sum-square of the non-mesh lines in 2-5 kHz and 5-10 kHz.
    other_rss_by_band: [f64; 2],
}

fn mesh_spectrum(samples: &[f64], bin_hz: f64, mesh_hz: f64) -> MeshSpectrum {
    let lines = line_amplitudes(samples);
    let mesh_bins = (mesh_hz / bin_hz).round() as usize;
    assert!((mesh_bins as f64 * bin_hz - mesh_hz).abs() < 1e-9);
    let mut out = MeshSpectrum {
        largest_mesh_line: 0.0,
        largest_other_line: (0.0, 0.0),
        other_rss_by_band: [0.0; 2],
    };
    for (i, &a) in lines.iter().enumerate().skip(1) {
        let f = i as f64 * bin_hz;
        if i % mesh_bins == 0 {
            out.largest_mesh_line = out.largest_mesh_line.max(a);
            continue;
        }
        if a > out.largest_other_line.0 {
            out.largest_other_line = (a, f);
        }
        let band = if (2000.0..5000.0).contains(&f) {
            Some(0)
        } else if f >= 5000.0 {
            Some(1)
        } else {
            None
        };
        if let Some(b) = band {
            out.other_rss_by_band[b] += a * a;
        }
    }
    out.other_rss_by_band = out.other_rss_by_band.map(f64::sqrt);
    out
}

#[test]
fn healthy_response_holds_mesh_harmonics_only() {
    let spec = GearboxSpec::default();
    let table = spec
        .stiffness_table(MeshStiffnessTable::DEFAULT_POINTS_PER_REVOLUTION)
        .unwrap();
    let (n1, n2) = (spec.pair.pinion_teeth, spec.pair.gear_teeth);
    // The pair's period: the pinion turns n2 / gcd(n1, n2) times before the teeth meet again.
    let gcd = (1..=n1.min(n2))
        .rev()
        .find(|d| n1 % d == 0 && n2 % d == 0)
        .unwrap();
    let period_s = f64::from(n2 / gcd) / SPEED_HZ;
    let config = SimulationConfig {
        duration_s: period_s,
        transient_s: 0.3,
        sample_rate_hz: SAMPLE_RATE_HZ,
        channels: vec![Channel::PinionYAcceleration, Channel::GearYAcceleration],
        ..SimulationConfig::default()
    };
    let out = spec.simulate(&table, &config, &mut |_| {}).unwrap();
    let mesh_hz = f64::from(n1) * SPEED_HZ;
    for (i, channel) in out.channels.iter().enumerate() {
        let s = &out.samples[i];
        assert_eq!(s.len() as f64, (period_s * SAMPLE_RATE_HZ).round());
        let m = mesh_spectrum(s, 1.0 / period_s, mesh_hz);
        let (other, other_hz) = m.largest_other_line;
        eprintln!(
            "{:>22}: largest mesh line {:.3e}, largest other {:.3e} at {:.3} Hz (ratio {:.2e}), \
             other RSS 2-5 kHz {:.2e}, 5-10 kHz {:.2e}",
            channel.name(),
            m.largest_mesh_line,
            other,
            other_hz,
            other / m.largest_mesh_line,
            m.other_rss_by_band[0],
            m.other_rss_by_band[1],
        );
        assert!(
            other <= 1e-3 * m.largest_mesh_line,
            "{}: a non-mesh line of {other:e} at {other_hz} Hz, largest mesh line {:e}",
            channel.name(),
            m.largest_mesh_line
        );
    }
}
