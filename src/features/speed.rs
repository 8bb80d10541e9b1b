//! The pinion shaft speed from the record itself: a comb of mesh harmonics, or a tachometer.
//!
//! In the data flow record -> (speed) -> synchronous average -> windows -> features this step
//! comes first: the synchronous average and the gear indicators need the speed to about 1e-5,
//! and a plant often knows only a nameplate speed (1-4 % off by motor slip) or none at all. The
//! model knows its pinion's tooth count `T`, so the mesh lines sit at `h T f` for the shaft speed
//! `f`; the record says where they are.
//!
//! [`estimate_shaft_speed`], in stages:
//! 1. **Spectrum.** Per channel, a Hann-windowed, 2x zero-padded power spectrum (the even bins
//!    of the channel's [`PaddedSpectrum`], which the refinement reads whole), divided by its
//!    local noise floor (the median of blocks of [`FLOOR_BLOCK_BINS`] bins): a line's
//!    *prominence*. The channels share one shaft, so their prominences are averaged.
//! 2. **Comb.** Every candidate speed of the search range ([`SpeedPrior`]) on a grid fine enough
//!    that its highest harmonic moves by half a bin per step is scored over its first
//!    [`MAX_COMB_HARMONICS`] mesh harmonics below 0.45 fs: harmonic `h` adds `w_h c_h`, with
//!    `c_h = ln(prominence / PRESENT_PROMINENCE)`, zero below [`PRESENT_PROMINENCE`], and
//!    `w_h = 1 / sqrt(h)`. On a log scale a comb gains more from explaining one more line than
//!    from one line being stronger, so one noise or interference peak cannot win (and a comb
//!    needs [`MIN_COMB_LINES`] lines to compete at all). Strength still counts: a cracked
//!    pinion puts lines at every shaft harmonic `k f`, so a comb at `m f / T` (every `m`-th
//!    shaft harmonic) explains as many lines as the mesh comb, only weaker ones. The falling
//!    weights reject the octave errors a wide range admits: at `f / 2` the true lines are the
//!    even harmonics (smaller weights) and the odd ones are noise, at `2 f` only the even true
//!    lines are explained.
//! 3. **Credibility.** The winner must explain at least [`MIN_COMB_LINES`] lines, the strongest
//!    of them [`MIN_LINE_PROMINENCE`] times above its floor; otherwise [`SpeedError::NoMeshLine`]
//!    (white noise at every speed of the range stays below a prominence of about 15). When its
//!    lines all sit at multiples `m h` (`m >= 2`) of its harmonics while at least two of the
//!    harmonics between are empty (below [`EMPTY_PROMINENCE`], so a weak line between keeps
//!    it quiet), the estimate says so ([`SpeedEstimate::sub_multiple`]): on a steady record
//!    those are the mesh lines of a shaft at `m` times the comb's speed, outside the range
//!    (inside it, that comb would have won). The empty harmonics sit at fractional shaft
//!    orders when `T` is not a multiple of `m`, so no gear fault fills them; when it is, a
//!    crack's shaft harmonics can, and such a record is read as before. Likewise, for a pinion
//!    of an odd tooth count, when the halves between its harmonics hold a credible comb of
//!    lines too (they sit at half-integer shaft orders, which no pinion fault fills), the comb
//!    is most likely at twice the shaft's speed ([`SpeedEstimate::half_speed`]). Either way
//!    the caller refuses or warns ([`SpeedEstimate::multiple_refusal`]) rather than average
//!    the record at a multiple or fraction of its speed unsaid; a drifting record's smeared
//!    lines can show the same patterns at a comb off its mean speed, so only the caller, who
//!    checks the drift, can tell.
//! 4. **Refinement.** Each channel refines the comb's speed with
//!    [`super::synchronous::refine_shaft_speed`] (4x padding, parabolic interpolation, to about
//!    1e-6), and the channels' speeds are averaged.
//!
//! [`tachometer_speed`] reads a once-per-revolution channel instead: rising edges through
//! mid-range with hysteresis, the period by a least-squares line through the edge times.

use thiserror::Error;

use super::spectrum::PaddedSpectrum;
use super::synchronous::{line_speed_in, MAX_HARMONIC_FRACTION};

/// Half-width of the search around a given speed, relative (a nameplate speed is rarely further
/// off than motor slip, a few per cent).
pub const GIVEN_SEARCH_FRACTION: f64 = 0.10;

/// How far a model's trained speed range is widened on each side when no speed is given,
/// relative to its ends.
pub const TRAINED_RANGE_WIDENING: f64 = 0.20;

/// Mesh harmonics a candidate speed is scored over.
pub const MAX_COMB_HARMONICS: usize = 10;

/// Prominence (power over the local floor) from which a line counts in a comb.
pub const PRESENT_PROMINENCE: f64 = 10.0;

/// Prominence the strongest line of the winning comb needs for the estimate to be credible.
pub const MIN_LINE_PROMINENCE: f64 = 30.0;

/// Prominence below which a harmonic counts as empty for [`SpeedEstimate::sub_multiple`]:
/// half of [`PRESENT_PROMINENCE`], so a weak line there (not quite present) is not taken for
/// a gap. Noise reaches it in about one harmonic in ten on one channel (three bins of
/// exponential powers over their median), far less on two averaged channels.
pub const EMPTY_PROMINENCE: f64 = 0.5 * PRESENT_PROMINENCE;

/// Power, relative to the comb's strongest line, from which a line counts as a mesh line
/// when the pattern of a comb's lines is judged ([`SpeedEstimate::sub_multiple`],
/// [`SpeedEstimate::half_speed`]): 30 dB. A shaft at a multiple or a fraction of the comb's
/// speed puts mesh harmonics within a few tens of dB of each other; a noise-free record shows
/// leakage 90 dB below its lines, yet far above its floor.
pub const STRONG_LINE_RATIO: f64 = 1e-3;

/// Power, relative to the comb's strongest line, below which a harmonic also counts as empty
/// (for a noise-free record, whose floor is leakage): 50 dB.
pub const EMPTY_LINE_RATIO: f64 = 1e-5;

/// Mesh lines the winning comb must explain (one line could be any tone).
pub const MIN_COMB_LINES: usize = 2;

/// Bins per block of the noise-floor median.
pub const FLOOR_BLOCK_BINS: usize = 256;

/// Fewest samples a record needs for a speed estimate.
pub const MIN_SAMPLES: usize = 256;

/// Hysteresis of the tachometer's edge detector, as a fraction of its range on each side of the
/// mid level.
pub const TACHOMETER_HYSTERESIS: f64 = 0.1;

/// Where to look for the speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpeedPrior {
    /// A given speed, Hz: searched within [`GIVEN_SEARCH_FRACTION`] of it.
    Given(f64),
    /// A range of speeds, Hz.
    Range {
        /// Lowest speed searched, Hz.
        lo_hz: f64,
        /// Highest speed searched, Hz.
        hi_hz: f64,
    },
}

impl SpeedPrior {
    /// The range a model trained on `trained_hz` ([lo, hi]) searches when no speed is given:
    /// widened by [`TRAINED_RANGE_WIDENING`] on each side. `None` for an unknown range ([0, 0]):
    /// a guess over all speeds would take any tone for a mesh line.
    pub fn from_trained(trained_hz: [f64; 2]) -> Option<Self> {
        let [lo, hi] = trained_hz;
        (lo > 0.0 && hi >= lo && hi.is_finite()).then_some(SpeedPrior::Range {
            lo_hz: lo * (1.0 - TRAINED_RANGE_WIDENING),
            hi_hz: hi * (1.0 + TRAINED_RANGE_WIDENING),
        })
    }

    /// The searched speeds, Hz.
    pub fn range_hz(self) -> (f64, f64) {
        match self {
            SpeedPrior::Given(f) => (
                f * (1.0 - GIVEN_SEARCH_FRACTION),
                f * (1.0 + GIVEN_SEARCH_FRACTION),
            ),
            SpeedPrior::Range { lo_hz, hi_hz } => (lo_hz, hi_hz),
        }
    }
}

/// A speed found in a record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedEstimate {
    /// The pinion shaft speed, refined, Hz.
    pub shaft_speed_hz: f64,
    /// The comb's speed before refinement, Hz.
    pub comb_hz: f64,
    /// Prominence of the comb's strongest line over its local noise floor.
    pub prominence: f64,
    /// Mesh lines the comb explains (of [`Self::harmonics`]).
    pub lines: usize,
    /// Mesh harmonics the comb was scored over.
    pub harmonics: usize,
    /// `Some(m)`: the lines fill only the comb's harmonics that are multiples of `m >= 2`,
    /// and at least two of the harmonics between are empty (stage 3).
    pub sub_multiple: Option<u32>,
    /// The halves between the comb's harmonics (odd multiples of half its mesh frequency)
    /// hold a credible comb of lines of their own, for a pinion of an odd tooth count
    /// (stage 3): the comb is most likely at twice the shaft's speed.
    pub half_speed: bool,
}

impl SpeedEstimate {
    /// Why this estimate, searched with `prior`, is most likely not the shaft's speed but a
    /// multiple or a fraction of it: its lines are those of a shaft [`Self::sub_multiple`]
    /// times faster, above the searched range, or of one at half its speed
    /// ([`Self::half_speed`]), below it. `None` for any other estimate.
    pub fn multiple_refusal(&self, prior: SpeedPrior) -> Option<SpeedError> {
        let (lo_hz, hi_hz) = prior.range_hz();
        let faster = self.sub_multiple.and_then(|multiple| {
            let likely_hz = f64::from(multiple) * self.shaft_speed_hz;
            (likely_hz > hi_hz).then_some(SpeedError::SubMultiple {
                lo_hz,
                hi_hz,
                comb_hz: self.comb_hz,
                multiple,
                likely_hz,
            })
        });
        let likely_hz = 0.5 * self.shaft_speed_hz;
        let slower = (self.half_speed && likely_hz < lo_hz).then_some(SpeedError::HalfSpeed {
            lo_hz,
            hi_hz,
            comb_hz: self.comb_hz,
            likely_hz,
        });
        faster.or(slower)
    }
}

/// Why no speed could be read from a record.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SpeedError {
    /// No comb of mesh lines stands credibly above the noise anywhere in the range.
    #[error(
        "no credible mesh line found for a shaft speed from {lo_hz:.3} to {hi_hz:.3} Hz: the \
         best comb explains {lines} line(s), the strongest {prominence:.1} times above the \
         noise floor (needed: {MIN_COMB_LINES} lines, one {MIN_LINE_PROMINENCE} times above)"
    )]
    NoMeshLine {
        /// Lowest speed searched, Hz.
        lo_hz: f64,
        /// Highest speed searched, Hz.
        hi_hz: f64,
        /// Prominence of the best comb's strongest line.
        prominence: f64,
        /// Lines the best comb explains.
        lines: usize,
    },
    /// The range holds no speed whose mesh frequency is below 0.45 of the sample rate.
    #[error(
        "no shaft speed from {lo_hz:.3} to {hi_hz:.3} Hz puts the mesh frequency \
         ({teeth} x speed) below 0.45 of the sample rate {sample_rate_hz} Hz"
    )]
    BadRange {
        /// Lowest speed asked for, Hz.
        lo_hz: f64,
        /// Highest speed asked for, Hz.
        hi_hz: f64,
        /// Pinion teeth.
        teeth: u32,
        /// Sample rate, Hz.
        sample_rate_hz: f64,
    },
    /// The record is too short for a spectrum that resolves the mesh lines.
    #[error("{samples} samples are too few to estimate the shaft speed (at least {MIN_SAMPLES})")]
    TooShort {
        /// Samples given.
        samples: usize,
    },
    /// The best comb's lines sit only at every `multiple`-th of its harmonics: the record's
    /// shaft most likely turns `multiple` times faster, outside the searched range
    /// ([`SpeedEstimate::multiple_refusal`]).
    #[error(
        "the mesh lines found sit only at the harmonics of a comb at {comb_hz:.3} Hz that are \
         multiples of {multiple}, so they are most likely those of a shaft turning at \
         {likely_hz:.3} Hz, outside the searched {lo_hz:.3} to {hi_hz:.3} Hz"
    )]
    SubMultiple {
        /// Lowest speed searched, Hz.
        lo_hz: f64,
        /// Highest speed searched, Hz.
        hi_hz: f64,
        /// The best comb's speed, Hz.
        comb_hz: f64,
        /// The step between the harmonics holding lines.
        multiple: u32,
        /// `multiple` x `comb_hz`, Hz.
        likely_hz: f64,
    },
    /// Lines stand halfway between the best comb's harmonics too: the record's shaft most
    /// likely turns at half the comb's speed, below the searched range
    /// ([`SpeedEstimate::multiple_refusal`]).
    #[error(
        "the record holds mesh lines halfway between the harmonics of the comb found at \
         {comb_hz:.3} Hz as well, so they are most likely those of a shaft turning at \
         {likely_hz:.3} Hz, below the searched {lo_hz:.3} to {hi_hz:.3} Hz"
    )]
    HalfSpeed {
        /// Lowest speed searched, Hz.
        lo_hz: f64,
        /// Highest speed searched, Hz.
        hi_hz: f64,
        /// The best comb's speed, Hz.
        comb_hz: f64,
        /// Half the estimated speed, Hz.
        likely_hz: f64,
    },
    /// A tachometer channel holds fewer than two rising edges (not one whole revolution).
    #[error(
        "the tachometer channel has {edges} rising edge(s) through mid-range; at least two \
         (one whole revolution) are needed"
    )]
    NoPulses {
        /// Edges found.
        edges: usize,
    },
}

/// The pinion speed of a record from its mesh lines, refined (see the module docs). `channels`
/// share one shaft and one sample rate; `teeth` is the pinion's tooth count.
pub fn estimate_shaft_speed(
    channels: &[&[f64]],
    sample_rate_hz: f64,
    teeth: u32,
    prior: SpeedPrior,
) -> Result<SpeedEstimate, SpeedError> {
    estimate_shaft_speed_in(&spectra_of(channels)?, sample_rate_hz, teeth, prior)
}

/// [`estimate_shaft_speed`] from the channels' spectra ([`spectra_of`]).
pub fn estimate_shaft_speed_in(
    spectra: &[PaddedSpectrum],
    sample_rate_hz: f64,
    teeth: u32,
    prior: SpeedPrior,
) -> Result<SpeedEstimate, SpeedError> {
    let comb = mesh_comb_speed_in(spectra, sample_rate_hz, teeth, prior)?;
    let refined = spectra
        .iter()
        .map(|s| line_speed_in(s, sample_rate_hz, comb.comb_hz, teeth))
        .sum::<f64>()
        / spectra.len() as f64;
    Ok(SpeedEstimate {
        shaft_speed_hz: refined,
        ..comb
    })
}

/// Stages 1-3 of [`estimate_shaft_speed`] without the refinement: the comb's speed, to about
/// 1e-4 (`shaft_speed_hz` = `comb_hz`). For a caller that refines each channel itself (the
/// synchronous average does).
pub fn mesh_comb_speed(
    channels: &[&[f64]],
    sample_rate_hz: f64,
    teeth: u32,
    prior: SpeedPrior,
) -> Result<SpeedEstimate, SpeedError> {
    mesh_comb_speed_in(&spectra_of(channels)?, sample_rate_hz, teeth, prior)
}

/// The spectra the speed stages read, one per channel, all over the shortest channel's length;
/// [`SpeedError::TooShort`] below [`MIN_SAMPLES`].
pub fn spectra_of(channels: &[&[f64]]) -> Result<Vec<PaddedSpectrum>, SpeedError> {
    let n = channels.iter().map(|c| c.len()).min().unwrap_or(0);
    if n < MIN_SAMPLES {
        return Err(SpeedError::TooShort { samples: n });
    }
    Ok(channels
        .iter()
        .map(|x| PaddedSpectrum::of(&x[..n]))
        .collect())
}

/// [`mesh_comb_speed`] from the channels' spectra, all of one length (as [`spectra_of`] makes
/// them).
pub fn mesh_comb_speed_in(
    spectra: &[PaddedSpectrum],
    sample_rate_hz: f64,
    teeth: u32,
    prior: SpeedPrior,
) -> Result<SpeedEstimate, SpeedError> {
    let n = spectra.iter().map(|s| s.samples).min().unwrap_or(0);
    if n < MIN_SAMPLES {
        return Err(SpeedError::TooShort { samples: n });
    }
    let (lo_asked, hi_asked) = prior.range_hz();
    let t = f64::from(teeth);
    let hi_hz = hi_asked.min(MAX_HARMONIC_FRACTION * sample_rate_hz / t);
    let lo_hz = lo_asked.max(f64::MIN_POSITIVE);
    if !(lo_hz.is_finite() && hi_hz.is_finite() && lo_hz <= hi_hz && teeth > 0) {
        return Err(SpeedError::BadRange {
            lo_hz: lo_asked,
            hi_hz: hi_asked,
            teeth,
            sample_rate_hz,
        });
    }
    debug_assert!(spectra.iter().all(|s| s.size == spectra[0].size));
    // The comb reads the 2x-padded spectrum: half the bins of the 4x one.
    let size = spectra[0].size / 2;
    let mut prominence = Prominence::new(spectra);
    let bin_hz = sample_rate_hz / size as f64;
    let best = best_comb(&mut prominence, bin_hz, sample_rate_hz, t, lo_hz, hi_hz);
    if best.lines < MIN_COMB_LINES || best.prominence < MIN_LINE_PROMINENCE {
        return Err(SpeedError::NoMeshLine {
            lo_hz,
            hi_hz,
            prominence: best.prominence,
            lines: best.lines,
        });
    }
    Ok(SpeedEstimate {
        shaft_speed_hz: best.speed_hz,
        comb_hz: best.speed_hz,
        prominence: best.prominence,
        lines: best.lines,
        harmonics: best.harmonics,
        sub_multiple: best.sub_multiple(),
        half_speed: best.half_speed(teeth),
    })
}

/// The best-scoring comb of a search.
#[derive(Debug, Clone, Copy, Default)]
struct Comb {
    speed_hz: f64,
    score: f64,
    prominence: f64,
    lines: usize,
    harmonics: usize,
    /// Prominence at harmonic `h + 1`, for `h < harmonics`.
    at_harmonic: [f64; MAX_COMB_HARMONICS],
    /// Prominence halfway between harmonics `h + 1/2`, for `h < harmonics`.
    at_half: [f64; MAX_COMB_HARMONICS],
}

impl Comb {
    /// A mesh line for judging the comb's pattern: present, and within
    /// [`STRONG_LINE_RATIO`] of the comb's strongest.
    fn strong(&self, q: f64) -> bool {
        q >= PRESENT_PROMINENCE && q >= STRONG_LINE_RATIO * self.prominence
    }

    /// No line at all: below [`EMPTY_PROMINENCE`], or [`EMPTY_LINE_RATIO`] below the strongest.
    fn empty(&self, q: f64) -> bool {
        q < EMPTY_PROMINENCE || q < EMPTY_LINE_RATIO * self.prominence
    }

    /// The largest `m >= 2` whose multiples hold every strong line (two at least), if at
    /// least two of the scored harmonics lie between them and all those are empty (stage 3).
    fn sub_multiple(&self) -> Option<u32> {
        let scored = &self.at_harmonic[..self.harmonics];
        let strong = || (1..).zip(scored).filter(|(_, &q)| self.strong(q));
        let m = strong().fold(0, |g, (h, _)| gcd(g, h));
        let mut between = (1..).zip(scored).filter(|(h, _)| m > 0 && h % m != 0);
        let gaps = between.clone().count();
        (m >= 2
            && strong().count() >= MIN_COMB_LINES
            && gaps >= 2
            && between.all(|(_, &q)| self.empty(q)))
        .then_some(m)
    }

    /// Whether the halves between the harmonics hold a credible comb of their own (as many
    /// lines, as strong, as a winning comb needs, each within [`STRONG_LINE_RATIO`] of the
    /// comb's strongest), for a pinion of `teeth` (stage 3). Only for an odd
    /// tooth count: the halves then sit at half-integer shaft orders, which no pinion fault
    /// fills; for an even one a crack's shaft harmonics sit there.
    fn half_speed(&self, teeth: u32) -> bool {
        let halves = &self.at_half[..self.harmonics];
        let strongest = halves.iter().copied().fold(0.0, f64::max);
        teeth % 2 == 1
            && halves.iter().filter(|&&q| self.strong(q)).count() >= MIN_COMB_LINES
            && strongest >= MIN_LINE_PROMINENCE
    }
}

/// Greatest common divisor (`gcd(0, b) = b`, so a fold from 0 starts at the first value).
fn gcd(a: u32, b: u32) -> u32 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// Scores every candidate speed in [lo_hz, hi_hz] over the prominence spectrum (stage 2).
///
/// Harmonic by harmonic rather than candidate by candidate: only a bin holding a line adds to
/// a score, and the candidates whose harmonic falls in that bin form one run of the grid, so
/// the search touches the few loud bins instead of every candidate's every harmonic (that was
/// a third of the speed stage). Each score gains its harmonics' terms in the same order as
/// [`CombGrid::comb_at`] adds them, so the winner and its score are the same bits as scoring
/// each candidate in turn. The scores take 9 bytes a candidate: 240 kB for a 1 s record over
/// 20-42 Hz, 16 MB for the longest record a request may hold (1.2 M samples), the size of half
/// of one channel's spectrum.
fn best_comb(
    prominence: &mut Prominence<'_>,
    bin_hz: f64,
    sample_rate_hz: f64,
    teeth: f64,
    lo_hz: f64,
    hi_hz: f64,
) -> Comb {
    let grid = CombGrid::new(
        prominence.len(),
        bin_hz,
        sample_rate_hz,
        teeth,
        lo_hz,
        hi_hz,
    );
    let (score, lines) = grid.scores(prominence);
    // A comb of one line is any tone: it competes only while no comb has two.
    let rank = |i: usize| (usize::from(lines[i]) >= MIN_COMB_LINES, score[i]);
    let best = (1..grid.candidates).fold(0, |best, i| if rank(i) > rank(best) { i } else { best });
    grid.comb_at(best, prominence)
}

/// Weight of harmonic `h + 1` in a comb's score.
fn harmonic_weight(h: usize) -> f64 {
    1.0 / ((h + 1) as f64).sqrt()
}

/// The candidate speeds of a search: `lo_hz + i step` for `i < candidates` (the last one capped
/// at `hi_hz`), the step moving the highest harmonic by half a bin.
struct CombGrid {
    lo_hz: f64,
    hi_hz: f64,
    step: f64,
    candidates: usize,
    teeth: f64,
    bin_hz: f64,
    /// Harmonics at or above this frequency are not scored, Hz.
    limit_hz: f64,
    /// Highest bin read as a line's centre (its right neighbour is the spectrum's last).
    last: usize,
}

impl CombGrid {
    fn new(
        bins: usize,
        bin_hz: f64,
        sample_rate_hz: f64,
        teeth: f64,
        lo_hz: f64,
        hi_hz: f64,
    ) -> Self {
        let step = 0.5 * bin_hz / (MAX_COMB_HARMONICS as f64 * teeth);
        Self {
            lo_hz,
            hi_hz,
            step,
            candidates: ((hi_hz - lo_hz) / step).ceil() as usize + 1,
            teeth,
            bin_hz,
            limit_hz: MAX_HARMONIC_FRACTION * sample_rate_hz,
            last: bins.saturating_sub(2),
        }
    }

    /// Candidate `i`'s speed, Hz.
    fn speed_hz(&self, i: usize) -> f64 {
        (self.lo_hz + i as f64 * self.step).min(self.hi_hz)
    }

    /// Harmonic `h + 1` of candidate `i`, Hz (rising with `i` and with `h`).
    fn line_hz(&self, h: usize, i: usize) -> f64 {
        (h + 1) as f64 * self.teeth * self.speed_hz(i)
    }

    /// The bin nearest harmonic `h + 1` of candidate `i` (never falling as `i` rises). Line
    /// frequencies are positive, so `+ 0.5` then truncation rounds (a libm call per harmonic
    /// and candidate was a tenth of the search).
    fn bin(&self, h: usize, i: usize) -> usize {
        self.nearest_bin(self.line_hz(h, i))
    }

    /// The bin nearest a positive frequency `hz`, within the bins a line is read at.
    fn nearest_bin(&self, hz: f64) -> usize {
        ((hz / self.bin_hz + 0.5) as usize).clamp(1, self.last)
    }

    /// How many candidates, from the first, have harmonic `h + 1` below the limit.
    fn below_limit(&self, h: usize) -> usize {
        let (mut lo, mut hi) = (0, self.candidates);
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if self.line_hz(h, mid) < self.limit_hz {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// The first candidate below `end` whose harmonic `h + 1` falls in bin `k` or above (`end`
    /// if none): guessed by inverting [`Self::bin`], then stepped to the exact boundary.
    fn first_at(&self, h: usize, k: usize, end: usize) -> usize {
        let guess = ((k as f64 - 0.5) * self.bin_hz / ((h + 1) as f64 * self.teeth) - self.lo_hz)
            / self.step;
        let mut i = if guess > 0.0 {
            (guess.ceil() as usize).min(end)
        } else {
            0
        };
        while i > 0 && self.bin(h, i - 1) >= k {
            i -= 1;
        }
        while i < end && self.bin(h, i) < k {
            i += 1;
        }
        i
    }

    /// Every candidate's score and count of lines, harmonic by harmonic (see [`best_comb`]):
    /// the terms of the bins holding a line, each added over its run of candidates.
    fn scores(&self, prominence: &mut Prominence<'_>) -> (Vec<f64>, Vec<u8>) {
        let mut score = vec![0.0; self.candidates];
        let mut lines = vec![0u8; self.candidates];
        let mut loud = Vec::new();
        for h in 0..MAX_COMB_HARMONICS {
            let end = self.below_limit(h);
            if end == 0 {
                break;
            }
            let weight = harmonic_weight(h);
            let (first, last) = (self.bin(h, 0), self.bin(h, end - 1));
            loud.clear();
            prominence.loud_bins(first - 1, last + 1, &mut loud);
            // A bin is scored when it or a neighbour is loud; `next` keeps each bin once.
            let mut next = first;
            for &l in &loud {
                for k in l.saturating_sub(1).max(next)..=(l + 1).min(last) {
                    let term = weight
                        * (CombGrid::line_prominence(prominence, k) / PRESENT_PROMINENCE).ln();
                    let run = self.first_at(h, k, end)..self.first_at(h, k + 1, end);
                    score[run.clone()].iter_mut().for_each(|s| *s += term);
                    lines[run].iter_mut().for_each(|n| *n += 1);
                    next = k + 1;
                }
            }
        }
        (score, lines)
    }

    /// The strongest prominence of bin `k` and its neighbours: a line's, wherever it falls
    /// between bins.
    fn line_prominence(prominence: &mut Prominence<'_>, k: usize) -> f64 {
        prominence
            .at(k - 1)
            .max(prominence.at(k))
            .max(prominence.at(k + 1))
    }

    /// Candidate `i` scored over its harmonics in turn.
    fn comb_at(&self, i: usize, prominence: &mut Prominence<'_>) -> Comb {
        let mut comb = Comb {
            speed_hz: self.speed_hz(i),
            ..Comb::default()
        };
        for h in 0..MAX_COMB_HARMONICS {
            if self.line_hz(h, i) >= self.limit_hz {
                break;
            }
            let q = Self::line_prominence(prominence, self.bin(h, i));
            comb.harmonics += 1;
            if q >= PRESENT_PROMINENCE {
                comb.lines += 1;
                comb.score += harmonic_weight(h) * (q / PRESENT_PROMINENCE).ln();
            }
            comb.at_harmonic[h] = q;
            comb.prominence = comb.prominence.max(q);
        }
        for h in 0..comb.harmonics {
            let half_hz = (h as f64 + 0.5) * self.teeth * comb.speed_hz;
            comb.at_half[h] = Self::line_prominence(prominence, self.nearest_bin(half_hz));
        }
        comb
    }
}

/// The channels' mean prominence: each one's Hann-windowed, 2x zero-padded power spectrum
/// over its local noise floor, the median of each block of [`FLOOR_BLOCK_BINS`] bins. A block
/// is normalised when the comb first reads it: a search around a given speed reads about half
/// of them (the floors' medians were a third of the speed stage).
struct Prominence<'s> {
    spectra: &'s [PaddedSpectrum],
    values: Vec<f64>,
    done: Vec<bool>,
    /// One block of one channel, sorted in part for its median.
    block: Vec<u64>,
}

impl<'s> Prominence<'s> {
    fn new(spectra: &'s [PaddedSpectrum]) -> Self {
        let bins = spectra.first().map_or(0, |s| s.size / 4);
        Self {
            spectra,
            values: vec![0.0; bins],
            done: vec![false; bins.div_ceil(FLOOR_BLOCK_BINS)],
            block: Vec::with_capacity(FLOOR_BLOCK_BINS),
        }
    }

    fn len(&self) -> usize {
        self.values.len()
    }

    /// The prominence of bin `k` (of the 2x-padded spectrum).
    fn at(&mut self, k: usize) -> f64 {
        self.ensure(k / FLOOR_BLOCK_BINS);
        self.values[k]
    }

    /// Appends the bins from `lo` to `hi` (inclusive) whose prominence reaches
    /// [`PRESENT_PROMINENCE`], in order.
    fn loud_bins(&mut self, lo: usize, hi: usize, out: &mut Vec<usize>) {
        for b in lo / FLOOR_BLOCK_BINS..=hi / FLOOR_BLOCK_BINS {
            self.ensure(b);
        }
        out.extend((lo..=hi).filter(|&k| self.values[k] >= PRESENT_PROMINENCE));
    }

    /// Normalises block `b` unless done.
    fn ensure(&mut self, b: usize) {
        if !self.done[b] {
            self.normalise(b);
            self.done[b] = true;
        }
    }

    /// Fills block `b`: every channel's power over its block median, averaged over channels.
    fn normalise(&mut self, b: usize) {
        let range = b * FLOOR_BLOCK_BINS..((b + 1) * FLOOR_BLOCK_BINS).min(self.values.len());
        let count = self.spectra.len() as f64;
        for s in self.spectra {
            // The even bins of the 4x spectrum (`PaddedSpectrum::half_padded`), as a slice
            // walk the compiler unrolls (the iterator's steps were a tenth of the stage).
            let padded = &s.power[2 * range.start..2 * range.end];
            let power = || padded.chunks_exact(2).map(|pair| pair[0]);
            // Powers are sums of squares (+0 or positive), whose bit patterns sort as they do.
            self.block.clear();
            self.block.extend(power().map(f64::to_bits));
            let mid = self.block.len() / 2;
            let floor = f64::from_bits(*self.block.select_nth_unstable(mid).1);
            // A silent block (all zeros) has no noise to stand above.
            let floor = if floor > 0.0 { floor } else { f64::INFINITY };
            for (v, p) in self.values[range.clone()].iter_mut().zip(power()) {
                *v += p / floor / count;
            }
        }
    }
}

/// A shaft speed read from a tachometer channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TachometerSpeed {
    /// Mean shaft speed over the whole pulses, Hz.
    pub shaft_speed_hz: f64,
    /// Rising edges found (revolutions + 1).
    pub edges: usize,
}

/// The mean shaft speed of a once-per-revolution tachometer channel (pulses or a square wave,
/// any unit): rising edges through the mid level of its range, armed [`TACHOMETER_HYSTERESIS`]
/// of the range below it and fired as far above (so noise on a level does not count twice),
/// each placed by linear interpolation at the mid-level crossing; the period is the slope of
/// a least-squares line through the edge times, which averages the sampling jitter of every
/// edge instead of only the first and last.
pub fn tachometer_speed(
    samples: &[f64],
    sample_rate_hz: f64,
) -> Result<TachometerSpeed, SpeedError> {
    let (lo, hi) = samples
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    let range = hi - lo;
    if !(range.is_finite() && range > 0.0) {
        return Err(SpeedError::NoPulses { edges: 0 });
    }
    let mid = lo + 0.5 * range;
    let (arm, fire) = (
        mid - TACHOMETER_HYSTERESIS * range,
        mid + TACHOMETER_HYSTERESIS * range,
    );
    let mut edges = Vec::new();
    let mut armed = false;
    // Index of the last sample below the mid level while armed: the crossing lies after it.
    let mut below = 0;
    for (i, &v) in samples.iter().enumerate() {
        if v < arm {
            armed = true;
        }
        if armed && v < mid {
            below = i;
        }
        if armed && v >= fire {
            armed = false;
            let (a, b) = (samples[below], samples[below + 1]);
            let frac = if b > a { (mid - a) / (b - a) } else { 0.0 };
            edges.push(below as f64 + frac.clamp(0.0, 1.0));
        }
    }
    if edges.len() < 2 {
        return Err(SpeedError::NoPulses { edges: edges.len() });
    }
    let period_samples = slope(&edges);
    Ok(TachometerSpeed {
        shaft_speed_hz: sample_rate_hz / period_samples,
        edges: edges.len(),
    })
}

/// Least-squares slope of `y` against its index.
fn slope(y: &[f64]) -> f64 {
    let n = y.len() as f64;
    let mean_i = (n - 1.0) / 2.0;
    let mean_y = y.iter().sum::<f64>() / n;
    let (mut num, mut den) = (0.0, 0.0);
    for (i, v) in y.iter().enumerate() {
        let di = i as f64 - mean_i;
        num += di * (v - mean_y);
        den += di * di;
    }
    num / den
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every bin's prominence the plain way: each channel's 2x spectrum normalised block by
    /// block, in full, then averaged over the channels.
    fn every_bin(spectra: &[PaddedSpectrum]) -> Vec<f64> {
        let mut mean = vec![0.0; spectra[0].size / 4];
        for s in spectra {
            let mut power: Vec<f64> = s.half_padded().collect();
            for chunk in power.chunks_mut(FLOOR_BLOCK_BINS) {
                let mut block = chunk.to_vec();
                let mid = block.len() / 2;
                let floor = *block.select_nth_unstable_by(mid, f64::total_cmp).1;
                let floor = if floor > 0.0 { floor } else { f64::INFINITY };
                chunk.iter_mut().for_each(|p| *p /= floor);
            }
            for (m, p) in mean.iter_mut().zip(power) {
                *m += p / spectra.len() as f64;
            }
        }
        mean
    }

    /// The search the plain way: every candidate scored over its harmonics in turn (by
    /// `comb_at`, the search's former inner loop without its memo of bins), the first of the
    /// best kept.
    fn every_candidate(prominence: &mut Prominence<'_>, grid: &CombGrid) -> Comb {
        let rank = |c: &Comb| (c.lines >= MIN_COMB_LINES, c.score);
        let mut best = grid.comb_at(0, prominence);
        for i in 1..grid.candidates {
            let comb = grid.comb_at(i, prominence);
            if rank(&comb) > rank(&best) {
                best = comb;
            }
        }
        best
    }

    /// A record at 20 kHz: the mesh lines of `speed_hz` (19 teeth) with `shaft` lines at every
    /// shaft harmonic, over pseudo-random noise.
    fn mesh_record(speed_hz: f64, shaft: f64, noise: f64, n: usize, seed: u64) -> Vec<f64> {
        let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        (0..n)
            .map(|t| {
                let time = t as f64 / 20_000.0;
                let mesh: f64 = (1..=8)
                    .map(|h| {
                        (std::f64::consts::TAU * (19 * h) as f64 * speed_hz * time).sin() / h as f64
                    })
                    .sum();
                let sidebands: f64 = (1..150)
                    .map(|k| (std::f64::consts::TAU * k as f64 * speed_hz * time + k as f64).sin())
                    .sum();
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                mesh + shaft * sidebands + noise * u
            })
            .collect()
    }

    #[test]
    fn the_harmonic_major_search_finds_the_same_comb_as_scoring_every_candidate() {
        let cases = [
            (30.0, 0.0, 1.0, 20_000, 20.0, 42.0),
            (33.3, 0.02, 3.0, 12_000, 20.0, 42.0),
            (27.1, 0.0, 20.0, 5_000, 24.0, 30.0),
            (50.0, 0.0, 0.5, 8_000, 20.0, 42.0),
            (40.0, 0.05, 0.2, 4_000, 36.0, 44.0),
            (30.0, 0.0, 1e3, 6_000, 20.0, 42.0),
        ];
        for (i, (speed, shaft, noise, n, lo, hi)) in cases.into_iter().enumerate() {
            let x = mesh_record(speed, shaft, noise, n, i as u64);
            let y = mesh_record(speed, shaft, 1.5 * noise, n, 100 + i as u64);
            let spectra = [PaddedSpectrum::of(&x), PaddedSpectrum::of(&y)];
            let bin_hz = 20_000.0 / (spectra[0].size / 2) as f64;
            let mut prominence = Prominence::new(&spectra);
            let fast = best_comb(&mut prominence, bin_hz, 20_000.0, 19.0, lo, hi);
            let grid = CombGrid::new(prominence.len(), bin_hz, 20_000.0, 19.0, lo, hi);
            let plain = every_candidate(&mut Prominence::new(&spectra), &grid);
            let bits = |c: &Comb| {
                (
                    c.speed_hz.to_bits(),
                    c.score.to_bits(),
                    c.prominence.to_bits(),
                    c.lines,
                    c.harmonics,
                    c.at_harmonic.map(f64::to_bits),
                    c.at_half.map(f64::to_bits),
                )
            };
            assert_eq!(bits(&fast), bits(&plain), "case {i}: {fast:?} vs {plain:?}");
            // Every candidate, not only the winner (a line lost at a run's edge rarely moves
            // the winner, which sits on the peaks).
            let (score, lines) = grid.scores(&mut Prominence::new(&spectra));
            let mut each = Prominence::new(&spectra);
            for c in 0..grid.candidates {
                let comb = grid.comb_at(c, &mut each);
                assert_eq!(
                    (score[c].to_bits(), usize::from(lines[c])),
                    (comb.score.to_bits(), comb.lines),
                    "case {i}, candidate {c}"
                );
            }
            assert!(grid.candidates > 1000, "case {i}");
            assert!(noise > 3.0 || fast.lines >= 4, "case {i}: {fast:?}");
        }
    }

    #[test]
    fn prominence_read_in_any_order_equals_the_full_normalisation() {
        let channel = |phase: f64| -> Vec<f64> {
            (0..3000)
                .map(|t| {
                    let a = 0.19 * t as f64 + phase;
                    a.sin() + 0.2 * (2.0 * a).cos() + 1e-3 * ((t * t) % 17) as f64
                })
                .collect()
        };
        let spectra = [
            PaddedSpectrum::of(&channel(0.3)),
            PaddedSpectrum::of(&channel(1.1)),
        ];
        let want = every_bin(&spectra);
        let mut lazy = Prominence::new(&spectra);
        assert_eq!(lazy.len(), want.len());
        // Backwards and strided, so blocks are filled out of order.
        for k in (0..want.len()).rev().step_by(7).chain(0..want.len()) {
            assert_eq!(lazy.at(k).to_bits(), want[k].to_bits(), "bin {k}");
        }
        let zeros = [PaddedSpectrum::of(&vec![0.0; 3000])];
        let mut lazy = Prominence::new(&zeros);
        assert!((0..lazy.len()).all(|k| lazy.at(k) == 0.0));
    }
}
