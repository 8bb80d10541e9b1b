//! The decision rules: from calibrated window probabilities to a record's verdict.
//!
//! Shared by diagnosis (one record) and by training and evaluation (scoring many), so the
//! figures a model reports are those of the rule it serves with.
//!
//! Combining windows: the record's class probabilities are the normalised geometric mean of the
//! windows' (the mean of log-probabilities, as if windows were independent evidence, but without
//! the overconfidence of the plain product). The verdict is `cracked` when the probability of the
//! healthy class is below one half; the class is then the most probable cracked class, so verdict
//! and class never disagree. The crack depth is the median of the windows' depth estimates (0 for
//! a healthy verdict).

/// The verdict rule: healthy when P(healthy) >= 1/2, else the most probable cracked class.
///
/// Returns the class index and whether the verdict is "cracked". Deciding healthy vs cracked on
/// P(healthy) (not on the arg-max over all classes) keeps the binary error rate that of the
/// calibrated probabilities; choosing the class among cracked ones afterwards keeps the class
/// consistent with the verdict.
pub fn decide_class(probabilities: &[f64], healthy: usize) -> (usize, bool) {
    if probabilities.get(healthy).copied().unwrap_or(0.0) >= 0.5 {
        return (healthy, false);
    }
    let best = probabilities
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != healthy)
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(healthy, |(i, _)| i);
    (best, best != healthy)
}

/// The record's class probabilities: the normalised geometric mean of the windows'.
pub fn combine_windows(windows: &[&[f64]], classes: usize) -> Vec<f64> {
    if windows.is_empty() {
        return vec![1.0 / classes as f64; classes];
    }
    let mut log_mean = vec![0.0; classes];
    for p in windows {
        for (m, &q) in log_mean.iter_mut().zip(p.iter()) {
            *m += q.max(1e-12).ln() / windows.len() as f64;
        }
    }
    let max = log_mean.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut out: Vec<f64> = log_mean.iter().map(|m| (m - max).exp()).collect();
    let total: f64 = out.iter().sum();
    out.iter_mut().for_each(|p| *p /= total);
    out
}

/// Median of a list (0 for an empty one).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}
