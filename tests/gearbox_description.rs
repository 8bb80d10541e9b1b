//! A plant's gearbox description: defaults are Table 1, what is left out is derived or assumed
//! (and said), every physical limit is refused with its reason, and the shipped descriptions
//! resolve. The command line reads them.

use std::f64::consts::PI;
use std::process::Command;

use gearbox_diag::dynamics::description::{
    solid_disc, DescriptionError, GearboxDescription, Source, STEEL_DENSITY_KG_PER_M3,
};
use gearbox_diag::dynamics::SystemParams;
use gearbox_diag::gear::{GearPair, Material, Member};

fn shipped(name: &str) -> GearboxDescription {
    let path = format!("{}/gearboxes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    toml::from_str(&std::fs::read_to_string(&path).unwrap())
        .unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn source_of(resolved: &gearbox_diag::dynamics::ResolvedGearbox, field: &str) -> Source {
    resolved
        .provenance
        .iter()
        .find(|p| p.field == field)
        .unwrap_or_else(|| panic!("{field} has no provenance"))
        .source
}

#[test]
fn an_empty_description_is_table_1_and_says_every_value_is_assumed() {
    let resolved = GearboxDescription::default().resolve().unwrap();
    assert_eq!(resolved.pair, GearPair::default());
    assert_eq!(resolved.material, Material::default());
    assert_eq!(resolved.params, SystemParams::table1());
    assert_eq!(resolved.mesh_order, 19);
    assert_eq!(resolved.provenance.len(), 15, "every SystemParams field");
    assert!(resolved
        .provenance
        .iter()
        .all(|p| p.source == Source::AssumedTable1));
}

#[test]
fn the_shipped_table_1_file_is_the_default_with_every_value_given() {
    let resolved = shipped("table1").resolve().unwrap();
    let default = GearboxDescription::default().resolve().unwrap();
    // Written in mm and degrees, the pair comes back to within rounding of the SI default.
    let (a, b) = (&resolved.pair, &default.pair);
    assert_eq!(
        (a.pinion_teeth, a.gear_teeth),
        (b.pinion_teeth, b.gear_teeth)
    );
    for (x, y) in [
        (a.module_m, b.module_m),
        (a.pressure_angle_rad, b.pressure_angle_rad),
        (a.face_width_m, b.face_width_m),
        (
            resolved.material.youngs_modulus_pa,
            default.material.youngs_modulus_pa,
        ),
    ] {
        assert!((x / y - 1.0).abs() < 1e-12, "{x} vs {y}");
    }
    assert_eq!(resolved.params, SystemParams::table1());
    assert!(resolved
        .provenance
        .iter()
        .all(|p| p.source == Source::Given));
}

#[test]
fn a_damping_ratio_gives_the_plausible_damping_set() {
    let mut description = GearboxDescription::default();
    description.bodies.damping_ratio = Some(0.05);
    let resolved = description.resolve().unwrap();
    let expected = SystemParams::plausible_damping();
    for (got, want) in [
        (
            resolved.params.input_coupling_damping_nms_per_rad,
            expected.input_coupling_damping_nms_per_rad,
        ),
        (
            resolved.params.output_coupling_damping_nms_per_rad,
            expected.output_coupling_damping_nms_per_rad,
        ),
        (
            resolved.params.pinion_bearing_damping_ns_per_m,
            expected.pinion_bearing_damping_ns_per_m,
        ),
        (
            resolved.params.gear_bearing_damping_ns_per_m,
            expected.gear_bearing_damping_ns_per_m,
        ),
    ] {
        assert!((got / want - 1.0).abs() < 1e-12, "{got} vs {want}");
    }
    assert_eq!(
        source_of(&resolved, "pinion_bearing_damping_ns_per_m"),
        Source::Derived
    );
    assert_eq!(
        source_of(&resolved, "mesh_damping_s"),
        Source::AssumedTable1
    );
}

#[test]
fn an_industrial_pair_gets_steel_disc_bodies_and_says_so() {
    let resolved = shipped("industrial-23-87").resolve().unwrap();
    assert_eq!(resolved.mesh_order, 23);
    // 23 teeth at module 4: pitch radius 46 mm; 40 mm face; steel.
    let r: f64 = 0.046;
    let mass = STEEL_DENSITY_KG_PER_M3 * PI * r * r * 0.040;
    assert!((resolved.params.pinion_mass_kg / mass - 1.0).abs() < 1e-12);
    assert!((resolved.params.pinion_inertia_kg_m2 / (0.5 * mass * r * r) - 1.0).abs() < 1e-12);
    let (gear_mass, _) = solid_disc(&resolved.pair, Member::Gear);
    assert!((gear_mass / mass - (87.0f64 / 23.0).powi(2)).abs() < 1e-9);
    for field in [
        "pinion_mass_kg",
        "gear_inertia_kg_m2",
        "gear_bearing_damping_ns_per_m",
    ] {
        assert_eq!(source_of(&resolved, field), Source::Derived, "{field}");
    }
    for field in ["motor_inertia_kg_m2", "input_coupling_stiffness_nm_per_rad"] {
        assert_eq!(
            source_of(&resolved, field),
            Source::AssumedTable1,
            "{field}"
        );
    }
    // Contact ratio of a standard 23/87 pair at 20 degrees: about 1.68.
    assert!(
        (1.6..1.75).contains(&resolved.contact_ratio),
        "{}",
        resolved.contact_ratio
    );
    assert!(
        resolved.max_crack_depth_mm > 3.0,
        "{}",
        resolved.max_crack_depth_mm
    );
}

#[test]
fn physical_limits_are_refused_with_their_reason() {
    let with = |edit: &dyn Fn(&mut GearboxDescription)| {
        let mut d = GearboxDescription::default();
        edit(&mut d);
        d.resolve().expect_err("refused")
    };
    // 14 teeth at 20 degrees undercut (the limit is 2 / sin^2 20 deg = 17.1).
    let e = with(&|d| d.pair.pinion_teeth = 14);
    assert!(
        matches!(
            e,
            DescriptionError::Undercut {
                min: 18,
                teeth: 14,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("undercut"), "{e}");
    // A short addendum leaves too little overlap.
    let e = with(&|d| {
        d.pair.addendum_coefficient = 0.6;
        d.pair.dedendum_coefficient = 0.85;
    });
    assert!(matches!(e, DescriptionError::ContactRatio { .. }), "{e}");
    assert!(e.to_string().contains("below 1.1"), "{e}");
    let e = with(&|d| d.bodies.damping_ratio = Some(1.5));
    assert!(matches!(e, DescriptionError::DampingRatio { .. }), "{e}");
    let e = with(&|d| d.bodies.gear_mass_kg = Some(-1.0));
    assert!(matches!(e, DescriptionError::Params { .. }), "{e}");
    let e = with(&|d| d.material.poisson_ratio = 0.7);
    assert!(matches!(e, DescriptionError::Gear { .. }), "{e}");
    let e = with(&|d| d.pair.face_width_mm = f64::NAN);
    assert!(
        matches!(
            e,
            DescriptionError::OutOfRange {
                field: "pair.face_width_mm",
                ..
            }
        ),
        "{e}"
    );
    // Sizes no industrial spur pair has, refused before any table is built for them.
    let e = with(&|d| d.pair.pinion_teeth = 100_000);
    assert!(e.to_string().contains("pair.pinion_teeth = 100000"), "{e}");
    let e = with(&|d| d.pair.module_mm = 1e6);
    assert!(e.to_string().contains("pair.module_mm"), "{e}");
    let e = with(&|d| d.material.youngs_modulus_gpa = 1e12);
    assert!(e.to_string().contains("youngs_modulus_gpa"), "{e}");
}

#[test]
fn unknown_fields_are_refused_not_ignored() {
    let e = toml::from_str::<GearboxDescription>("[pair]\nteeth = 20\n").unwrap_err();
    assert!(e.to_string().contains("unknown field"), "{e}");
}

fn gearbox_diag(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gearbox-diag"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("binary runs")
}

/// Mean of the `stiffness` command's second column.
fn mean_stiffness(args: &[&str]) -> f64 {
    let out = gearbox_diag(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let k: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split_once(',').unwrap().1.parse().unwrap())
        .collect();
    k.iter().sum::<f64>() / k.len() as f64
}

#[test]
fn the_command_line_reads_descriptions() {
    let table1 = mean_stiffness(&["stiffness", "--points", "2000"]);
    let from_file = mean_stiffness(&[
        "stiffness",
        "--points",
        "2000",
        "--gearbox",
        "gearboxes/table1.toml",
    ]);
    assert!(
        (from_file / table1 - 1.0).abs() < 1e-9,
        "{from_file} vs {table1}"
    );
    // A 40 mm face instead of 16 mm: the stiffness scales with the face width; the teeth differ
    // too, so only the order of magnitude is the same.
    let industrial = mean_stiffness(&[
        "stiffness",
        "--points",
        "2000",
        "--gearbox",
        "gearboxes/industrial-23-87.toml",
    ]);
    assert!(
        industrial > 1.5 * table1 && industrial < 4.0 * table1,
        "{industrial} vs {table1}"
    );

    let out = gearbox_diag(&["gearbox", "gearboxes/industrial-23-87.toml"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let resolved: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(resolved["mesh_order"], 23);
    assert!(resolved["provenance"]
        .as_array()
        .unwrap()
        .iter()
        .any(|p| p["source"] == "derived"));

    let dir = std::env::temp_dir().join(format!("gearbox-description-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[pair]\npinion_teeth = 12\n").unwrap();
    let out = gearbox_diag(&["gearbox", bad.to_str().unwrap()]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("undercut"), "{stderr}");
    let out = gearbox_diag(&[
        "simulate",
        "--duration-s",
        "0.05",
        "--transient-s",
        "0.05",
        "--gearbox",
        "gearboxes/industrial-23-87.toml",
        "--channels",
        "pinion_y_acceleration",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).lines().count(),
        1 + 1000
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
