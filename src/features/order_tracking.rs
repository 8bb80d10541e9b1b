//! Computed order tracking: a record whose shaft speed drifts, resampled at uniform shaft angle.
//!
//! In the data flow record -> windows -> features this is an alternative front for
//! [`super::synchronous`]: the harmonic fit there assumes one constant revolution period, and a
//! speed that drifts by +-2 % within a 1 s record smears the 300th shaft harmonic over +-6
//! orders, so the average keeps little of the signal. Here the instantaneous shaft phase comes
//! from the record itself (the mesh lines are the strongest periodic content of a gearbox
//! signal; the mesh phase is `teeth` times the shaft phase):
//!
//! 1. a coarse estimate ([`coarse_phase`]): the speed of each two-revolution segment from the
//!    power of its mesh harmonics, integrated;
//! 2. resample the record at uniform steps of the current phase estimate with a band-limited
//!    interpolator ([`interpolate`]);
//! 3. in that angle domain, band-pass every mesh line to +-0.5 order by FFT masking, take each
//!    analytic signal's unwrapped phase over its order less the uniform angle, and average them
//!    weighted by their phase-noise variance: what is left is the estimate's error, which
//!    corrects it (one line alone is too noisy: in a 20 dB bearing acceleration the fundamental
//!    is buried, and the strongest line's phase error is still 1e-3 revolution, a third of a
//!    cycle at the 300th order the average keeps);
//! 4. repeat 2-3 (up to [`MAX_PASSES`]) until the correction is below [`CONVERGED_REV`].
//!
//! The last resampled record holds the same number of samples at uniform angle; read at the
//! record's rate it is a constant-speed record at the mean speed, so the synchronous fit
//! ([`super::synchronous::synchronous_part_in_place`]) averages it exactly and windows and
//! indicators downstream keep their lengths. The fit leaves out `EDGE_REVOLUTIONS` at each
//! end, where the tracked phase is least sure, and fills them from its periodic part. Pure
//! numerics: slices in, values out.

use std::f64::consts::{PI, TAU};
use std::sync::OnceLock;

use rustfft::num_complex::Complex;

use super::noise_floor::NoiseReader;
use super::spectrum::{with_planner, PaddedSpectrum};
use super::synchronous::{
    synchronous_part_to_mesh_in_place, SynchronousFit, MAX_HARMONIC_FRACTION,
};

/// Revolutions at each end of a tracked record left out of its average, and filled with the
/// average. There the phase is least sure (the mesh-line band's kernel spans about two
/// revolutions and is cut by the record's end; a drifting record's tracked phase is furthest
/// off there) and the interpolator repeats the end samples: a mesh harmonic of order 285 so
/// misplaced puts a broadband burst into the ends, which the average spreads over every shaft
/// order. Averaged whole, a clean healthy record drifting +-2 % at 26.3 Hz read a
/// mesh-synchronous residual 0.40 of a 1.3 mm crack's at constant speed; without its ends below
/// a quarter (`tests/order_tracking.rs`), and the clean drifting records that read cracked read
/// healthy (docs/evaluation.md, section 8).
const EDGE_REVOLUTIONS: f64 = 2.0;

/// Most refining passes (each: one resampling, one forward FFT and one inverse per mesh line).
pub const MAX_PASSES: usize = 3;

/// RMS phase correction (revolutions) below which the estimate is taken as converged.
pub const CONVERGED_REV: f64 = 1e-5;

/// Length of the segments of the first, coarse speed estimate, in revolutions (short enough
/// that a +-2 % fluctuation with a 0.5 s period moves the speed by about 1 % within one).
const SEGMENT_REVOLUTIONS: f64 = 2.0;

/// Relative range searched around the given speed by the coarse estimate.
const COARSE_SEARCH: f64 = 0.05;

/// Half-width of the band kept around the mesh line, in shaft orders: wide enough for the
/// residual drift, narrow enough to exclude the once-per-revolution sidebands a crack puts at
/// +-1 order.
const BAND_HALF_WIDTH_ORDERS: f64 = 0.5;

/// Largest local speed, relative to the mean, a tracked phase may imply (beyond it the line was
/// lost and the estimate is refused).
const MAX_SPEED_RATIO: f64 = 1.5;

/// Taps on each side of the interpolation point.
const HALF_TAPS: usize = 32;

/// Kernel rows per unit fraction (linear interpolation between rows).
const KERNEL_PHASES: usize = 512;

/// What order tracking found in one channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedFit {
    /// The synchronous fit of the resampled record.
    pub fit: SynchronousFit,
    /// Mean shaft speed over the record (the speed the resampled record runs at).
    pub mean_shaft_speed_hz: f64,
    /// Tracking passes made.
    pub passes: usize,
}

/// The windowed-sinc kernel, tabulated: row p holds h(p / R - k) for k = -W+1..=W, where h is
/// the sinc cut off at the Nyquist rate under a 4-term Blackman-Harris window of half-width W
/// (sidelobes at -92 dB; the passband is flat to about 1e-5 up to 0.4 of the rate). Each row is
/// normalised to unit sum so a constant passes exactly.
fn kernel() -> &'static [f64] {
    static TABLE: OnceLock<Vec<f64>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let taps = 2 * HALF_TAPS;
        let w = HALF_TAPS as f64;
        let mut table = Vec::with_capacity((KERNEL_PHASES + 1) * taps);
        for p in 0..=KERNEL_PHASES {
            let u = p as f64 / KERNEL_PHASES as f64;
            let start = table.len();
            for k in 0..taps {
                let s = u - (k as f64 - w + 1.0);
                let sinc = if s.abs() < 1e-12 {
                    1.0
                } else {
                    (PI * s).sin() / (PI * s)
                };
                let r = 0.5 + 0.5 * s / w;
                let window = if (0.0..=1.0).contains(&r) {
                    0.35875 - 0.48829 * (TAU * r).cos() + 0.14128 * (2.0 * TAU * r).cos()
                        - 0.01168 * (3.0 * TAU * r).cos()
                } else {
                    0.0
                };
                table.push(sinc * window);
            }
            let sum: f64 = table[start..].iter().sum();
            table[start..].iter_mut().for_each(|v| *v /= sum);
        }
        table
    })
}

/// The band-limited value of `x` at fractional sample position `t` (windowed sinc, 64 taps).
///
/// Beyond the record's ends the end samples are repeated, so the first and last
/// `HALF_TAPS` samples carry an edge error; inside, the error for a sine up to 0.4 of the
/// rate is about 1e-4 of its amplitude (tested).
pub fn interpolate(x: &[f64], t: f64) -> f64 {
    let n = x.len();
    if n == 0 {
        return 0.0;
    }
    let t = t.clamp(0.0, (n - 1) as f64);
    let j = t.floor() as usize;
    let pos = (t - j as f64) * KERNEL_PHASES as f64;
    let p = (pos as usize).min(KERNEL_PHASES - 1);
    let frac = pos - p as f64;
    let taps = 2 * HALF_TAPS;
    let table = kernel();
    let (r0, r1) = (
        &table[p * taps..(p + 1) * taps],
        &table[(p + 1) * taps..(p + 2) * taps],
    );
    let first = j as isize - HALF_TAPS as isize + 1;
    if first >= 0 && (first as usize) + taps <= n {
        let xs = &x[first as usize..first as usize + taps];
        let a = super::dot(xs, r0);
        let b = super::dot(xs, r1);
        return a + frac * (b - a);
    }
    (0..taps)
        .map(|k| {
            let i = (first + k as isize).clamp(0, n as isize - 1) as usize;
            x[i] * (r0[k] + frac * (r1[k] - r0[k]))
        })
        .sum()
}

/// The shaft phase (revolutions, one value per sample, starting near 0) of a record whose speed
/// is near `shaft_speed_hz` and may drift within it; `None` when the record is too short, the
/// mesh line lies above [`MAX_HARMONIC_FRACTION`] of the rate, or the line was lost (the phase
/// would imply a local speed beyond 1.5 times or below 1/1.5 of the mean).
pub fn track_shaft_phase(
    x: &[f64],
    sample_rate_hz: f64,
    shaft_speed_hz: f64,
    teeth: u32,
) -> Option<(Vec<f64>, usize)> {
    let n = x.len();
    let step_rev = shaft_speed_hz / sample_rate_hz;
    if n < 4 * HALF_TAPS
        || !(step_rev.is_finite() && step_rev > 0.0)
        || f64::from(teeth) * step_rev >= MAX_HARMONIC_FRACTION
        || (n as f64) * step_rev < 2.0
    {
        return None;
    }
    let mut phase = coarse_phase(x, sample_rate_hz, shaft_speed_hz, teeth);
    // Zero-padded to twice the length, so a band signal does not wrap from the record's end to
    // its start (which would bend the phase at both ends).
    let size = 2 * n;
    let (forward, inverse) = with_planner(|p| (p.plan_fft_forward(size), p.plan_fft_inverse(size)));
    let mut resampled = vec![0.0; n];
    let mut buf = vec![Complex::new(0.0, 0.0); size];
    let mut band = vec![Complex::new(0.0, 0.0); size];
    let mut passes = 0;
    while passes < MAX_PASSES {
        passes += 1;
        let step = resample_uniform(x, &phase, &mut resampled)?;
        let mean = resampled.iter().sum::<f64>() / n as f64;
        buf.fill(Complex::new(0.0, 0.0));
        buf.iter_mut()
            .zip(&resampled)
            .for_each(|(c, &v)| *c = Complex::new(v - mean, 0.0));
        forward.process(&mut buf);
        let correction = mesh_phase_correction(&buf, &mut band, &*inverse, n, step, teeth)?;
        let rms = (correction.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
        apply_correction(&mut phase, &correction, step);
        check_monotone(&phase)?;
        if rms < CONVERGED_REV {
            break;
        }
    }
    Some((phase, passes))
}

/// A first phase estimate (revolutions per sample) from short segments: in each (two
/// revolutions, half overlapping), the speed whose mesh harmonics hold the most power
/// (`segment_speed`); the speeds are joined linearly between segment centres and integrated.
/// It gets the drift to about 1e-4 of the speed, which puts every mesh line of the first
/// resampled record inside its +-0.5 order band.
pub fn coarse_phase(x: &[f64], sample_rate_hz: f64, shaft_speed_hz: f64, teeth: u32) -> Vec<f64> {
    let n = x.len();
    let per_rev = sample_rate_hz / shaft_speed_hz;
    let len = ((SEGMENT_REVOLUTIONS * per_rev) as usize).min(n).max(16);
    let hop = (len / 2).max(1);
    let (mut centres, mut speeds) = (Vec::new(), Vec::new());
    let mut start = 0;
    loop {
        // The segment's Hann-windowed spectrum, zero-padded 4x.
        let spectrum = PaddedSpectrum::of(&x[start..start + len]);
        centres.push(start as f64 + 0.5 * (len - 1) as f64);
        speeds.push(segment_speed(
            &spectrum.power,
            spectrum.bin_hz(sample_rate_hz),
            sample_rate_hz,
            shaft_speed_hz,
            teeth,
        ));
        if start + len >= n {
            break;
        }
        start = (start + hop).min(n - len);
    }
    integrate_speeds(&centres, &speeds, n, sample_rate_hz)
}

/// The speed within [`COARSE_SEARCH`] of `shaft_speed_hz` whose mesh harmonics (up to
/// [`MAX_HARMONIC_FRACTION`] of the rate) hold the most power in one segment's spectrum: a grid
/// of 401 candidates, refined by a parabola through the best three.
fn segment_speed(
    power: &[f64],
    bin_hz: f64,
    sample_rate_hz: f64,
    shaft_speed_hz: f64,
    teeth: u32,
) -> f64 {
    let score = |speed: f64| -> f64 {
        (1..)
            .map(|h| (h * teeth as usize) as f64 * speed)
            .take_while(|&f| f <= MAX_HARMONIC_FRACTION * sample_rate_hz)
            .map(|f| {
                power
                    .get((f / bin_hz).round() as usize)
                    .copied()
                    .unwrap_or(0.0)
            })
            .sum()
    };
    const GRID: usize = 401;
    let step = 2.0 * COARSE_SEARCH * shaft_speed_hz / (GRID - 1) as f64;
    let candidate = |k: usize| shaft_speed_hz * (1.0 - COARSE_SEARCH) + k as f64 * step;
    let scores: Vec<f64> = (0..GRID).map(|k| score(candidate(k))).collect();
    let k = (0..GRID)
        .max_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .unwrap_or(GRID / 2);
    let mut speed = candidate(k);
    if k > 0 && k + 1 < GRID {
        let (a, b, c) = (scores[k - 1], scores[k], scores[k + 1]);
        let curvature = a - 2.0 * b + c;
        if curvature < 0.0 {
            speed += 0.5 * (a - c) / curvature * step;
        }
    }
    speed
}

/// Phase (revolutions) at each of `n` samples from speeds at segment centres (sample
/// positions): linear between centres, constant beyond the first and last, integrated by the
/// trapezoid rule from 0.
fn integrate_speeds(centres: &[f64], speeds: &[f64], n: usize, sample_rate_hz: f64) -> Vec<f64> {
    let last = centres.len() - 1;
    let mut j = 0;
    let (mut phase, mut previous) = (0.0, 0.0);
    (0..n)
        .map(|i| {
            let t = i as f64;
            while j < last && centres[j + 1] <= t {
                j += 1;
            }
            let f = if t <= centres[0] {
                speeds[0]
            } else if j == last {
                speeds[last]
            } else {
                let u = (t - centres[j]) / (centres[j + 1] - centres[j]);
                speeds[j] + u * (speeds[j + 1] - speeds[j])
            };
            let rate = f / sample_rate_hz;
            if i > 0 {
                phase += 0.5 * (previous + rate);
            }
            previous = rate;
            phase
        })
        .collect()
}

/// Resamples `x` at `n` uniform steps of `phase` from its first to its last value; returns the
/// step (revolutions per output sample), or `None` when the phase does not increase.
fn resample_uniform(x: &[f64], phase: &[f64], out: &mut [f64]) -> Option<f64> {
    let n = x.len();
    let (first, last) = (phase[0], phase[n - 1]);
    let step = (last - first) / (n - 1) as f64;
    if !(step.is_finite() && step > 0.0) {
        return None;
    }
    let mut j = 0usize;
    for (m, y) in out.iter_mut().enumerate() {
        let target = first + m as f64 * step;
        while j + 2 < n && phase[j + 1] <= target {
            j += 1;
        }
        // The phase is smooth at the sample scale, so a linear inverse is exact to ~1e-9 rev.
        let t = j as f64 + (target - phase[j]) / (phase[j + 1] - phase[j]);
        *y = interpolate(x, t);
    }
    Some(step)
}

/// Error of the uniform angle grid (revolutions per output sample `step`), from the analytic band
/// signal of one mesh line of the given order: unwrapped phase over the order, less the grid's
/// angle, with its mean removed (a constant shift of the angle is not an error).
fn phase_error_rev(analytic: &[Complex<f64>], step: f64, order: f64) -> Vec<f64> {
    let mut previous = analytic[0].arg();
    let mut unwrapped = previous;
    let mut errors: Vec<f64> = analytic
        .iter()
        .enumerate()
        .map(|(m, z)| {
            let a = z.arg();
            let mut d = a - previous;
            d -= TAU * (d / TAU).round();
            unwrapped += if m == 0 { 0.0 } else { d };
            previous = a;
            unwrapped / (TAU * order) - m as f64 * step
        })
        .collect();
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    errors.iter_mut().for_each(|e| *e -= mean);
    errors
}

/// Adds to each sample's phase the error found at its place on the uniform grid.
fn apply_correction(phase: &mut [f64], correction: &[f64], step: f64) {
    let first = phase[0];
    let last = correction.len() - 1;
    for p in phase.iter_mut() {
        let pos = ((*p - first) / step).clamp(0.0, last as f64);
        let j = (pos as usize).min(last.saturating_sub(1));
        let frac = pos - j as f64;
        *p += correction[j] + frac * (correction[(j + 1).min(last)] - correction[j]);
    }
}

/// Refuses a phase whose local speed leaves [1/1.5, 1.5] times its mean.
fn check_monotone(phase: &[f64]) -> Option<()> {
    let n = phase.len();
    let mean = (phase[n - 1] - phase[0]) / (n - 1) as f64;
    let ok = mean > 0.0
        && phase.windows(2).all(|w| {
            let d = w[1] - w[0];
            d > mean / MAX_SPEED_RATIO && d < mean * MAX_SPEED_RATIO
        });
    ok.then_some(())
}

/// Replaces `x` by the synchronous part of its order-tracked form, read at the mean speed (see
/// the module docs). `None` leaves `x` unchanged (tracking refused, or the synchronous fit's own
/// conditions not met).
pub fn tracked_synchronous_part_in_place(
    x: &mut [f64],
    sample_rate_hz: f64,
    shaft_speed_hz: f64,
    teeth: u32,
) -> Option<TrackedFit> {
    tracked_synchronous_part_with(x, sample_rate_hz, shaft_speed_hz, teeth, None)
}

/// [`tracked_synchronous_part_in_place`], the fit's noise read by `noise` (over the
/// angle-domain record and its synchronous part) when given, as the plain fit's is for
/// `features.noise_estimate = "in_band"`.
pub fn tracked_synchronous_part_with(
    x: &mut [f64],
    sample_rate_hz: f64,
    shaft_speed_hz: f64,
    teeth: u32,
    noise: Option<NoiseReader>,
) -> Option<TrackedFit> {
    let (phase, passes) = track_shaft_phase(x, sample_rate_hz, shaft_speed_hz, teeth)?;
    let mut resampled = vec![0.0; x.len()];
    let step = resample_uniform(x, &phase, &mut resampled)?;
    let n = x.len();
    let period = 1.0 / step;
    let edge = ((EDGE_REVOLUTIONS * period).ceil() as usize).min(n / 4);
    let interior = &mut resampled[edge..n - edge];
    let angle_domain = noise.map(|read| (read, interior.to_vec()));
    let mut fit = synchronous_part_to_mesh_in_place(interior, period, teeth)?;
    if let Some((read, original)) = angle_domain {
        read(&mut fit, &original, interior);
    }
    extend_periodically(&mut resampled, edge, period);
    x.copy_from_slice(&resampled);
    Some(TrackedFit {
        fit,
        mean_shaft_speed_hz: step * sample_rate_hz,
        passes,
    })
}

/// Fills the `edge` samples at each end of `x` with the periodic part fitted between them
/// (period `period` samples), read whole periods inside by the band-limited interpolator.
fn extend_periodically(x: &mut [f64], edge: usize, period: f64) {
    let n = x.len();
    if edge == 0 {
        return;
    }
    let fitted = x[edge..n - edge].to_vec();
    let (lo, hi) = (HALF_TAPS as f64, (fitted.len() - HALF_TAPS - 1) as f64);
    for t in (0..edge).chain(n - edge..n) {
        let mut u = t as f64 - edge as f64;
        while u < lo {
            u += period;
        }
        while u > hi {
            u -= period;
        }
        x[t] = interpolate(&fitted, u);
    }
}

/// The correction of the current angle grid from the mesh lines of the resampled record's
/// spectrum (zero-padded: `spectrum.len()` bins for `n` samples of `step` revolutions). Each
/// mesh line below [`MAX_HARMONIC_FRACTION`] of the rate is cut out with a raised-cosine band of
/// +-0.5 order (its kernel is real, even and short, so the phase stays unbiased up to the
/// record's ends for a line at the band's centre) and gives one correction
/// ([`phase_error_rev`]); they are averaged with weights `power h^2`, the inverse of each one's
/// phase-noise variance in revolutions under white noise. Lines below 1 % of the largest weight
/// are skipped (cost, not accuracy).
fn mesh_phase_correction(
    spectrum: &[Complex<f64>],
    band: &mut [Complex<f64>],
    inverse: &dyn rustfft::Fft<f64>,
    n: usize,
    step: f64,
    teeth: u32,
) -> Option<Vec<f64>> {
    let size = spectrum.len();
    let revolutions = size as f64 * step;
    let max_order = MAX_HARMONIC_FRACTION / step;
    let half_width = BAND_HALF_WIDTH_ORDERS;
    let window = |order: f64, b: usize| {
        let d = (b as f64 / revolutions - order) / half_width;
        if d.abs() < 1.0 {
            0.5 + 0.5 * (PI * d).cos()
        } else {
            0.0
        }
    };
    let bins = |order: f64| {
        let lo = ((order - half_width) * revolutions).ceil().max(1.0) as usize;
        let hi = (((order + half_width) * revolutions).floor() as usize).min(size / 2);
        lo..=hi
    };
    let lines: Vec<(f64, f64)> = (1..)
        .map(|h| (h, (h * teeth as usize) as f64))
        .take_while(|&(_, o)| o + half_width < max_order)
        .map(|(h, o)| {
            let power: f64 = bins(o).map(|b| spectrum[b].norm_sqr() * window(o, b)).sum();
            (o, power * (h * h) as f64)
        })
        .collect();
    let strongest = lines.iter().map(|l| l.1).fold(0.0, f64::max);
    if strongest <= 0.0 || !strongest.is_finite() {
        return None;
    }
    let mut total = vec![0.0; n];
    let mut weights = 0.0;
    for &(order, weight) in lines
        .iter()
        .filter(|l| l.1 >= LINE_WEIGHT_FLOOR * strongest)
    {
        band.fill(Complex::new(0.0, 0.0));
        for b in bins(order) {
            band[b] = spectrum[b] * window(order, b);
        }
        inverse.process(band);
        let e = phase_error_rev(&band[..n], step, order);
        total.iter_mut().zip(&e).for_each(|(t, v)| *t += weight * v);
        weights += weight;
    }
    total.iter_mut().for_each(|t| *t /= weights);
    Some(total)
}

/// Mesh lines weighing less than this fraction of the strongest are skipped.
const LINE_WEIGHT_FLOOR: f64 = 0.01;

#[cfg(test)]
mod tests {
    use super::*;

    /// The kernel passes a constant exactly and interpolates a sine at 0.1-0.4 of the rate to
    /// about 1e-4 of its amplitude away from the ends.
    #[test]
    fn interpolator_is_band_limited_and_accurate() {
        let n = 2000;
        assert!((interpolate(&vec![3.0; n], 517.37) - 3.0).abs() < 1e-12);
        for f in [0.1, 0.2, 0.3, 0.4] {
            let x: Vec<f64> = (0..n).map(|i| (TAU * f * i as f64 + 0.3).sin()).collect();
            let mut worst: f64 = 0.0;
            for k in 0..3000 {
                let t = HALF_TAPS as f64 + k as f64 * 0.3117 % (n - 2 * HALF_TAPS) as f64;
                let e = interpolate(&x, t) - (TAU * f * t + 0.3).sin();
                worst = worst.max(e.abs());
            }
            assert!(worst < 2e-4, "f = {f}: worst error {worst}");
        }
    }
}
