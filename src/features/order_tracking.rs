//! Computed order tracking: a record whose shaft speed drifts, resampled at uniform shaft angle.
//!
//! In the data flow record -> windows -> features this is an alternative front for
//! [`super::synchronous`]: the harmonic fit there assumes one constant revolution period, and a
//! speed that drifts by +-2 % within a 1 s record smears the 300th shaft harmonic over +-6
//! orders, so the average keeps little of the signal. Here the instantaneous shaft phase comes
//! from the record itself (the mesh lines are the strongest periodic content of a gearbox
//! signal; the mesh phase is `teeth` times the shaft phase):
//!
//! 1. resample the record at uniform steps of the current phase estimate (at first the given
//!    speed's straight line) with a band-limited interpolator ([`interpolate`]);
//! 2. in that angle domain, band-pass the strongest of the first mesh harmonics to +-0.5 order by
//!    FFT masking, take the analytic signal's unwrapped phase, divide by the harmonic's order and
//!    subtract the uniform angle: what is left is the estimate's error, which corrects it;
//! 3. repeat (up to [`MAX_PASSES`]) until the correction is below [`CONVERGED_REV`]; the
//!    first pass's band is narrower than the smeared line, the later ones see it sharp.
//!
//! The last resampled record holds the same number of samples at uniform angle; read at the
//! record's rate it is a constant-speed record at the mean speed, so the synchronous fit
//! ([`super::synchronous::synchronous_part_in_place`]) averages it exactly and windows and
//! indicators downstream keep their lengths. Pure numerics: slices in, values out.

use std::f64::consts::{PI, TAU};
use std::sync::OnceLock;

use rustfft::num_complex::Complex;
use rustfft::FftPlanner;

use super::synchronous::{synchronous_part_in_place, SynchronousFit, MAX_HARMONIC_FRACTION};

/// Most tracking passes (each: one resampling, one forward and one inverse FFT).
pub const MAX_PASSES: usize = 3;

/// RMS phase correction (revolutions) below which the estimate is taken as converged.
pub const CONVERGED_REV: f64 = 1e-5;

/// Mesh harmonics searched for the strongest line.
const SEARCHED_MESH_HARMONICS: usize = 10;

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
/// [`HALF_TAPS`] samples carry an edge error; inside, the error for a sine up to 0.4 of the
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
    let mut phase: Vec<f64> = (0..n).map(|i| i as f64 * step_rev).collect();
    let mut planner = FftPlanner::new();
    let (forward, inverse) = (planner.plan_fft_forward(n), planner.plan_fft_inverse(n));
    let mut resampled = vec![0.0; n];
    let mut buf = vec![Complex::new(0.0, 0.0); n];
    let mut passes = 0;
    while passes < MAX_PASSES {
        passes += 1;
        let step = resample_uniform(x, &phase, &mut resampled)?;
        buf.iter_mut()
            .zip(&resampled)
            .for_each(|(c, &v)| *c = Complex::new(v, 0.0));
        forward.process(&mut buf);
        let order = mask_strongest_mesh_line(&mut buf, n as f64 * step, teeth)?;
        inverse.process(&mut buf);
        let correction = phase_error_rev(&buf, step, order);
        let rms = (correction.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
        apply_correction(&mut phase, &correction, step);
        check_monotone(&phase)?;
        if rms < CONVERGED_REV {
            break;
        }
    }
    Some((phase, passes))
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

/// Keeps only the band of +-0.5 order around the strongest of the first mesh harmonics (positive
/// frequencies: the inverse transform is then the analytic band signal); returns its order.
/// `revolutions` is what the `n` bins of the spectrum span.
fn mask_strongest_mesh_line(
    spectrum: &mut [Complex<f64>],
    revolutions: f64,
    teeth: u32,
) -> Option<f64> {
    let n = spectrum.len();
    let max_order = MAX_HARMONIC_FRACTION * n as f64 / revolutions;
    let band = |order: f64| {
        let lo = ((order - BAND_HALF_WIDTH_ORDERS) * revolutions)
            .ceil()
            .max(1.0) as usize;
        let hi = (((order + BAND_HALF_WIDTH_ORDERS) * revolutions).floor() as usize).min(n / 2);
        lo..=hi
    };
    let order = (1..=SEARCHED_MESH_HARMONICS)
        .map(|h| (h * teeth as usize) as f64)
        .take_while(|&o| o + BAND_HALF_WIDTH_ORDERS < max_order)
        .map(|o| (o, band(o).map(|b| spectrum[b].norm_sqr()).sum::<f64>()))
        .max_by(|a, b| a.1.total_cmp(&b.1))?
        .0;
    let keep = band(order);
    for (b, c) in spectrum.iter_mut().enumerate() {
        if !keep.contains(&b) {
            *c = Complex::new(0.0, 0.0);
        }
    }
    Some(order)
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
    let (phase, passes) = track_shaft_phase(x, sample_rate_hz, shaft_speed_hz, teeth)?;
    let mut resampled = vec![0.0; x.len()];
    let step = resample_uniform(x, &phase, &mut resampled)?;
    let fit = synchronous_part_in_place(&mut resampled, 1.0 / step)?;
    x.copy_from_slice(&resampled);
    Some(TrackedFit {
        fit,
        mean_shaft_speed_hz: step * sample_rate_hz,
        passes,
    })
}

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
