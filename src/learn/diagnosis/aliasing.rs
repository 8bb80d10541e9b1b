//! The refusal of a record sampled without an anti-alias filter, by a model trained on filtered
//! ones.
//!
//! A converter without a filter in front folds the sensor's lines from above the Nyquist
//! frequency into the band; the mesh harmonics among them land where the record's speed puts
//! them ([`crate::features::aliasing`]). No training run of a model simulated through a filter
//! held such lines, and its features read them as a crack's: 34 of 40 clean healthy records of
//! the default gearbox through a plain converter were called cracked, with the true speed sent
//! (docs/evaluation.md, section 8, "Another acquisition chain"). Such a record is refused,
//! 422 `outside-training`, with the strongest folded line named. A model trained on runs through
//! weak or no filters (`variation.anti_alias_attenuation_db`), or on recordings (whose chain is
//! the plant's own), is not checked.

use crate::features::aliasing::{folded_mesh_lines, FoldedLine};
use crate::features::speed::MIN_LINE_PROMINENCE;
use crate::learn::model::DiagnosisModel;

use super::contract::PreparedRecord;
use super::DiagnoseError;

/// Folded mesh harmonics that make a record refused: healthy records of the default gearbox
/// through a plain converter hold three times as many, none through a 20 dB filter
/// (`tests/aliasing.rs`).
pub const MIN_FOLDED_LINES: usize = 4;

/// Share of a channel's power from which a folded line counts (-30 dB): through a filter of
/// 20 dB the folds are weaker again by its attenuation.
pub const MIN_FOLDED_SHARE: f64 = 1e-3;

/// Weakest anti-alias filter of a model's training runs from which its records are checked, dB.
pub const FILTERED_TRAINING_DB: f64 = 40.0;

impl DiagnosisModel {
    /// Refuses `record` ([`DiagnoseError::Aliased`]) if it holds [`MIN_FOLDED_LINES`] folded
    /// mesh harmonics, each [`MIN_FOLDED_SHARE`] of its channels' power and
    /// [`MIN_LINE_PROMINENCE`] above its floor, at the speed chosen for it; a model that could
    /// have met such records in training, or a record without a speed or spectra (a model that
    /// reads no speed), passes.
    pub fn check_folded_mesh_lines(&self, record: &PreparedRecord) -> Result<(), DiagnoseError> {
        let training = &self.payload().training.config;
        let weakest_db = training.variation.anti_alias_attenuation_db[0];
        if training.recordings.is_some() || weakest_db < FILTERED_TRAINING_DB {
            return Ok(());
        }
        let (Some(fs), Some(speed_hz)) =
            (self.input_contract().sample_rate_hz, record.shaft_speed_hz)
        else {
            return Ok(());
        };
        let shaft = speed_hz / fs;
        let teeth = f64::from(self.payload().feature_config.pinion_teeth);
        let folded = folded_mesh_lines(&record.spectra, teeth * shaft, shaft, MIN_FOLDED_SHARE);
        let standing: Vec<&FoldedLine> = folded.standing(MIN_LINE_PROMINENCE).collect();
        let strongest = standing.iter().max_by(|a, b| a.share.total_cmp(&b.share));
        match strongest {
            Some(line) if standing.len() >= MIN_FOLDED_LINES => Err(DiagnoseError::Aliased {
                lines: standing.len(),
                harmonic: line.harmonic,
                from_hz: line.from_fraction * fs,
                at_hz: line.at_fraction * fs,
                share_percent: 100.0 * line.share,
                shaft_speed_hz: speed_hz,
                sample_rate_hz: fs,
                min_attenuation_db: weakest_db,
            }),
            _ => Ok(()),
        }
    }
}
