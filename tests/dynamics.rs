//! Independent checks of the 6-DOF model: energy, eigenfrequencies, static deflection, drive,
//! sampling and parameter validation.

use gearbox_diag::dynamics::integrator::Propagator;
use gearbox_diag::dynamics::model::{State, N_DOF, N_STATE};
use gearbox_diag::dynamics::{
    simulate, Channel, ConstantStiffness, DynamicsError, GearboxModel, SimulationConfig,
    SpeedRegulator, SystemParams,
};
use nalgebra::{DMatrix, SMatrix};

const RB1: f64 = 0.028_343_5;
const RB2: f64 = 0.071_604_6;
const K_MESH: f64 = 2.0e8;

/// One run of the Table 1 geometry at the constant test stiffness.
fn simulate_constant(
    config: &SimulationConfig,
) -> Result<gearbox_diag::dynamics::SimulationOutput, DynamicsError> {
    simulate(
        config,
        RB1,
        RB2,
        19,
        &ConstantStiffness(K_MESH),
        None,
        &mut |_| {},
    )
}

/// Mass matrix from the kinetic energy, written independently of the model code.
fn mass_matrix(p: &SystemParams) -> SMatrix<f64, 6, 6> {
    SMatrix::<f64, 6, 6>::from_diagonal(&nalgebra::SVector::<f64, 6>::from_column_slice(&[
        p.motor_inertia_kg_m2,
        p.pinion_inertia_kg_m2,
        p.pinion_mass_kg,
        p.gear_mass_kg,
        p.gear_inertia_kg_m2,
        p.load_inertia_kg_m2,
    ]))
}

/// Stiffness matrix as the Hessian of the potential energy: a sum of k e e^T over the springs.
fn stiffness_matrix(p: &SystemParams, k_mesh: f64) -> SMatrix<f64, 6, 6> {
    let springs: [(f64, [f64; 6]); 5] = [
        (
            p.input_coupling_stiffness_nm_per_rad,
            [1.0, -1.0, 0.0, 0.0, 0.0, 0.0],
        ),
        (
            p.output_coupling_stiffness_nm_per_rad,
            [0.0, 0.0, 0.0, 0.0, 1.0, -1.0],
        ),
        (
            p.pinion_bearing_stiffness_n_per_m,
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        ),
        (
            p.gear_bearing_stiffness_n_per_m,
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        ),
        (k_mesh, [0.0, RB1, -1.0, 1.0, -RB2, 0.0]),
    ];
    let mut k = SMatrix::<f64, 6, 6>::zeros();
    for (stiffness, e) in springs {
        let e = nalgebra::SVector::<f64, 6>::from_column_slice(&e);
        k += stiffness * e * e.transpose();
    }
    k
}

/// Total energy including the work potential of the constant torques.
fn energy(p: &SystemParams, model: &GearboxModel, x: &State, feedforward: f64) -> f64 {
    let m = mass_matrix(p);
    let k = stiffness_matrix(p, K_MESH);
    let q = x.fixed_rows::<6>(0).into_owned();
    let v = x.fixed_rows::<6>(N_DOF).into_owned();
    0.5 * (v.transpose() * m * v)[0] + 0.5 * (q.transpose() * k * q)[0] - feedforward * q[0]
        + model.load_torque_nm() * q[5]
}

#[test]
fn undamped_model_conserves_energy() {
    let p = SystemParams::table1().undamped();
    let load = 48.8;
    let model = GearboxModel::new(p, RB1, RB2, load, SpeedRegulator::off()).unwrap();
    let prop = Propagator::new(&model, 5e-6, K_MESH, 4);
    let mut x = State::zeros();
    // Start away from equilibrium in every coordinate.
    for i in 0..N_STATE {
        x[i] = 1e-5 * ((i as f64) * 1.7).sin();
    }
    let ff = load * RB1 / RB2;
    let e0 = energy(&p, &model, &x, ff);
    let mut worst: f64 = 0.0;
    for _ in 0..100_000 {
        x = prop.step(&x, K_MESH);
        worst = worst.max((energy(&p, &model, &x, ff) - e0).abs());
    }
    assert!(
        worst / e0.abs() < 1e-9,
        "relative energy drift {}",
        worst / e0.abs()
    );
}

#[test]
fn damped_model_loses_energy() {
    // The same check must fail when dissipation is present: energy decreases monotonically.
    let p = SystemParams::plausible_damping();
    let model = GearboxModel::new(p, RB1, RB2, 48.8, SpeedRegulator::off()).unwrap();
    let prop = Propagator::new(&model, 5e-6, K_MESH, 4);
    let mut x = State::zeros();
    x[2] = 1e-5;
    let ff = 48.8 * RB1 / RB2;
    let mut e_prev = energy(&p, &model, &x, ff);
    for _ in 0..2000 {
        x = prop.step(&x, K_MESH);
        let e = energy(&p, &model, &x, ff);
        assert!(e <= e_prev + 1e-12 * e_prev.abs());
        e_prev = e;
    }
}

#[test]
fn eigenfrequencies_match_independent_mass_stiffness_analysis() {
    let p = SystemParams::table1().undamped();
    let model = GearboxModel::new(p, RB1, RB2, 48.8, SpeedRegulator::off()).unwrap();
    let a = model.state_matrix(K_MESH);
    let mut from_code: Vec<f64> = a
        .complex_eigenvalues()
        .iter()
        .filter(|l| l.im > 1e-3)
        .map(|l| l.im)
        .collect();
    from_code.sort_by(f64::total_cmp);

    let m = mass_matrix(&p);
    let k = stiffness_matrix(&p, K_MESH);
    let m_inv_sqrt = m.map(|v| if v > 0.0 { 1.0 / v.sqrt() } else { 0.0 });
    let sym = DMatrix::from_iterator(6, 6, (m_inv_sqrt * k * m_inv_sqrt).iter().copied());
    let mut omega2: Vec<f64> = sym.symmetric_eigen().eigenvalues.iter().copied().collect();
    omega2.sort_by(f64::total_cmp);
    // One rigid-body mode (the whole drive train turning), five elastic ones.
    assert!(omega2[0].abs() < 1e-6 * omega2[5]);
    let independent: Vec<f64> = omega2[1..].iter().map(|w| w.sqrt()).collect();
    assert_eq!(from_code.len(), 5, "eigenvalues {:?}", from_code);
    for (a, b) in from_code.iter().zip(&independent) {
        assert!(
            (a - b).abs() < 1e-6 * b,
            "code {a} rad/s vs independent {b} rad/s"
        );
    }
}

#[test]
fn static_mesh_deflection_matches_analytic_value() {
    let load = 48.8;
    let config = SimulationConfig {
        duration_s: 0.2,
        transient_s: 0.3,
        channels: vec![
            Channel::TransmissionError,
            Channel::PinionY,
            Channel::GearY,
            Channel::MeshForce,
        ],
        ..SimulationConfig::default()
    };
    let out = simulate_constant(&config).unwrap();
    let mean = |c| {
        let s = out.channel(c).unwrap();
        s.iter().sum::<f64>() / s.len() as f64
    };
    let force = load / RB2;
    let expect = [
        (Channel::TransmissionError, force / K_MESH),
        (Channel::PinionY, force / 6.56e7),
        (Channel::GearY, -force / 6.56e7),
        (Channel::MeshForce, force),
    ];
    for (c, e) in expect {
        let m = mean(c);
        assert!((m - e).abs() < 1e-6 * e.abs(), "{c:?}: {m} vs analytic {e}");
    }
    assert_eq!(out.separated_steps, 0);
}

#[test]
fn drive_holds_requested_speed() {
    for speed in [20.0, 30.0, 45.0] {
        let config = SimulationConfig {
            duration_s: 0.5,
            channels: vec![Channel::MotorSpeed],
            operating_point: gearbox_diag::dynamics::OperatingPoint {
                input_speed_hz: speed,
                load_torque_nm: 60.0,
            },
            ..SimulationConfig::default()
        };
        let out = simulate_constant(&config).unwrap();
        assert!(
            (out.mean_input_speed_hz - speed).abs() < 1e-3 * speed,
            "mean speed {} for {speed}",
            out.mean_input_speed_hz
        );
    }
}

#[test]
fn interpolated_step_maps_match_exact_ones() {
    let model = GearboxModel::new(
        SystemParams::table1(),
        RB1,
        RB2,
        48.8,
        SpeedRegulator::default(),
    )
    .unwrap();
    let h = 5e-6;
    let prop = Propagator::new(&model, h, 4e8, 256);
    let x = model.equilibrium(1.7e8).unwrap() * 1.3;
    for k in [1.234e8, 2.5e8, 3.9e8] {
        let exact = gearbox_diag::dynamics::integrator::step_map(&model, k, h);
        let mut z = nalgebra::SVector::<f64, 13>::zeros();
        z.fixed_rows_mut::<12>(0).copy_from(&x);
        z[12] = 1.0;
        let want = exact * z;
        let got = prop.step(&x, k);
        let err = (got - want).norm() / want.norm();
        assert!(err < 1e-6, "k = {k}: relative error {err}");
    }
}

#[test]
fn bad_parameters_are_typed_errors() {
    let run = |c: SimulationConfig| simulate_constant(&c);
    let mut c = SimulationConfig::default();
    c.params.pinion_mass_kg = -1.0;
    assert!(matches!(
        run(c),
        Err(DynamicsError::InvalidParameter {
            name: "pinion_mass_kg",
            ..
        })
    ));
    let c = SimulationConfig {
        sample_rate_hz: 1000.0,
        ..Default::default()
    };
    assert!(matches!(
        run(c),
        Err(DynamicsError::SampleRateTooLow { .. })
    ));
    let mut c = SimulationConfig::default();
    c.operating_point.input_speed_hz = f64::NAN;
    assert!(matches!(
        run(c),
        Err(DynamicsError::InvalidParameter {
            name: "speed_hz",
            ..
        })
    ));
    let mut c = SimulationConfig::default();
    c.params.gear_bearing_damping_ns_per_m = f64::NAN;
    assert!(run(c).is_err());
    let c = SimulationConfig {
        snr_db: Some(f64::INFINITY),
        ..Default::default()
    };
    assert!(run(c).is_err());
    let c = SimulationConfig {
        duration_s: 1e9,
        ..Default::default()
    };
    assert!(run(c).is_err());
}

#[test]
fn noise_has_the_requested_snr() {
    let base = SimulationConfig {
        duration_s: 0.5,
        channels: vec![Channel::PinionYAcceleration],
        ..SimulationConfig::default()
    };
    // A constant stiffness gives a nearly silent accelerometer; perturb the start to get signal.
    let base = SimulationConfig {
        transient_s: 0.0,
        initial_perturbation: 0.5,
        ..base
    };
    let clean = simulate_constant(&base).unwrap();
    let noisy = simulate_constant(&SimulationConfig {
        snr_db: Some(10.0),
        ..base.clone()
    })
    .unwrap();
    let c = clean.channel(Channel::PinionYAcceleration).unwrap();
    let n = noisy.channel(Channel::PinionYAcceleration).unwrap();
    let var = |s: &[f64]| {
        let m = s.iter().sum::<f64>() / s.len() as f64;
        s.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / s.len() as f64
    };
    let noise: Vec<f64> = n.iter().zip(c).map(|(a, b)| a - b).collect();
    let snr = 10.0 * (var(c) / var(&noise)).log10();
    assert!((snr - 10.0).abs() < 0.2, "measured SNR {snr} dB");
}

#[test]
fn a_huge_crack_phase_is_the_same_as_its_reduced_angle() {
    use gearbox_diag::dynamics::GearboxSpec;
    let spec = GearboxSpec::with_crack_mm(3.1);
    let table = spec.stiffness_table(1 << 12).unwrap();
    let run = |phase: f64| {
        let config = SimulationConfig {
            duration_s: 0.05,
            transient_s: 0.02,
            cracked_tooth_angle_rad: phase,
            channels: vec![Channel::PinionYAcceleration],
            ..SimulationConfig::default()
        };
        spec.simulate(&table, &config, &mut |_| {}).unwrap().samples
    };
    // Found by schemathesis: -5.7e16 rad left the mesh angle no precision and hung the run.
    let huge = -5.7e16_f64;
    assert_eq!(run(huge), run(huge.rem_euclid(std::f64::consts::TAU)));
}
