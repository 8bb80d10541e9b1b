//! Which shaft speed a record is diagnosed at: the stage between the input contract and the
//! synchronous average.
//!
//! The synchronous average and the gear indicators need the speed to about 1e-5; a speed off by
//! 1 % made every record look cracked, with a 200 (issue 14). So, for a model with a sample rate
//! that uses the speed (gear indicators or the synchronous average):
//! - a **tachometer** channel gives it (source `tachometer`); the mesh lines are a cross-check,
//!   a warning if they disagree by more than [`MAX_SPEED_CORRECTION`];
//! - a **given** speed is searched around ([`SpeedPrior::Given`], +-10 %): within
//!   [`MAX_SPEED_CORRECTION`] of the record's mesh lines it is kept and refined per channel by
//!   the synchronous step (source `given`, or `refined` if that moved it); farther off, the
//!   record's speed wins, with a warning naming both (source `estimated`), unless the record's
//!   lines make a comb at the given speed too, as long as the stronger one, nearly as strong
//!   and not its shaft harmonics (another machine's mesh outscored the record's own): then the
//!   given speed is kept, with a warning naming the other comb;
//! - **no speed**: the model's trained range widened by 20 % is searched (source `estimated`);
//!   a model that knows no trained range refuses (`MissingShaftSpeed`) rather than guess. When
//!   that speed's parts drift or no comb is credible, and most parts, each searched over the
//!   range, agree on another speed, a drifting record is searched near theirs, with a warning
//!   (`Search::read_speed`: a drift smears a long record's lines into a 3/2 comb).
//!
//! A record in which no credible comb of mesh lines is found is refused (`NoMeshLine`, 422;
//! a drifting one sent without its speed may be read from its parts, above): a verdict at an
//! unverified speed could be confidently wrong. So is a record read from its
//! lines alone (source `estimated`) that is steady, checked over its parts or too short to be
//! checked (under 2 x [`MIN_DRIFT_PART_S`]; a longer one with fewer than two parts of credible
//! lines gets the warning), and whose lines fill only every m-th harmonic of
//! the comb found (the lines of a shaft m times faster, once averaged over m revolutions at a
//! fraction of its speed with no warning), or, for a pinion of an odd tooth count, stand
//! halfway between them too (a shaft at half the comb's speed):
//! [`SpeedEstimate::multiple_refusal`]. A given speed the lines confirm or a tachometer's
//! keeps its answer, with that reason as a warning; a drifting record is order-tracked (its
//! smeared lines can show the pattern at a comb off its mean speed; a record too short to be
//! checked is too short for that smear).
//!
//! A record whose speed drifts, the mesh lines of its parts (up to four), each searched around
//! the chosen speed, giving speeds more than [`MAX_SPEED_DRIFT`] apart (a +-2 % fluctuation made
//! every healthy record read cracked), is order-tracked by the synchronous step
//! ([`PreparedRecord::drift`]) and diagnosed at its mean speed; it is refused (`SpeedDrift`,
//! 422) beyond [`MAX_TRACKED_DRIFT`] or for a model without the synchronous average, and
//! (`SpeedNotTracked`) when tracking fails (checked after the step, in `diagnose.rs`). Records
//! shorter than 2 x [`MIN_DRIFT_PART_S`] are not checked; a fluctuation faster than the parts
//! (several periods per part) is not seen. A model in per-sample units keeps the old rules: the
//! given speed, as given.

use std::cell::OnceCell;

use super::contract::PreparedRecord;
use super::request::DiagnoseError;
use super::response::{ShaftSpeed, SpeedDrift, SpeedSource};
use crate::features::spectrum::PaddedSpectrum;
use crate::features::speed::{
    estimate_shaft_speed_in, spectra_of, SpeedError, SpeedEstimate, SpeedPrior,
};
use crate::features::synchronous::MAX_SPEED_CORRECTION;
use crate::features::ChannelNoise;
use crate::learn::model::DiagnosisModel;

/// The speed chosen before the synchronous average, and where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChosenSpeed {
    /// Speed handed to the synchronous step, Hz.
    pub hz: f64,
    /// Its source (`Given` may still become `Refined` there).
    pub source: SpeedSource,
    /// The request's speed.
    pub given_hz: Option<f64>,
}

impl ChosenSpeed {
    /// The speed the record was diagnosed at, once the synchronous step refined it per
    /// channel (`noise`, empty if nothing was averaged), with the record's `drift`.
    pub fn used(self, noise: &[ChannelNoise], drift: Option<SpeedDrift>) -> ShaftSpeed {
        let hz = averaged_speed_hz(noise).unwrap_or(self.hz);
        let source = match self.source {
            SpeedSource::Given if hz != self.hz => SpeedSource::Refined,
            other => other,
        };
        ShaftSpeed {
            hz,
            source,
            given_hz: self.given_hz,
            drift,
        }
    }
}

/// The mean of the channels' refined (or tracked) speeds, Hz; `None` if nothing was averaged.
pub(super) fn averaged_speed_hz(noise: &[ChannelNoise]) -> Option<f64> {
    (!noise.is_empty())
        .then(|| noise.iter().map(|n| n.shaft_speed_hz).sum::<f64>() / noise.len() as f64)
}

/// Largest relative difference of the speeds of a record's parts that still counts as one
/// steady speed. Steady records, clean to 5 dB, differ by about 1e-4 or less; a +-2 % sinusoidal
/// fluctuation over the record gives 2-3 % between its quarters, a 1 % ramp 0.75 %.
pub const MAX_SPEED_DRIFT: f64 = 0.003;

/// Largest drift between a record's parts that order tracking is trusted with: beyond it
/// the record is refused. Tracking follows a local speed up to 1.5 times the mean
/// (`features::order_tracking`), but the evaluation covers fluctuations of +-2 % (2-3 %
/// between parts), and parts 9 % apart were seen when the search had taken a wrong comb of
/// lines (`evaluate`, section 8, speed omitted).
pub const MAX_TRACKED_DRIFT: f64 = 0.05;

/// Shortest part, seconds, whose speed is measured: with less the estimate of a part is coarse.
pub const MIN_DRIFT_PART_S: f64 = 0.25;

/// At most this many parts (quarters: a sinusoid of one period per record, whatever its phase,
/// moves between them; halves miss one whose halves balance).
const MAX_DRIFT_PARTS: usize = 4;

/// Prominence of its strongest line, relative to the winning comb's, from which a comb at a
/// given speed stands for the record's own mesh ([`Search::comb_at_given`]): 10 dB. Another
/// machine's mesh is a peer of the record's own; the lines a clean record holds between its
/// mesh lines (the two shafts' harmonics, a crack's sidebands) are weaker.
const OWN_COMB_PROMINENCE: f64 = 0.1;

/// How close to a whole shaft order of the winning comb's speed a comb's mesh line may lie and
/// still be read as the winner's shaft harmonic ([`Search::comb_at_given`]): twice the
/// spread of two combs' speeds read to about 1e-4, at the twentieth order.
const SHAFT_ORDER_TOLERANCE: f64 = 0.02;

fn relative(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

impl DiagnosisModel {
    /// Chooses the record's speed (see the module docs), sets it in `record` and returns it;
    /// `None` when the model uses no speed and none was given.
    pub fn choose_shaft_speed(
        &self,
        record: &mut PreparedRecord,
    ) -> Result<Option<ChosenSpeed>, DiagnoseError> {
        let contract = self.input_contract();
        let config = &self.payload().feature_config;
        let given = record.shaft_speed_hz;
        let (Some(fs), true) = (
            contract.sample_rate_hz,
            contract.requires_shaft_speed || config.synchronous_average,
        ) else {
            return Ok(given.map(|hz| ChosenSpeed {
                hz,
                source: SpeedSource::Given,
                given_hz: Some(hz),
            }));
        };
        let teeth = config.pinion_teeth;
        let channels: Vec<&[f64]> = record.channels.iter().map(Vec::as_slice).collect();
        let search = Search {
            spectra: spectra_of(&channels),
            part_spectra: OnceCell::new(),
            channels,
            fs,
            teeth,
        };
        let mut warnings = Vec::new();
        // The parts' speeds around the chosen one, if choosing measured them already.
        let mut known_parts = None;
        let (chosen, doubt) = match (record.tachometer_hz, given) {
            (Some(tach), _) => (search.tachometer(tach, given, &mut warnings), None),
            (None, Some(g)) => search.around_given(g, &mut warnings)?,
            (None, None) => {
                let prior =
                    SpeedPrior::from_trained(contract.trained_speed_hz).ok_or_else(|| {
                        DiagnoseError::MissingShaftSpeed {
                            needed: format!(
                                "{}, and shaft_speed_hz or a tachometer channel (it knows no \
                             trained speed range to read the speed from the record in)",
                                contract.describe()
                            ),
                        }
                    })?;
                let (e, parts) = search.read_speed(prior, &mut warnings)?;
                let chosen = ChosenSpeed {
                    hz: e.shaft_speed_hz,
                    source: SpeedSource::Estimated,
                    given_hz: None,
                };
                known_parts = Some(parts);
                (chosen, e.multiple_refusal(prior))
            }
        };
        if f64::from(teeth) * chosen.hz >= fs / 2.0 {
            return Err(DiagnoseError::BadShaftSpeed {
                shaft_speed_hz: chosen.hz,
                pinion_teeth: teeth,
            });
        }
        let parts = known_parts.unwrap_or_else(|| search.parts(chosen.hz));
        let drift = drift_of(&parts);
        if let (Some(reason), None) = (doubt, drift) {
            // Steady over its parts, or too short for a drift to smear its lines into the
            // pattern (a 0.05 s window of a 50 Hz shaft read at 25 Hz came back cracked).
            let steady = parts.len() >= 2 || search.part_count() < 2;
            if chosen.source == SpeedSource::Estimated && steady {
                return Err(DiagnoseError::NoMeshLine { reason });
            }
            warnings.push(format!(
                "{reason}; the record is diagnosed at {:.4} Hz, so its verdict holds only if \
                 that is the shaft's speed",
                chosen.hz
            ));
        }
        if let Some(drift) = drift {
            if !config.synchronous_average {
                return Err(drift_error(drift, MAX_SPEED_DRIFT));
            }
            if drift.relative() > MAX_TRACKED_DRIFT {
                return Err(drift_error(drift, MAX_TRACKED_DRIFT));
            }
            warnings.push(format!(
                "the shaft speed changes within the record: the mesh lines of its {} parts give \
                 {:.4} to {:.4} Hz ({:.2} % apart); the record was averaged at uniform shaft \
                 angle (order tracking) and is diagnosed at its mean speed",
                drift.parts,
                drift.lowest_hz,
                drift.highest_hz,
                100.0 * drift.relative()
            ));
        }
        let spectra = search.spectra.unwrap_or_default();
        record.warnings.extend(warnings);
        record.shaft_speed_hz = Some(chosen.hz);
        record.spectra = spectra;
        record.drift = drift;
        Ok(Some(chosen))
    }
}

/// Whether [`DiagnosisModel::choose_shaft_speed`] would order-track this record: its parts,
/// searched around `around_hz`, more than [`MAX_SPEED_DRIFT`] apart (and not so far apart that
/// it would refuse the record). Training asks it of its drifting runs, so that their windows
/// are averaged as a request's would be.
pub fn drift_seen(channels: &[&[f64]], fs: f64, teeth: u32, around_hz: f64) -> bool {
    let search = Search {
        // The parts alone are searched: the whole record's spectra are not needed.
        spectra: Ok(Vec::new()),
        part_spectra: OnceCell::new(),
        channels: channels.to_vec(),
        fs,
        teeth,
    };
    drift_of(&search.parts(around_hz)).is_some_and(|d| d.relative() <= MAX_TRACKED_DRIFT)
}

/// The drift the parts' speeds show, if they are more than [`MAX_SPEED_DRIFT`] apart.
fn drift_of(parts: &[f64]) -> Option<SpeedDrift> {
    if parts.len() < 2 {
        return None;
    }
    let drift = SpeedDrift {
        parts: parts.len(),
        lowest_hz: parts.iter().copied().fold(f64::INFINITY, f64::min),
        highest_hz: parts.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    };
    (drift.relative() > MAX_SPEED_DRIFT).then_some(drift)
}

/// The refusal of a record whose drift cannot be averaged away (`limit`: the relative drift
/// this model could have averaged).
fn drift_error(drift: SpeedDrift, limit: f64) -> DiagnoseError {
    DiagnoseError::SpeedDrift {
        parts: drift.parts,
        lowest_hz: drift.lowest_hz,
        highest_hz: drift.highest_hz,
        drift_percent: 100.0 * drift.relative(),
        limit_percent: 100.0 * limit,
    }
}

/// A record's channels, ready to be searched for the speed.
struct Search<'r> {
    channels: Vec<&'r [f64]>,
    /// The channels' spectra (one transform each, shared by every stage), or why there are none.
    spectra: Result<Vec<PaddedSpectrum>, SpeedError>,
    /// Each part's spectra ([`Self::part_count`] parts; `None`: too short), made on first use:
    /// a drifting record's parts are searched up to three times (around the whole record's
    /// comb, over the range, around the parts' speed).
    part_spectra: OnceCell<Vec<Option<Vec<PaddedSpectrum>>>>,
    fs: f64,
    teeth: u32,
}

impl Search<'_> {
    /// The mesh-line estimate for `prior`, or the refusal (`given`: the request's speed).
    fn run(&self, prior: SpeedPrior, given: Option<f64>) -> Result<SpeedEstimate, DiagnoseError> {
        // Refined to the mesh lines' own speed here, not left to the synchronous step: that
        // keeps a speed within 2e-5 of the lines, and the comb's lands there often on a long
        // record, whose average needs better (healthy 4 s records then read cracked).
        let found = match &self.spectra {
            Ok(spectra) => estimate_shaft_speed_in(spectra, self.fs, self.teeth, prior),
            Err(e) => Err(e.clone()),
        };
        found.map_err(|e| match (e, given) {
            (SpeedError::BadRange { .. }, Some(g)) => DiagnoseError::BadShaftSpeed {
                shaft_speed_hz: g,
                pinion_teeth: self.teeth,
            },
            (reason, _) => DiagnoseError::NoMeshLine { reason },
        })
    }

    /// The speed read from a record sent without one (`prior`: the model's widened range), with
    /// its parts' speeds around it ([`Self::parts`]).
    ///
    /// The whole record's comb, unless the record drifts (its parts disagree) or holds no
    /// credible comb, and a majority of its parts, each searched over the whole range, agree on
    /// a speed more than [`MAX_TRACKED_DRIFT`] from that comb's: then the whole record is
    /// searched within half that of theirs, with a warning, if a credible comb is found there
    /// (and, where the whole range held none, the record drifts around it); a record whose
    /// parts around the whole record's comb agree is read as before. A drift smears a record's lines, the higher
    /// harmonics most, and a comb at 3/2 of the speed (its every other harmonic on every third
    /// mesh line) then often won over a drifting record at the low end of the range, which was
    /// refused; a part holds a quarter of the drift, so its lines stand sharper.
    fn read_speed(
        &self,
        prior: SpeedPrior,
        warnings: &mut Vec<String>,
    ) -> Result<(SpeedEstimate, Vec<f64>), DiagnoseError> {
        let whole = self.run(prior, None);
        let whole_parts = whole.as_ref().ok().map(|e| self.parts(e.shaft_speed_hz));
        if let (Ok(e), Some(parts)) = (&whole, &whole_parts) {
            if drift_of(parts).is_none() {
                return Ok((*e, whole_parts.unwrap_or_default()));
            }
        }
        let agreed = self.parts_agree(prior).filter(|hz| match &whole {
            Ok(e) => relative(e.shaft_speed_hz, *hz) > MAX_TRACKED_DRIFT,
            Err(_) => true,
        });
        let Some(agreed_hz) = agreed else {
            let e = whole?;
            return Ok((e, whole_parts.unwrap_or_default()));
        };
        // Within the range searched, near the parts' speed; kept only if it lands there and,
        // for a record in which the whole range held no credible comb, if the record drifts
        // (a steady one keeps its refusal: parts hold a quarter of a line's prominence each).
        let (lo_hz, hi_hz) = prior.range_hz();
        let half = 0.5 * MAX_TRACKED_DRIFT;
        let near = SpeedPrior::Range {
            lo_hz: lo_hz.max(agreed_hz * (1.0 - half)),
            hi_hz: hi_hz.min(agreed_hz * (1.0 + half)),
        };
        let around = self
            .run(near, None)
            .ok()
            .filter(|e| relative(e.shaft_speed_hz, agreed_hz) <= half)
            .map(|e| (e, self.parts(e.shaft_speed_hz)))
            .filter(|(_, parts)| whole.is_ok() || drift_of(parts).is_some());
        let Some((around, parts)) = around else {
            let e = whole?;
            return Ok((e, whole_parts.unwrap_or_default()));
        };
        let from_whole = match &whole {
            Ok(e) => format!("a comb at {:.4} Hz", e.shaft_speed_hz),
            Err(_) => "no credible comb".to_owned(),
        };
        warnings.push(format!(
            "the whole record's mesh lines gave {from_whole}, but most of its parts, each read \
             alone, agree on about {agreed_hz:.4} Hz (a drifting speed smears a long record's \
             lines, the higher harmonics most); the record was read near their speed, at \
             {:.4} Hz",
            around.shaft_speed_hz
        ));
        Ok((around, parts))
    }

    /// The speed a majority of the record's parts agree on, each searched with `prior`: the
    /// mean of those within [`MAX_TRACKED_DRIFT`] / 2 of the parts' median; `None` for a record
    /// too short to cut in two, or when no majority agrees.
    fn parts_agree(&self, prior: SpeedPrior) -> Option<f64> {
        let count = self.part_count();
        if count < 2 {
            return None;
        }
        let speeds: Vec<f64> = (0..count)
            .filter_map(|k| self.part_speed(k, prior))
            .collect();
        let median = super::rules::median(speeds.clone());
        let agreeing: Vec<f64> = speeds
            .into_iter()
            .filter(|s| relative(*s, median) <= 0.5 * MAX_TRACKED_DRIFT)
            .collect();
        (agreeing.len() >= 2 && 2 * agreeing.len() > count)
            .then(|| agreeing.iter().sum::<f64>() / agreeing.len() as f64)
    }

    /// The refined mesh-line speeds of the record's parts (up to [`MAX_DRIFT_PARTS`] of at least
    /// [`MIN_DRIFT_PART_S`]), each searched around `around_hz`; empty for a record too short to
    /// cut in two. A part without credible mesh lines is left out (the whole record's search has
    /// judged the record).
    fn parts(&self, around_hz: f64) -> Vec<f64> {
        let count = self.part_count();
        if count < 2 {
            return Vec::new();
        }
        (0..count)
            .filter_map(|k| self.part_speed(k, SpeedPrior::Given(around_hz)))
            .collect()
    }

    /// The refined mesh-line speed of part `k` of [`Self::part_count`], searched with `prior`;
    /// `None` if it holds no credible lines.
    fn part_speed(&self, k: usize, prior: SpeedPrior) -> Option<f64> {
        let spectra = self.part_spectra.get_or_init(|| {
            let count = self.part_count();
            let len = self.samples() / count.max(1);
            (0..count)
                .map(|k| {
                    let part: Vec<&[f64]> = self
                        .channels
                        .iter()
                        .map(|c| &c[k * len..(k + 1) * len])
                        .collect();
                    spectra_of(&part).ok()
                })
                .collect()
        });
        estimate_shaft_speed_in(spectra.get(k)?.as_ref()?, self.fs, self.teeth, prior)
            .ok()
            .map(|e| e.shaft_speed_hz)
    }

    /// Samples of the shortest channel.
    fn samples(&self) -> usize {
        self.channels.iter().map(|c| c.len()).min().unwrap_or(0)
    }

    /// Parts the drift check cuts the record in (below 2 it is not checked).
    fn part_count(&self) -> usize {
        let fit = (self.samples() as f64 / (MIN_DRIFT_PART_S * self.fs)).floor() as usize;
        fit.min(MAX_DRIFT_PARTS)
    }

    /// The tachometer's speed, cross-checked against the mesh lines and the given speed.
    fn tachometer(&self, tach: f64, given: Option<f64>, warnings: &mut Vec<String>) -> ChosenSpeed {
        let prior = SpeedPrior::Given(tach);
        match self.run(prior, None) {
            Ok(e) => {
                if let Some(reason) = e.multiple_refusal(prior) {
                    warnings.push(format!(
                        "the tachometer gives {tach:.4} Hz but {reason}; the tachometer's speed \
                         is used (check its pulses per revolution)"
                    ))
                } else if relative(e.shaft_speed_hz, tach) > MAX_SPEED_CORRECTION {
                    warnings.push(format!(
                        "the tachometer gives {tach:.4} Hz but the mesh lines of the record say \
                         {:.4} Hz; the tachometer's speed is used (check its pulses per \
                         revolution)",
                        e.shaft_speed_hz
                    ))
                }
            }
            Err(e) => warnings.push(format!(
                "the tachometer's {tach:.4} Hz could not be cross-checked: {e}"
            )),
        }
        if let Some(g) = given.filter(|g| relative(*g, tach) > MAX_SPEED_CORRECTION) {
            warnings.push(format!(
                "shaft_speed_hz {g} Hz ignored: the tachometer gives {tach:.4} Hz"
            ));
        }
        ChosenSpeed {
            hz: tach,
            source: SpeedSource::Tachometer,
            given_hz: given,
        }
    }

    /// A credible comb of mesh lines within [`MAX_SPEED_CORRECTION`] of a given speed that
    /// explains as many mesh harmonics as `winner`, the stronger comb the search found farther
    /// off, with lines nearly as strong ([`OWN_COMB_PROMINENCE`]) and not the winner's shaft
    /// harmonics. A neighbouring machine's gear mesh (a few lines, each stronger than the
    /// record's own) took the search, and a plant that sent its right speed got a refusal
    /// (tests/learn.rs, the interfering comb). A clean record holds lines between its mesh
    /// lines (both shafts' harmonics, a crack's sidebands), so near a given speed a few per cent
    /// off they make combs as long as the mesh comb: weaker ones, or at `k f / T` (its speed
    /// `f`, `T` teeth) its own shaft harmonics. The given speed is then wrong, and loses.
    fn comb_at_given(&self, given: f64, winner: &SpeedEstimate) -> Option<SpeedEstimate> {
        let near = SpeedPrior::Range {
            lo_hz: given * (1.0 - MAX_SPEED_CORRECTION),
            hi_hz: given * (1.0 + MAX_SPEED_CORRECTION),
        };
        self.run(near, Some(given))
            .ok()
            .filter(|e| relative(e.shaft_speed_hz, given) <= MAX_SPEED_CORRECTION)
            .filter(|e| {
                e.lines >= winner.lines && e.prominence >= OWN_COMB_PROMINENCE * winner.prominence
            })
            .filter(|e| {
                let orders = f64::from(self.teeth) * e.shaft_speed_hz / winner.shaft_speed_hz;
                (orders - orders.round()).abs() > SHAFT_ORDER_TOLERANCE
            })
    }

    /// A given speed, kept if the mesh lines confirm it (the strongest comb near it, or else a
    /// credible comb at it: [`Self::comb_at_given`]), else replaced by theirs; with the reason
    /// to doubt both if those lines are a faster or a slower shaft's
    /// ([`SpeedEstimate::multiple_refusal`]).
    fn around_given(
        &self,
        given: f64,
        warnings: &mut Vec<String>,
    ) -> Result<(ChosenSpeed, Option<SpeedError>), DiagnoseError> {
        let prior = SpeedPrior::Given(given);
        let e = self.run(prior, Some(given))?;
        let doubt = e.multiple_refusal(prior);
        let kept = ChosenSpeed {
            hz: given,
            source: SpeedSource::Given,
            given_hz: Some(given),
        };
        if relative(e.shaft_speed_hz, given) <= MAX_SPEED_CORRECTION {
            return Ok((kept, doubt));
        }
        if let Some(own) = self.comb_at_given(given, &e) {
            warnings.push(format!(
                "the strongest comb of mesh lines in the record is at {:.4} Hz, {:+.2} % from \
                 shaft_speed_hz {given} Hz, but the record's lines confirm the given speed too \
                 (another machine's mesh can be the stronger); the given speed is used, so \
                 check it if this gearbox may run at {:.4} Hz",
                e.shaft_speed_hz,
                100.0 * (e.shaft_speed_hz / given - 1.0),
                e.shaft_speed_hz
            ));
            return Ok((kept, own.multiple_refusal(prior)));
        }
        warnings.push(format!(
            "shaft_speed_hz {given} Hz is {:+.2} % off the {:.4} Hz the mesh lines of the record \
             give (more than the {} % a given speed is refined by); the record's speed is used",
            100.0 * (given / e.shaft_speed_hz - 1.0),
            e.shaft_speed_hz,
            100.0 * MAX_SPEED_CORRECTION
        ));
        let chosen = ChosenSpeed {
            hz: e.shaft_speed_hz,
            source: SpeedSource::Estimated,
            given_hz: Some(given),
        };
        Ok((chosen, doubt))
    }
}
