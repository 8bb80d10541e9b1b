//! The input contract of a model and the edge where requests are checked against it.
//!
//! In the data flow request -> windows -> features -> model this is the first step: a
//! [`DiagnoseRequest`] is checked once, here, against the [`InputContract`] the model was trained
//! with, and turned into a [`PreparedRecord`]: the contract's channels in the contract's order and
//! units, at the contract's sample rate, equally long, finite, within the physical bounds of
//! their quantities and not dominated by spikes ([`super::plausibility`]), at least one window.
//! Everything after it trusts those properties.
//!
//! What is accepted beyond an exact match, and why it is sound:
//! - units: `m/s^2` (also spelled `m/s2`, `m s^-2`, `m/s²`) and `g` (standard gravity,
//!   9.80665 m/s^2) for acceleration; `m/s`, `mm/s` for velocity; `m`, `mm`, `um` for
//!   displacement. A linear unit change does not alter the signal's shape.
//! - sample rates: the contract's rate, or a higher one up to 16x whose ratio to it is an integer
//!   (decimated) or a fraction `down/up` with `up` up to 1000 and `down` up to 4096 (25.6, 51.2, 44.1 or 48 kHz for a
//!   20 kHz model; resampled by a polyphase filter), both behind the low-pass of the simulator's
//!   DAQ chain ([`super::resample`]), so the error they add is at its -80 dB. Lower rates are
//!   refused: they lack the band the features were made from; so are rates that are no short
//!   fraction of the model's, which would need an arbitrary interpolation.
//! - a model trained in a non-SI unit (e.g. `raw`, an uncalibrated sensor) accepts exactly that
//!   unit and no other: no factor between them is known.
//! - a model trained without a sample rate (per-sample units, `sample_rate_hz: None`) accepts
//!   records with or without one; a given rate is ignored (named in the warnings), since the
//!   model has no rate to resample to.
//! - extra channels are ignored (and named in the response's warnings); the record's tail that
//!   does not fill a window is ignored too.
//! - a channel of quantity `tachometer` (once-per-revolution pulses or a square wave, any unit,
//!   at the request's rate) is not a vibration channel: it is not bounded as one, and gives the
//!   shaft speed ([`crate::features::speed::tachometer_speed`]).
//! - the shaft speed may be omitted by a model with a sample rate: diagnosis reads it from the
//!   record ([`super::speed`]). A model in per-sample units that uses it still needs it.

use serde::{Deserialize, Serialize};

use super::plausibility::{self, Glitch};
use super::request::{ChannelRecord, DiagnoseError, DiagnoseRequest};
use super::resample::{RateChange, MAX_DOWN, MAX_RATIO, MAX_UP};
use super::response::SpeedDrift;
use crate::features::phase_space::Quantity;
use crate::features::spectrum::PaddedSpectrum;
use crate::features::speed::tachometer_speed;

/// The quantity a request names a tachometer channel with.
pub const TACHOMETER_QUANTITY: &str = "tachometer";

/// Most samples accepted per channel and record (60 s at 20 kHz).
pub const MAX_SAMPLES_PER_CHANNEL: usize = 1_200_000;

/// One channel the model needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContractChannel {
    /// Channel name in requests, e.g. `pinion_y`.
    pub name: String,
    /// Measured quantity: `acceleration`, `velocity` or `displacement`.
    pub quantity: Quantity,
    /// SI unit the model works in, e.g. `m/s^2`.
    pub unit: String,
}

/// What a request must provide for this model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputContract {
    /// The channels, in the order the model uses them.
    pub channels: Vec<ContractChannel>,
    /// The model's sample rate (`None`: per-sample units, any rate).
    pub sample_rate_hz: Option<f64>,
    /// Samples per window at that rate.
    pub window_samples: usize,
    /// Window length in seconds (if the rate is known).
    pub window_s: Option<f64>,
    /// Whether `shaft_speed_hz` is required (the model uses gear indicators).
    pub requires_shaft_speed: bool,
    /// Input speeds the model was trained on, Hz (outside them a warning is returned; [0, 0]:
    /// not known, no warning).
    pub trained_speed_hz: [f64; 2],
}

/// A request checked against the contract: what the feature extractor may trust.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedRecord {
    /// Samples per contract channel, in contract order and SI units, at the contract rate.
    pub channels: Vec<Vec<f64>>,
    /// Whole windows in the record.
    pub windows: usize,
    /// The request's shaft speed (validated if given); diagnosis replaces it by the speed used.
    pub shaft_speed_hz: Option<f64>,
    /// The shaft speed the request's tachometer channel gives, Hz (if it has one).
    pub tachometer_hz: Option<f64>,
    /// Notes for the caller: ignored channels, resampling, operating point outside training.
    pub warnings: Vec<String>,
    /// The speed search's spectra of `channels` as given (empty until the search ran): the
    /// synchronous average's speed refinement reads them instead of transforming again.
    pub spectra: Vec<PaddedSpectrum>,
    /// The speed's drift within the record, when the speed search found one: the synchronous
    /// average then order-tracks the record instead of fitting one revolution period.
    pub drift: Option<SpeedDrift>,
}

/// SI unit of a quantity.
pub fn si_unit(quantity: Quantity) -> &'static str {
    match quantity {
        Quantity::Displacement => "m",
        Quantity::Velocity => "m/s",
        Quantity::Acceleration => "m/s^2",
    }
}

/// Name of a quantity as requests spell it.
pub fn quantity_name(quantity: Quantity) -> &'static str {
    match quantity {
        Quantity::Displacement => "displacement",
        Quantity::Velocity => "velocity",
        Quantity::Acceleration => "acceleration",
    }
}

/// Units accepted for a quantity, with their factor to SI.
fn accepted_units(quantity: Quantity) -> &'static [(&'static str, f64)] {
    match quantity {
        Quantity::Acceleration => &[
            ("m/s^2", 1.0),
            ("m/s2", 1.0),
            ("m s^-2", 1.0),
            ("m/s\u{b2}", 1.0),
            ("g", 9.806_65),
        ],
        Quantity::Velocity => &[("m/s", 1.0), ("mm/s", 1e-3)],
        Quantity::Displacement => &[("m", 1.0), ("mm", 1e-3), ("um", 1e-6)],
    }
}

/// Whether a request channel is a tachometer.
fn is_tachometer(channel: &ChannelRecord) -> bool {
    channel
        .quantity
        .trim()
        .eq_ignore_ascii_case(TACHOMETER_QUANTITY)
}

fn parse_quantity(text: &str) -> Option<Quantity> {
    match text.trim().to_ascii_lowercase().as_str() {
        "acceleration" => Some(Quantity::Acceleration),
        "velocity" => Some(Quantity::Velocity),
        "displacement" => Some(Quantity::Displacement),
        _ => None,
    }
}

impl InputContract {
    /// Whether a shaft speed lies outside the speeds the model was trained on (never for a
    /// model trained without known speeds, `[0, 0]`).
    pub fn outside_trained_speeds(&self, shaft_speed_hz: f64) -> bool {
        self.beyond_trained_speeds(shaft_speed_hz).is_some()
    }

    /// How far a shaft speed lies outside the trained speeds, relative to the nearer end, and
    /// on which side (`true`: above); `None` inside them or for a model trained without known
    /// speeds.
    pub fn beyond_trained_speeds(&self, shaft_speed_hz: f64) -> Option<(f64, bool)> {
        let [lo, hi] = self.trained_speed_hz;
        if hi <= 0.0 {
            return None;
        }
        if shaft_speed_hz < lo {
            Some((1.0 - shaft_speed_hz / lo, false))
        } else if shaft_speed_hz > hi {
            Some((shaft_speed_hz / hi - 1.0, true))
        } else {
            None
        }
    }

    /// One-line description of what the model needs, for error messages.
    pub fn describe(&self) -> String {
        let channels: Vec<String> = self
            .channels
            .iter()
            .map(|c| format!("`{}` ({} in {})", c.name, quantity_name(c.quantity), c.unit))
            .collect();
        let rate = match self.sample_rate_hz {
            Some(r) => format!(
                "at {r} Hz (or a higher rate up to {MAX_RATIO}x, an integer or short fraction of it \
                 such as 1.28x), at least {} samples ({} s)",
                self.window_samples,
                self.window_s.unwrap_or(0.0)
            ),
            None => format!("at least {} samples", self.window_samples),
        };
        let speed = if self.requires_shaft_speed && self.sample_rate_hz.is_none() {
            ", and shaft_speed_hz"
        } else {
            ""
        };
        format!("channels {} {rate}{speed}", channels.join(", "))
    }

    /// Checks a request and converts it to the contract's channels, units and rate;
    /// `pinion_teeth` is the tooth count of the pinion the model was trained on (its feature
    /// configuration's), which puts the mesh frequency at that many times the shaft speed.
    ///
    /// The stages: the record's shape (every channel, used or not), the sample rate, the shaft
    /// speed, each contract channel found, converted and checked for plausibility
    /// ([`super::plausibility`]), then the whole windows.
    pub fn prepare(
        &self,
        request: &DiagnoseRequest,
        pinion_teeth: u32,
    ) -> Result<PreparedRecord, DiagnoseError> {
        let mut warnings = Vec::new();
        self.check_shape(request)?;
        let rate_change = self.rate_change_for(request.sample_rate_hz)?;
        if !rate_change.is_none() {
            let how = if rate_change.is_integer() {
                "decimated"
            } else {
                "resampled"
            };
            let model_hz = self.sample_rate_hz.unwrap_or(0.0);
            warnings.push(format!(
                "{how} from {} Hz to the model's {model_hz} Hz; a record's noise brought down \
                 from a faster DAQ is not the white noise the model was trained on \
                 (docs/evaluation.md, section 8): a plant at this rate should train a model at \
                 it",
                request.sample_rate_hz.unwrap_or(0.0),
            ));
        }
        if let (None, Some(rate)) = (self.sample_rate_hz, request.sample_rate_hz) {
            warnings.push(format!(
                "sample rate {rate} Hz ignored: the model works in per-sample units"
            ));
        }
        let shaft_speed_hz = self.check_shaft_speed(request, pinion_teeth, &mut warnings)?;
        let tachometer_hz = self.tachometer(request, &mut warnings)?;
        let mut channels = Vec::with_capacity(self.channels.len());
        for want in &self.channels {
            let (got, factor) = self.find_channel(request, want)?;
            // The request's rate is the samples' own once the contract has a rate (checked by
            // `rate_change_for`); a per-sample model ignores it, and so do the checks.
            let rate = self.sample_rate_hz.and(request.sample_rate_hz);
            check_plausible(got, want, factor, rate, &mut warnings)?;
            channels.push(convert(&got.samples, factor, rate_change));
        }
        for extra in request
            .channels
            .iter()
            .filter(|c| !self.channels.iter().any(|w| w.name == c.name) && !is_tachometer(c))
        {
            warnings.push(format!(
                "channel `{}` is not used by this model",
                extra.name
            ));
        }
        let windows = self.whole_windows(request, &channels, rate_change, &mut warnings)?;
        Ok(PreparedRecord {
            channels,
            windows,
            shaft_speed_hz,
            tachometer_hz,
            warnings,
            spectra: Vec::new(),
            drift: None,
        })
    }

    /// The speed of the request's tachometer channel, if it has one and the rate is known (a
    /// model in per-sample units ignores it, with a warning).
    fn tachometer(
        &self,
        request: &DiagnoseRequest,
        warnings: &mut Vec<String>,
    ) -> Result<Option<f64>, DiagnoseError> {
        let Some(tach) = request.channels.iter().find(|c| is_tachometer(c)) else {
            return Ok(None);
        };
        let (Some(_), Some(rate)) = (self.sample_rate_hz, request.sample_rate_hz) else {
            warnings.push(format!(
                "tachometer channel `{}` ignored: the model works in per-sample units",
                tach.name
            ));
            return Ok(None);
        };
        tachometer_speed(&tach.samples, rate)
            .map(|t| Some(t.shaft_speed_hz))
            .map_err(|reason| DiagnoseError::BadTachometer {
                channel: tach.name.clone(),
                reason,
            })
    }

    /// Lengths and finiteness of every channel, named or not, so a malformed request is refused
    /// whatever the model uses.
    fn check_shape(&self, request: &DiagnoseRequest) -> Result<(), DiagnoseError> {
        let Some(first) = request.channels.first() else {
            return Err(DiagnoseError::NoChannels {
                needed: self.describe(),
            });
        };
        for (i, ch) in request.channels.iter().enumerate() {
            if request.channels[..i].iter().any(|o| o.name == ch.name) {
                return Err(DiagnoseError::DuplicateChannel(ch.name.clone()));
            }
            if ch.samples.len() > MAX_SAMPLES_PER_CHANNEL {
                return Err(DiagnoseError::TooManySamples {
                    channel: ch.name.clone(),
                    samples: ch.samples.len(),
                    max: MAX_SAMPLES_PER_CHANNEL,
                });
            }
            if ch.samples.len() != first.samples.len() {
                return Err(DiagnoseError::LengthMismatch {
                    first: first.name.clone(),
                    expected: first.samples.len(),
                    channel: ch.name.clone(),
                    len: ch.samples.len(),
                });
            }
            if let Some(index) = ch.samples.iter().position(|s| !s.is_finite()) {
                return Err(DiagnoseError::NonFinite {
                    channel: ch.name.clone(),
                    index,
                });
            }
        }
        Ok(())
    }

    /// The request's shaft speed, checked against the plausible range, the contract and the
    /// Nyquist limit of the mesh frequency; a speed outside training is a warning.
    fn check_shaft_speed(
        &self,
        request: &DiagnoseRequest,
        pinion_teeth: u32,
        warnings: &mut Vec<String>,
    ) -> Result<Option<f64>, DiagnoseError> {
        let bad = |shaft_speed_hz| DiagnoseError::BadShaftSpeed {
            shaft_speed_hz,
            pinion_teeth,
        };
        let f = match request.shaft_speed_hz {
            Some(f) if !(f.is_finite() && (0.1..=1000.0).contains(&f)) => return Err(bad(f)),
            Some(f) => f,
            // With a rate, diagnosis reads the speed from the record; without one it cannot.
            None if self.requires_shaft_speed && self.sample_rate_hz.is_none() => {
                return Err(DiagnoseError::MissingShaftSpeed {
                    needed: self.describe(),
                })
            }
            None => return Ok(None),
        };
        if self.outside_trained_speeds(f) {
            let [lo, hi] = self.trained_speed_hz;
            warnings.push(format!(
                "shaft speed {f} Hz is outside the training range [{lo}, {hi}] Hz"
            ));
        }
        if let (true, Some(rate)) = (self.requires_shaft_speed, self.sample_rate_hz) {
            if f64::from(pinion_teeth) * f >= rate / 2.0 {
                return Err(bad(f));
            }
        }
        Ok(Some(f))
    }

    /// The request's channel for `want`, with the factor from its unit to the contract's.
    fn find_channel<'r>(
        &self,
        request: &'r DiagnoseRequest,
        want: &ContractChannel,
    ) -> Result<(&'r ChannelRecord, f64), DiagnoseError> {
        // A record may carry several quantities of one location (displacement, velocity and
        // acceleration of `pinion_y`): prefer the one the model needs.
        let got = request
            .channels
            .iter()
            .find(|c| c.name == want.name && parse_quantity(&c.quantity) == Some(want.quantity))
            .or_else(|| request.channels.iter().find(|c| c.name == want.name))
            .ok_or_else(|| DiagnoseError::MissingChannel {
                channel: want.name.clone(),
                needed: self.describe(),
            })?;
        let quantity = parse_quantity(&got.quantity);
        if quantity != Some(want.quantity) {
            return Err(DiagnoseError::WrongQuantity {
                channel: got.name.clone(),
                got: got.quantity.clone(),
                expected: quantity_name(want.quantity).to_owned(),
            });
        }
        // A model trained in a non-SI unit (an uncalibrated sensor's `raw`, say) takes
        // exactly that unit: no factor to SI is known.
        let units: &[(&str, f64)] = if want.unit == si_unit(want.quantity) {
            accepted_units(want.quantity)
        } else {
            &[(want.unit.as_str(), 1.0)]
        };
        let factor = units
            .iter()
            .find(|(u, _)| *u == got.unit.trim())
            .map(|&(_, f)| f)
            .ok_or_else(|| DiagnoseError::WrongUnit {
                channel: got.name.clone(),
                got: got.unit.clone(),
                expected: want.unit.clone(),
                accepted: units.iter().map(|(u, _)| (*u).to_owned()).collect(),
            })?;
        Ok((got, factor))
    }

    /// How many whole windows the converted channels hold (at least one); the tail is a warning.
    fn whole_windows(
        &self,
        request: &DiagnoseRequest,
        channels: &[Vec<f64>],
        rate_change: RateChange,
        warnings: &mut Vec<String>,
    ) -> Result<usize, DiagnoseError> {
        let len = channels.first().map_or(0, Vec::len);
        let windows = len / self.window_samples;
        if windows == 0 {
            return Err(self.too_short(request, rate_change));
        }
        let tail = len - windows * self.window_samples;
        if tail > 0 {
            let at = if rate_change.is_none() {
                ""
            } else {
                " at the model's rate"
            };
            warnings.push(format!(
                "the last {tail} samples{at} (less than one window) were not used"
            ));
        }
        Ok(windows)
    }

    /// Why a request holds no whole window: the samples one needs at the request's rate (with
    /// a resampling filter's ends) and the time they span.
    fn too_short(&self, request: &DiagnoseRequest, rate_change: RateChange) -> DiagnoseError {
        let needed = rate_change.input_len(self.window_samples);
        let needed_s = match (rate_change.is_none(), request.sample_rate_hz) {
            (false, Some(rate)) => Some(needed as f64 / rate),
            _ => self.window_s,
        };
        DiagnoseError::TooShort {
            channel: self.channels[0].name.clone(),
            samples: request.channels[0].samples.len(),
            needed,
            needed_s,
        }
    }

    /// The rate change that brings the request's rate to the model's, or why none does.
    fn rate_change_for(&self, rate: Option<f64>) -> Result<RateChange, DiagnoseError> {
        let Some(model_rate) = self.sample_rate_hz else {
            return Ok(RateChange::NONE);
        };
        let Some(rate) = rate else {
            return Err(DiagnoseError::MissingSampleRate {
                expected_hz: model_rate,
            });
        };
        RateChange::between(rate, model_rate).ok_or(DiagnoseError::UnsupportedSampleRate {
            got_hz: rate,
            expected_hz: model_rate,
            max_ratio: MAX_RATIO,
            max_up: MAX_UP,
            max_down: MAX_DOWN,
        })
    }
}

/// Refuses a channel with a sample beyond its quantity's physical bound, or whose spikes would
/// dominate its features; warns of spikes that do not (see [`super::plausibility`]). `factor`
/// converts the request's unit to the contract's.
fn check_plausible(
    got: &ChannelRecord,
    want: &ContractChannel,
    factor: f64,
    sample_rate_hz: Option<f64>,
    warnings: &mut Vec<String>,
) -> Result<(), DiagnoseError> {
    let bound_si = if want.unit == si_unit(want.quantity) {
        plausibility::max_abs_si(want.quantity)
    } else {
        plausibility::MAX_RAW_COUNTS
    };
    let bound = bound_si / factor;
    if let Some((index, value)) = plausibility::first_beyond(&got.samples, bound) {
        return Err(DiagnoseError::ImplausibleValue {
            channel: got.name.clone(),
            index,
            value,
            unit: got.unit.trim().to_owned(),
            bound,
            quantity: quantity_name(want.quantity).to_owned(),
        });
    }
    check_held_and_clipped(got, sample_rate_hz, warnings)?;
    let Some(spikes) = plausibility::find_spikes(&got.samples) else {
        return Ok(());
    };
    if spikes.dominate() {
        return Err(DiagnoseError::ImplausibleRecord {
            channel: got.name.clone(),
            count: spikes.count,
            first_index: spikes.first_index,
            sigmas: plausibility::OUTLIER_SIGMAS,
            peak_sigmas: spikes.peak_sigmas,
            energy_percent: 100.0 * spikes.energy_fraction,
        });
    }
    warnings.push(format!(
        "channel `{}`: {} sample(s), the first at index {}, lie beyond {} robust standard \
         deviations (a sensor glitch?); they carry {:.1}% of its energy and bias the features",
        got.name,
        spikes.count,
        spikes.first_index,
        plausibility::OUTLIER_SIGMAS,
        100.0 * spikes.energy_fraction
    ));
    Ok(())
}

/// A dead channel, a held stretch or clipping (refused; light clipping warned of). A held
/// stretch is named before clipping (a channel stuck at zero but for one glitch has all its
/// samples on one rail), unless it is one plateau of many on a clipped rail: heavy clipping
/// holds its rails for a while at every peak, and is clipping.
fn check_held_and_clipped(
    got: &ChannelRecord,
    sample_rate_hz: Option<f64>,
    warnings: &mut Vec<String>,
) -> Result<(), DiagnoseError> {
    let samples = &got.samples;
    let channel = || got.name.clone();
    match plausibility::held_or_clipped(samples, sample_rate_hz) {
        None => Ok(()),
        Some(Glitch::Dead { value }) => Err(DiagnoseError::DeadChannel {
            channel: channel(),
            samples: samples.len(),
            value,
        }),
        Some(Glitch::Held(held)) => Err(DiagnoseError::HeldValue {
            channel: channel(),
            index: held.index,
            len: held.len,
            value: held.value,
            duration: sample_rate_hz.map_or_else(String::new, |fs| {
                format!(" ({:.1} ms)", 1e3 * held.len as f64 / fs)
            }),
        }),
        Some(Glitch::Clipped(c)) => Err(DiagnoseError::Clipped {
            channel: channel(),
            count: c.at_max + c.at_min,
            percent: 100.0 * c.fraction,
            min: c.min,
            max: c.max,
            limit_percent: 100.0 * plausibility::MAX_CLIPPED_FRACTION,
        }),
        Some(Glitch::LightlyClipped(c)) => {
            warnings.push(format!(
                "channel `{}`: {} samples ({:.2}% of them) sit exactly at its extreme values ({} \
                 and {}): lightly clipped (a sensor, amplifier or converter at the end of its \
                 range?); the peaks the features read are cut off there",
                got.name,
                c.at_max + c.at_min,
                100.0 * c.fraction,
                c.min,
                c.max
            ));
            Ok(())
        }
    }
}

/// A channel at the contract's rate and in its unit.
fn convert(samples: &[f64], factor: f64, rate_change: RateChange) -> Vec<f64> {
    let mut out = rate_change.apply(samples);
    if factor != 1.0 {
        out.iter_mut().for_each(|s| *s *= factor);
    }
    out
}
