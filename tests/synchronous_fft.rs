//! The synchronous fit by chirp-z FFTs (src/features/synchronous.rs) against the per-harmonic
//! rotating-phasor fit it replaced, kept here as the reference: the averaged record, the noise
//! estimates and the default model's features and verdicts must not move.

/// The fit as it was before the chirp-z transform (two passes of K rotating phasors).
mod reference {
    use std::f64::consts::{PI, TAU};

    use gearbox_diag::features::synchronous::{
        self, SynchronousFit, MAX_HARMONIC_FRACTION, MIN_REVOLUTIONS,
    };
    use rustfft::num_complex::Complex;

    const REANCHOR_SAMPLES: usize = 512;

    pub fn synchronous_part_in_place(x: &mut [f64], period_samples: f64) -> Option<SynchronousFit> {
        synchronous_part_to_mesh(x, period_samples, 1)
    }

    /// The fit ending at the highest multiple of `teeth` below the cut (when there is one), as
    /// the extractor's average does.
    pub fn synchronous_part_to_mesh(
        x: &mut [f64],
        period_samples: f64,
        teeth: u32,
    ) -> Option<SynchronousFit> {
        let n = x.len();
        if !(period_samples.is_finite() && period_samples > 4.0)
            || (n as f64) < MIN_REVOLUTIONS * period_samples
        {
            return None;
        }
        let w = TAU / period_samples;
        // The harmonic count is the library's rule (tests/features.rs checks it); what this
        // reference stands for is the fit by rotating phasors.
        let harmonics = synchronous::fitted_harmonics(period_samples, teeth);
        let b = harmonic_projections(x, w, harmonics);
        let dirichlet = dirichlet_sums(n, w, 2 * harmonics);
        let c = solve_toeplitz_cg(&dirichlet, &b, harmonics);
        let energy: f64 = {
            let mean = x.iter().sum::<f64>() / n as f64;
            x.iter().map(|v| (v - mean) * (v - mean)).sum()
        };
        let mut residual = 0.0;
        synthesise(&c, w, harmonics, n, |t, v| {
            let r = x[t] - v;
            residual += r * r;
            x[t] = v;
        });
        let kept = (2 * harmonics + 1) as f64;
        Some(SynchronousFit {
            revolutions: n as f64 / period_samples,
            harmonics,
            noise_power: residual / (n as f64 - kept).max(1.0) * kept / n as f64,
            asynchronous_fraction: if energy > 0.0 { residual / energy } else { 0.0 },
            strongest_line: None,
        })
    }

    /// The speed refinement as it was (a fresh FFT plan per call).
    pub fn refine_shaft_speed(
        x: &[f64],
        sample_rate_hz: f64,
        shaft_speed_hz: f64,
        teeth: u32,
    ) -> f64 {
        let n = x.len();
        let mesh = f64::from(teeth) * shaft_speed_hz;
        if n < 64 || !(mesh > 0.0 && mesh < MAX_HARMONIC_FRACTION * sample_rate_hz) {
            return shaft_speed_hz;
        }
        let size = (4 * n).next_power_of_two();
        let mean = x.iter().sum::<f64>() / n as f64;
        let mut buf: Vec<Complex<f64>> = x
            .iter()
            .enumerate()
            .map(|(t, v)| {
                let hann = 0.5 - 0.5 * (TAU * t as f64 / (n - 1) as f64).cos();
                Complex::new((v - mean) * hann, 0.0)
            })
            .collect();
        buf.resize(size, Complex::new(0.0, 0.0));
        rustfft::FftPlanner::new()
            .plan_fft_forward(size)
            .process(&mut buf);
        let bin_hz = sample_rate_hz / size as f64;
        let power: Vec<f64> = buf[..size / 2].iter().map(|c| c.norm_sqr()).collect();
        let mut band = Vec::new();
        // The strongest bin within `half_hz` of `f`: (frequency by a parabola through the log
        // power, its power over the band's median); None on the band's edge (a skirt, not a line).
        let mut line = |f: f64, half_hz: f64| -> Option<(f64, f64)> {
            let lo = ((f - half_hz) / bin_hz).floor().max(1.0) as usize;
            let hi = (((f + half_hz) / bin_hz).ceil() as usize).min(power.len() - 2);
            if hi <= lo + 2 {
                return None;
            }
            let k = (lo..=hi).max_by(|&a, &b| power[a].total_cmp(&power[b]))?;
            if k == lo || k == hi || power[k] <= 0.0 {
                return None;
            }
            band.clear();
            band.extend_from_slice(&power[lo..=hi]);
            let mid = band.len() / 2;
            let median = *band.select_nth_unstable_by(mid, f64::total_cmp).1;
            let (a, b, c) = (power[k - 1].ln(), power[k].ln(), power[k + 1].ln());
            let curvature = a - 2.0 * b + c;
            let offset = if curvature < 0.0 {
                (0.5 * (a - c) / curvature).clamp(-0.5, 0.5)
            } else {
                0.0
            };
            Some((
                (k as f64 + offset) * bin_hz,
                power[k] / median.max(f64::MIN_POSITIVE),
            ))
        };
        let harmonics =
            ((MAX_HARMONIC_FRACTION * sample_rate_hz / mesh).floor() as usize).clamp(1, 10);
        let best = (1..=harmonics)
            .filter_map(|h| {
                let h = h as f64;
                let (f, prominence) = line(
                    h * mesh,
                    2.0 * synchronous::MAX_SPEED_CORRECTION * h * mesh + bin_hz,
                )?;
                Some((f / h, prominence))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            // A given speed that agrees with the lines to within the line estimate's own scatter
            // (a few 1e-6 at 5 dB SNR over 1 s) is kept: it is the better of the two.
            Some((mesh_found, prominence))
                if prominence >= 20.0
                    && (mesh_found / mesh - 1.0).abs() <= synchronous::MAX_SPEED_CORRECTION
                    && (mesh_found / mesh - 1.0).abs() > synchronous::SPEED_AGREEMENT =>
            {
                mesh_found / f64::from(teeth)
            }
            _ => shaft_speed_hz,
        }
    }

    /// A complex number as (re, im).
    type Cx = (f64, f64);

    fn conj(a: Cx) -> Cx {
        (a.0, -a.1)
    }

    /// Phasor `exp(i k w t)` for k = 1..=K at sample t, and the per-sample rotations, advanced in
    /// independent lanes (the inner loops vectorise) and re-anchored every [`REANCHOR_SAMPLES`].
    struct Phasors {
        w: f64,
        re: Vec<f64>,
        im: Vec<f64>,
        rot_re: Vec<f64>,
        rot_im: Vec<f64>,
    }

    impl Phasors {
        fn new(w: f64, harmonics: usize) -> Self {
            let (rot_im, rot_re) = (1..=harmonics).map(|k| (k as f64 * w).sin_cos()).unzip();
            Self {
                w,
                re: vec![1.0; harmonics],
                im: vec![0.0; harmonics],
                rot_re,
                rot_im,
            }
        }

        /// Sets the phasors to their exact values at sample t.
        fn anchor(&mut self, t: usize) {
            for (k, (re, im)) in self.re.iter_mut().zip(self.im.iter_mut()).enumerate() {
                // Reduce the phase before sin_cos so large t keeps full precision.
                let phase = ((k + 1) as f64 * self.w * t as f64) % TAU;
                (*im, *re) = phase.sin_cos();
            }
        }

        fn advance(&mut self) {
            for k in 0..self.re.len() {
                let (re, im) = (self.re[k], self.im[k]);
                self.re[k] = re * self.rot_re[k] - im * self.rot_im[k];
                self.im[k] = re * self.rot_im[k] + im * self.rot_re[k];
            }
        }
    }

    /// `b_k = sum_t x[t] exp(-i k w t)` for k = -K..=K, stored at index k + K.
    fn harmonic_projections(x: &[f64], w: f64, harmonics: usize) -> Vec<Cx> {
        let mut ph = Phasors::new(w, harmonics);
        let (mut acc_re, mut acc_im) = (vec![0.0; harmonics], vec![0.0; harmonics]);
        let mut sum = 0.0;
        for (t, &v) in x.iter().enumerate() {
            if t % REANCHOR_SAMPLES == 0 {
                ph.anchor(t);
            }
            sum += v;
            for k in 0..harmonics {
                acc_re[k] += v * ph.re[k];
                acc_im[k] -= v * ph.im[k];
            }
            ph.advance();
        }
        let mut b = vec![(0.0, 0.0); 2 * harmonics + 1];
        b[harmonics] = (sum, 0.0);
        for k in 0..harmonics {
            let bk = (acc_re[k], acc_im[k]);
            b[harmonics + k + 1] = bk;
            b[harmonics - k - 1] = conj(bk);
        }
        b
    }

    /// `D(m) = sum_{t < n} exp(i m w t)` for m = 0..=max_m, in closed form.
    fn dirichlet_sums(n: usize, w: f64, max_m: usize) -> Vec<Cx> {
        let nf = n as f64;
        (0..=max_m)
            .map(|m| {
                let a = m as f64 * w;
                let half = (0.5 * a).sin();
                if half.abs() < 1e-12 {
                    return (nf, 0.0);
                }
                let amp = ((0.5 * nf * a) % (2.0 * PI)).sin() / half;
                let phase = (0.5 * (nf - 1.0) * a) % TAU;
                (amp * phase.cos(), amp * phase.sin())
            })
            .collect()
    }

    /// Products with the Hermitian Toeplitz matrix `G[j][l] = t(l - j)` in O(m log m): `G` sits in
    /// a circulant of size L >= 2 m - 1, whose product is two FFTs of length L (m = 601 for a 30 Hz
    /// shaft at 20 kHz: 2 x 2048-point FFTs instead of 361,201 complex multiply-adds).
    struct ToeplitzProduct {
        m: usize,
        spectrum: Vec<Complex<f64>>,
        forward: std::sync::Arc<dyn rustfft::Fft<f64>>,
        inverse: std::sync::Arc<dyn rustfft::Fft<f64>>,
        buf: Vec<Complex<f64>>,
    }

    impl ToeplitzProduct {
        fn new(m: usize, t: impl Fn(isize) -> Cx) -> Self {
            let l = (2 * m).next_power_of_two();
            let mut planner = rustfft::FftPlanner::new();
            let (forward, inverse) = (planner.plan_fft_forward(l), planner.plan_fft_inverse(l));
            // y_j = sum_l t(l - j) x_l = sum_l u(j - l) x_l with u(k) = t(-k): a convolution.
            let mut spectrum = vec![Complex::new(0.0, 0.0); l];
            for k in 0..m {
                let u = t(-(k as isize));
                spectrum[k] = Complex::new(u.0, u.1);
                if k > 0 {
                    let u = t(k as isize);
                    spectrum[l - k] = Complex::new(u.0, u.1);
                }
            }
            forward.process(&mut spectrum);
            let scale = 1.0 / l as f64;
            spectrum.iter_mut().for_each(|c| *c *= scale);
            Self {
                m,
                spectrum,
                forward,
                inverse,
                buf: vec![Complex::new(0.0, 0.0); l],
            }
        }

        fn apply(&mut self, v: &[Cx], out: &mut [Cx]) {
            self.buf
                .iter_mut()
                .for_each(|c| *c = Complex::new(0.0, 0.0));
            for (b, x) in self.buf.iter_mut().zip(v) {
                *b = Complex::new(x.0, x.1);
            }
            self.forward.process(&mut self.buf);
            for (b, s) in self.buf.iter_mut().zip(&self.spectrum) {
                *b *= *s;
            }
            self.inverse.process(&mut self.buf);
            for (o, b) in out.iter_mut().zip(&self.buf[..self.m]) {
                *o = (b.re, b.im);
            }
        }
    }

    /// Solves `G c = b`, `G[j][l] = D(l - j)` (D(-m) = conj D(m)), by conjugate gradients.
    fn solve_toeplitz_cg(dirichlet: &[Cx], b: &[Cx], harmonics: usize) -> Vec<Cx> {
        let m = 2 * harmonics + 1;
        let d = |k: isize| -> Cx {
            if k >= 0 {
                dirichlet[k as usize]
            } else {
                conj(dirichlet[(-k) as usize])
            }
        };
        let mut toeplitz = ToeplitzProduct::new(m, d);
        let mut matvec = |v: &[Cx], out: &mut [Cx]| toeplitz.apply(v, out);
        let dot = |a: &[Cx], b: &[Cx]| -> f64 {
            a.iter().zip(b).map(|(x, y)| x.0 * y.0 + x.1 * y.1).sum()
        };
        let diag = dirichlet[0].0;
        let mut c: Vec<Cx> = b.iter().map(|v| (v.0 / diag, v.1 / diag)).collect();
        let mut gc = vec![(0.0, 0.0); m];
        matvec(&c, &mut gc);
        let mut r: Vec<Cx> = b
            .iter()
            .zip(&gc)
            .map(|(x, y)| (x.0 - y.0, x.1 - y.1))
            .collect();
        let mut p = r.clone();
        let mut rr = dot(&r, &r);
        let tol = 1e-24 * dot(b, b).max(f64::MIN_POSITIVE);
        let mut gp = vec![(0.0, 0.0); m];
        for _ in 0..4 * m.min(100) {
            if rr <= tol {
                break;
            }
            matvec(&p, &mut gp);
            let pgp = dot(&p, &gp);
            if pgp <= 0.0 {
                break;
            }
            let alpha = rr / pgp;
            for i in 0..m {
                c[i].0 += alpha * p[i].0;
                c[i].1 += alpha * p[i].1;
                r[i].0 -= alpha * gp[i].0;
                r[i].1 -= alpha * gp[i].1;
            }
            let rr_new = dot(&r, &r);
            let beta = rr_new / rr;
            rr = rr_new;
            for i in 0..m {
                p[i] = (r[i].0 + beta * p[i].0, r[i].1 + beta * p[i].1);
            }
        }
        c
    }

    /// Calls `sink(t, value)` with the fitted series at every sample t < n of the record.
    fn synthesise(c: &[Cx], w: f64, harmonics: usize, n: usize, mut sink: impl FnMut(usize, f64)) {
        let c0 = c[harmonics].0;
        // x[t] = c0 + 2 Re sum_k c_k exp(i k w t) for a real signal (c_{-k} = conj c_k).
        let (ck_re, ck_im): (Vec<f64>, Vec<f64>) = c[harmonics + 1..]
            .iter()
            .map(|v| (2.0 * v.0, 2.0 * v.1))
            .unzip();
        let mut ph = Phasors::new(w, harmonics);
        for t in 0..n {
            if t % REANCHOR_SAMPLES == 0 {
                ph.anchor(t);
            }
            let mut v = c0;
            for k in 0..harmonics {
                v += ck_re[k] * ph.re[k] - ck_im[k] * ph.im[k];
            }
            sink(t, v);
            ph.advance();
        }
    }
}

use std::f64::consts::TAU;
use std::sync::atomic::AtomicBool;

use gearbox_diag::features::synchronous::{
    refine_shaft_speed, synchronous_part_in_place, SynchronousFit,
};
use gearbox_diag::features::{ChannelNoise, ExtractScratch, SampleRate, Window};
use gearbox_diag::learn::diagnosis::contract::PreparedRecord;
use gearbox_diag::learn::scenario::{plan_runs, record_request, simulate_runs};
use gearbox_diag::learn::{default_model, DiagnoseRequest, DiagnosisModel, TrainingConfig};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// Largest difference between two series over the larger of their largest magnitudes.
fn relative_gap(a: &[f64], b: &[f64]) -> f64 {
    let scale = a.iter().chain(b).fold(0.0f64, |m, v| m.max(v.abs()));
    let gap = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    gap / scale.max(f64::MIN_POSITIVE)
}

fn power(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(f64::MIN_POSITIVE)
}

/// Mesh harmonics of a 19-tooth pinion, a once-per-revolution pulse, and white noise.
fn signal(n: usize, period: f64, noise: f64, seed: u64) -> Vec<f64> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|t| {
            let phase = TAU * t as f64 / period;
            let local = (phase / TAU).fract() - 0.3;
            0.2 + (19.0 * phase).sin()
                + 0.4 * (38.0 * phase + 0.7).cos()
                + 0.3 * (-(local * local) * 900.0).exp()
                + noise * rng.sample::<f64, _>(StandardNormal)
        })
        .collect()
}

/// The fits agree to `tolerance` relative; the two noise figures, which are rounding noise for
/// a clean record, down to a floor of 1e-12 of the record's power (resp. energy).
fn assert_fits_agree(
    new: SynchronousFit,
    old: SynchronousFit,
    power: f64,
    tolerance: f64,
    case: &str,
) {
    assert_eq!(new.harmonics, old.harmonics, "{case}");
    assert_eq!(new.revolutions, old.revolutions, "{case}");
    for (what, a, b, floor) in [
        (
            "noise_power",
            new.noise_power,
            old.noise_power,
            1e-12 * power,
        ),
        (
            "asynchronous_fraction",
            new.asynchronous_fraction,
            old.asynchronous_fraction,
            1e-12,
        ),
    ] {
        assert!(
            (a - b).abs() / a.abs().max(b.abs()).max(floor) < tolerance,
            "{case}: {what} {a:e} vs {b:e}"
        );
    }
}

#[test]
fn the_chirp_z_fit_equals_the_phasor_fit() {
    // 1 s and 0.25 s records at 20 kHz and 25-35 Hz (fractional periods), clean and noisy; a
    // short record of 2 revolutions; a record of whole revolutions.
    let cases = [
        (20_000, 20_000.0 / 30.0, 0.3),
        (20_000, 20_000.0 / 29.871_3, 1.0),
        (20_000, 20_000.0 / 34.2, 0.0),
        (5_000, 20_000.0 / 25.3, 0.5),
        (1_400, 666.67, 0.2),
        (6_000, 200.0, 0.1),
        (6_000, 157.3, 0.0),
    ];
    for (i, &(n, period, noise)) in cases.iter().enumerate() {
        let x = signal(n, period, noise, i as u64);
        let (mut new, mut old) = (x.clone(), x.clone());
        let fit_new = synchronous_part_in_place(&mut new, period).expect("long enough");
        let fit_old = reference::synchronous_part_in_place(&mut old, period).expect("same");
        let case = format!("n {n}, period {period}, noise {noise}");
        let gap = relative_gap(&new, &old);
        assert!(gap < 1e-10, "{case}: averaged records differ by {gap:e}");
        assert_fits_agree(fit_new, fit_old, power(&x), 1e-9, &case);
    }
}

#[test]
fn records_the_fit_refuses_are_refused_alike() {
    let x = signal(180, 157.3, 0.0, 1);
    for period in [157.3, f64::NAN, 3.0] {
        let (mut new, mut old) = (x.clone(), x.clone());
        assert_eq!(
            synchronous_part_in_place(&mut new, period),
            reference::synchronous_part_in_place(&mut old, period)
        );
        assert_eq!(new, x);
    }
}

/// A single 0.05 s window (1.5 revolutions at 30 Hz): the badly conditioned case, where the
/// conjugate gradients stop on their iteration cap; the averaged window still agrees closely.
#[test]
fn a_single_window_is_averaged_as_before() {
    for (seed, shaft) in [(1, 30.0), (2, 25.0), (3, 34.7)] {
        let period = 20_000.0 / shaft;
        let x = signal(1000, period, 0.3, seed);
        let (mut new, mut old) = (x.clone(), x.clone());
        let fit_new = synchronous_part_in_place(&mut new, period).unwrap();
        let fit_old = reference::synchronous_part_in_place(&mut old, period).unwrap();
        let gap = relative_gap(&new, &old);
        assert!(gap < 1e-8, "{shaft} Hz: averaged windows differ by {gap:e}");
        let case = format!("window at {shaft} Hz");
        assert_fits_agree(fit_new, fit_old, power(&x), 1e-7, &case);
    }
}

/// Features and per-window probabilities of the default model with the record averaged by the
/// reference fit (the rest of the pipeline as `diagnose` runs it).
fn reference_windows(
    model: &DiagnosisModel,
    request: &DiagnoseRequest,
) -> Vec<(Vec<f64>, Vec<f64>)> {
    windows_with(model, request, |record, rate| {
        let fs = rate.hz().unwrap();
        let shaft = record.shaft_speed_hz.unwrap();
        let teeth = model.payload().feature_config.pinion_teeth;
        record
            .channels
            .iter_mut()
            .map(|x| {
                let speed = reference::refine_shaft_speed(x, fs, shaft, teeth);
                let original = x.clone();
                let mut fit = reference::synchronous_part_to_mesh(x, fs / speed, teeth).unwrap();
                // The model's own noise estimate, read over the reference fit's residual.
                let estimate = model.payload().feature_config.noise_estimate;
                if let Some(read) = estimate.reader(false) {
                    read(&mut fit, &original, x);
                }
                let k = fit.harmonics as f64;
                let outside_mesh =
                    1.0 - (2.0 * (k / f64::from(teeth)).floor() + 1.0) / (2.0 * k + 1.0);
                ChannelNoise {
                    shaft_speed_hz: speed,
                    revolutions: fit.revolutions,
                    asynchronous_fraction: fit.asynchronous_fraction,
                    residual_noise_power: fit.noise_power * outside_mesh,
                    strongest_line: fit.strongest_line,
                }
            })
            .collect()
    })
}

fn windows_with(
    model: &DiagnosisModel,
    request: &DiagnoseRequest,
    average: impl Fn(&mut PreparedRecord, SampleRate) -> Vec<ChannelNoise>,
) -> Vec<(Vec<f64>, Vec<f64>)> {
    let contract = model.input_contract();
    let teeth = model.payload().feature_config.pinion_teeth;
    let mut record = contract.prepare(request, teeth).unwrap();
    let rate = SampleRate::from_option(contract.sample_rate_hz).unwrap();
    let noise = average(&mut record, rate);
    let names: Vec<String> = contract.channels.iter().map(|c| c.name.clone()).collect();
    let n = contract.window_samples;
    let (mut scratch, mut all) = (ExtractScratch::default(), Vec::new());
    (0..record.windows)
        .map(|w| {
            let slices: Vec<(&str, &[f64])> = names
                .iter()
                .zip(&record.channels)
                .map(|(name, s)| (name.as_str(), &s[w * n..(w + 1) * n]))
                .collect();
            let window = Window::new(&slices, rate, 1).unwrap();
            let f = model.selected_features_in_record(
                &window,
                record.shaft_speed_hz,
                &noise,
                &mut scratch,
                &mut all,
            );
            let p = model.predict_features(&f).probabilities;
            (f, p)
        })
        .collect()
}

/// The shipped default model on seeded simulated records (healthy and cracked, clean and noisy,
/// 25-35 Hz): the features move by less than 1e-9 relative and the verdicts and probabilities
/// by less than 1e-9, so the model needs no retraining.
#[test]
fn the_default_model_answers_as_with_the_phasor_fit() {
    let model = default_model();
    let mut config =
        TrainingConfig::from_toml(include_str!("../models/default.toml")).expect("default recipe");
    config.runs_per_class = 4;
    config.svm.folds = 2;
    config.selection.folds = 2;
    config.record_s = 0.5;
    config.variation.record_s_cycle.clear();
    config.transient_s = 0.1;
    let config = config.check().unwrap();
    let runs: Vec<_> = plan_runs(&config).into_iter().step_by(4).collect();
    let records = simulate_runs(&config, &runs, &|_| {}, &AtomicBool::new(false)).unwrap();
    for (run, record) in runs.iter().zip(&records) {
        let request = record_request(&config, run, record, model.input_contract());
        let old = reference_windows(&model, &request);
        let new = windows_with(&model, &request, |record, rate| {
            model.prepare_record(record, rate)
        });
        let response = model.diagnose(&request).unwrap();
        assert_eq!(old.len(), new.len());
        assert_eq!(response.windows.len(), new.len());
        for (w, ((f_old, p_old), (f_new, p_new))) in old.iter().zip(&new).enumerate() {
            let case = format!("run {} ({:?} dB), window {w}", run.id, run.snr_db);
            for (a, b) in f_old.iter().zip(f_new) {
                // Standardised features: relative to their unit scale where they cross zero.
                let gap = (a - b).abs() / a.abs().max(b.abs()).max(1.0);
                assert!(gap < 1e-9, "{case}: feature {a} vs {b}");
            }
            for (a, b) in p_old.iter().zip(p_new) {
                assert!((a - b).abs() < 1e-9, "{case}: probability {a} vs {b}");
            }
            // And the served path is the one compared here.
            for (name, p) in model.class_names().iter().zip(p_new) {
                assert_eq!(response.windows[w].probabilities[name], *p, "{case}");
            }
        }
    }
}

#[test]
fn the_speed_refinement_is_unchanged() {
    for (seed, shaft, given) in [
        (1, 30.0, 30.0),
        (2, 29.87, 30.0),
        (3, 25.2, 25.0),
        (4, 34.9, 35.1),
    ] {
        let x = signal(20_000, 20_000.0 / shaft, 0.5, seed);
        for len in [20_000, 1000, 4_000] {
            let new = refine_shaft_speed(&x[..len], 20_000.0, given, 19);
            let old = reference::refine_shaft_speed(&x[..len], 20_000.0, given, 19);
            assert!(
                relative(new, old) < 1e-12,
                "{shaft} Hz, {len} samples: {new} vs {old}"
            );
        }
    }
}
