//! The refusal of a noisy record whose verdict the noise would decide.
//!
//! Below [`NOISY_AVERAGED_SNR_DB`] once averaged, the default model could no longer tell a
//! healthy pinion from its shallowest crack: answered with the warning alone, fresh 1 s records
//! at 5 dB (about 20 dB averaged; 3 seeds of 40 runs per class) had 40 of 120 healthy ones
//! called cracked and 56 of 480 cracks missed, at least 54 of them 1.3 mm ones, and a scratch
//! run found the wrong verdicts as sure as the right ones, so no probability threshold separates
//! them. The deeper cracks it still told from both: refused as below, no record is wrong, and
//! 118 of 120 2.2 mm records and every deeper one are called cracked (docs/evaluation.md,
//! section 8, **Too noisy to tell**, gives the command). A noisy record is therefore answered
//! only when it reads as a deeper crack; otherwise it is refused, 422 `too-noisy`, with what the
//! record does say and the record length that would average it to a firm verdict (4 s records
//! at 5 dB read about 26 dB averaged and scored 97.5 % on 200 records). A model with a single
//! crack class, or trained on recordings (whose separability at noise nothing here measured),
//! keeps the warning alone.

use std::collections::BTreeMap;

use crate::learn::model::DiagnosisModel;

use super::noise::{is_noisy, ChannelSnr, NOISY_AVERAGED_SNR_DB, NOISY_WARNING_START};
use super::DiagnoseError;

/// Probability of the crack classes deeper than the shallowest, together, from which a noisy
/// record is answered (the 2.2 mm records at 5 dB: 118 of 120 above it).
pub const NOISY_DEEPER_PROBABILITY: f64 = 0.5;

/// How far above [`NOISY_AVERAGED_SNR_DB`] the refusal's advice aims, dB: about the averaged SNR
/// of a 4 s record at 5 dB, which scored about as a 1 s record at 10 dB.
pub const FIRM_MARGIN_DB: f64 = 3.0;

impl DiagnosisModel {
    /// Refuses a noisy record ([`is_noisy`]) whose record `probabilities` give the crack classes
    /// deeper than the shallowest less than [`NOISY_DEEPER_PROBABILITY`]
    /// ([`DiagnoseError::TooNoisy`]); any other record, and any record of a model this does not
    /// apply to (see the module docs), passes.
    pub fn check_noisy_verdict(
        &self,
        snr: Option<&ChannelSnr>,
        probabilities: &BTreeMap<String, f64>,
        shaft_speed_hz: Option<f64>,
        warnings: &[String],
    ) -> Result<(), DiagnoseError> {
        let training = &self.payload().training.config;
        let Some(snr) = snr.filter(|s| is_noisy(s)) else {
            return Ok(());
        };
        if training.recordings.is_some() {
            return Ok(());
        }
        let mut cracks: Vec<(f64, &str)> = training
            .classes
            .iter()
            .filter_map(|c| Some((c.crack_depth_mm.filter(|d| *d > 0.0)?, c.name.as_str())))
            .collect();
        cracks.sort_by(|a, b| a.0.total_cmp(&b.0));
        let [(shallowest_mm, shallowest), (deeper_mm, _), ..] = cracks[..] else {
            return Ok(());
        };
        let deeper: f64 = cracks[1..]
            .iter()
            .filter_map(|(_, name)| probabilities.get(*name))
            .sum();
        if deeper >= NOISY_DEEPER_PROBABILITY {
            return Ok(());
        }
        let aim_db = NOISY_AVERAGED_SNR_DB + FIRM_MARGIN_DB;
        let needed_revolutions =
            snr.revolutions * 10f64.powf((aim_db - snr.averaged_snr_db) / 10.0);
        Err(DiagnoseError::TooNoisy {
            averaged_snr_db: snr.averaged_snr_db,
            threshold_db: NOISY_AVERAGED_SNR_DB,
            revolutions: snr.revolutions,
            shallowest_class: shallowest.to_owned(),
            shallowest_mm,
            deeper_mm,
            deeper_percent: 100.0 * deeper,
            needed_revolutions,
            needed_record_s: shaft_speed_hz.map(|hz| needed_revolutions / hz),
            // The noisy warning says what the refusal says.
            warnings: warnings
                .iter()
                .filter(|w| !w.starts_with(NOISY_WARNING_START))
                .cloned()
                .collect(),
        })
    }
}
