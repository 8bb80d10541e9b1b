//! Evaluation behind `gearbox-diag evaluate`: the fair-vs-paper protocol ([`protocol`]) and
//! leave-one-group-out on recordings ([`groups`]), healthy-only detection on recordings
//! ([`novelty`]), records without their exact shaft speed ([`speed_errors`]).
//!
//! The metrics themselves are in [`super::metrics`], the scoring of a model in
//! [`super::score`], and the verdict rule in [`super::diagnosis::rules`].

pub mod groups;
pub mod novelty;
pub mod protocol;
pub mod speed_errors;
