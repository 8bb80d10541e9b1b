//! Learning: scenarios and datasets, scaling, SVMs, folds, grid search, forward selection,
//! evaluation, the model file and diagnosis.
//!
//! Data flow, in module order:
//!
//! - [`config`]: [`TrainingConfig`], the serialisable recipe of one training (TOML or JSON),
//!   and where its data comes from (simulation, or [`RecordingsSource`]).
//! - [`dataset`]: [`Dataset`], the feature windows of runs, the one shape both sources end in.
//! - [`scenario`]: the runs a configuration asks for (operating point, crack phase, initial
//!   state, noise, each drawn from a seeded stream per run), simulated in parallel and cut into
//!   feature windows: a [`Dataset`] whose groups are runs.
//! - [`recorded`]: the other source of a [`Dataset`]: labelled recordings from a manifest, cut
//!   into windows by the same extractor, with recordings (or their manifest groups) as the
//!   groups, so the stages after the dataset are the same functions.
//! - [`folds`]: group k-fold by run, stratified by class (a run never straddles two folds), and
//!   the paper's random-window folds for comparison.
//! - [`scaler`]: standardisation, always fitted on the training rows of a split only.
//! - [`svm`]: binary RBF C-SVC and epsilon-SVR fitted with linfa-svm, stored as plain support
//!   vectors and coefficients; one-vs-one multi-class with Platt scaling and pairwise coupling.
//! - [`grid`]: cross-validated grid search over C and gamma; [`selection`]: greedy forward
//!   feature selection; [`ranking`]: Fisher scores per feature.
//! - [`metrics`]: confusion matrices, accuracies, depth errors, as a model file stores them;
//!   [`score`]: a model scored on dataset rows with the rules it serves with.
//! - [`train`](mod@train): the whole pipeline behind [`train()`], with progress and cancellation.
//! - [`novelty`]: healthy-only scoring (robust Mahalanobis, one-class SVM), alarm thresholds
//!   for a false-alarm rate, ROC AUC.
//! - [`gate`]: champion against challenger on the same fresh runs, before a retrain replaces
//!   the active model.
//! - [`model_file`]: the versioned, checksummed bytes of a model and the consistency checks of
//!   its payload; [`probe`]: the feature fingerprint; [`model`]: the runtime [`DiagnosisModel`]
//!   and inference on one window.
//! - [`diagnosis`]: one `POST /diagnose`, parse to apply: request, input contract, the model
//!   over the windows, the decision rules, the response.
//! - [`evaluate`]: the fair-vs-paper evaluation protocol behind `gearbox-diag evaluate`.
//!
//! Nothing here knows HTTP; the service and the CLI call [`DiagnosisModel::diagnose`] and
//! [`train()`].

pub mod config;
pub mod dataset;
pub mod diagnosis;
pub mod evaluate;
pub mod folds;
pub mod gate;
pub mod grid;
pub mod metrics;
pub mod model;
pub mod model_file;
pub mod novelty;
pub mod physics_opinion;
pub mod probe;
pub mod ranking;
pub mod recorded;
pub mod scaler;
pub mod scenario;
pub mod score;
pub mod selection;
pub mod shards;
pub mod svm;
pub mod train;
pub mod train_healthy;
pub mod trained;

pub use config::{
    CheckedConfig, ClassSpec, DepthConfig, OperatingRanges, RecordingsSource, SelectionConfig,
    SensorSpec, SvmConfig, TrainingConfig, VariationConfig,
};
pub use dataset::{Dataset, RunSpec};
pub use diagnosis::{
    ChannelRecord, ContractChannel, DiagnoseBody, DiagnoseError, DiagnoseReply, DiagnoseRequest,
    DiagnoseResponse, InputContract, ModelRef, Timing, Verdict, WindowResult,
    MAX_SAMPLES_PER_CHANNEL,
};
pub use folds::{group_k_fold, random_window_folds, Split};
pub use model::{default_model, DiagnosisModel, ModelMetadata, WindowPrediction};
pub use model_file::ModelFileError;
pub use scaler::Standardiser;
pub use train::{train, train_on_manifest, TrainOutcome, TrainingReport};

use serde::{Deserialize, Serialize};

/// Why training (or evaluation) could not finish.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LearnError {
    /// The training configuration has an impossible value.
    #[error("invalid training configuration: {0}")]
    Config(String),
    /// A class name that the configuration does not define.
    #[error("invalid training configuration: unknown class `{0}`")]
    UnknownClass(String),
    /// The cancel flag was set.
    #[error("training was cancelled")]
    Cancelled,
    /// A run could not be simulated.
    #[error("simulation of run {run} failed: {source}")]
    Simulation {
        /// Run index.
        run: usize,
        /// The simulator's error.
        source: crate::dynamics::DynamicsError,
    },
    /// Feature extraction failed.
    #[error("feature extraction failed: {0}")]
    Features(#[from] crate::features::FeatureError),
    /// The SVM solver rejected a problem.
    #[error("SVM fit failed: {0}")]
    Svm(String),
    /// The data cannot support the requested model (e.g. a class without windows).
    #[error("not enough data: {0}")]
    Data(String),
    /// A recording or its manifest was rejected (the message names file and line).
    #[error("{0}")]
    Recording(#[from] crate::recordings::RecordingError),
}

/// `Err(Cancelled)` once `cancel` is set: the check every stage of a training makes between tasks.
pub(crate) fn check_cancel(cancel: &std::sync::atomic::AtomicBool) -> Result<(), LearnError> {
    if cancel.load(std::sync::atomic::Ordering::Relaxed) {
        Err(LearnError::Cancelled)
    } else {
        Ok(())
    }
}

/// The stage a training run is in, for progress reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Reading labelled recordings (instead of simulating).
    Reading,
    /// Simulating the runs.
    Simulating,
    /// Extracting window features.
    Features,
    /// Cross-validated grid search over C and gamma.
    GridSearch,
    /// Forward feature selection.
    Selection,
    /// Fitting the final models, calibrating them and scoring the held-out runs.
    Evaluating,
    /// Scoring the new model and the active one on fresh runs (a retrain's gate).
    Gating,
    /// Finished.
    Done,
}

impl Stage {
    /// Stable snake_case name, as serialised.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Reading => "reading",
            Stage::Simulating => "simulating",
            Stage::Features => "features",
            Stage::GridSearch => "grid_search",
            Stage::Selection => "selection",
            Stage::Evaluating => "evaluating",
            Stage::Gating => "gating",
            Stage::Done => "done",
        }
    }
}

/// One progress report: the stage and the fraction of it done (0 to 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// Current stage.
    pub stage: Stage,
    /// Fraction of the stage done, 0 to 1.
    pub fraction: f64,
}
