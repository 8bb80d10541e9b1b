//! One diagnosis, parse to apply: a checked record at a checked speed cut into windows, each window through the
//! model, the windows combined by [`super::rules`].
//!
//! The last step of the data flow: a request is checked against the model's input contract
//! ([`super::contract`]), its shaft speed chosen ([`super::speed`]), cut into windows, each window goes through the feature extractor, the
//! scaler, the one-vs-one SVMs with calibrated probabilities and the depth regressor
//! ([`crate::learn::model`]); the windows of a record are then combined. The service and
//! `gearbox-diag diagnose` both call [`DiagnosisModel::diagnose_body`], so they share one format
//! and one code path.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use super::contract::InputContract;
use super::noise::{noisy_record_warning, record_snr};
use super::request::{DiagnoseBody, DiagnoseError, DiagnoseRequest, MAX_BATCH_RECORDS};
use super::request::{FAR_MARGIN_SPANS, MIN_RANGE_RUNS};
use super::response::{Anomaly, DiagnoseReply, DiagnoseResponse, Timing, Verdict, WindowResult};
use super::response::{SpeedDrift, SpeedSource};
use super::rules::{combine_windows, decide_class, median};
use super::speed::{averaged_speed_hz, ChosenSpeed};
use super::tone::tone_warning;
use crate::features::synchronous::MAX_SPEED_CORRECTION;
use crate::features::ChannelNoise;
use crate::features::{ExtractScratch, SampleRate, Window};
use crate::learn::model::{DiagnosisModel, RangeExcess, WindowPrediction};

thread_local! {
    /// Feature scratch reused by every diagnosis on this thread (no allocation per window).
    static SCRATCH: RefCell<(ExtractScratch, Vec<f64>)> = RefCell::new(Default::default());
}

impl DiagnosisModel {
    /// Diagnoses a single record or a batch (the whole of `POST /diagnose`).
    pub fn diagnose_body(&self, body: &DiagnoseBody) -> Result<DiagnoseReply, DiagnoseError> {
        self.diagnose_body_until(body, &AtomicBool::new(false))
    }

    /// [`Self::diagnose_body`], stopping between records once `cancel` is set (the service sets
    /// it when the request times out or its client goes away, so abandoned work ends early).
    pub fn diagnose_body_until(
        &self,
        body: &DiagnoseBody,
        cancel: &AtomicBool,
    ) -> Result<DiagnoseReply, DiagnoseError> {
        match body {
            DiagnoseBody::Single(r) => Ok(DiagnoseReply::Single(Box::new(self.diagnose(r)?))),
            DiagnoseBody::Batch { records } => {
                if records.is_empty() || records.len() > MAX_BATCH_RECORDS {
                    return Err(DiagnoseError::BatchSize {
                        got: records.len(),
                        max: MAX_BATCH_RECORDS,
                    });
                }
                let results = records
                    .iter()
                    .enumerate()
                    .map(|(index, r)| {
                        if cancel.load(Ordering::Relaxed) {
                            return Err(DiagnoseError::Cancelled { done: index });
                        }
                        self.diagnose(r).map_err(|e| DiagnoseError::InRecord {
                            index,
                            source: Box::new(e),
                        })
                    })
                    .collect::<Result<_, _>>()?;
                Ok(DiagnoseReply::Batch { results })
            }
        }
    }

    /// Diagnoses one record: every whole window, then the windows combined.
    pub fn diagnose(&self, request: &DiagnoseRequest) -> Result<DiagnoseResponse, DiagnoseError> {
        let t0 = Instant::now();
        let contract = self.input_contract();
        let mut record = contract.prepare(request, self.payload().feature_config.pinion_teeth)?;
        let chosen = self.choose_shaft_speed(&mut record)?;
        self.check_folded_mesh_lines(&record)?;
        let rate = SampleRate::from_option(contract.sample_rate_hz)
            .expect("the contract's rate was checked when the model was loaded");
        let noise = self.prepare_record(&mut record, rate);
        if let Some(drift) = record.drift {
            check_tracked(drift, &noise)?;
        }
        let n = contract.window_samples;
        let names = self.channel_names();
        let mut features: Vec<Vec<f64>> = Vec::with_capacity(record.windows);
        SCRATCH.with(|cell| {
            let (scratch, out) = &mut *cell.borrow_mut();
            for w in 0..record.windows {
                let slices: Vec<(&str, &[f64])> = names
                    .iter()
                    .zip(&record.channels)
                    .map(|(name, s)| (name.as_str(), &s[w * n..(w + 1) * n]))
                    .collect();
                // prepare() checked lengths, names, finiteness and bounds; the synchronous
                // average may still not be representable, which is the record's fault.
                let window = Window::new(&slices, rate, 1)
                    .map_err(|_| DiagnoseError::NonFiniteFeatures { window: w })?;
                let f = self.selected_features_in_record(
                    &window,
                    record.shaft_speed_hz,
                    &noise,
                    scratch,
                    out,
                );
                // A NaN feature would make every kernel value NaN and the verdict arbitrary.
                if !f.iter().all(|v| v.is_finite()) {
                    return Err(DiagnoseError::NonFiniteFeatures { window: w });
                }
                features.push(f);
            }
            Ok(())
        })?;
        let t1 = Instant::now();
        let mut warnings = record.warnings;
        let snr = record_snr(&noise);
        warnings.extend(snr.as_ref().and_then(noisy_record_warning));
        warnings.extend(rate.hz().and_then(|fs| tone_warning(names, &noise, fs)));
        if let Some(threshold) = self.healthy_only().map(|h| h.summary.threshold) {
            check_speed_margin(chosen, contract, &warnings)?;
            let scores: Vec<f64> = features
                .iter()
                .filter_map(|f| self.anomaly_score(f))
                .collect();
            let response =
                self.combine_scores(&features, &scores, threshold, &warnings, contract.window_s);
            return Ok(DiagnoseResponse {
                shaft_speed: chosen.map(|c| c.used(&noise, record.drift)),
                snr_db: snr.map(|s| s.snr_db),
                averaged_snr_db: snr.map(|s| s.averaged_snr_db),
                timing: Timing {
                    windows: scores.len(),
                    feature_us: (t1 - t0).as_micros() as u64,
                    predict_us: t1.elapsed().as_micros() as u64,
                },
                ..response
            });
        }
        let range = RangeCheck::of(self, &features);
        let outside = range.outside;
        check_credible(chosen, contract, &range, &warnings)?;
        let predictions: Vec<WindowPrediction> =
            features.iter().map(|f| self.predict_features(f)).collect();
        if outside > 0 {
            warnings.push(format!(
                "{outside} of {} windows have features outside the range the model was trained \
                 on (more noise than trained, or another operating point); the verdict is \
                 unreliable",
                features.len()
            ));
        }
        let response = self.combine(&predictions, &warnings, contract.window_s);
        self.check_noisy_verdict(
            snr.as_ref(),
            &response.probabilities,
            record.shaft_speed_hz,
            &warnings,
        )?;
        let t2 = Instant::now();
        Ok(DiagnoseResponse {
            shaft_speed: chosen.map(|c| c.used(&noise, record.drift)),
            snr_db: snr.map(|s| s.snr_db),
            averaged_snr_db: snr.map(|s| s.averaged_snr_db),
            timing: Timing {
                windows: predictions.len(),
                feature_us: (t1 - t0).as_micros() as u64,
                predict_us: (t2 - t1).as_micros() as u64,
            },
            ..response
        })
    }

    /// Turns per-window predictions into the record's response (timing left at zero).
    fn combine(
        &self,
        predictions: &[WindowPrediction],
        warnings: &[String],
        window_s: Option<f64>,
    ) -> DiagnoseResponse {
        let classes = self.class_names();
        let per_window: Vec<&[f64]> = predictions
            .iter()
            .map(|p| p.probabilities.as_slice())
            .collect();
        let record_p = combine_windows(&per_window, classes.len());
        let median = median(predictions.iter().map(|p| p.depth_mm).collect());
        let (verdict, class, depth) = self.decide(&record_p, median);
        let windows = predictions
            .iter()
            .enumerate()
            .map(|(index, p)| {
                let (verdict, class, depth) = self.decide(&p.probabilities, p.depth_mm);
                WindowResult {
                    index,
                    start_s: window_s.map(|s| s * index as f64),
                    verdict,
                    class,
                    crack_depth_mm: depth,
                    probabilities: named(classes, &p.probabilities),
                    anomaly: None,
                }
            })
            .collect();
        DiagnoseResponse {
            verdict,
            class,
            crack_depth_mm: depth,
            probabilities: named(classes, &record_p),
            anomaly: None,
            windows,
            shaft_speed: None,
            model: self.model_ref(),
            timing: Timing::default(),
            warnings: warnings.to_vec(),
            snr_db: None,
            averaged_snr_db: None,
        }
    }

    /// A healthy-only model's response from the windows' anomaly scores: a window alarms above
    /// the threshold, the record when the median of its windows' scores is above it (so one
    /// glitched window does not alarm a record); timing left at zero.
    fn combine_scores(
        &self,
        features: &[Vec<f64>],
        scores: &[f64],
        threshold: f64,
        warnings: &[String],
        window_s: Option<f64>,
    ) -> DiagnoseResponse {
        let judge = |score: f64| {
            let alarm = score > threshold;
            let verdict = if alarm {
                Verdict::Anomalous
            } else {
                Verdict::Healthy
            };
            (
                verdict,
                Anomaly {
                    score,
                    threshold,
                    alarm,
                    physics: None,
                },
            )
        };
        let windows = scores
            .iter()
            .enumerate()
            .map(|(index, &s)| {
                let (verdict, anomaly) = judge(s);
                WindowResult {
                    index,
                    start_s: window_s.map(|w| w * index as f64),
                    verdict,
                    class: verdict.as_str().to_owned(),
                    crack_depth_mm: 0.0,
                    probabilities: BTreeMap::new(),
                    anomaly: Some(anomaly),
                }
            })
            .collect();
        let (verdict, mut anomaly) = judge(median(scores.to_vec()));
        if anomaly.alarm {
            let physics = self.healthy_only().and_then(|h| h.physics.as_ref());
            anomaly.physics = physics.map(|p| p.judge(features));
        }
        DiagnoseResponse {
            verdict,
            class: verdict.as_str().to_owned(),
            crack_depth_mm: 0.0,
            probabilities: BTreeMap::new(),
            anomaly: Some(anomaly),
            windows,
            shaft_speed: None,
            model: self.model_ref(),
            timing: Timing::default(),
            warnings: warnings.to_vec(),
            snr_db: None,
            averaged_snr_db: None,
        }
    }

    /// Verdict, class and depth from class probabilities (see the module docs).
    fn decide(&self, probabilities: &[f64], depth_mm: f64) -> (Verdict, String, f64) {
        let healthy = self.healthy_class();
        let classes = self.class_names();
        let (class, _) = decide_class(probabilities, healthy);
        if class == healthy {
            (Verdict::Healthy, classes[healthy].clone(), 0.0)
        } else {
            (Verdict::Cracked, classes[class].clone(), depth_mm)
        }
    }
}

fn named(classes: &[String], p: &[f64]) -> BTreeMap<String, f64> {
    classes.iter().cloned().zip(p.iter().copied()).collect()
}

/// A drifting record's order tracking, checked: every channel tracked, at a mean speed within
/// the speeds of the record's parts (give or take [`MAX_SPEED_CORRECTION`]). A steady-speed
/// average of a drifting record would read as a crack, and a tracked mean outside its parts'
/// speeds means the search took a wrong comb of lines (seen with the speed omitted on a deep
/// crack's record: lines 28/19 of the shaft speed apart). The whole record's comb is no
/// reference: a sinusoidal drift's mesh lines peak near its extremes, about 2 % off the mean.
fn check_tracked(drift: SpeedDrift, noise: &[ChannelNoise]) -> Result<(), DiagnoseError> {
    let refuse = |reason: String| DiagnoseError::SpeedNotTracked {
        parts: drift.parts,
        lowest_hz: drift.lowest_hz,
        highest_hz: drift.highest_hz,
        reason,
    };
    let Some(tracked_hz) = averaged_speed_hz(noise) else {
        return Err(refuse(
            "no mesh line could be tracked through the record".to_owned(),
        ));
    };
    let lowest_hz = drift.lowest_hz * (1.0 - MAX_SPEED_CORRECTION);
    let highest_hz = drift.highest_hz * (1.0 + MAX_SPEED_CORRECTION);
    if !(lowest_hz..=highest_hz).contains(&tracked_hz) {
        return Err(refuse(format!(
            "the tracked mean speed, {tracked_hz:.4} Hz, lies outside the parts' speeds"
        )));
    }
    Ok(())
}

/// How a record's windows lie against the model's training range, for [`check_credible`].
#[derive(Debug, Clone, PartialEq)]
struct RangeCheck<'m> {
    /// Windows in the record.
    windows: usize,
    /// Windows more than [`RANGE_MARGIN_SPANS`](super::request::RANGE_MARGIN_SPANS) outside the
    /// range (the warning's count).
    outside: usize,
    /// Windows more than [`FAR_MARGIN_SPANS`] outside it.
    far: usize,
    /// The selected feature furthest outside, over the windows, and how far.
    furthest: (&'m str, RangeExcess),
    /// Training runs the range was drawn from.
    runs: usize,
}

impl<'m> RangeCheck<'m> {
    /// Where a record's standardised windows lie against `model`'s training range.
    fn of(model: &'m DiagnosisModel, features: &[Vec<f64>]) -> Self {
        let excess: Vec<RangeExcess> = features.iter().map(|f| model.range_excess(f)).collect();
        let furthest = excess
            .iter()
            .copied()
            .max_by(|a, b| a.spans.total_cmp(&b.spans))
            .unwrap_or_default();
        let name = model
            .payload()
            .selected_features
            .get(furthest.feature)
            .map_or("", String::as_str);
        RangeCheck {
            windows: features.len(),
            outside: excess.iter().filter(|e| e.outside).count(),
            far: excess.iter().filter(|e| e.spans > FAR_MARGIN_SPANS).count(),
            furthest: (name, furthest),
            runs: model.payload().training.train_runs,
        }
    }
}

/// How far beyond its trained speeds a model reads a record (relative to the nearer end): the
/// default model called 8 of 40 clean healthy records 0-5 % below its 25-35 Hz cracked, and 29
/// of 40 at 10 dB, most of their windows inside the training range, so no check of the windows
/// refused them (docs/evaluation.md, section 8, "Outside the training"). Checked after the
/// windows' checks (`check_credible`), whose refusals say more (a speed read at a multiple,
/// a tachometer's doubt).
pub const MAX_SPEED_EXTRAPOLATION: f64 = 0.02;

/// [`DiagnoseError::BeyondTrainedSpeeds`] for a record read at a speed more than
/// [`MAX_SPEED_EXTRAPOLATION`] outside the model's trained speeds, from any source
/// (`warnings`: the record's so far, which may say why the speed is off).
fn check_speed_margin(
    chosen: Option<ChosenSpeed>,
    contract: &InputContract,
    warnings: &[String],
) -> Result<(), DiagnoseError> {
    let Some(c) = chosen else {
        return Ok(());
    };
    match contract.beyond_trained_speeds(c.hz) {
        Some((beyond, above)) if beyond > MAX_SPEED_EXTRAPOLATION => {
            Err(DiagnoseError::BeyondTrainedSpeeds {
                shaft_speed_hz: c.hz,
                speed_from: match c.source {
                    SpeedSource::Given | SpeedSource::Refined => "given",
                    SpeedSource::Estimated => "read from the record",
                    SpeedSource::Tachometer => "the tachometer's",
                }
                .to_owned(),
                side: if above { "above" } else { "below" }.to_owned(),
                beyond_percent: 100.0 * beyond,
                trained_speed_hz: contract.trained_speed_hz,
                margin_percent: 100.0 * MAX_SPEED_EXTRAPOLATION,
                warnings: warnings.to_vec(),
            })
        }
        _ => Ok(()),
    }
}

/// The record's features, checked against what the model knows: a record most of whose windows
/// lie outside the training range is refused when its speed says why. Read at an estimated
/// speed, it was most likely read at a wrong one: the comb search keeps to the trained range
/// widened by 20 % (or 10 % around a given speed), so a record outside it is read at the
/// multiple or fraction of its speed that falls inside (a healthy 16 Hz record read at 32 Hz
/// came back cracked). At a given or tachometer speed outside the trained speeds the model
/// would extrapolate in its operating point: healthy records of a plant running 5-20 % slower
/// than trained came back cracked with the warning alone (docs/evaluation.md, section 8,
/// "Outside the training"). Inside the trained speeds a given speed keeps the answer and the
/// warning: a range drawn from a small training set (a plant's own, a test's tiny recipe) leaves
/// out fresh records of its own kind, and refusing those there turned away working models'
/// answers (tried: `tests/service/admin.rs` and `tests/gate.rs` failed). Far outside a range
/// drawn from [`MIN_RANGE_RUNS`] or more, at a given or tachometer speed or with none needed,
/// the record is refused as unlike the training ([`check_far`]): the records of a DAQ without
/// an anti-alias filter lie there at the trained speeds, and came back wrong with the warning
/// alone.
fn check_credible(
    chosen: Option<ChosenSpeed>,
    contract: &InputContract,
    range: &RangeCheck,
    warnings: &[String],
) -> Result<(), DiagnoseError> {
    let (outside, windows) = (range.outside, range.windows);
    if let Some(c) = chosen.filter(|_| 2 * outside > windows) {
        if c.source == SpeedSource::Estimated {
            return Err(DiagnoseError::SpeedNotCredible {
                shaft_speed_hz: c.hz,
                outside,
                windows,
            });
        }
        if contract.outside_trained_speeds(c.hz) {
            return Err(DiagnoseError::OutsideTraining {
                shaft_speed_hz: c.hz,
                tachometer: c.source == SpeedSource::Tachometer,
                trained_speed_hz: contract.trained_speed_hz,
                outside,
                windows,
                warnings: warnings.to_vec(),
            });
        }
    }
    check_speed_margin(chosen, contract, warnings)?;
    check_far(chosen, range, warnings)
}

/// [`DiagnoseError::UnlikeTraining`] if most windows lie far outside a range drawn from
/// enough runs to trust.
fn check_far(
    chosen: Option<ChosenSpeed>,
    range: &RangeCheck,
    warnings: &[String],
) -> Result<(), DiagnoseError> {
    if 2 * range.far <= range.windows || range.runs < MIN_RANGE_RUNS {
        return Ok(());
    }
    let (feature, furthest) = &range.furthest;
    Err(DiagnoseError::UnlikeTraining {
        shaft_speed_hz: chosen.map(|c| c.hz),
        far: range.far,
        windows: range.windows,
        feature: (*feature).to_owned(),
        excess_spans: furthest.spans,
        above: furthest.above,
        warnings: warnings.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(hz: f64, source: SpeedSource) -> Option<ChosenSpeed> {
        Some(ChosenSpeed {
            hz,
            source,
            given_hz: None,
        })
    }

    const GIVEN: [SpeedSource; 3] = [
        SpeedSource::Given,
        SpeedSource::Refined,
        SpeedSource::Tachometer,
    ];
    /// The default model's contract, trained at `trained_speed_hz`.
    const TRAINED: [f64; 2] = [25.0, 35.0];

    /// `outside` of `windows` windows outside the range, `far` of them far, of a range drawn
    /// from `runs` runs.
    fn range(outside: usize, far: usize, windows: usize, runs: usize) -> RangeCheck<'static> {
        RangeCheck {
            windows,
            outside,
            far,
            furthest: (
                "pinion_y.ind.asynchronous_fraction",
                RangeExcess {
                    outside: true,
                    spans: 0.42,
                    feature: 7,
                    above: true,
                },
            ),
            runs,
        }
    }

    /// Only `outside` of `windows` outside, none far, of the default model's 320 runs.
    fn near(outside: usize, windows: usize) -> RangeCheck<'static> {
        range(outside, 0, windows, 320)
    }

    fn trained(trained_speed_hz: [f64; 2]) -> InputContract {
        InputContract {
            trained_speed_hz,
            ..crate::learn::default_model().input_contract().clone()
        }
    }

    #[test]
    fn speeds_beyond_the_margin_of_the_trained_ones_are_refused_from_any_source() {
        let contract = trained(TRAINED);
        let sources = [
            SpeedSource::Given,
            SpeedSource::Refined,
            SpeedSource::Estimated,
            SpeedSource::Tachometer,
        ];
        for source in sources {
            for hz in [25.0, 30.0, 35.0, 24.51, 35.69] {
                assert!(
                    check_speed_margin(at(hz, source), &contract, &[]).is_ok(),
                    "{hz}"
                );
            }
            for (hz, side) in [(24.49, "below"), (20.0, "below"), (35.71, "above")] {
                let err = check_speed_margin(at(hz, source), &contract, &[]).unwrap_err();
                let DiagnoseError::BeyondTrainedSpeeds { side: s, .. } = &err else {
                    panic!("{err:?}");
                };
                assert_eq!(s, side);
                assert!(err.to_string().contains("25-35 Hz"), "{err}");
            }
        }
        assert!(check_speed_margin(None, &contract, &[]).is_ok());
        let unknown = trained([0.0, 0.0]);
        assert!(check_speed_margin(at(3.0, SpeedSource::Given), &unknown, &[]).is_ok());
    }

    #[test]
    fn half_the_windows_or_fewer_outside_keep_the_answer_from_any_source() {
        // Inside the trained speeds, or within MAX_SPEED_EXTRAPOLATION of them (24.6 Hz); 21 Hz
        // is refused by the margin whatever its windows.
        for hz in [24.6, 30.0] {
            let sources = GIVEN.iter().chain([&SpeedSource::Estimated]);
            for c in sources.map(|&s| at(hz, s)).chain([None]) {
                assert!(check_credible(c, &trained(TRAINED), &near(10, 20), &[]).is_ok());
            }
        }
        for &s in GIVEN.iter().chain([&SpeedSource::Estimated]) {
            let err = check_credible(at(21.0, s), &trained(TRAINED), &near(10, 20), &[]);
            assert_eq!(err.unwrap_err().kind(), "BeyondTrainedSpeeds");
        }
    }

    #[test]
    fn an_estimated_speed_with_most_windows_outside_is_not_credible() {
        let err = check_credible(
            at(30.0, SpeedSource::Estimated),
            &trained(TRAINED),
            &near(11, 20),
            &[],
        );
        assert_eq!(err.unwrap_err().kind(), "SpeedNotCredible");
    }

    #[test]
    fn a_given_speed_outside_the_trained_speeds_with_most_windows_outside_is_refused() {
        let warnings = ["the tachometer gives 21.0 Hz".to_owned()];
        for &source in &GIVEN {
            // Inside the trained speeds: answered, with the warning.
            assert!(check_credible(
                at(30.0, source),
                &trained(TRAINED),
                &near(20, 20),
                &warnings
            )
            .is_ok());
            let err = check_credible(
                at(21.0, source),
                &trained(TRAINED),
                &near(11, 20),
                &warnings,
            );
            let err = err.unwrap_err();
            assert_eq!(err.kind(), "OutsideTraining", "{source:?}");
            let text = err.to_string();
            assert!(text.starts_with("11 of 20 windows"), "{text}");
            let speed = if source == SpeedSource::Tachometer {
                "at the shaft speed of 21.0000 Hz from the tachometer, outside the trained 25-35 Hz"
            } else {
                "at the shaft speed of 21.0000 Hz, outside the trained 25-35 Hz"
            };
            assert!(text.contains(speed), "{text}");
            // The warnings so far go with it: they may name the cause.
            assert!(
                text.ends_with("; the record's warnings: the tachometer gives 21.0 Hz"),
                "{text}"
            );
        }
        // No speed needed, or no trained speeds known: nothing to say the record is elsewhere.
        assert!(check_credible(None, &trained(TRAINED), &near(20, 20), &[]).is_ok());
        let unknown = check_credible(
            at(21.0, SpeedSource::Given),
            &trained([0.0, 0.0]),
            &near(20, 20),
            &[],
        );
        assert!(unknown.is_ok());
    }

    #[test]
    fn most_windows_far_outside_a_range_of_enough_runs_are_refused_at_any_speed() {
        let warnings = ["shaft_speed_hz 30 Hz was refined".to_owned()];
        for c in GIVEN.iter().map(|&s| at(30.0, s)).chain([None]) {
            // Half far or fewer, or a range of too few runs: answered (with the warning).
            let half = range(20, 10, 20, 320);
            assert!(check_credible(c, &trained(TRAINED), &half, &warnings).is_ok());
            let small = range(20, 20, 20, MIN_RANGE_RUNS - 1);
            assert!(check_credible(c, &trained(TRAINED), &small, &warnings).is_ok());
            let most = range(20, 11, 20, MIN_RANGE_RUNS);
            let err = check_credible(c, &trained(TRAINED), &most, &warnings).unwrap_err();
            assert_eq!(err.kind(), "UnlikeTraining", "{c:?}");
            let text = err.to_string();
            assert!(
                text.starts_with("11 of 20 windows have features far outside"),
                "{text}"
            );
            assert!(
                text.contains(
                    "furthest: `pinion_y.ind.asynchronous_fraction`, 0.42 of its span above it"
                ),
                "{text}"
            );
            assert!(text.contains("without an anti-alias filter"), "{text}");
            assert_eq!(
                text.contains("at the shaft speed of 30.0000 Hz"),
                c.is_some(),
                "{text}"
            );
            assert!(text.ends_with("the record's warnings: shaft_speed_hz 30 Hz was refined"));
        }
        // Read from the record, most windows outside already say the speed is not credible.
        let estimated = at(30.0, SpeedSource::Estimated);
        let most = range(20, 11, 20, MIN_RANGE_RUNS);
        let err = check_credible(estimated, &trained(TRAINED), &most, &warnings).unwrap_err();
        assert_eq!(err.kind(), "SpeedNotCredible");
    }
}
