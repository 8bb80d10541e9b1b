//! The shaft speed from a record: the mesh-harmonic comb over a wide range or near a given
//! speed, its refusals, its octave traps, and the tachometer's edges.

use std::f64::consts::TAU;

use gearbox_diag::features::speed::{
    estimate_shaft_speed, tachometer_speed, SpeedError, SpeedPrior,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const FS: f64 = 20_000.0;
const TEETH: u32 = 19;
/// The default model's trained range, widened as diagnosis widens it.
const WIDE: [f64; 2] = [25.0, 35.0];

fn wide() -> SpeedPrior {
    SpeedPrior::from_trained(WIDE).unwrap()
}

/// A mesh comb at `speed_hz`: harmonic h with amplitude `amplitudes[h - 1]` and a phase of its
/// own, plus white noise of standard deviation `noise_sd`.
fn comb(speed_hz: f64, amplitudes: &[f64], noise_sd: f64, seconds: f64, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mesh = f64::from(TEETH) * speed_hz;
    (0..(seconds * FS) as usize)
        .map(|i| {
            let t = i as f64 / FS;
            let lines: f64 = amplitudes
                .iter()
                .enumerate()
                .map(|(h, a)| a * (TAU * (h + 1) as f64 * mesh * t + 0.7 * h as f64).sin())
                .sum();
            let e: f64 = StandardNormal.sample(&mut rng);
            lines + noise_sd * e
        })
        .collect()
}

fn relative(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

#[test]
fn a_noisy_comb_gives_its_speed_anywhere_in_the_widened_range() {
    // Amplitudes 1, 0.6, 0.8, 0.4, ... and noise at about 0 dB: each line still stands far above
    // the floor of a 1 s spectrum.
    let amplitudes = [1.0, 0.6, 0.8, 0.4, 0.5, 0.3];
    for (i, speed) in [21.0, 24.3, 30.0, 33.77, 41.5].into_iter().enumerate() {
        let x = comb(speed, &amplitudes, 1.0, 1.0, i as u64);
        let y = comb(speed, &amplitudes, 1.5, 1.0, 100 + i as u64);
        let e = estimate_shaft_speed(&[&x, &y], FS, TEETH, wide()).unwrap();
        assert!(
            relative(e.shaft_speed_hz, speed) < 1e-4,
            "{speed} Hz: {e:?}"
        );
        assert!(e.lines >= 5, "{e:?}");
    }
}

#[test]
fn a_speed_given_some_per_cent_off_is_found_near_it() {
    let x = comb(29.3, &[1.0, 0.5, 0.5], 0.5, 1.0, 7);
    for off in [-0.08, -0.05, 0.01, 0.03, 0.1] {
        let prior = SpeedPrior::Given(29.3 * (1.0 + off));
        let e = estimate_shaft_speed(&[&x], FS, TEETH, prior).unwrap();
        assert!(relative(e.shaft_speed_hz, 29.3) < 1e-4, "{off}: {e:?}");
    }
}

#[test]
fn white_noise_has_no_mesh_line() {
    for seed in 0..4 {
        let x = comb(30.0, &[], 1.0, 1.0, seed);
        let y = comb(30.0, &[], 1.0, 1.0, seed + 50);
        let got = estimate_shaft_speed(&[&x, &y], FS, TEETH, wide());
        assert!(
            matches!(got, Err(SpeedError::NoMeshLine { .. })),
            "{seed}: {got:?}"
        );
        let given = estimate_shaft_speed(&[&x], FS, TEETH, SpeedPrior::Given(30.0));
        assert!(
            matches!(given, Err(SpeedError::NoMeshLine { .. })),
            "{given:?}"
        );
    }
}

#[test]
fn one_tone_is_not_a_mesh_comb() {
    // A single strong line (say an electrical hum) inside the mesh band of the range.
    let x = comb(30.0, &[5.0], 0.5, 1.0, 3);
    let got = estimate_shaft_speed(&[&x], FS, TEETH, wide());
    assert!(
        matches!(got, Err(SpeedError::NoMeshLine { lines: 1, .. })),
        "{got:?}"
    );
}

#[test]
fn half_and_double_speed_are_rejected_inside_a_wide_range() {
    // [20, 42] Hz holds both 21 and 42 (double), and both 20 and 40 (half).
    let amplitudes = [1.0, 0.7, 0.5, 0.6, 0.4];
    for (speed, trap) in [(21.0, 42.0), (40.0, 20.0)] {
        let x = comb(speed, &amplitudes, 0.7, 1.0, 11);
        let e = estimate_shaft_speed(&[&x], FS, TEETH, wide()).unwrap();
        assert!(
            relative(e.shaft_speed_hz, speed) < 1e-4,
            "{speed} Hz (trap {trap}): {e:?}"
        );
    }
}

#[test]
fn a_record_above_the_range_is_flagged_as_read_at_a_fraction_of_its_speed() {
    // [20, 42] Hz: at 50 Hz only the comb at 25 Hz (its even harmonics) and at 75 Hz only the
    // one at 37.5 Hz fit; a given speed at half the truth is the same trap.
    let amplitudes = [1.0, 0.7, 0.5, 0.6, 0.4];
    for (speed, prior, comb_hz) in [
        (50.0, wide(), 25.0),
        (75.0, wide(), 37.5),
        (60.0, SpeedPrior::Given(30.5), 30.0),
    ] {
        // With noise, and without (the floor is then leakage, far below the lines).
        for noise in [0.5, 0.0] {
            let x = comb(speed, &amplitudes, noise, 1.0, 13);
            let e = estimate_shaft_speed(&[&x], FS, TEETH, prior).unwrap();
            assert!(relative(e.comb_hz, comb_hz) < 1e-3, "{speed} Hz: {e:?}");
            let multiple = e
                .sub_multiple
                .unwrap_or_else(|| panic!("{speed} Hz: {e:?}"));
            assert_eq!(f64::from(multiple) * comb_hz, speed);
            match e.multiple_refusal(prior) {
                Some(SpeedError::SubMultiple { likely_hz, .. }) => {
                    assert!(relative(likely_hz, speed) < 1e-3, "{speed} Hz: {likely_hz}")
                }
                other => panic!("{speed} Hz: {other:?}"),
            }
        }
    }
    // The same lines inside the range are the speed itself.
    for noise in [0.5, 0.0] {
        let x = comb(37.5, &amplitudes, noise, 1.0, 13);
        let e = estimate_shaft_speed(&[&x], FS, TEETH, wide()).unwrap();
        assert!(relative(e.shaft_speed_hz, 37.5) < 1e-4, "{e:?}");
        assert_eq!(
            (e.sub_multiple, e.half_speed, e.multiple_refusal(wide())),
            (None, false, None)
        );
    }
}

#[test]
fn a_record_below_the_range_is_flagged_as_read_at_twice_its_speed() {
    // [20, 42] Hz: a 16 Hz record's even mesh harmonics make a comb at 32 Hz, its odd ones
    // stand halfway between that comb's harmonics; a speed given at twice the truth likewise.
    let amplitudes = [1.0, 0.7, 0.5, 0.6, 0.4, 0.5, 0.3, 0.4];
    for (speed, prior) in [(16.0, wide()), (29.3, SpeedPrior::Given(58.6))] {
        for noise in [0.5, 0.0] {
            let x = comb(speed, &amplitudes, noise, 1.0, 17);
            let e = estimate_shaft_speed(&[&x], FS, TEETH, prior).unwrap();
            assert!(
                relative(e.shaft_speed_hz, 2.0 * speed) < 1e-4,
                "{speed} Hz: {e:?}"
            );
            assert!(e.half_speed, "{speed} Hz: {e:?}");
            match e.multiple_refusal(prior) {
                Some(SpeedError::HalfSpeed { likely_hz, .. }) => {
                    assert!(relative(likely_hz, speed) < 1e-4, "{speed} Hz: {likely_hz}")
                }
                other => panic!("{speed} Hz: {other:?}"),
            }
        }
    }
    // An even tooth count: the halves are whole shaft orders, where a crack puts lines, so
    // they say nothing.
    let x = comb(16.0, &amplitudes, 0.5, 1.0, 17);
    let e = estimate_shaft_speed(&[&x], FS, 38, SpeedPrior::Given(16.5)).unwrap();
    assert!(!e.half_speed, "{e:?}");
}

#[test]
fn a_record_whose_fundamental_is_buried_gives_the_speed_from_its_second_harmonic() {
    // The 2nd mesh harmonic carries nearly everything; the fundamental is below the noise, the
    // 3rd and 4th are weak. At 30 Hz neither 15 nor 60 Hz lies in the range.
    let x = comb(30.0, &[0.0, 2.0, 0.15, 0.1], 1.0, 1.0, 5);
    let e = estimate_shaft_speed(&[&x], FS, TEETH, wide()).unwrap();
    assert!(relative(e.shaft_speed_hz, 30.0) < 1e-4, "{e:?}");
    let given = estimate_shaft_speed(&[&x], FS, TEETH, SpeedPrior::Given(31.0)).unwrap();
    assert!(relative(given.shaft_speed_hz, 30.0) < 1e-4, "{given:?}");
}

#[test]
fn an_unknown_trained_range_is_no_prior_and_a_range_above_nyquist_is_refused() {
    assert_eq!(SpeedPrior::from_trained([0.0, 0.0]), None);
    let x = comb(30.0, &[1.0, 1.0], 0.1, 0.2, 1);
    let got = estimate_shaft_speed(&[&x], FS, TEETH, SpeedPrior::Given(600.0));
    assert!(matches!(got, Err(SpeedError::BadRange { .. })), "{got:?}");
    let short = estimate_shaft_speed(&[&x[..100]], FS, TEETH, wide());
    assert!(matches!(short, Err(SpeedError::TooShort { samples: 100 })));
}

/// Once-per-revolution pulses at `speed_hz`: `high` for `duty` of each revolution, else `low`,
/// starting at phase `phase` (fraction of a revolution), with noise of `noise_sd`.
fn pulses(speed_hz: f64, duty: f64, low: f64, high: f64, noise_sd: f64, phase: f64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    (0..FS as usize)
        .map(|i| {
            let revolution = (i as f64 / FS * speed_hz + phase).fract();
            let e: f64 = StandardNormal.sample(&mut rng);
            (if revolution < duty { high } else { low }) + noise_sd * e
        })
        .collect()
}

#[test]
fn tachometer_pulses_and_square_waves_give_the_mean_speed() {
    for (speed, duty, low, high, noise) in [
        (30.0, 0.05, 0.0, 5.0, 0.0),
        (27.31, 0.5, -1.0, 1.0, 0.05),
        (41.7, 0.1, 12.0, 2.0, 0.2),
    ] {
        let x = pulses(speed, duty, low, high, noise, 0.3);
        let tach = tachometer_speed(&x, FS).unwrap();
        assert!(
            relative(tach.shaft_speed_hz, speed) < 1e-4,
            "{speed}: {tach:?}"
        );
        assert!(tach.edges >= (speed as usize) - 1, "{tach:?}");
    }
}

#[test]
fn a_tachometer_without_two_edges_is_refused() {
    assert_eq!(
        tachometer_speed(&[3.0; 1000], FS),
        Err(SpeedError::NoPulses { edges: 0 })
    );
    // One step up: one edge, no whole revolution.
    let step: Vec<f64> = (0..1000).map(|i| if i < 500 { 0.0 } else { 1.0 }).collect();
    assert_eq!(
        tachometer_speed(&step, FS),
        Err(SpeedError::NoPulses { edges: 1 })
    );
}

#[test]
fn shaft_harmonics_of_a_cracked_pinion_do_not_make_a_comb_of_their_own() {
    // A cracked tooth puts a line at every shaft harmonic k f; a comb at m f / 19 (every m-th
    // shaft harmonic, 13 <= m <= 26 in the range) explains as many lines as the mesh comb, only
    // weaker ones. It must not win.
    let speed = 30.0;
    let mut x = comb(speed, &[1.0, 0.8, 0.6, 0.5, 0.4], 0.05, 1.0, 21);
    for (i, v) in x.iter_mut().enumerate() {
        let t = i as f64 / FS;
        *v += (1..250)
            .map(|k| 0.03 * (TAU * k as f64 * speed * t + 0.3 * k as f64).sin())
            .sum::<f64>();
    }
    let e = estimate_shaft_speed(&[&x], FS, TEETH, wide()).unwrap();
    assert!(relative(e.shaft_speed_hz, speed) < 1e-4, "{e:?}");
    // Its shaft harmonics sit at whole orders: neither the gaps nor the halves are mistaken.
    assert!(!e.half_speed && e.sub_multiple.is_none(), "{e:?}");
}
