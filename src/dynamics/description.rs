//! A plant's gearbox, described once: the spur pair, its material and the 6-DOF parameters, in
//! the units a plant's drawings use (mm, degrees, GPa), with Table 1 as the default.
//!
//! It sits above [`crate::gear`] and [`super::params`]: [`GearboxDescription::resolve`] turns a
//! description into the pair, the material and the [`SystemParams`] the simulator takes, checks
//! every physical limit a plant can get wrong (contact ratio, undercut, interference, a tip too
//! thin, damping) with a message that says which value and why, and lists where each parameter
//! came from: given, derived from the geometry, or assumed from Table 1. What can be derived is:
//! the pinion's and the gear's mass and inertia, as solid steel discs of pitch diameter and face
//! width (a plant that knows only the drawing gets plausible bodies; hubs and shafts add to both,
//! so measured values are better), and the coupling and bearing damping from a damping ratio.
//! The drive, the couplings and the bearings cannot be derived from the gear drawing: if they
//! are not given, Table 1's values are used and said to be assumed.

use serde::{Deserialize, Serialize};

use super::params::SystemParams;
use super::DynamicsError;
use crate::gear::{Crack, GearError, GearPair, Material, Member};

/// Smallest contact ratio accepted: below about 1.1 a pair runs on one tooth at the start and end
/// of engagement with no margin for tolerances, and the potential-energy model's load sharing
/// does not describe it.
pub const MIN_CONTACT_RATIO: f64 = 1.1;

/// Smallest tooth thickness at the tip circle, in modules (a common design rule: 0.2-0.4 m;
/// thinner tips chip and harden through). Unshifted pairs that pass the undercut and contact
/// ratio checks keep about 0.6 m; the check guards long addenda near those limits.
pub const MIN_TIP_THICKNESS_MODULES: f64 = 0.2;

/// Design ranges a description must fall in, beyond the geometric model's own checks: (field,
/// least, most, unit). Spur pairs outside them are not industrial gearboxes, and a pinion of
/// thousands of teeth would make the stiffness table (16 samples per tooth at least) and a
/// simulation cost without bound.
pub const DESIGN_RANGES: [(&str, f64, f64, &str); 5] = [
    ("pair.pinion_teeth", 1.0, 200.0, "teeth"),
    ("pair.gear_teeth", 1.0, 1000.0, "teeth"),
    ("pair.module_mm", 0.2, 50.0, "mm"),
    ("pair.face_width_mm", 0.5, 2000.0, "mm"),
    ("material.youngs_modulus_gpa", 1.0, 1000.0, "GPa"),
];

/// Density of steel, kg/m^3, for bodies derived from the geometry.
pub const STEEL_DENSITY_KG_PER_M3: f64 = 7850.0;

/// The spur pair in drawing units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PairDescription {
    /// Pinion (input) tooth count.
    pub pinion_teeth: u32,
    /// Gear (output) tooth count.
    pub gear_teeth: u32,
    /// Module, mm (pitch diameter over teeth; 25.4 / diametral pitch).
    pub module_mm: f64,
    /// Pressure angle, degrees.
    pub pressure_angle_deg: f64,
    /// Face width, mm.
    pub face_width_mm: f64,
    /// Addendum, in modules (1 for full depth).
    pub addendum_coefficient: f64,
    /// Dedendum, in modules (1.25 for full depth).
    pub dedendum_coefficient: f64,
}

impl Default for PairDescription {
    fn default() -> Self {
        Self::from_pair(&GearPair::default())
    }
}

impl PairDescription {
    /// The description of a pair in SI units.
    pub fn from_pair(pair: &GearPair) -> Self {
        Self {
            pinion_teeth: pair.pinion_teeth,
            gear_teeth: pair.gear_teeth,
            module_mm: pair.module_m * 1e3,
            pressure_angle_deg: pair.pressure_angle_rad.to_degrees(),
            face_width_mm: pair.face_width_m * 1e3,
            addendum_coefficient: pair.addendum_coefficient,
            dedendum_coefficient: pair.dedendum_coefficient,
        }
    }

    /// The pair in SI units (not yet validated).
    pub fn to_pair(&self) -> GearPair {
        GearPair {
            pinion_teeth: self.pinion_teeth,
            gear_teeth: self.gear_teeth,
            module_m: self.module_mm * 1e-3,
            pressure_angle_rad: self.pressure_angle_deg.to_radians(),
            face_width_m: self.face_width_mm * 1e-3,
            addendum_coefficient: self.addendum_coefficient,
            dedendum_coefficient: self.dedendum_coefficient,
        }
    }
}

/// The tooth material in drawing units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaterialDescription {
    /// Young's modulus, GPa.
    pub youngs_modulus_gpa: f64,
    /// Poisson's ratio.
    pub poisson_ratio: f64,
}

impl Default for MaterialDescription {
    fn default() -> Self {
        let m = Material::default();
        Self {
            youngs_modulus_gpa: m.youngs_modulus_pa * 1e-9,
            poisson_ratio: m.poisson_ratio,
        }
    }
}

/// The 6-DOF parameters a plant may know; each one left out is derived or assumed (see the
/// module documentation). Names and units as in [`SystemParams`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BodyDescription {
    /// Pinion mass with its shaft share, kg.
    pub pinion_mass_kg: Option<f64>,
    /// Gear mass with its shaft share, kg.
    pub gear_mass_kg: Option<f64>,
    /// Pinion polar inertia, kg m^2.
    pub pinion_inertia_kg_m2: Option<f64>,
    /// Gear polar inertia, kg m^2.
    pub gear_inertia_kg_m2: Option<f64>,
    /// Motor rotor inertia, kg m^2.
    pub motor_inertia_kg_m2: Option<f64>,
    /// Load (brake) inertia, kg m^2.
    pub load_inertia_kg_m2: Option<f64>,
    /// Motor-pinion coupling torsional stiffness, N m/rad.
    pub input_coupling_stiffness_nm_per_rad: Option<f64>,
    /// Gear-load coupling torsional stiffness, N m/rad.
    pub output_coupling_stiffness_nm_per_rad: Option<f64>,
    /// Motor-pinion coupling damping, N m s/rad.
    pub input_coupling_damping_nms_per_rad: Option<f64>,
    /// Gear-load coupling damping, N m s/rad.
    pub output_coupling_damping_nms_per_rad: Option<f64>,
    /// Pinion bearing radial stiffness, N/m.
    pub pinion_bearing_stiffness_n_per_m: Option<f64>,
    /// Gear bearing radial stiffness, N/m.
    pub gear_bearing_stiffness_n_per_m: Option<f64>,
    /// Pinion bearing radial damping, N s/m.
    pub pinion_bearing_damping_ns_per_m: Option<f64>,
    /// Gear bearing radial damping, N s/m.
    pub gear_bearing_damping_ns_per_m: Option<f64>,
    /// Mesh damping scale (c = mu k), s.
    pub mesh_damping_s: Option<f64>,
    /// Damping ratio of each coupling and bearing mode (e.g. 0.05), for the damping values not
    /// given; without it they are Table 1's.
    pub damping_ratio: Option<f64>,
}

/// A plant's gearbox: the pair, the material and the 6-DOF parameters. Every field is optional;
/// the defaults are the paper's gearbox (Table 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GearboxDescription {
    /// A name for reports and model metadata.
    pub name: String,
    /// The spur pair.
    pub pair: PairDescription,
    /// The tooth material (both members).
    pub material: MaterialDescription,
    /// Masses, inertias, couplings, bearings and damping.
    pub bodies: BodyDescription,
}

impl Default for GearboxDescription {
    fn default() -> Self {
        Self {
            name: "table1".to_owned(),
            pair: PairDescription::default(),
            material: MaterialDescription::default(),
            bodies: BodyDescription::default(),
        }
    }
}

/// The field of [`SystemParams`] a resolved value goes to.
type Slot = fn(&mut SystemParams) -> &mut f64;

/// Where a resolved parameter came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// Given in the description.
    Given,
    /// Computed from the geometry (solid steel disc) or from the damping ratio.
    Derived,
    /// Not given and not derivable: Table 1's value.
    AssumedTable1,
}

/// One parameter of a resolved gearbox and where it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The field name, as in [`BodyDescription`].
    pub field: String,
    /// The value used, in the field's unit.
    pub value: f64,
    /// Where it came from.
    pub source: Source,
}

/// A checked description: what the simulator takes, with the provenance of every parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResolvedGearbox {
    /// The description's name.
    pub name: String,
    /// The pair, SI units, validated.
    pub pair: GearPair,
    /// The material, SI units, validated.
    pub material: Material,
    /// The 6-DOF parameters, validated.
    pub params: SystemParams,
    /// Every parameter of `params` with its source.
    pub provenance: Vec<Provenance>,
    /// Contact ratio of the pair.
    pub contact_ratio: f64,
    /// Deepest root crack the pinion takes at 45 degrees (to the tooth's centre line), mm.
    pub max_crack_depth_mm: f64,
    /// Mesh frequencies over shaft speed: the pinion's tooth count.
    pub mesh_order: u32,
}

/// Why a gearbox description was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DescriptionError {
    /// The pair or material fails the geometric model's checks.
    #[error("gearbox `{name}`: {source}")]
    Gear {
        /// The description's name.
        name: String,
        /// The check that failed.
        source: GearError,
    },
    /// The contact ratio is below [`MIN_CONTACT_RATIO`].
    #[error(
        "gearbox `{name}`: contact ratio {contact_ratio:.3} is below {MIN_CONTACT_RATIO}: the pair \
         would run on a single tooth pair with no margin; use more teeth, a smaller pressure angle \
         or a longer addendum"
    )]
    ContactRatio {
        /// The description's name.
        name: String,
        /// The pair's contact ratio.
        contact_ratio: f64,
    },
    /// A member has fewer teeth than an unshifted standard rack cuts without undercut.
    #[error(
        "gearbox `{name}`: the {member} has {teeth} teeth; a standard rack with addendum \
         coefficient {addendum} at {pressure_angle_deg} degrees undercuts below {min} teeth \
         (2 ha / sin^2 alpha), and the involute model does not describe an undercut root"
    )]
    Undercut {
        /// The description's name.
        name: String,
        /// Which member.
        member: Member,
        /// Its tooth count.
        teeth: u32,
        /// The smallest count without undercut.
        min: u32,
        /// Addendum coefficient of the cutting rack (the mating dedendum minus clearance).
        addendum: f64,
        /// Pressure angle, degrees.
        pressure_angle_deg: f64,
    },
    /// The tooth tip is thinner than [`MIN_TIP_THICKNESS_MODULES`].
    #[error(
        "gearbox `{name}`: the {member}'s tip is {thickness_mm:.3} mm thick, below \
         {MIN_TIP_THICKNESS_MODULES} modules ({min_mm:.3} mm); shorten the addendum"
    )]
    ThinTip {
        /// The description's name.
        name: String,
        /// Which member.
        member: Member,
        /// Tip thickness, mm.
        thickness_mm: f64,
        /// The least accepted, mm.
        min_mm: f64,
    },
    /// A parameter value is not physical (see [`SystemParams::validate`]).
    #[error("gearbox `{name}`: {source}")]
    Params {
        /// The description's name.
        name: String,
        /// The check that failed.
        source: Box<DynamicsError>,
    },
    /// A value outside [`DESIGN_RANGES`].
    #[error("gearbox `{name}`: {field} = {value} is outside [{min}, {max}] {unit}")]
    OutOfRange {
        /// The description's name.
        name: String,
        /// The field, dotted.
        field: &'static str,
        /// The value given.
        value: f64,
        /// Least accepted.
        min: f64,
        /// Most accepted.
        max: f64,
        /// Its unit.
        unit: &'static str,
    },
    /// The damping ratio is not in [0, 1].
    #[error("gearbox `{name}`: damping_ratio {value} is outside [0, 1]")]
    DampingRatio {
        /// The description's name.
        name: String,
        /// The rejected ratio.
        value: f64,
    },
}

impl GearboxDescription {
    /// Checks the description and derives what it leaves out (see the module documentation).
    pub fn resolve(&self) -> Result<ResolvedGearbox, DescriptionError> {
        let pair = self.checked_pair()?;
        let material = Material {
            youngs_modulus_pa: self.material.youngs_modulus_gpa * 1e9,
            poisson_ratio: self.material.poisson_ratio,
        };
        material
            .validate()
            .map_err(|source| self.gear_error(source))?;
        let (params, provenance) = self.params(&pair)?;
        Ok(ResolvedGearbox {
            name: self.name.clone(),
            contact_ratio: pair.contact_ratio(),
            max_crack_depth_mm: Crack::max_depth_m(&pair, 45f64.to_radians()) * 1e3,
            mesh_order: pair.pinion_teeth,
            pair,
            material,
            params,
            provenance,
        })
    }

    fn gear_error(&self, source: GearError) -> DescriptionError {
        DescriptionError::Gear {
            name: self.name.clone(),
            source,
        }
    }

    /// The pair, through the geometric model's checks and the design limits above them. Undercut
    /// comes first: too few teeth also cause interference, and undercut is the reason to give.
    fn checked_pair(&self) -> Result<GearPair, DescriptionError> {
        self.check_design_ranges()?;
        let pair = self.pair.to_pair();
        for member in [Member::Pinion, Member::Gear] {
            self.check_undercut(&pair, member)?;
        }
        pair.validate().map_err(|source| self.gear_error(source))?;
        let contact_ratio = pair.contact_ratio();
        if contact_ratio < MIN_CONTACT_RATIO {
            return Err(DescriptionError::ContactRatio {
                name: self.name.clone(),
                contact_ratio,
            });
        }
        for member in [Member::Pinion, Member::Gear] {
            let thickness_mm = 2.0 * pair.tip_half_thickness_m(member) * 1e3;
            let min_mm = MIN_TIP_THICKNESS_MODULES * self.pair.module_mm;
            if thickness_mm < min_mm {
                return Err(DescriptionError::ThinTip {
                    name: self.name.clone(),
                    member,
                    thickness_mm,
                    min_mm,
                });
            }
        }
        Ok(pair)
    }

    /// Every value of [`DESIGN_RANGES`] within its range (NaN is outside every range).
    fn check_design_ranges(&self) -> Result<(), DescriptionError> {
        let values = [
            f64::from(self.pair.pinion_teeth),
            f64::from(self.pair.gear_teeth),
            self.pair.module_mm,
            self.pair.face_width_mm,
            self.material.youngs_modulus_gpa,
        ];
        for ((field, min, max, unit), value) in DESIGN_RANGES.into_iter().zip(values) {
            if !(min..=max).contains(&value) {
                return Err(DescriptionError::OutOfRange {
                    name: self.name.clone(),
                    field,
                    value,
                    min,
                    max,
                    unit,
                });
            }
        }
        Ok(())
    }

    /// The generating rack's straight flank reaches `addendum_coefficient` modules below the
    /// pitch line (its tip radius below that cuts the fillet, not the involute): no undercut
    /// while z >= 2 ha / sin^2 alpha (17.1 at 20 degrees, ha = 1). A pressure angle or addendum
    /// that is not a positive number is left to the geometric checks.
    fn check_undercut(&self, pair: &GearPair, member: Member) -> Result<(), DescriptionError> {
        let addendum = pair.addendum_coefficient;
        let sin = pair.pressure_angle_rad.sin();
        if !(addendum > 0.0 && sin > 0.0 && addendum.is_finite()) {
            return Ok(());
        }
        let min = (2.0 * addendum / (sin * sin))
            .ceil()
            .min(f64::from(u32::MAX)) as u32;
        let teeth = pair.teeth(member);
        if teeth < min {
            return Err(DescriptionError::Undercut {
                name: self.name.clone(),
                member,
                teeth,
                min,
                addendum,
                pressure_angle_deg: self.pair.pressure_angle_deg,
            });
        }
        Ok(())
    }

    /// The 6-DOF parameters: given, derived or Table 1's, each recorded.
    fn params(&self, pair: &GearPair) -> Result<(SystemParams, Vec<Provenance>), DescriptionError> {
        let b = &self.bodies;
        let table1 = SystemParams::table1();
        // Table 1's bodies belong to Table 1's pair; any other pair gets discs of its own size.
        let own_bodies = *pair != GearPair::default();
        let disc = |member| solid_disc(pair, member);
        let mut log = Vec::new();
        let mut pick = |field: &str, given: Option<f64>, derived: Option<f64>, table: f64| {
            let (value, source) = match (given, derived) {
                (Some(v), _) => (v, Source::Given),
                (None, Some(v)) => (v, Source::Derived),
                (None, None) => (table, Source::AssumedTable1),
            };
            log.push(Provenance {
                field: field.to_owned(),
                value,
                source,
            });
            value
        };
        let derive = |on: bool, v: f64| on.then_some(v);
        let mut p = SystemParams {
            pinion_mass_kg: pick(
                "pinion_mass_kg",
                b.pinion_mass_kg,
                derive(own_bodies, disc(Member::Pinion).0),
                table1.pinion_mass_kg,
            ),
            gear_mass_kg: pick(
                "gear_mass_kg",
                b.gear_mass_kg,
                derive(own_bodies, disc(Member::Gear).0),
                table1.gear_mass_kg,
            ),
            pinion_inertia_kg_m2: pick(
                "pinion_inertia_kg_m2",
                b.pinion_inertia_kg_m2,
                derive(own_bodies, disc(Member::Pinion).1),
                table1.pinion_inertia_kg_m2,
            ),
            gear_inertia_kg_m2: pick(
                "gear_inertia_kg_m2",
                b.gear_inertia_kg_m2,
                derive(own_bodies, disc(Member::Gear).1),
                table1.gear_inertia_kg_m2,
            ),
            ..table1
        };
        let assumed: [(&str, Option<f64>, f64, Slot); 6] = [
            (
                "motor_inertia_kg_m2",
                b.motor_inertia_kg_m2,
                table1.motor_inertia_kg_m2,
                |p| &mut p.motor_inertia_kg_m2,
            ),
            (
                "load_inertia_kg_m2",
                b.load_inertia_kg_m2,
                table1.load_inertia_kg_m2,
                |p| &mut p.load_inertia_kg_m2,
            ),
            (
                "input_coupling_stiffness_nm_per_rad",
                b.input_coupling_stiffness_nm_per_rad,
                table1.input_coupling_stiffness_nm_per_rad,
                |p| &mut p.input_coupling_stiffness_nm_per_rad,
            ),
            (
                "output_coupling_stiffness_nm_per_rad",
                b.output_coupling_stiffness_nm_per_rad,
                table1.output_coupling_stiffness_nm_per_rad,
                |p| &mut p.output_coupling_stiffness_nm_per_rad,
            ),
            (
                "pinion_bearing_stiffness_n_per_m",
                b.pinion_bearing_stiffness_n_per_m,
                table1.pinion_bearing_stiffness_n_per_m,
                |p| &mut p.pinion_bearing_stiffness_n_per_m,
            ),
            (
                "gear_bearing_stiffness_n_per_m",
                b.gear_bearing_stiffness_n_per_m,
                table1.gear_bearing_stiffness_n_per_m,
                |p| &mut p.gear_bearing_stiffness_n_per_m,
            ),
        ];
        for (field, given, table, slot) in assumed {
            *slot(&mut p) = pick(field, given, None, table);
        }
        let ratio = match b.damping_ratio {
            Some(z) if !(0.0..=1.0).contains(&z) => {
                return Err(DescriptionError::DampingRatio {
                    name: self.name.clone(),
                    value: z,
                })
            }
            other => other,
        };
        let critical = CriticalDamping::of(&p);
        let damping: [(&str, Option<f64>, f64, f64, Slot); 4] = [
            (
                "input_coupling_damping_nms_per_rad",
                b.input_coupling_damping_nms_per_rad,
                critical.input_coupling,
                table1.input_coupling_damping_nms_per_rad,
                |p| &mut p.input_coupling_damping_nms_per_rad,
            ),
            (
                "output_coupling_damping_nms_per_rad",
                b.output_coupling_damping_nms_per_rad,
                critical.output_coupling,
                table1.output_coupling_damping_nms_per_rad,
                |p| &mut p.output_coupling_damping_nms_per_rad,
            ),
            (
                "pinion_bearing_damping_ns_per_m",
                b.pinion_bearing_damping_ns_per_m,
                critical.pinion_bearing,
                table1.pinion_bearing_damping_ns_per_m,
                |p| &mut p.pinion_bearing_damping_ns_per_m,
            ),
            (
                "gear_bearing_damping_ns_per_m",
                b.gear_bearing_damping_ns_per_m,
                critical.gear_bearing,
                table1.gear_bearing_damping_ns_per_m,
                |p| &mut p.gear_bearing_damping_ns_per_m,
            ),
        ];
        for (field, given, critical, table, slot) in damping {
            *slot(&mut p) = pick(field, given, ratio.map(|z| z * critical), table);
        }
        p.mesh_damping_s = pick(
            "mesh_damping_s",
            b.mesh_damping_s,
            None,
            table1.mesh_damping_s,
        );
        p.validate().map_err(|e| DescriptionError::Params {
            name: self.name.clone(),
            source: Box::new(e),
        })?;
        Ok((p, log))
    }
}

/// Mass (kg) and polar inertia (kg m^2) of a solid steel disc of the member's pitch diameter
/// and the pair's face width: m = rho pi r^2 L, I = m r^2 / 2.
pub fn solid_disc(pair: &GearPair, member: Member) -> (f64, f64) {
    let r = pair.pitch_radius_m(member);
    let mass = STEEL_DENSITY_KG_PER_M3 * std::f64::consts::PI * r * r * pair.face_width_m;
    (mass, 0.5 * mass * r * r)
}

/// Critical damping of each coupling's two-inertia torsional mode and each bearing's radial
/// mode, `2 sqrt(k m_eff)`; a damping ratio scales these.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CriticalDamping {
    /// Motor-pinion coupling, N m s/rad.
    pub input_coupling: f64,
    /// Gear-load coupling, N m s/rad.
    pub output_coupling: f64,
    /// Pinion bearing, N s/m.
    pub pinion_bearing: f64,
    /// Gear bearing, N s/m.
    pub gear_bearing: f64,
}

impl CriticalDamping {
    /// The critical damping of each mode of `p`.
    pub fn of(p: &SystemParams) -> Self {
        let reduced = |a: f64, b: f64| a * b / (a + b);
        let critical = |k: f64, m: f64| 2.0 * (k * m).sqrt();
        Self {
            input_coupling: critical(
                p.input_coupling_stiffness_nm_per_rad,
                reduced(p.motor_inertia_kg_m2, p.pinion_inertia_kg_m2),
            ),
            output_coupling: critical(
                p.output_coupling_stiffness_nm_per_rad,
                reduced(p.gear_inertia_kg_m2, p.load_inertia_kg_m2),
            ),
            pinion_bearing: critical(p.pinion_bearing_stiffness_n_per_m, p.pinion_mass_kg),
            gear_bearing: critical(p.gear_bearing_stiffness_n_per_m, p.gear_mass_kg),
        }
    }
}
