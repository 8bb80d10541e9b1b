//! Champion against challenger: whether a retrained model may replace the one serving.
//!
//! One held-out figure per model says nothing about whether a new model is better or worse
//! than the active one, and two models' held-out runs are not the same runs. So the gate
//! simulates fresh runs from the challenger's recipe (their own seed stream, never the
//! training's), scores both models on the very same records through
//! [`DiagnosisModel::diagnose`] (a verdict per record, as a plant gets it), clean and at every
//! SNR of the recipe's noise list, and tallies them overall, by class and by SNR band.
//!
//! The challenger passes when its record accuracy clears an absolute floor and, if a champion
//! exists, when it is not worse than the champion by more than a margin overall or in any SNR
//! band. Both models answer the same records, so "worse" is counted pair by pair: the records
//! the new model loses minus those it wins, which must exceed the margin and twice its standard
//! error (McNemar) to refuse it; a band of 40 records cannot refuse a better model over 3 of
//! them (the first full-size retrain was refused that way: better clean and overall, 3 records
//! worse at 5 dB). A record the champion cannot read (another sample rate or sensor set) counts against
//! it; a champion that can read none of them is not compared (the report says so) and the
//! floor alone decides. Per-class tallies are reported, not gated: with a few records per
//! class one miss moves them by tens of points.

use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Deserialize, Serialize};

use super::config::TrainingConfig;
use super::diagnosis::request::DiagnoseRequest;
use super::model::DiagnosisModel;
use super::scenario::{add_noise, plan_runs, record_request, simulate_runs, Record};
use super::{LearnError, RunSpec};

/// Mixed into the recipe's seed so that gate runs are never the training runs.
const GATE_SEED: u64 = 0x6761_7465_5f72_756e;

/// When a challenger may replace the champion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GatePolicy {
    /// Record accuracy the challenger needs whatever the champion scores, 0 to 1.
    pub floor: f64,
    /// How much worse than the champion it may be, overall and per SNR band, 0 to 1.
    pub margin: f64,
}

/// The fresh records of a gate: simulated once, scored by both models.
#[derive(Debug, Clone)]
pub struct GateRuns {
    config: TrainingConfig,
    runs: Vec<RunSpec>,
    records: Vec<Record>,
}

/// Correct verdicts out of records, for one slice of the gate records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tally {
    /// The slice: `all`, a class name, or an SNR band (`clean`, `10 dB`).
    pub name: String,
    /// Records in it.
    pub records: usize,
    /// Records whose verdict names the true class.
    pub correct: usize,
    /// `correct / records` (0 without records).
    pub accuracy: f64,
}

/// One model's verdicts on the gate records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GateScore {
    /// The model's version.
    pub version: String,
    /// Over every record.
    pub overall: Tally,
    /// Per true class.
    pub by_class: Vec<Tally>,
    /// Per SNR band, clean first.
    pub by_snr: Vec<Tally>,
    /// Records the model refused (its input contract does not read them); counted as wrong.
    pub refused: usize,
    /// Per record, in the gate's order: whether the verdict was right (for the paired
    /// comparison; not serialised).
    #[serde(skip)]
    pub record_correct: Vec<bool>,
    /// Per record: the index of its SNR band in `by_snr` (not serialised).
    #[serde(skip)]
    pub record_band: Vec<usize>,
}

/// The gate's verdict on a challenger, with both scores and every condition that failed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GateReport {
    /// The policy applied.
    pub policy: GatePolicy,
    /// Fresh runs simulated for the gate (each scored clean and at every SNR band).
    pub runs: usize,
    /// The new model.
    pub challenger: GateScore,
    /// The active model on the same records (absent for a first model of a name).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub champion: Option<GateScore>,
    /// True when every condition holds.
    pub passed: bool,
    /// The conditions that failed, in words.
    pub failed: Vec<String>,
    /// Why the champion was not compared, or what the figures are, when that needs saying.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl GateRuns {
    /// Simulates `runs_per_class` fresh clean runs per class of `config`'s recipe.
    pub fn simulate(
        config: &TrainingConfig,
        runs_per_class: usize,
        progress: &(dyn Fn(f64) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Self, LearnError> {
        let mut c = config.clone();
        c.seed = config.seed ^ GATE_SEED;
        c.runs_per_class = runs_per_class.max(1);
        c.held_out_fraction = 0.0;
        c.depth.enabled = false;
        c.variation.snr_db = Vec::new();
        c.variation.windows_alone_fraction = 0.0;
        let runs = plan_runs(&c);
        let records = simulate_runs(&c, &runs, progress, cancel)?;
        // Noise is added per band at scoring, so the recipe's list is kept for it.
        c.variation.snr_db = config.variation.snr_db.clone();
        Ok(Self {
            config: c,
            runs,
            records,
        })
    }

    /// Simulated runs.
    pub fn len(&self) -> usize {
        self.runs.len()
    }

    /// True without runs.
    pub fn is_empty(&self) -> bool {
        self.runs.is_empty()
    }

    /// The SNR bands every run is scored in: clean, then the recipe's levels (deduplicated).
    fn bands(&self) -> Vec<Option<f64>> {
        let mut bands = vec![None];
        for &snr in &self.config.variation.snr_db {
            if !bands.contains(&Some(snr)) {
                bands.push(Some(snr));
            }
        }
        bands
    }

    /// Every record's verdict from `model`, tallied.
    pub fn score(
        &self,
        model: &DiagnosisModel,
        cancel: &AtomicBool,
    ) -> Result<GateScore, LearnError> {
        let classes: Vec<String> = self.config.classes.iter().map(|c| c.name.clone()).collect();
        let bands = self.bands();
        let mut overall = Counts::default();
        let mut by_class = vec![Counts::default(); classes.len()];
        let mut by_snr = vec![Counts::default(); bands.len()];
        let mut refused = 0;
        let (mut record_correct, mut record_band) = (Vec::new(), Vec::new());
        for (run, record) in self.runs.iter().zip(&self.records) {
            let Some(class) = run.class else { continue };
            for (b, band) in bands.iter().enumerate() {
                if cancel.load(Ordering::Relaxed) {
                    return Err(LearnError::Cancelled);
                }
                let request = self.request(run, record, *band, model);
                let correct = match model.diagnose(&request) {
                    Ok(response) => response.class == classes[class],
                    Err(_) => {
                        refused += 1;
                        false
                    }
                };
                for counts in [&mut overall, &mut by_class[class], &mut by_snr[b]] {
                    counts.add(correct);
                }
                record_correct.push(correct);
                record_band.push(b);
            }
        }
        Ok(GateScore {
            version: model.version().to_owned(),
            overall: overall.tally("all"),
            by_class: classes
                .iter()
                .zip(&by_class)
                .map(|(name, c)| c.tally(name))
                .collect(),
            by_snr: bands
                .iter()
                .zip(&by_snr)
                .map(|(band, c)| c.tally(&band_name(*band)))
                .collect(),
            refused,
            record_correct,
            record_band,
        })
    }

    fn request(
        &self,
        run: &RunSpec,
        record: &Record,
        band: Option<f64>,
        model: &DiagnosisModel,
    ) -> DiagnoseRequest {
        let contract = model.input_contract();
        match band {
            None => record_request(&self.config, run, record, contract),
            Some(snr_db) => {
                let mut noisy = record.clone();
                add_noise(&mut noisy, snr_db, run);
                record_request(&self.config, run, &noisy, contract)
            }
        }
    }
}

fn band_name(band: Option<f64>) -> String {
    match band {
        None => "clean".to_owned(),
        Some(snr_db) => format!("{snr_db} dB"),
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Counts {
    records: usize,
    correct: usize,
}

impl Counts {
    fn add(&mut self, correct: bool) {
        self.records += 1;
        self.correct += usize::from(correct);
    }

    fn tally(self, name: &str) -> Tally {
        Tally {
            name: name.to_owned(),
            records: self.records,
            correct: self.correct,
            accuracy: if self.records == 0 {
                0.0
            } else {
                self.correct as f64 / self.records as f64
            },
        }
    }
}

impl GatePolicy {
    /// Judges `challenger` against the floor and, when there is one, against `champion`.
    pub fn judge(
        self,
        runs: usize,
        challenger: GateScore,
        champion: Option<GateScore>,
    ) -> GateReport {
        let mut failed = Vec::new();
        let mut note = None;
        let accuracy = challenger.overall.accuracy;
        // A NaN accuracy fails the floor too.
        if challenger.overall.records == 0 || accuracy.is_nan() || accuracy < self.floor {
            failed.push(format!(
                "floor: record accuracy {accuracy:.4} ({} of {}) is below {}",
                challenger.overall.correct, challenger.overall.records, self.floor
            ));
        }
        match &champion {
            Some(champ) if champ.refused >= champ.overall.records => {
                note = Some(format!(
                    "the active model ({}) cannot read these records (another sample rate or \
                     sensor set): compared with the floor only",
                    champ.version
                ));
            }
            Some(champ) => failed.extend(self.worse_than(&challenger, champ)),
            None => {}
        }
        GateReport {
            policy: self,
            runs,
            passed: failed.is_empty(),
            challenger,
            champion,
            failed,
            note,
        }
    }

    /// Every slice (overall and each SNR band) where `new` is worse than `old` by more than
    /// the margin, and beyond chance when both were scored record by record on the same records
    /// (see [`paired_drop`]).
    fn worse_than(&self, new: &GateScore, old: &GateScore) -> Vec<String> {
        let paired = !new.record_correct.is_empty()
            && new.record_correct.len() == old.record_correct.len()
            && new.record_band == old.record_band;
        if paired {
            let slices = std::iter::once((None, &new.overall)).chain(
                new.by_snr
                    .iter()
                    .enumerate()
                    .map(|(band, tally)| (Some(band), tally)),
            );
            return slices
                .filter_map(|(band, tally)| {
                    let drop = paired_drop(new, old, band);
                    drop.fails(self.margin).then(|| {
                        format!(
                            "champion: {}: the new model is wrong on {} records the active one \
                             gets right and right on {} it gets wrong (of {}): worse by {:.4}, \
                             more than the margin {} and beyond chance",
                            tally.name,
                            drop.lost,
                            drop.won,
                            drop.records,
                            drop.fraction(),
                            self.margin
                        )
                    })
                })
                .collect();
        }
        std::iter::once((&new.overall, &old.overall))
            .chain(new.by_snr.iter().zip(&old.by_snr))
            // NaN on either side counts as worse.
            .filter(|(n, o)| {
                n.records > 0
                    && n.accuracy
                        .partial_cmp(&(o.accuracy - self.margin))
                        .is_none_or(|c| c.is_lt())
            })
            .map(|(n, o)| {
                format!(
                    "champion: {} record accuracy {:.4} is below the active model's {:.4} by \
                     more than the margin {}",
                    n.name, n.accuracy, o.accuracy, self.margin
                )
            })
            .collect()
    }

    /// The gate of a model trained on recordings, or of a healthy-only model: the floor on its
    /// held-out accuracy (fresh recordings cannot be simulated, and the champion's held-out
    /// groups are not these; a healthy-only model's is the share of held-out healthy windows
    /// that did not alarm).
    pub fn judge_held_out(self, version: &str, held_out_accuracy: f64) -> GateReport {
        let overall = Tally {
            name: "held-out windows".to_owned(),
            records: 0,
            correct: 0,
            accuracy: held_out_accuracy,
        };
        let mut failed = Vec::new();
        if held_out_accuracy.is_nan() || held_out_accuracy < self.floor {
            failed.push(format!(
                "floor: held-out accuracy {held_out_accuracy:.4} is below {}",
                self.floor
            ));
        }
        GateReport {
            policy: self,
            runs: 0,
            challenger: GateScore {
                version: version.to_owned(),
                overall,
                by_class: Vec::new(),
                by_snr: Vec::new(),
                refused: 0,
                record_correct: Vec::new(),
                record_band: Vec::new(),
            },
            champion: None,
            passed: failed.is_empty(),
            failed,
            note: Some(
                "a model trained on recordings, or a healthy-only model, is gated by the floor \
                 on its held-out windows only (no champion comparison; for a healthy-only model \
                 the held-out healthy windows that did not alarm)"
                    .to_owned(),
            ),
        }
    }
}

/// Two models' verdicts on the same records of one slice, compared pair by pair.
#[derive(Debug, Clone, Copy)]
struct PairedDrop {
    records: usize,
    /// Records the new model gets wrong and the old one right.
    lost: usize,
    /// Records the new model gets right and the old one wrong.
    won: usize,
}

impl PairedDrop {
    fn fraction(self) -> f64 {
        (self.lost as f64 - self.won as f64) / self.records.max(1) as f64
    }

    /// Worse by more than `margin`, and by more than chance: the net loss exceeds twice its
    /// standard error under "no difference" (McNemar's test at about 95 %), so that one record
    /// in forty (2.5 points) cannot refuse a model that is better everywhere else.
    fn fails(self, margin: f64) -> bool {
        let net = self.lost as f64 - self.won as f64;
        self.records > 0
            && self.fraction() > margin
            && net > 2.0 * ((self.lost + self.won) as f64).sqrt()
    }
}

/// The paired comparison of `new` and `old` over every record (`band: None`) or one SNR band.
fn paired_drop(new: &GateScore, old: &GateScore, band: Option<usize>) -> PairedDrop {
    let mut drop = PairedDrop {
        records: 0,
        lost: 0,
        won: 0,
    };
    for ((&n, &o), &b) in new
        .record_correct
        .iter()
        .zip(&old.record_correct)
        .zip(&new.record_band)
    {
        if band.is_some_and(|band| band != b) {
            continue;
        }
        drop.records += 1;
        drop.lost += usize::from(o && !n);
        drop.won += usize::from(n && !o);
    }
    drop
}
