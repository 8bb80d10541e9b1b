//! Markdown tables shared by the evaluation reports (`evaluate` and `evaluate --recordings`).

use std::fmt::Write as _;

use crate::learn::metrics::ConfusionMatrix;

/// A confusion matrix as a Markdown table (truth in rows).
pub(super) fn matrix_md(m: &ConfusionMatrix) -> String {
    let mut s = String::from("| truth \\ predicted |");
    for l in &m.labels {
        let _ = write!(s, " {l} |");
    }
    s.push_str("\n|---|");
    s.push_str(&"---:|".repeat(m.labels.len()));
    s.push('\n');
    for (l, row) in m.labels.iter().zip(&m.counts) {
        let _ = write!(s, "| {l} |");
        for c in row {
            let _ = write!(s, " {c} |");
        }
        s.push('\n');
    }
    s
}
