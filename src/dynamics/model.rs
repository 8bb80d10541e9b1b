//! The 6-DOF equations of motion (Bartelmus 2001), derived from the Lagrangian, not copied.
//!
//! Sits between the parameters and the integrator: it turns parameters, a mesh stiffness value and
//! the operating point into the linear system `x' = A(k) x + b` that holds while the stiffness is
//! constant. The integrator propagates it exactly.
//!
//! Coordinates are deviations from the nominal rigid rotation (motor and pinion at Omega1, gear and
//! load at Omega1 Rb1/Rb2), so the state stays small and the system has no rigid-body drift:
//! `q = [phi_m, phi_1, y_1, y_2, phi_2, phi_b]`, state `x = [q, q']`.
//!
//! Kinetic energy T = 1/2 (Im phi_m'^2 + I1 phi_1'^2 + m1 y1'^2 + m2 y2'^2 + I2 phi_2'^2 + Ib phi_b'^2),
//! potential energy V = 1/2 kp (phi_m - phi_1)^2 + 1/2 kg (phi_2 - phi_b)^2 + 1/2 ky1 y1^2 +
//! 1/2 ky2 y2^2 + 1/2 k_t delta^2, with mesh deflection delta = Rb1 phi_1 - Rb2 phi_2 - y1 + y2.
//! Rayleigh dissipation has the same form with the c's and c_t = mu k_t. Lagrange's equations give
//! the mesh force F = k_t delta + c_t delta' acting as -Rb1 F on the pinion, +F on y1, -F on y2 and
//! +Rb2 F on the gear (the printed Eq. 2 and 4 have the wrong signs; see docs/model.md).

use nalgebra::{SMatrix, SVector};

use super::params::{SpeedRegulator, SystemParams};
use super::DynamicsError;

/// Degrees of freedom: motor, pinion, pinion y, gear y, gear, load.
pub const N_DOF: usize = 6;
/// State size: positions then velocities.
pub const N_STATE: usize = 2 * N_DOF;

/// Index of the motor angle deviation in the state.
pub const MOTOR: usize = 0;
/// Index of the pinion angle deviation.
pub const PINION: usize = 1;
/// Index of the pinion centre's y displacement.
pub const PINION_Y: usize = 2;
/// Index of the gear centre's y displacement.
pub const GEAR_Y: usize = 3;
/// Index of the gear angle deviation.
pub const GEAR: usize = 4;
/// Index of the load angle deviation.
pub const LOAD: usize = 5;

/// The 12-element state: six position deviations then six velocity deviations.
pub type State = SVector<f64, N_STATE>;
/// A 12 x 12 state matrix.
pub type StateMatrix = SMatrix<f64, N_STATE, N_STATE>;

/// The gearbox at one operating point (load torque, drive), ready to give `A(k)` and `b`.
#[derive(Debug, Clone)]
pub struct GearboxModel {
    params: SystemParams,
    pinion_base_radius_m: f64,
    gear_base_radius_m: f64,
    load_torque_nm: f64,
    feedforward_torque_nm: f64,
    drive_kp_nms_per_rad: f64,
    drive_ki_nm_per_rad: f64,
    drive_train_inertia_kg_m2: f64,
}

impl GearboxModel {
    /// Builds the model; the motor's feed-forward torque balances the load exactly.
    pub fn new(
        params: SystemParams,
        pinion_base_radius_m: f64,
        gear_base_radius_m: f64,
        load_torque_nm: f64,
        regulator: SpeedRegulator,
    ) -> Result<Self, DynamicsError> {
        params.validate()?;
        regulator.validate()?;
        for (name, value) in [
            ("pinion_base_radius_m", pinion_base_radius_m),
            ("gear_base_radius_m", gear_base_radius_m),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(DynamicsError::InvalidParameter {
                    name,
                    value,
                    expected: "a finite value > 0",
                });
            }
        }
        if !load_torque_nm.is_finite() {
            return Err(DynamicsError::InvalidParameter {
                name: "load_nm",
                value: load_torque_nm,
                expected: "a finite torque",
            });
        }
        let ratio = pinion_base_radius_m / gear_base_radius_m;
        let drive_train_inertia = params.motor_inertia_kg_m2
            + params.pinion_inertia_kg_m2
            + (params.gear_inertia_kg_m2 + params.load_inertia_kg_m2) * ratio * ratio;
        let (kp, ki) = regulator.gains(drive_train_inertia);
        Ok(Self {
            params,
            pinion_base_radius_m,
            gear_base_radius_m,
            load_torque_nm,
            feedforward_torque_nm: load_torque_nm * ratio,
            drive_kp_nms_per_rad: kp,
            drive_ki_nm_per_rad: ki,
            drive_train_inertia_kg_m2: drive_train_inertia,
        })
    }

    /// The parameters the model was built with.
    pub fn params(&self) -> &SystemParams {
        &self.params
    }

    /// Base radii (pinion, gear).
    pub fn base_radii_m(&self) -> (f64, f64) {
        (self.pinion_base_radius_m, self.gear_base_radius_m)
    }

    /// Load torque on the output shaft.
    pub fn load_torque_nm(&self) -> f64 {
        self.load_torque_nm
    }

    /// Direction of the mesh deflection in q: delta = g . q.
    pub fn mesh_direction(&self) -> [f64; N_DOF] {
        [
            0.0,
            self.pinion_base_radius_m,
            -1.0,
            1.0,
            -self.gear_base_radius_m,
            0.0,
        ]
    }

    /// Mesh deflection delta = Rb1 phi_1 - Rb2 phi_2 - y1 + y2 (positive when teeth are loaded).
    pub fn mesh_deflection_m(&self, x: &State) -> f64 {
        let g = self.mesh_direction();
        (0..N_DOF).map(|i| g[i] * x[i]).sum()
    }

    /// Rate of the mesh deflection.
    pub fn mesh_deflection_rate_m_per_s(&self, x: &State) -> f64 {
        let g = self.mesh_direction();
        (0..N_DOF).map(|i| g[i] * x[N_DOF + i]).sum()
    }

    /// Motor torque commanded by the drive for this state.
    pub fn motor_torque_nm(&self, x: &State) -> f64 {
        self.feedforward_torque_nm
            - self.drive_kp_nms_per_rad * x[N_DOF + MOTOR]
            - self.drive_ki_nm_per_rad * x[MOTOR]
    }

    /// Generalised accelerations q'' for state x, mesh stiffness k (0 when the teeth separate),
    /// with or without the constant torques. This is the one place the equations are written.
    fn accelerations(&self, x: &State, mesh_stiffness_n_per_m: f64, torques: bool) -> [f64; N_DOF] {
        let p = &self.params;
        let (q, v) = (|i: usize| x[i], |i: usize| x[N_DOF + i]);
        let k = mesh_stiffness_n_per_m;
        let mesh_force = k * self.mesh_deflection_m(x)
            + p.mesh_damping_s * k * self.mesh_deflection_rate_m_per_s(x);
        let input_shaft = p.input_coupling_stiffness_nm_per_rad * (q(MOTOR) - q(PINION))
            + p.input_coupling_damping_nms_per_rad * (v(MOTOR) - v(PINION));
        let output_shaft = p.output_coupling_stiffness_nm_per_rad * (q(GEAR) - q(LOAD))
            + p.output_coupling_damping_nms_per_rad * (v(GEAR) - v(LOAD));
        let motor_torque = if torques {
            self.motor_torque_nm(x)
        } else {
            self.motor_torque_nm(x) - self.feedforward_torque_nm
        };
        let load_torque = if torques { self.load_torque_nm } else { 0.0 };
        let (rb1, rb2) = (self.pinion_base_radius_m, self.gear_base_radius_m);
        [
            (motor_torque - input_shaft) / p.motor_inertia_kg_m2,
            (input_shaft - rb1 * mesh_force) / p.pinion_inertia_kg_m2,
            (-p.pinion_bearing_stiffness_n_per_m * q(PINION_Y)
                - p.pinion_bearing_damping_ns_per_m * v(PINION_Y)
                + mesh_force)
                / p.pinion_mass_kg,
            (-p.gear_bearing_stiffness_n_per_m * q(GEAR_Y)
                - p.gear_bearing_damping_ns_per_m * v(GEAR_Y)
                - mesh_force)
                / p.gear_mass_kg,
            (-output_shaft + rb2 * mesh_force) / p.gear_inertia_kg_m2,
            (output_shaft - load_torque) / p.load_inertia_kg_m2,
        ]
    }

    /// Time derivative x' = A(k) x + b.
    pub fn derivative(&self, x: &State, mesh_stiffness_n_per_m: f64) -> State {
        let acc = self.accelerations(x, mesh_stiffness_n_per_m, true);
        let mut dx = State::zeros();
        for i in 0..N_DOF {
            dx[i] = x[N_DOF + i];
            dx[N_DOF + i] = acc[i];
        }
        dx
    }

    /// State matrix A(k), built column by column from the equations (they are linear in x).
    pub fn state_matrix(&self, mesh_stiffness_n_per_m: f64) -> StateMatrix {
        let mut a = StateMatrix::zeros();
        for j in 0..N_STATE {
            let mut e = State::zeros();
            e[j] = 1.0;
            let acc = self.accelerations(&e, mesh_stiffness_n_per_m, false);
            if j >= N_DOF {
                a[(j - N_DOF, j)] = 1.0;
            }
            for i in 0..N_DOF {
                a[(N_DOF + i, j)] = acc[i];
            }
        }
        a
    }

    /// Constant forcing b: the feed-forward motor torque and the load torque.
    pub fn forcing(&self) -> State {
        let mut b = State::zeros();
        b[N_DOF + MOTOR] = self.feedforward_torque_nm / self.params.motor_inertia_kg_m2;
        b[N_DOF + LOAD] = -self.load_torque_nm / self.params.load_inertia_kg_m2;
        b
    }

    /// Forcing per unit nominal pinion acceleration (rad/s^2), for a varying speed profile
    /// (see [`super::speed_profile`]): in deviation coordinates every rotating body feels
    /// `-alpha` (gear and load `-alpha Rb1/Rb2`), and the drive's feed-forward adds the rigid
    /// drive train's `J alpha` on the motor, so a rigid train follows the profile exactly.
    pub fn nominal_acceleration_forcing(&self) -> State {
        let p = &self.params;
        let ratio = self.pinion_base_radius_m / self.gear_base_radius_m;
        let mut c = State::zeros();
        c[N_DOF + MOTOR] = self.drive_train_inertia_kg_m2 / p.motor_inertia_kg_m2 - 1.0;
        c[N_DOF + PINION] = -1.0;
        c[N_DOF + GEAR] = -ratio;
        c[N_DOF + LOAD] = -ratio;
        c
    }

    /// Static equilibrium under the load for a constant mesh stiffness: A(k) x = -b.
    pub fn equilibrium(&self, mesh_stiffness_n_per_m: f64) -> Result<State, DynamicsError> {
        let a = self.state_matrix(mesh_stiffness_n_per_m);
        a.lu()
            .solve(&(-self.forcing()))
            .ok_or(DynamicsError::NoEquilibrium)
    }
}
