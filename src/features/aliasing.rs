//! Mesh harmonics folded into the band by a converter without an anti-alias filter.
//!
//! A record sampled without a filter in front of the converter holds the sensor's lines above
//! the Nyquist frequency too, folded: the mesh harmonic at `j f_m` reads at its distance to the
//! nearest multiple of the rate. Those positions are known once the speed is: in cycles per
//! sample they are `|j mu - round(j mu)|` (`mu` the mesh frequency over the rate), whatever the
//! converter's clock, since the speed was read in the record's own samples. They are no shaft
//! harmonic (the rate is no whole multiple of the shaft's), so the average takes them for noise
//! that does not repeat with the shaft, and the noise-aware indicators read them as a crack's
//! excess: clean healthy records of the default gearbox through such a converter were called
//! cracked (docs/evaluation.md, **Another acquisition chain**). Behind a filter (the recipe's:
//! 80 dB, its passband edge at 0.4 of the rate) none stands above the floor.
//!
//! Only the positions the filter's passband would hold (below [`PASSBAND_FRACTION`]) folded from
//! above `1 - PASSBAND_FRACTION` of the rate are looked at, and none so near a pinion-shaft
//! harmonic that its line could be taken for the fold ([`GUARD_BINS`]; a crack's sidebands
//! stand on every shaft order near the mesh lines). Every fold from one multiple of the rate
//! lies the same distance from the shaft orders (`j` times the mesh frequency is a whole shaft
//! order), so at some speeds all of them are too near to look at: about one speed in sixteen
//! for a 1 s record at 20 kHz (`tests/aliasing.rs`), fewer as records grow. A window sent alone
//! has lobes wider than the shaft's spacing, so no position is looked at.

use super::spectrum::PaddedSpectrum;

/// Highest frequency looked at after folding, and the filter's passband edge it stands for
/// (a share of the rate): a filtered converter's transition band may let a fold through above.
pub const PASSBAND_FRACTION: f64 = 0.4;

/// Highest frequency a folded harmonic is looked for from (a multiple of the rate): the
/// simulator's content ends at 3 (its 120 kHz integration for a 20 kHz record), and a plant's
/// accelerometer rolls off near its mounted resonance, 20-30 kHz.
pub const MAX_FOLDED_FROM: f64 = 3.0;

/// Distance kept from every pinion-shaft harmonic beyond the stretch a fold is looked for in,
/// in bins of the unpadded record: a line there (a mesh harmonic, a crack's sideband) then has
/// its peak outside the stretch, and its main lobe falls through it with no maximum of its own.
pub const GUARD_BINS: f64 = 0.5;

/// Half-width of the local floor around a position, in bins of the 4x-padded spectrum.
const FLOOR_HALF_BINS: usize = 128;

/// Relative uncertainty of the mesh frequency the positions are computed from (the refined
/// speed keeps 2e-5 of the lines; twice that).
const MESH_UNCERTAINTY: f64 = 4e-5;

/// One folded position and how far its line stands above the floor there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FoldedLine {
    /// Mesh harmonic (1 = the mesh frequency).
    pub harmonic: u32,
    /// Where it is, cycles per sample (above 0.5: beyond the Nyquist frequency).
    pub from_fraction: f64,
    /// Where it reads after folding, cycles per sample.
    pub at_fraction: f64,
    /// Peak power near it over the local median, averaged over the channels.
    pub prominence: f64,
    /// Its line's share of the channel's power (from the peak), averaged over the channels.
    pub share: f64,
}

/// The folded mesh harmonics of a record's channels.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FoldedMeshLines {
    /// Positions looked at.
    pub looked: usize,
    /// Those holding a line of the share asked for, in the order of their harmonics.
    pub lines: Vec<FoldedLine>,
}

impl FoldedMeshLines {
    /// The lines standing at least `prominence` above their floor.
    pub fn standing(&self, prominence: f64) -> impl Iterator<Item = &FoldedLine> {
        self.lines
            .iter()
            .filter(move |l| l.prominence >= prominence)
    }

    /// The most prominent line, if any position was looked at.
    pub fn strongest(&self) -> Option<&FoldedLine> {
        self.lines
            .iter()
            .max_by(|a, b| a.prominence.total_cmp(&b.prominence))
    }
}

/// The mesh harmonics between `1 - PASSBAND_FRACTION` and [`MAX_FOLDED_FROM`] of the rate,
/// folded, in `spectra` (one per channel, all of one length, as the speed search made them),
/// whose lines hold `min_share` of the channels' power or more; `mesh_fraction` is the mesh
/// frequency over the rate, `shaft_fraction` the pinion's. The floor under a line, a median, is
/// read only for those, so a filtered record needs none.
pub fn folded_mesh_lines(
    spectra: &[PaddedSpectrum],
    mesh_fraction: f64,
    shaft_fraction: f64,
    min_share: f64,
) -> FoldedMeshLines {
    let Some(first) = spectra.first() else {
        return FoldedMeshLines::default();
    };
    if !(mesh_fraction > 0.0 && shaft_fraction > 0.0 && first.samples >= 2) {
        return FoldedMeshLines::default();
    }
    let size = first.size as f64;
    // A Hann line's main lobe spans two bins of the unpadded record each side.
    let bin = 1.0 / first.samples as f64;
    let lobe = 2.0 * bin;
    let lowest = (1.0 - PASSBAND_FRACTION) / mesh_fraction;
    let highest = MAX_FOLDED_FROM / mesh_fraction;
    let totals: Vec<f64> = spectra.iter().map(|s| super::sum(&s.power)).collect();
    let mut looked = 0;
    let mut lines = Vec::new();
    for j in (lowest.ceil() as u32).max(1)..=(highest.floor() as u32) {
        let from = f64::from(j) * mesh_fraction;
        let at = (from - from.round()).abs();
        let orders = at / shaft_fraction;
        let off_shaft = (orders - orders.round()).abs() * shaft_fraction;
        let tolerance = (MESH_UNCERTAINTY * from).max(0.5 * lobe);
        let guard = tolerance + GUARD_BINS * bin;
        if at > PASSBAND_FRACTION || at < guard || off_shaft < guard {
            continue;
        }
        looked += 1;
        let peaks: Vec<Peak> = spectra
            .iter()
            .zip(&totals)
            .map(|(s, total)| Peak::near(s, at * size, tolerance * size, *total))
            .collect();
        let share = peaks.iter().map(|p| p.share).sum::<f64>() / spectra.len() as f64;
        if share < min_share {
            continue;
        }
        let prominence = spectra
            .iter()
            .zip(&peaks)
            .map(|(s, p)| p.prominence(s))
            .sum::<f64>()
            / spectra.len() as f64;
        lines.push(FoldedLine {
            harmonic: j,
            from_fraction: from,
            at_fraction: at,
            prominence,
            share,
        });
    }
    FoldedMeshLines { looked, lines }
}

/// The largest local maximum of one channel's power in a stretch about a fold (a bin above both
/// neighbours: the skirt of a line beside the stretch rises towards its edge and has none).
struct Peak {
    /// Bins of the stretch.
    lo: usize,
    hi: usize,
    /// Its power (0 without a maximum).
    power: f64,
    /// As a share of the channel's power (`total`, the sum of every bin), as a steady sine's
    /// peak on a bin gives it: `3 size / (2 n)` times its share of the bins' sum (Hann window,
    /// n samples zero-padded to `size`).
    share: f64,
}

impl Peak {
    /// The peak within `half_bins` of bin `centre` of `s`.
    fn near(s: &PaddedSpectrum, centre: f64, half_bins: f64, total: f64) -> Self {
        let last = s.power.len().saturating_sub(2);
        let lo = ((centre - half_bins).floor().max(1.0) as usize).min(last);
        let hi = ((centre + half_bins).ceil().max(1.0) as usize).min(last);
        let power = (lo..=hi)
            .filter(|&k| s.power[k] > s.power[k - 1] && s.power[k] > s.power[k + 1])
            .map(|k| s.power[k])
            .fold(0.0, f64::max);
        let share = if total > 0.0 {
            power / total * 3.0 * s.size as f64 / (2.0 * s.samples as f64)
        } else {
            0.0
        };
        Self {
            lo,
            hi,
            power,
            share,
        }
    }

    /// Its power over the median of the bins about the stretch.
    fn prominence(&self, s: &PaddedSpectrum) -> f64 {
        if self.power > 0.0 {
            prominence_over_floor(s, self.lo, self.hi, self.power)
        } else {
            0.0
        }
    }
}

/// `peak` over the median of the bins about `lo..=hi` ([`FLOOR_HALF_BINS`] each side).
fn prominence_over_floor(s: &PaddedSpectrum, lo: usize, hi: usize, peak: f64) -> f64 {
    let last = s.power.len().saturating_sub(1);
    let floor_lo = lo.saturating_sub(FLOOR_HALF_BINS);
    let floor_hi = (hi + FLOOR_HALF_BINS).min(last);
    // Powers are sums of squares (+0 or positive), whose bit patterns sort as they do.
    let mut around: Vec<u64> = s.power[floor_lo..lo]
        .iter()
        .chain(&s.power[hi + 1..=floor_hi])
        .map(|p| p.to_bits())
        .collect();
    if around.is_empty() {
        return 0.0;
    }
    let mid = around.len() / 2;
    let floor = f64::from_bits(*around.select_nth_unstable(mid).1);
    if floor > 0.0 {
        peak / floor
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    /// A record of mesh harmonics 1..=`top` of `mesh` (cycles per sample, before any folding),
    /// each of amplitude 0.3, plus a little deterministic noise.
    fn record(n: usize, mesh: f64, top: u32) -> Vec<f64> {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        (0..n)
            .map(|t| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let noise = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                let tone: f64 = (1..=top)
                    .map(|j| (TAU * f64::from(j) * mesh * t as f64 + 0.3 * f64::from(j)).sin())
                    .map(|v| v * 0.3)
                    .sum();
                tone + 1e-3 * noise
            })
            .collect()
    }

    #[test]
    fn folded_harmonics_stand_out_only_when_sampled_without_a_filter() {
        // 30 Hz shaft, 19 teeth, 20 kHz: mesh 570 Hz; harmonics up to 60 kHz folded (plain
        // converter) against the same record with nothing above 0.4 of the rate (filtered).
        let (shaft, teeth, n) = (30.0 / 20_000.0, 19.0, 20_000);
        let mesh = teeth * shaft;
        let plain = record(n, mesh, (3.0 / mesh) as u32);
        let filtered = record(n, mesh, (0.4 / mesh) as u32);
        let read = |x: &[f64], min_share| {
            folded_mesh_lines(&[PaddedSpectrum::of(x)], mesh, shaft, min_share)
        };
        // 105 lines of equal power: each holds 0.95 % of it.
        let (plain, filtered) = (read(&plain, 1e-3), read(&filtered, 0.0));
        assert!(plain.looked > 20, "{}", plain.looked);
        assert_eq!(plain.looked, filtered.looked);
        assert_eq!(plain.lines.len(), plain.looked);
        assert_eq!(plain.standing(30.0).count(), plain.looked);
        assert_eq!(filtered.lines.len(), filtered.looked);
        assert_eq!(
            filtered.standing(30.0).count(),
            0,
            "{:?}",
            filtered.strongest()
        );
        for l in &plain.lines {
            assert!((l.share * 105.0 - 1.0).abs() < 0.05, "{l:?}");
        }
        for l in &plain.lines {
            assert!(l.from_fraction > 1.0 - PASSBAND_FRACTION && l.from_fraction <= 3.0);
            assert!(l.at_fraction <= PASSBAND_FRACTION);
            let rate_multiple = l.from_fraction.round();
            let folded = (l.from_fraction - rate_multiple).abs();
            assert!((folded - l.at_fraction).abs() < 1e-12, "{l:?}");
        }
    }

    #[test]
    fn positions_near_shaft_harmonics_and_windows_alone_are_not_looked_at() {
        let (shaft, teeth) = (30.0 / 20_000.0, 19.0);
        let mesh = teeth * shaft;
        // A 0.05 s window: its lobes (80 Hz) are wider than the shaft's spacing (30 Hz).
        let window = record(1_000, mesh, 100);
        let window = folded_mesh_lines(&[PaddedSpectrum::of(&window)], mesh, shaft, 0.0);
        assert_eq!(window.looked, 0);
        let long = folded_mesh_lines(
            &[PaddedSpectrum::of(&record(20_000, mesh, 3))],
            mesh,
            shaft,
            0.0,
        );
        assert!(!long.lines.is_empty());
        for l in &long.lines {
            let orders = l.at_fraction / shaft;
            let off = (orders - orders.round()).abs() * shaft;
            assert!(off >= (1.0 + GUARD_BINS) / 20_000.0, "{l:?}");
        }
    }
}
