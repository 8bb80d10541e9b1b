//! The warning a record with a strong steady tone earns.
//!
//! A tone that is no harmonic of the pinion shaft (mains hum, another machine's line) averages
//! out over the revolutions, and a model whose noise reader caps the residual's lines
//! (`features.noise_estimate = "in_band_lines_capped"`) does not take it for noise. Over a
//! record of finite length a strong tone still leaks into the shaft orders beside it, which
//! read as a crack's modulation (clean healthy records at 31.3 Hz with 50 Hz hum at -10 dB of
//! each channel's power were called cracked, `scripts/sensor-glitches`), so such a model takes
//! it out of the record before the average ([`crate::features::tones`]). The verdict then
//! stands, but a plant wants to know its sensor chain picks up hum: from [`TONE_WARNING_SHARE`]
//! of a channel's power on, the response says which channel, the tone's frequency and its share.

use crate::features::ChannelNoise;

use super::noise::MIN_JUDGED_REVOLUTIONS;

/// Share of a channel's power in one steady tone from which the verdict is warned: -15 dB,
/// between the -20 dB tones every record was answered rightly with even before tones were taken
/// out and the -10 dB hum that then turned clean healthy records cracked.
pub const TONE_WARNING_SHARE: f64 = 0.03;

/// The warning for the strongest tone of the record's channels (`names` in the order of
/// `noise`), if one holds [`TONE_WARNING_SHARE`] of its channel's power; `None` for a record of
/// fewer than [`MIN_JUDGED_REVOLUTIONS`] (a window sent alone spans too few spectral bins to
/// tell a tone from the signal's own lines) and for a model whose noise reader finds no lines.
pub fn tone_warning(
    names: &[String],
    noise: &[ChannelNoise],
    sample_rate_hz: f64,
) -> Option<String> {
    let (name, line) = names
        .iter()
        .zip(noise)
        .filter(|(_, n)| n.revolutions >= MIN_JUDGED_REVOLUTIONS)
        .filter_map(|(name, n)| Some((name, n.strongest_line?)))
        .filter(|(_, line)| line.share >= TONE_WARNING_SHARE)
        .max_by(|a, b| a.1.share.total_cmp(&b.1.share))?;
    let what = if line.removed {
        "it was taken out of the record before the average, as well as a tone can be"
    } else {
        "the average removes most of it, but a tone this strong leaks into it and can read as \
         damage"
    };
    Some(format!(
        "channel `{name}` holds a steady tone near {:.0} Hz that is no harmonic of the pinion \
         shaft, with {:.1} % of its power (mains hum, another machine): {what}; keep it out of \
         the signal (cabling, grounding, a notch filter in the DAQ) for a firmer verdict",
        line.frequency_fraction * sample_rate_hz,
        100.0 * line.share
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::synchronous::ResidualLine;

    fn channel(revolutions: f64, line: Option<(f64, f64)>) -> ChannelNoise {
        ChannelNoise {
            revolutions,
            strongest_line: line.map(|(frequency_fraction, share)| ResidualLine {
                frequency_fraction,
                share,
                removed: true,
            }),
            ..ChannelNoise::default()
        }
    }

    #[test]
    fn the_strongest_tone_above_the_share_is_named_with_its_frequency_and_share() {
        let names = ["pinion_y".to_owned(), "gear_y".to_owned()];
        let noise = [
            channel(31.0, Some((0.0025, 0.05))),
            channel(31.0, Some((0.0617, 0.091))),
        ];
        let warning = tone_warning(&names, &noise, 20_000.0).unwrap();
        assert!(warning.contains("`gear_y`"), "{warning}");
        assert!(warning.contains("near 1234 Hz"), "{warning}");
        assert!(warning.contains("9.1 %"), "{warning}");
        assert!(warning.contains("taken out"), "{warning}");
    }

    #[test]
    fn weak_tones_windows_alone_and_readers_without_lines_are_not_warned() {
        let names = ["pinion_y".to_owned()];
        let warn = |c: ChannelNoise| tone_warning(&names, &[c], 20_000.0);
        assert_eq!(warn(channel(31.0, Some((0.0025, 0.01)))), None);
        assert_eq!(warn(channel(1.5, Some((0.0025, 0.5)))), None);
        assert_eq!(warn(channel(31.0, None)), None);
        assert!(warn(channel(31.0, Some((0.0025, TONE_WARNING_SHARE)))).is_some());
    }
}
