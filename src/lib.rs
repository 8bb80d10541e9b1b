//! gearbox-diag: tooth-root crack diagnosis for a single-stage spur gearbox.
//!
//! Data flows one way, and the modules are listed in that order:
//!
//! - [`gear`]: involute geometry of the 19/48 pair (radii, contact ratio, where each tooth pair
//!   touches) and the potential-energy mesh stiffness, healthy or with a root crack on one pinion
//!   tooth (Yang & Lin 1987, Tian 2004).
//! - [`dynamics`]: the 6-DOF Bartelmus model derived from its Lagrangian, the speed-regulated drive,
//!   an exponential integrator that is exact for piecewise-constant stiffness, and sampling the way
//!   a data-acquisition system does (fine solution, anti-alias filter, decimation).
//! - [`recordings`]: labelled measured recordings (CSV + manifest), the other source of training
//!   data beside the simulator.
//! - [`features`]: windows, Gaussian KDE with Silverman's bandwidth fitted by Legendre polynomials
//!   (the phase-space features), statistics and gear condition indicators.
//! - [`learn`]: scenarios and fair datasets (many runs per class, split by run), standardisation,
//!   RBF SVMs (linfa-svm) in one-vs-one with Platt-calibrated probabilities and a depth SVR, group
//!   cross-validation, grid search, forward selection, evaluation, and the versioned model file
//!   whose [`learn::DiagnosisModel::diagnose`] answers `POST /diagnose`.
//! - [`service`]: the HTTP service on top of everything else: `POST /diagnose` and `/simulate`,
//!   health, readiness, metrics, and the admin API that retrains on its own thread and swaps the
//!   active model atomically (axum, tokio; nothing below it knows HTTP).
//! - [`atomic_file`]: the one way files are written (temp, fsync, rename), for the CLI and the
//!   service alike; nothing below them touches the file system. [`model_io`]: a model file read
//!   from and written to a path, through it. [`shard_io`]: the simulated runs of one dataset
//!   shard as Parquet (`generate`, `train --dataset`).
//! - [`cli`]: the command line (`stiffness`, `simulate`, ...), the I/O edge for scripts.
pub mod atomic_file;
pub mod cli;
pub mod dynamics;
pub mod features;
pub mod gear;
pub mod learn;
pub mod model_io;
pub mod recordings;
pub mod service;
pub mod shard_io;
