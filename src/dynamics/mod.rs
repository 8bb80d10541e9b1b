//! The 6-DOF dynamics of the one-stage gearbox and its DAQ-style sampling.
//!
//! Data flow: mesh stiffness profile (from [`crate::gear`]) -> [`model`] (equations derived from
//! the Lagrangian) -> [`integrator`] (exact exponential steps) -> [`daq`] (anti-alias filter,
//! decimation, sensor noise) -> [`simulate::SimulationOutput`].

pub mod daq;
pub mod description;
pub mod gearbox;
pub mod integrator;
pub mod model;
pub mod params;
pub mod simulate;
pub mod speed_profile;

pub use description::{GearboxDescription, ResolvedGearbox};
pub use gearbox::GearboxSpec;
pub use model::GearboxModel;
pub use params::{ParamPreset, SpeedRegulator, SystemParams};
pub use simulate::{
    simulate, Channel, ConstantStiffness, MeshEvents, OperatingPoint, SimulationConfig,
    SimulationOutput, StiffnessProfile,
};
pub use speed_profile::{NominalRotation, SpeedProfile};

/// Why a simulation cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    /// A parameter is out of its domain.
    #[error("invalid {name} = {value}: expected {expected}")]
    InvalidParameter {
        /// Field name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What would be valid.
        expected: &'static str,
    },
    /// The output rate cannot resolve the mesh frequency.
    #[error("sample rate {sample_rate_hz} Hz is below twice the mesh frequency ({mesh_frequency_hz} Hz)")]
    SampleRateTooLow {
        /// Requested rate.
        sample_rate_hz: f64,
        /// Mesh frequency at the requested speed.
        mesh_frequency_hz: f64,
    },
    /// The gear pair, material or crack was rejected.
    #[error(transparent)]
    Gear(#[from] crate::gear::GearError),
    /// The static equilibrium is undefined (no speed regulation holds the drive train).
    #[error("no static equilibrium: the drive train is free to rotate (speed regulator off)")]
    NoEquilibrium,
}
