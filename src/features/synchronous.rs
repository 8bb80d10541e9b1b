//! Time-synchronous averaging of a whole record over the pinion's revolutions, before windowing.
//!
//! In the data flow record -> windows -> features this is an optional step in front of the
//! windowing. A root crack on one pinion tooth repeats once per pinion revolution, and so does
//! the whole healthy mesh signal (the mesh frequency is 19 times the pinion speed); white sensor
//! noise does not repeat at all. The revolution-periodic part of a record therefore keeps the
//! crack and keeps only a small share of the noise: with `K` shaft harmonics and `n` samples the
//! noise that survives is `(2 K + 1) / n` of it, about the reciprocal of the number of
//! revolutions (1 s at 30 Hz: 30 revolutions, 14.6 dB less noise). This is the classical
//! time-synchronous average (McFadden 1987; the TSA that FM4 and NA4 were defined on), done as an
//! exact least-squares fit of the shaft harmonics, so the record need not hold a whole number of
//! revolutions and no angular resampling or interpolation is needed.
//!
//! The fit: `x[t] ~ sum over k in -K..=K of c_k exp(i k w t)` with `w = 2 pi / P`, `P` samples
//! per revolution, harmonics up to 0.45 of the sample rate (above it the anti-alias filter of
//! any DAQ has removed the content; the extractor ends them at the last mesh order below it,
//! [`synchronous_part_to_mesh_in_place`]). Its normal equations `G c = b` have a Hermitian Toeplitz
//! Gram matrix `G[j][l] = D(l - j)`, `D` the Dirichlet sum, which is diagonally dominant once the
//! record holds a few revolutions; conjugate gradients solve it in a few dozen iterations.
//! Cost per channel of a 1 s record at 20 kHz and 30 Hz (K = 300): two passes of K rotations
//! over the record and about 20 Toeplitz products of size 601: a few milliseconds.

use std::f64::consts::{PI, TAU};

use rustfft::num_complex::Complex;

use super::spectrum::{with_planner, PaddedSpectrum};

/// Fewest revolutions a record must hold to be averaged. Below about one revolution the fit has
/// nearly as many unknowns as samples and nothing is left to estimate the noise from; from 1.2
/// on, even a single 0.05 s window (1.25 revolutions at 25 Hz) gets a noise estimate, though the
/// averaging itself then removes little noise (it removes 1 - (2 K + 1) / n of it).
pub const MIN_REVOLUTIONS: f64 = 1.2;

/// Highest harmonic frequency fitted, as a fraction of the sample rate.
pub const MAX_HARMONIC_FRACTION: f64 = 0.45;

/// What the synchronous fit of one channel found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynchronousFit {
    /// Revolutions in the record (`n / P`).
    pub revolutions: f64,
    /// Shaft harmonics fitted (`K`).
    pub harmonics: usize,
    /// Energy left outside the synchronous part over the energy about the mean (0 for a
    /// perfectly periodic record; close to 1 - (2 K + 1) / n for white noise).
    pub asynchronous_fraction: f64,
    /// Estimated power per sample of the white noise that the synchronous part still holds:
    /// the asynchronous power per degree of freedom times the (2 K + 1) the fit keeps, over n.
    /// It assumes the asynchronous part is white noise (true of sensor noise; a plant's other
    /// shafts add to it, which makes the estimate conservative).
    pub noise_power: f64,
    /// The strongest narrow line of what the fit left, where a noise reader that caps lines
    /// found one ([`super::noise_floor::in_band_capped_noise`]); `None` from the fit itself.
    pub strongest_line: Option<ResidualLine>,
}

/// A narrow line in what the synchronous fit left: a steady tone that is no shaft harmonic
/// (mains hum, another machine), which the average removes but which leaks into it when strong.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualLine {
    /// Its frequency as a fraction of the sample rate, to the noise reader's spectral bin
    /// (about 20 Hz at 20 kHz on a 1 s record).
    pub frequency_fraction: f64,
    /// Its power above the floor beneath it, over the channel's power about its mean.
    pub share: f64,
    /// Whether it was taken out of the record before the average ([`super::tones`]).
    pub removed: bool,
}

/// Replaces `x` by its revolution-synchronous part (see the module docs).
///
/// `period_samples` is the pinion revolution in samples (`fs / f_shaft`). Returns `None` and
/// leaves `x` unchanged when the record holds fewer than [`MIN_REVOLUTIONS`] revolutions or the
/// period is not usable.
pub fn synchronous_part_in_place(x: &mut [f64], period_samples: f64) -> Option<SynchronousFit> {
    synchronous_part_to_mesh_in_place(x, period_samples, 1)
}

/// [`synchronous_part_in_place`] with the fit ending at the highest harmonic of `teeth` (the
/// mesh order) below [`MAX_HARMONIC_FRACTION`] of the rate, not at the shaft order nearest it.
///
/// A mesh line just above a cut that falls between mesh orders is not fitted, and over a record
/// of finite length it leaks into the shaft orders just below the cut. Those are not mesh orders,
/// so the mesh-synchronous residual (`features::indicators`) reads them as a modulation once per
/// revolution, as it reads a crack: clean healthy windows sent alone at 31.9 Hz (the 15th mesh
/// line 3 orders above the cut) and a clean 1 s record at 25.01 Hz (the 19th, 2 above) were
/// called cracked so (docs/evaluation.md, section 8). Ending at a mesh order puts the nearest
/// line not fitted `teeth` orders above the fit (`tests/features.rs` measures the leak on a
/// window). `teeth` 1 is the plain fit; a mesh line above the cut leaves the plain fit too.
pub fn synchronous_part_to_mesh_in_place(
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
    let harmonics = fitted_harmonics(period_samples, teeth);
    let mut plan = FitPlan::take(period_samples, n, harmonics);
    let b = plan.chirp.harmonic_projections(x);
    // The Gram matrix's diagonal is D(0) = n.
    let c = solve_toeplitz_cg(&mut plan.gram, n as f64, &b);
    // Sums in four lanes: one serial chain of 20,000 adds is 25 us, and a 1 s record took
    // three per channel.
    let mean = super::sum(x) / n as f64;
    let mut lanes = [0.0; 4];
    for (t, v) in x.iter().enumerate() {
        lanes[t % 4] += (v - mean) * (v - mean);
    }
    let energy: f64 = lanes.iter().sum();
    let mut lanes = [0.0; 4];
    plan.chirp.synthesise(&c, |t, v| {
        let r = x[t] - v;
        lanes[t % 4] += r * r;
        x[t] = v;
    });
    let residual: f64 = lanes.iter().sum();
    plan.keep();
    let kept = (2 * harmonics + 1) as f64;
    Some(SynchronousFit {
        revolutions: n as f64 / period_samples,
        harmonics,
        noise_power: residual / (n as f64 - kept).max(1.0) * kept / n as f64,
        asynchronous_fraction: if energy > 0.0 { residual / energy } else { 0.0 },
        strongest_line: None,
    })
}

/// Shaft harmonics the synchronous fit keeps: every one below [`MAX_HARMONIC_FRACTION`] of the
/// rate, down to the last multiple of `teeth` among them when there is one (see
/// [`synchronous_part_to_mesh_in_place`]).
pub fn fitted_harmonics(period_samples: f64, teeth: u32) -> usize {
    let below_cut = ((MAX_HARMONIC_FRACTION * period_samples).floor() as usize).max(1);
    let teeth = (teeth as usize).max(1);
    match below_cut / teeth * teeth {
        0 => below_cut,
        mesh => mesh,
    }
}

/// What the fit of a record of `n` samples at one period needs before it reads the record: the
/// chirp-z transform's chirp and kernel spectrum and the spectrum of the circulant that holds
/// the Gram matrix (from its Dirichlet sums). The channels of a record are mostly averaged at the same refined
/// speed, so each thread keeps its last plan: the second channel then skips two transforms,
/// `n` chirp steps and 2 K + 1 Dirichlet sums, and no request allocates the transforms'
/// buffers afresh.
struct FitPlan {
    /// (period's bits, n, K) it was made for.
    key: (u64, usize, usize),
    chirp: ChirpZ,
    /// Products with the Gram matrix.
    gram: ToeplitzProduct,
}

thread_local! {
    static LAST_PLAN: std::cell::RefCell<Option<FitPlan>> = const { std::cell::RefCell::new(None) };
}

impl FitPlan {
    /// This thread's last plan if it was made for the same record length, period and
    /// harmonics, else a new one.
    fn take(period_samples: f64, n: usize, harmonics: usize) -> Self {
        let key = (period_samples.to_bits(), n, harmonics);
        let last = LAST_PLAN.with(|cell| cell.borrow_mut().take());
        match last {
            Some(plan) if plan.key == key => plan,
            _ => {
                let dirichlet = dirichlet_sums(n, TAU / period_samples, 2 * harmonics);
                Self {
                    key,
                    chirp: ChirpZ::new(period_samples, n, harmonics),
                    gram: ToeplitzProduct::gram(&dirichlet, harmonics),
                }
            }
        }
    }

    /// Keeps this plan as the thread's last.
    fn keep(self) {
        LAST_PLAN.with(|cell| *cell.borrow_mut() = Some(self));
    }
}

/// Largest relative correction [`refine_shaft_speed`] makes to a given speed (a plant's speed
/// reading is rarely further off; beyond it another spectral line could be taken for the mesh).
pub const MAX_SPEED_CORRECTION: f64 = 0.005;

/// Relative difference below which a given speed is taken to agree with the mesh lines.
pub const SPEED_AGREEMENT: f64 = 2e-5;

/// The pinion speed, refined from the record itself, near a given `shaft_speed_hz`.
///
/// The average needs the speed to about 1e-5 (a 1 s record at 30 Hz averages harmonics up to
/// the 300th over 30 revolutions), far finer than a tachometer reading or a nominal speed. The
/// mesh lines give it. In a Hann-windowed, 4x zero-padded spectrum, each of the first ten mesh
/// harmonics below 0.45 fs is searched for within twice [`MAX_SPEED_CORRECTION`] of its nominal
/// place, and the one that stands highest above its band's median power (an accelerometer's
/// strongest mesh line is rarely the fundamental, and noise can hide the fundamental) gives the
/// speed, by parabolic interpolation of the log power, divided by its harmonic number. The given
/// speed is kept when no line stands 20 times above its band, when the line found lies further
/// than [`MAX_SPEED_CORRECTION`] from the given speed, or when the record is too short.
pub fn refine_shaft_speed(x: &[f64], sample_rate_hz: f64, shaft_speed_hz: f64, teeth: u32) -> f64 {
    if x.len() < 64 {
        return shaft_speed_hz;
    }
    refine_shaft_speed_in(
        &PaddedSpectrum::of(x),
        sample_rate_hz,
        shaft_speed_hz,
        teeth,
    )
}

/// [`refine_shaft_speed`] from the channel's [`PaddedSpectrum`], when the speed search has
/// computed it already.
pub fn refine_shaft_speed_in(
    spectrum: &PaddedSpectrum,
    sample_rate_hz: f64,
    shaft_speed_hz: f64,
    teeth: u32,
) -> f64 {
    refine_in(
        spectrum,
        sample_rate_hz,
        shaft_speed_hz,
        teeth,
        SPEED_AGREEMENT,
    )
}

/// The mesh lines' own speed near `shaft_speed_hz`: [`refine_shaft_speed_in`] without keeping
/// a speed that agrees to [`SPEED_AGREEMENT`], for a speed with no authority of its own (the
/// speed search's comb, about 1e-4). Kept, such a speed is up to 2e-5 off, which a 1 s average
/// tolerates and a 4 s one does not (120 revolutions: healthy 4 s records read cracked).
pub fn line_speed_in(
    spectrum: &PaddedSpectrum,
    sample_rate_hz: f64,
    shaft_speed_hz: f64,
    teeth: u32,
) -> f64 {
    refine_in(spectrum, sample_rate_hz, shaft_speed_hz, teeth, 0.0)
}

/// The refinement, keeping `shaft_speed_hz` when the line found agrees with it to `agreement`.
fn refine_in(
    spectrum: &PaddedSpectrum,
    sample_rate_hz: f64,
    shaft_speed_hz: f64,
    teeth: u32,
    agreement: f64,
) -> f64 {
    let mesh = f64::from(teeth) * shaft_speed_hz;
    if spectrum.samples < 64 || !(mesh > 0.0 && mesh < MAX_HARMONIC_FRACTION * sample_rate_hz) {
        return shaft_speed_hz;
    }
    let power = &spectrum.power;
    let bin_hz = spectrum.bin_hz(sample_rate_hz);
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
    let harmonics = ((MAX_HARMONIC_FRACTION * sample_rate_hz / mesh).floor() as usize).clamp(1, 10);
    let best = (1..=harmonics)
        .filter_map(|h| {
            let h = h as f64;
            let (f, prominence) = line(h * mesh, 2.0 * MAX_SPEED_CORRECTION * h * mesh + bin_hz)?;
            Some((f / h, prominence))
        })
        .max_by(|a, b| a.1.total_cmp(&b.1));
    match best {
        // A given speed that agrees with the lines to within the line estimate's own scatter
        // (a few 1e-6 at 5 dB SNR over 1 s) is kept: it is the better of the two.
        Some((mesh_found, prominence))
            if prominence >= 20.0
                && (mesh_found / mesh - 1.0).abs() <= MAX_SPEED_CORRECTION
                && (mesh_found / mesh - 1.0).abs() > agreement =>
        {
            mesh_found / f64::from(teeth)
        }
        _ => shaft_speed_hz,
    }
}

/// Samples between exact restarts of the chirp's recurrence in [`ChirpZ::new`].
const CHIRP_RESTART: usize = 64;

/// A complex number as (re, im); the few operations here do not warrant a dependency.
type Cx = (f64, f64);

fn conj(a: Cx) -> Cx {
    (a.0, -a.1)
}

/// The harmonic sums of the fit by the chirp-z transform (Bluestein 1970): with
/// `k t = (k^2 + t^2 - (k - t)^2) / 2`, both `b_k = sum_t x[t] exp(-i k w t)` (k = 0..=K) and
/// `y[t] = sum_k c_k exp(i k w t)` (t < n) are a chirp times a convolution with the chirp
/// `exp(i w m^2 / 2)`, which three FFTs of a length L >= n + K compute exactly for any period,
/// whole or fractional (a 1 s record at 30 Hz: 5 FFTs of 20,480 points instead of 2 x 300
/// rotations of 20,000 samples). The chirp's phase `pi m^2 / P` is reduced modulo 2 pi on the
/// exact integer `m^2` before its sine and cosine, so it keeps full precision for any record.
struct ChirpZ {
    n: usize,
    harmonics: usize,
    /// `exp(i pi m^2 / P)` for m = 0..n.
    chirp: Vec<Complex<f64>>,
    /// Spectrum of the kernel `chirp(j)`, j in -(n - 1)..=K, over L (the 1 / L of the
    /// inverse FFT folded in).
    kernel: Vec<Complex<f64>>,
    forward: std::sync::Arc<dyn rustfft::Fft<f64>>,
    inverse: std::sync::Arc<dyn rustfft::Fft<f64>>,
    buf: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl ChirpZ {
    fn new(period_samples: f64, n: usize, harmonics: usize) -> Self {
        let len = fast_fft_len(n + harmonics);
        let (forward, inverse) =
            with_planner(|p| (p.plan_fft_forward(len), p.plan_fft_inverse(len)));
        let two_periods = 2.0 * period_samples;
        // exp(i pi q / P) for an integer q < 2^53, exact to rounding: q and its remainder after
        // whole multiples of 2 P (one fused multiply-add; a quotient off by one only shifts the
        // phase by 2 pi) keep full precision however long the record.
        let exact = |q: f64| {
            let remainder = (-(q / two_periods).floor()).mul_add(two_periods, q);
            let (s, c) = (PI * remainder / period_samples).sin_cos();
            Complex::new(c, s)
        };
        // chirp(m + 1) = chirp(m) exp(i pi (2 m + 1) / P), whose step advances by exp(2 pi i / P):
        // two products per sample instead of a sine and cosine, restarted exactly every
        // CHIRP_RESTART samples so rounding grows over no more than that many steps (< 1e-14).
        let advance = exact(2.0);
        let mut chirp = Vec::with_capacity(n);
        let (mut value, mut step) = (Complex::new(1.0, 0.0), Complex::new(1.0, 0.0));
        for m in 0..n {
            if m % CHIRP_RESTART == 0 {
                let mf = m as f64;
                value = exact(mf * mf);
                step = exact(2.0 * mf + 1.0);
            }
            chirp.push(value);
            value *= step;
            step *= advance;
        }
        let mut kernel = vec![Complex::new(0.0, 0.0); len];
        kernel[..=harmonics].copy_from_slice(&chirp[..=harmonics]);
        for m in 1..n {
            kernel[len - m] = chirp[m];
        }
        let scratch_len = forward
            .get_inplace_scratch_len()
            .max(inverse.get_inplace_scratch_len());
        let mut scratch = vec![Complex::new(0.0, 0.0); scratch_len];
        forward.process_with_scratch(&mut kernel, &mut scratch);
        let scale = 1.0 / len as f64;
        kernel.iter_mut().for_each(|c| *c *= scale);
        Self {
            n,
            harmonics,
            chirp,
            kernel,
            forward,
            inverse,
            buf: vec![Complex::new(0.0, 0.0); len],
            scratch,
        }
    }

    /// `b_k = sum_t x[t] exp(-i k w t)` for k = 0..=K (those for -k are their conjugates).
    fn harmonic_projections(&mut self, x: &[f64]) -> Vec<Cx> {
        let (n, harmonics) = (self.n, self.harmonics);
        // b_k = conj(chirp(k)) sum_t [x_t conj(chirp(t))] chirp(k - t).
        self.buf.fill(Complex::new(0.0, 0.0));
        for ((b, &v), c) in self.buf.iter_mut().zip(x).zip(&self.chirp) {
            *b = c.conj() * v;
        }
        self.forward
            .process_with_scratch(&mut self.buf, &mut self.scratch);
        for (b, k) in self.buf.iter_mut().zip(&self.kernel) {
            *b *= *k;
        }
        self.inverse
            .process_with_scratch(&mut self.buf, &mut self.scratch);
        let mut b = Vec::with_capacity(harmonics + 1);
        b.push((super::sum(&x[..n]), 0.0));
        b.extend((1..=harmonics).map(|k| {
            let v = self.chirp[k].conj() * self.buf[k];
            (v.re, v.im)
        }));
        b
    }

    /// Calls `sink(t, value)` with the fitted series `c0 + 2 Re sum_k c_k exp(i k w t)` (a real
    /// signal: c_{-k} = conj c_k), given `c` for k = 0..=K, at every sample t < n of the record.
    fn synthesise(&mut self, c: &[Cx], mut sink: impl FnMut(usize, f64)) {
        let n = self.n;
        // conj(y_t) = conj(chirp(t)) sum_k [conj(c_k) conj(chirp(k))] chirp(t - k), j = t - k in
        // -K..n: the projection kernel reversed, whose spectrum is the kernel's at -f.
        self.buf.fill(Complex::new(0.0, 0.0));
        for (k, (&(re, im), chirp)) in c.iter().zip(&self.chirp).enumerate().skip(1) {
            self.buf[k] = Complex::new(re, -im) * chirp.conj();
        }
        self.forward
            .process_with_scratch(&mut self.buf, &mut self.scratch);
        // The kernel at -f: bin 0 itself, then the bins from the top down.
        let (first, rest) = self
            .buf
            .split_first_mut()
            .expect("a transform of length >= 1");
        *first *= self.kernel[0];
        for (b, k) in rest.iter_mut().zip(self.kernel[1..].iter().rev()) {
            *b *= *k;
        }
        self.inverse
            .process_with_scratch(&mut self.buf, &mut self.scratch);
        let c0 = c[0].0;
        for t in 0..n {
            // y_t = conj of the convolution times chirp(t); only its real part is needed.
            let v = (self.buf[t] * self.chirp[t].conj()).re;
            sink(t, c0 + 2.0 * v);
        }
    }
}

/// The smallest length >= `min` whose only prime factors are 2, 3 and 5 (rustfft's fast sizes).
fn fast_fft_len(min: usize) -> usize {
    let mut best = min.next_power_of_two();
    let mut p5 = 1;
    while p5 < best {
        let mut p35 = p5;
        while p35 < best {
            let mut v = p35;
            while v < min {
                v *= 2;
            }
            best = best.min(v);
            p35 *= 3;
        }
        p5 *= 5;
    }
    best
}

/// Steps between exact restarts of the rotations in [`dirichlet_sums`].
const DIRICHLET_RESTART: usize = 16;

/// `D(m) = sum_{t < n} exp(i m w t)` for m = 0..=max_m, in closed form: `sin(n a / 2) /
/// sin(a / 2)` times `exp(i (n - 1) a / 2)`, `a = m w`. The three angles advance with `m` by a
/// rotation each, recomputed exactly every [`DIRICHLET_RESTART`] steps (four sines and cosines
/// per term were a fifth of a window's average; rounding stays below 1e-14).
fn dirichlet_sums(n: usize, w: f64, max_m: usize) -> Vec<Cx> {
    let nf = n as f64;
    // exp(i k angle(m)) for the three angles' factors k, exact: the angle reduced modulo 2 pi.
    let exact = |angle: f64| -> Cx {
        let (s, c) = (angle % TAU).sin_cos();
        (c, s)
    };
    let mul = |a: Cx, b: Cx| -> Cx { (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0) };
    let factors = [0.5 * w, 0.5 * nf * w, 0.5 * (nf - 1.0) * w];
    let steps = factors.map(exact);
    let mut angles = [(1.0, 0.0); 3];
    (0..=max_m)
        .map(|m| {
            if m.is_multiple_of(DIRICHLET_RESTART) {
                angles = factors.map(|f| exact(m as f64 * f));
            }
            let [half, whole, phase] = angles;
            for (a, s) in angles.iter_mut().zip(&steps) {
                *a = mul(*a, *s);
            }
            if half.1.abs() < 1e-12 {
                return (nf, 0.0);
            }
            let amp = whole.1 / half.1;
            (amp * phase.0, amp * phase.1)
        })
        .collect()
}

/// Products with the Hermitian Toeplitz matrix `G[j][l] = t(l - j)` in O(m log m), for the
/// conjugate-symmetric vectors of the fit (`v[K - k] = conj v[K + k]`, a real signal's
/// harmonics; conjugate gradients keep every iterate so). `G` sits in a circulant of size
/// L >= 2 m - 1 (m = 601 for a 30 Hz shaft at 20 kHz: L = 2,048), centred on harmonic 0.
/// There both the circulant's kernel and the vector are Hermitian, so their spectra are real,
/// and the product is two FFTs of L / 2 points instead of two of L:
/// - the vector's real spectrum V at the even and odd bins is one complex FFT of L / 2 points
///   of `v(k) (1 + i exp(-i pi k / (L / 2)))`, `z[n] = V[2n] + i V[2n+1]`;
/// - `R = U V` with the kernel's real spectrum U;
/// - the inverse FFT of `R[2n] + i R[2n+1]` is `A + i B`, A and B the inverse transforms of the
///   even and odd bins (each Hermitian, so they separate), and the product's harmonic k is
///   `(A[k] + exp(i pi k / (L / 2)) B[k]) / L`.
///
/// A power of two: its plan is the same whatever the thread planned before (a 2-3-5 circulant's
/// plan depended on it, and a dataset's last bits then changed with the thread count,
/// `tests/learn.rs`).
struct ToeplitzProduct {
    /// The kernel's real spectrum at the even bins and at the odd bins, over L.
    even: Vec<f64>,
    odd: Vec<f64>,
    /// Per harmonic k = 0..=K: `1 + i exp(-i pi k / (L / 2))` and `1 + i exp(i pi k / (L / 2))`,
    /// the input's factors at +k and -k, and `exp(i pi k / (L / 2))`, the output's.
    up: Vec<Complex<f64>>,
    down: Vec<Complex<f64>>,
    back: Vec<Complex<f64>>,
    forward: std::sync::Arc<dyn rustfft::Fft<f64>>,
    inverse: std::sync::Arc<dyn rustfft::Fft<f64>>,
    buf: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl ToeplitzProduct {
    /// The fit's Gram matrix `G[j][l] = D(l - j)` (D(-m) = conj D(m)) for harmonics up to K,
    /// from the Dirichlet sums `D(0..=2 K)`.
    fn gram(dirichlet: &[Cx], harmonics: usize) -> Self {
        let d = |k: isize| -> Cx {
            if k >= 0 {
                dirichlet[k as usize]
            } else {
                conj(dirichlet[(-k) as usize])
            }
        };
        Self::new(2 * harmonics + 1, d)
    }

    fn new(m: usize, t: impl Fn(isize) -> Cx) -> Self {
        let harmonics = (m - 1) / 2;
        let l = (2 * m).next_power_of_two();
        let half = l / 2;
        let (full, forward, inverse) = with_planner(|p| {
            (
                p.plan_fft_forward(l),
                p.plan_fft_forward(half),
                p.plan_fft_inverse(half),
            )
        });
        // y_j = sum_l t(l - j) x_l = sum_l u(j - l) x_l with u(k) = t(-k): a convolution.
        let mut kernel = vec![Complex::new(0.0, 0.0); l];
        for k in 0..m {
            let u = t(-(k as isize));
            kernel[k] = Complex::new(u.0, u.1);
            if k > 0 {
                let u = t(k as isize);
                kernel[l - k] = Complex::new(u.0, u.1);
            }
        }
        full.process(&mut kernel);
        let scale = 1.0 / l as f64;
        // Real, as u is Hermitian (its imaginary parts are rounding).
        let even = kernel.iter().step_by(2).map(|c| c.re * scale).collect();
        let odd = kernel
            .iter()
            .skip(1)
            .step_by(2)
            .map(|c| c.re * scale)
            .collect();
        let back: Vec<Complex<f64>> = (0..=harmonics)
            .map(|k| {
                let (s, c) = (PI * k as f64 / half as f64).sin_cos();
                Complex::new(c, s)
            })
            .collect();
        let i = Complex::new(0.0, 1.0);
        let up = back.iter().map(|b| 1.0 + i * b.conj()).collect();
        let down = back.iter().map(|b| 1.0 + i * b).collect();
        let scratch_len = forward
            .get_inplace_scratch_len()
            .max(inverse.get_inplace_scratch_len());
        Self {
            even,
            odd,
            up,
            down,
            back,
            forward,
            inverse,
            buf: vec![Complex::new(0.0, 0.0); half],
            scratch: vec![Complex::new(0.0, 0.0); scratch_len],
        }
    }

    /// `out = G v` for harmonics 0..=K, given `v` at harmonics 0..=K (the rest is their
    /// conjugate).
    fn apply(&mut self, v: &[Cx], out: &mut [Cx]) {
        let half = self.buf.len();
        self.buf.fill(Complex::new(0.0, 0.0));
        for (k, (&(re, im), (up, down))) in v.iter().zip(self.up.iter().zip(&self.down)).enumerate()
        {
            self.buf[k] = Complex::new(re, im) * up;
            if k > 0 {
                self.buf[half - k] = Complex::new(re, -im) * down;
            }
        }
        self.forward
            .process_with_scratch(&mut self.buf, &mut self.scratch);
        for ((z, e), o) in self.buf.iter_mut().zip(&self.even).zip(&self.odd) {
            *z = Complex::new(z.re * e, z.im * o);
        }
        self.inverse
            .process_with_scratch(&mut self.buf, &mut self.scratch);
        for (k, (o, back)) in out.iter_mut().zip(&self.back).enumerate() {
            // Bin -k, i.e. half - k but bin 0 for k = 0 (no division per harmonic).
            let mirror = if k == 0 { 0 } else { half - k };
            let (z, mirror) = (self.buf[k], self.buf[mirror].conj());
            let (a, b) = ((z + mirror) * 0.5, (z - mirror) * Complex::new(0.0, -0.5));
            let y = a + back * b;
            *o = (y.re, y.im);
        }
    }
}

/// Solves `G c = b`, `G[j][l] = D(l - j)` (D(-m) = conj D(m)), with `toeplitz` its products
/// and `diag` its diagonal D(0), by conjugate gradients on the harmonics 0..=K alone (`b` and
/// `c` hold those): `b` and so every iterate are conjugate-symmetric (see [`ToeplitzProduct`]),
/// and the inner products count each harmonic k >= 1 twice.
fn solve_toeplitz_cg(toeplitz: &mut ToeplitzProduct, diag: f64, b: &[Cx]) -> Vec<Cx> {
    let n = b.len();
    let m = 2 * n - 1;
    let mut c: Vec<Cx> = b.iter().map(|v| (v.0 / diag, v.1 / diag)).collect();
    let mut gc = vec![(0.0, 0.0); n];
    toeplitz.apply(&c, &mut gc);
    let mut r: Vec<Cx> = b
        .iter()
        .zip(&gc)
        .map(|(x, y)| (x.0 - y.0, x.1 - y.1))
        .collect();
    let mut p = r.clone();
    let mut rr = symmetric_dot(&r, &r);
    let tol = 1e-24 * symmetric_dot(b, b).max(f64::MIN_POSITIVE);
    let mut gp = vec![(0.0, 0.0); n];
    for _ in 0..4 * m.min(100) {
        if rr <= tol {
            break;
        }
        toeplitz.apply(&p, &mut gp);
        let pgp = symmetric_dot(&p, &gp);
        if pgp <= 0.0 {
            break;
        }
        let alpha = rr / pgp;
        for ((c, r), (p, gp)) in c.iter_mut().zip(r.iter_mut()).zip(p.iter().zip(&gp)) {
            c.0 += alpha * p.0;
            c.1 += alpha * p.1;
            r.0 -= alpha * gp.0;
            r.1 -= alpha * gp.1;
        }
        let rr_new = symmetric_dot(&r, &r);
        let beta = rr_new / rr;
        rr = rr_new;
        for (p, r) in p.iter_mut().zip(&r) {
            *p = (r.0 + beta * p.0, r.1 + beta * p.1);
        }
    }
    c
}

/// The real inner product of two conjugate-symmetric vectors from their harmonics 0..=K,
/// in four lanes (a serial sum of 600 terms was a fifth of a short record's fit).
fn symmetric_dot(a: &[Cx], b: &[Cx]) -> f64 {
    let term = |x: &Cx, y: &Cx| x.0 * y.0 + x.1 * y.1;
    let (Some(a0), Some(b0)) = (a.first(), b.first()) else {
        return 0.0;
    };
    let (ca, cb) = (a[1..].chunks_exact(4), b[1..].chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| term(x, y))
        .sum();
    let mut lanes = [0.0; 4];
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            lanes[k] += term(&x[k], &y[k]);
        }
    }
    term(a0, b0) + 2.0 * (lanes.iter().sum::<f64>() + tail)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    /// A revolution-periodic test signal: a few harmonics and a once-per-revolution pulse.
    fn periodic(n: usize, period: f64) -> Vec<f64> {
        (0..n)
            .map(|t| {
                let phase = TAU * t as f64 / period;
                let local = (phase / TAU).fract() - 0.3;
                0.4 + (3.0 * phase).sin()
                    + 0.5 * (19.0 * phase + 0.3).cos()
                    + 0.8 * (-(local * local) * 400.0).exp()
            })
            .collect()
    }

    #[test]
    fn a_periodic_record_with_a_fractional_period_is_kept() {
        let (n, period) = (6000, 157.3);
        let x = periodic(n, period);
        let mut y = x.clone();
        let fit = synchronous_part_in_place(&mut y, period).expect("38 revolutions");
        let err = x
            .iter()
            .zip(&y)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // The pulse is not band-limited: what lies above 0.45 fs is lost, nothing else.
        assert!(err < 2e-3, "max error {err}");
        assert!(fit.asynchronous_fraction < 1e-5, "{fit:?}");
        assert_eq!(fit.harmonics, 70);
    }

    #[test]
    fn white_noise_is_reduced_by_the_number_of_revolutions() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let (n, period) = (20_000, 666.67);
        let clean = periodic(n, period);
        let noise: Vec<f64> = (0..n)
            .map(|_| rng.sample::<f64, _>(StandardNormal))
            .collect();
        let mut y: Vec<f64> = clean.iter().zip(&noise).map(|(a, b)| a + b).collect();
        let fit = synchronous_part_in_place(&mut y, period).unwrap();
        let left: f64 = y
            .iter()
            .zip(&clean)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            / n as f64;
        let expected = (2 * fit.harmonics + 1) as f64 / n as f64;
        // Noise power 1 before; the fit keeps (2K + 1) / n of it (a chi-square share).
        assert!(
            (left / expected - 1.0).abs() < 0.15,
            "left {left}, expected {expected}"
        );
        assert!(left < 0.04, "{left}");
        // The fit's own estimate of that, from the asynchronous part alone.
        assert!(
            (fit.noise_power / left - 1.0).abs() < 0.15,
            "{fit:?} vs {left}"
        );
        let mean = clean.iter().sum::<f64>() / n as f64;
        let signal = clean.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
        let fraction = fit.asynchronous_fraction * (signal + 1.0);
        assert!((fraction - 1.0).abs() < 0.1, "{fit:?}");
    }

    #[test]
    fn dirichlet_sums_equal_the_direct_sums() {
        for (n, period) in [
            (1000, 666.67),
            (20_000, 666.67),
            (6000, 157.3),
            (1000, 35.09),
        ] {
            let w = TAU / period;
            let max_m = 2 * ((MAX_HARMONIC_FRACTION * period).floor() as usize);
            let got = dirichlet_sums(n, w, max_m);
            for (m, &(re, im)) in got.iter().enumerate() {
                let (mut want_re, mut want_im) = (0.0, 0.0);
                for t in 0..n {
                    let (s, c) = ((m * t) as f64 * w % TAU).sin_cos();
                    want_re += c;
                    want_im += s;
                }
                let err = ((re - want_re).powi(2) + (im - want_im).powi(2)).sqrt();
                assert!(
                    err < 1e-9 * n as f64,
                    "n {n} m {m}: {re},{im} vs {want_re},{want_im}"
                );
            }
        }
    }

    #[test]
    fn the_toeplitz_product_equals_the_direct_sum() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        // m = 601: 30 Hz at 20 kHz; 3 the fewest harmonics; 513 just past a power of two.
        for m in [3, 5, 513, 601] {
            let k_max = (m - 1) / 2;
            let d: Vec<Cx> = (0..m)
                .map(|k| {
                    let im = if k == 0 {
                        0.0
                    } else {
                        rng.gen_range(-1.0..1.0)
                    };
                    (
                        rng.gen_range(-1.0..1.0) + if k == 0 { m as f64 } else { 0.0 },
                        im,
                    )
                })
                .collect();
            let t = |k: isize| {
                if k >= 0 {
                    d[k as usize]
                } else {
                    conj(d[(-k) as usize])
                }
            };
            let mut v = vec![(0.0, 0.0); m];
            v[k_max] = (rng.gen_range(-1.0..1.0), 0.0);
            for k in 1..=k_max {
                let c = (rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
                v[k_max + k] = c;
                v[k_max - k] = conj(c);
            }
            let mut got = vec![(0.0, 0.0); k_max + 1];
            ToeplitzProduct::new(m, t).apply(&v[k_max..], &mut got);
            for (j, got) in (k_max..m).zip(&got) {
                let (mut re, mut im) = (0.0, 0.0);
                for (l, x) in v.iter().enumerate() {
                    let g = t(l as isize - j as isize);
                    re += g.0 * x.0 - g.1 * x.1;
                    im += g.0 * x.1 + g.1 * x.0;
                }
                let err = ((got.0 - re).powi(2) + (got.1 - im).powi(2)).sqrt();
                assert!(
                    err < 1e-11 * m as f64,
                    "m {m} j {j}: {got:?} vs ({re}, {im})"
                );
            }
        }
    }

    #[test]
    fn too_short_records_are_left_alone() {
        let mut x = periodic(180, 157.3);
        let before = x.clone();
        assert!(synchronous_part_in_place(&mut x, 157.3).is_none());
        assert_eq!(x, before);
        assert!(synchronous_part_in_place(&mut x, f64::NAN).is_none());
    }
}

#[cfg(test)]
mod speed_tests {
    use super::*;

    fn mesh_record(n: usize, fs: f64, shaft: f64) -> Vec<f64> {
        (0..n)
            .map(|t| {
                let w = TAU * 19.0 * shaft * t as f64 / fs;
                w.sin() + 0.3 * (2.0 * w + 0.4).sin() + 0.1 * (TAU * 7.3 * t as f64 / fs).sin()
            })
            .collect()
    }

    #[test]
    fn a_nominal_speed_is_refined_to_the_mesh_lines() {
        let (fs, true_hz) = (20_000.0, 29.87);
        let x = mesh_record(20_000, fs, true_hz);
        for nominal in [30.0, 29.87, 29.8] {
            let refined = refine_shaft_speed(&x, fs, nominal, 19);
            assert!(
                (refined / true_hz - 1.0).abs() < 2e-6,
                "{nominal} -> {refined}"
            );
        }
        // An accelerometer: weak fundamental, strong third harmonic, noise at about 5 dB.
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let noisy: Vec<f64> = (0..20_000)
            .map(|t| {
                let w = TAU * 19.0 * true_hz * t as f64 / fs;
                0.05 * w.sin()
                    + (3.0 * w + 0.2).sin()
                    + 0.6 * rng.sample::<f64, _>(rand_distr::StandardNormal)
            })
            .collect();
        let refined = refine_shaft_speed(&noisy, fs, 30.0, 19);
        assert!((refined / true_hz - 1.0).abs() < 5e-6, "{refined}");
        // Too far off: the given speed is kept rather than another line taken for the mesh.
        assert_eq!(refine_shaft_speed(&x, fs, 31.0, 19), 31.0);
        assert_eq!(refine_shaft_speed(&x[..10], fs, 30.0, 19), 30.0);
    }
}
