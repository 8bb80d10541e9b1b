//! Speed profiles of the input shaft: constant, a linear ramp, or a sinusoidal fluctuation.
//!
//! Sits between the operating point and the simulator: a plant's shaft speed is rarely constant
//! within a record (motor slip with the load, a supply's ripple, a run-up), and every
//! revolution-synchronous method in [`crate::features`] must be tested against that. The
//! simulator's states are deviations from the nominal rotation; with a profile the nominal pinion
//! angle is `theta0 + 2 pi integral of f(t) dt` (closed form here), the mesh stiffness and the
//! stiffness-jump events are read at it, and the speed regulator's reference follows it (its error
//! is the deviation state). The nominal rotation's angular acceleration `alpha(t)` puts an
//! inertial torque `-J alpha` on every rotating body in deviation coordinates, and the drive's
//! feed-forward supplies the rigid drive train's `J alpha` (so the regulator only corrects the
//! error); both are included as forcing that is constant within one internal step
//! ([`super::model::GearboxModel::nominal_acceleration_forcing`]). Their size, for scale: a
//! 2 % fluctuation with a 0.5 s period at 30 Hz has `alpha` up to 47 rad/s^2, about 0.46 N m on
//! Table 1's drive train (1.5 % of the 30 N m the motor delivers).

use serde::{Deserialize, Serialize};

use super::DynamicsError;

/// How the input shaft's nominal speed varies over a run (relative to the operating point's).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SpeedProfile {
    /// The operating point's speed throughout (the default; what the shipped models saw).
    #[default]
    Constant,
    /// Constant through the transient, then linear from `f` at the record's start to
    /// `f (1 + relative_change)` at its end.
    Ramp {
        /// Speed change over the record, relative to the operating point's speed.
        relative_change: f64,
    },
    /// `f (1 + relative_amplitude sin(2 pi t / period_s + phase_rad))` from t = 0 on; its mean
    /// over whole periods is the operating point's speed.
    Sinusoidal {
        /// Amplitude relative to the operating point's speed (0.02: +-2 %).
        relative_amplitude: f64,
        /// Period of the fluctuation.
        period_s: f64,
        /// Phase at t = 0.
        #[serde(default)]
        phase_rad: f64,
    },
}

/// Largest relative amplitude or ramp a profile may have (the model is linearised about the
/// nominal rotation and the mesh needs a speed well away from 0).
pub const MAX_RELATIVE_VARIATION: f64 = 0.5;

impl SpeedProfile {
    /// Whether this is the constant profile (serialisation omits it, so old files read the same).
    pub fn is_constant(&self) -> bool {
        matches!(self, SpeedProfile::Constant)
    }

    /// Largest speed over the run relative to the nominal one (for the sampling-rate check).
    pub fn max_speed_factor(&self) -> f64 {
        match *self {
            SpeedProfile::Constant => 1.0,
            SpeedProfile::Ramp { relative_change } => 1.0 + relative_change.max(0.0),
            SpeedProfile::Sinusoidal {
                relative_amplitude, ..
            } => 1.0 + relative_amplitude.abs(),
        }
    }

    /// Smallest speed over the run relative to the nominal one.
    pub fn min_speed_factor(&self) -> f64 {
        match *self {
            SpeedProfile::Constant => 1.0,
            SpeedProfile::Ramp { relative_change } => 1.0 + relative_change.min(0.0),
            SpeedProfile::Sinusoidal {
                relative_amplitude, ..
            } => 1.0 - relative_amplitude.abs(),
        }
    }

    /// Checks the profile's own ranges.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let bad = |name, value, expected| {
            Err(DynamicsError::InvalidParameter {
                name,
                value,
                expected,
            })
        };
        match *self {
            SpeedProfile::Constant => Ok(()),
            SpeedProfile::Ramp { relative_change } => {
                if !(relative_change.is_finite() && relative_change.abs() <= MAX_RELATIVE_VARIATION)
                {
                    return bad(
                        "speed_profile.relative_change",
                        relative_change,
                        "a relative change from -0.5 to 0.5",
                    );
                }
                Ok(())
            }
            SpeedProfile::Sinusoidal {
                relative_amplitude,
                period_s,
                phase_rad,
            } => {
                if !(relative_amplitude.is_finite()
                    && (0.0..=MAX_RELATIVE_VARIATION).contains(&relative_amplitude))
                {
                    return bad(
                        "speed_profile.relative_amplitude",
                        relative_amplitude,
                        "a relative amplitude from 0 to 0.5",
                    );
                }
                if !(period_s.is_finite() && (0.01..=1000.0).contains(&period_s)) {
                    return bad(
                        "speed_profile.period_s",
                        period_s,
                        "a period from 0.01 to 1000 s",
                    );
                }
                if !(phase_rad.is_finite() && phase_rad.abs() <= 1000.0) {
                    return bad(
                        "speed_profile.phase_rad",
                        phase_rad,
                        "a phase of at most 1000 rad in size",
                    );
                }
                Ok(())
            }
        }
    }
}

/// A profile bound to a run: nominal speed, record start and length, so that the nominal angle,
/// speed and acceleration can be evaluated at any time of the run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NominalRotation {
    profile: SpeedProfile,
    speed_hz: f64,
    omega_rad_per_s: f64,
    record_start_s: f64,
    record_s: f64,
}

impl NominalRotation {
    /// Binds `profile` to a nominal speed and the record's start and length (the ramp's span).
    pub fn new(profile: SpeedProfile, speed_hz: f64, record_start_s: f64, record_s: f64) -> Self {
        Self {
            profile,
            speed_hz,
            omega_rad_per_s: 2.0 * std::f64::consts::PI * speed_hz,
            record_start_s,
            record_s: record_s.max(f64::MIN_POSITIVE),
        }
    }

    /// Whether the rotation is uniform (the simulator then takes today's exact code path).
    pub fn is_constant(&self) -> bool {
        self.profile.is_constant()
    }

    /// The nominal pinion angle at time t, starting from `theta0_rad` at t = 0.
    #[inline]
    pub fn angle_rad(&self, theta0_rad: f64, t_s: f64) -> f64 {
        theta0_rad + self.turned_rad(t_s)
    }

    /// Angle turned from t = 0 to t (2 pi times the integral of the speed).
    #[inline]
    pub fn turned_rad(&self, t_s: f64) -> f64 {
        let w = self.omega_rad_per_s;
        match self.profile {
            SpeedProfile::Constant => w * t_s,
            SpeedProfile::Ramp { relative_change: r } => {
                let (t0, span) = (self.record_start_s, self.record_s);
                let u = (t_s - t0).clamp(0.0, span);
                // Constant speed before the ramp and after it, the ramp's integral within.
                w * (t_s + r * u * u / (2.0 * span) + r * (t_s - t0 - span).max(0.0))
            }
            SpeedProfile::Sinusoidal {
                relative_amplitude: a,
                period_s: p,
                phase_rad: phi,
            } => {
                let k = std::f64::consts::TAU / p;
                w * (t_s + a / k * (phi.cos() - (k * t_s + phi).cos()))
            }
        }
    }

    /// Nominal speed at time t.
    pub fn speed_hz(&self, t_s: f64) -> f64 {
        self.speed_hz * self.speed_factor(t_s)
    }

    fn speed_factor(&self, t_s: f64) -> f64 {
        match self.profile {
            SpeedProfile::Constant => 1.0,
            SpeedProfile::Ramp { relative_change: r } => {
                1.0 + r * ((t_s - self.record_start_s) / self.record_s).clamp(0.0, 1.0)
            }
            SpeedProfile::Sinusoidal {
                relative_amplitude: a,
                period_s: p,
                phase_rad: phi,
            } => 1.0 + a * (std::f64::consts::TAU * t_s / p + phi).sin(),
        }
    }

    /// Mean nominal angular acceleration over [a, b] (exact: the change of the speed over the
    /// interval), the constant inertial forcing of one internal step.
    #[inline]
    pub fn mean_acceleration_rad_per_s2(&self, t_a_s: f64, t_b_s: f64) -> f64 {
        self.omega_rad_per_s * (self.speed_factor(t_b_s) - self.speed_factor(t_a_s))
            / (t_b_s - t_a_s)
    }

    /// Mean nominal speed over [a, b].
    pub fn mean_speed_hz(&self, t_a_s: f64, t_b_s: f64) -> f64 {
        match self.profile {
            SpeedProfile::Constant => self.speed_hz,
            _ => {
                (self.turned_rad(t_b_s) - self.turned_rad(t_a_s))
                    / (std::f64::consts::TAU * (t_b_s - t_a_s))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed-form angle is the integral of the speed (checked by the trapezoid rule).
    #[test]
    fn angle_is_the_integral_of_the_speed() {
        for profile in [
            SpeedProfile::Ramp {
                relative_change: 0.03,
            },
            SpeedProfile::Sinusoidal {
                relative_amplitude: 0.02,
                period_s: 0.37,
                phase_rad: 1.1,
            },
        ] {
            let rot = NominalRotation::new(profile, 30.0, 0.2, 1.0);
            let n = 200_000;
            let h = 1.5 / n as f64;
            let mut integral = 0.0;
            for i in 0..n {
                let (a, b) = (i as f64 * h, (i + 1) as f64 * h);
                integral += 0.5 * (rot.speed_hz(a) + rot.speed_hz(b)) * h;
            }
            let turned = rot.turned_rad(1.5) / std::f64::consts::TAU;
            assert!(
                (turned - integral).abs() < 1e-6,
                "{profile:?}: {turned} vs {integral}"
            );
        }
    }
}
