//! Potential-energy mesh stiffness of the pair, healthy or with the root crack on pinion tooth 0,
//! and its table over one pinion revolution. This is the hand-off point of the gear stage: the
//! dynamics reads only [`MeshStiffnessTable`].
//!
//! Reference model (Yang & Lin 1987; Tian 2004; Wu, Zuo & Parey 2008): each tooth is a
//! non-uniform cantilever built in at the base circle; one tooth pair's compliance is
//! 1/k = 1/kh + sum over pinion and gear of (1/kb + 1/ks + 1/ka), with no fillet-foundation term.
//! With E Young's modulus, nu Poisson's ratio, L the face width, alpha1 the force angle at the
//! contact, alpha2 the base half tooth angle and h(a) = sin a + (alpha2 - a) cos a:
//!
//! - Hertzian: kh = pi E L / (4 (1 - nu^2)), constant along the path.
//! - bending: 1/kb = int_{-alpha1}^{alpha2} 3 {1 + cos alpha1 [(alpha2 - a) sin a - cos a]}^2
//!   (alpha2 - a) cos a / (2 E L h(a)^3) da
//! - shear: 1/ks = int 1.2 (1 + nu) (alpha2 - a) cos a cos^2 alpha1 / (E L h(a)) da
//! - axial compression: 1/ka = int (alpha2 - a) cos a sin^2 alpha1 / (2 E L h(a)) da
//!
//! On the cracked tooth, sections cut by the limiting line (see [`super::crack`]) use
//! [sin alpha2 - q sin v / rb1 + h(a)] in place of 2 h(a) in the section thickness: the bending
//! integrand becomes 12 {..}^2 (alpha2 - a) cos a / (E L [..]^3) and the shear one
//! 2.4 (1 + nu) (alpha2 - a) cos a cos^2 alpha1 / (E L [..]); Hertzian and axial are unchanged.
//! `tests/gear.rs` checks these forms against a direct integration of the beam energies along the
//! tooth height. The integrals are tabulated once per tooth along the profile (private module
//! `tooth_energy`), so a contact position costs a four-point remainder and a 2^15-point table
//! builds in about 10 ms.

use std::f64::consts::{PI, TAU};

use rayon::prelude::*;

use super::crack::{Crack, CutSections};
use super::geometry::{wrap_angle_rad, GearPair, Member};
use super::tooth_energy::{thickness_zero_rad, CumulativeEnergy, Resolution, SectionTerms, TERMS};
use super::GearError;

/// Isotropic elastic constants of both members.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Material {
    /// Young's modulus E, pascals.
    pub youngs_modulus_pa: f64,
    /// Poisson's ratio nu.
    pub poisson_ratio: f64,
}

impl Default for Material {
    /// Steel as in Table 1: E = 2.068e11 Pa, nu = 0.3.
    fn default() -> Self {
        Material {
            youngs_modulus_pa: 2.068e11,
            poisson_ratio: 0.3,
        }
    }
}

impl Material {
    /// Checks E > 0 finite and nu in (-1, 0.5).
    pub fn validate(&self) -> Result<(), GearError> {
        if !(self.youngs_modulus_pa.is_finite() && self.youngs_modulus_pa > 0.0) {
            return Err(GearError::NotPositiveFinite {
                name: "youngs_modulus_pa",
                value: self.youngs_modulus_pa,
            });
        }
        if !(self.poisson_ratio > -1.0 && self.poisson_ratio < 0.5) {
            return Err(GearError::PoissonRatioOutOfRange {
                value: self.poisson_ratio,
            });
        }
        Ok(())
    }

    /// Shear modulus G = E / (2 (1 + nu)), pascals.
    pub fn shear_modulus_pa(&self) -> f64 {
        self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))
    }
}

/// Hertzian contact stiffness kh = pi E L / (4 (1 - nu^2)) of one tooth pair (Yang & Lin 1987), N/m.
pub fn hertzian_stiffness_n_per_m(pair: &GearPair, material: &Material) -> f64 {
    let nu = material.poisson_ratio;
    PI * material.youngs_modulus_pa * pair.face_width_m / (4.0 * (1.0 - nu * nu))
}

/// Compliances of one tooth at one contact position, m/N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToothCompliance {
    /// 1/kb, from the bending energy.
    pub bending_m_per_n: f64,
    /// 1/ks, from the shear energy.
    pub shear_m_per_n: f64,
    /// 1/ka, from the axial compressive energy.
    pub axial_m_per_n: f64,
}

impl ToothCompliance {
    /// 1/kb + 1/ks + 1/ka.
    pub fn total_m_per_n(&self) -> f64 {
        self.bending_m_per_n + self.shear_m_per_n + self.axial_m_per_n
    }
}

/// The compliance terms of one tooth pair at one contact position, m/N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairCompliance {
    /// 1/kh, Hertzian contact.
    pub hertzian_m_per_n: f64,
    /// The pinion tooth's terms (cracked if the pair is tooth 0 of a cracked pinion).
    pub pinion: ToothCompliance,
    /// The gear tooth's terms.
    pub gear: ToothCompliance,
}

impl PairCompliance {
    /// The pair's total compliance 1/k.
    pub fn total_m_per_n(&self) -> f64 {
        self.hertzian_m_per_n + self.pinion.total_m_per_n() + self.gear.total_m_per_n()
    }

    /// The pair's stiffness k.
    pub fn stiffness_n_per_m(&self) -> f64 {
        1.0 / self.total_m_per_n()
    }
}

/// Compliance breakdown of one tooth pair touching at line-of-action position `s_m` (metres from
/// T1, within [contact start, contact end]); `crack` applies to the pinion tooth of this pair.
/// Inputs are assumed valid (see [`MeshStiffnessTable::build`]); invalid ones give unspecified
/// numbers, never a panic.
pub fn tooth_pair_compliance(
    pair: &GearPair,
    material: &Material,
    crack: Option<&Crack>,
    s_m: f64,
) -> PairCompliance {
    PairModel::new(pair, material, crack).pair_compliance(s_m, true)
}

/// Stiffness of one tooth pair touching at line-of-action position `s_m`, N/m (see
/// [`tooth_pair_compliance`]).
pub fn tooth_pair_stiffness_n_per_m(
    pair: &GearPair,
    material: &Material,
    crack: Option<&Crack>,
    s_m: f64,
) -> f64 {
    tooth_pair_compliance(pair, material, crack, s_m).stiffness_n_per_m()
}

/// One member's tooth, with its energy integrals tabulated along the profile.
#[derive(Debug, Clone)]
struct ToothEnergy {
    member: Member,
    intact: CumulativeEnergy,
    /// For the cracked tooth: the integrals over cut sections, tabulated from alpha2 down to
    /// -alpha_g (or the tip), and alpha_g itself.
    cut: Option<(CumulativeEnergy, f64)>,
}

impl ToothEnergy {
    fn new(
        pair: &GearPair,
        member: Member,
        cut: Option<CutSections>,
        resolution: &Resolution,
    ) -> Self {
        let alpha2 = pair.base_half_tooth_angle_rad(member);
        // The tip is where the contact ends on this member's flank: s_end on the pinion,
        // s_start on the gear.
        let tip_s = match member {
            Member::Pinion => pair.contact_end_m(),
            Member::Gear => pair.contact_start_m(),
        };
        let tip = -pair.force_angle_rad(member, tip_s);
        let gap = tip - thickness_zero_rad(alpha2, tip);
        let max_cell =
            ((alpha2 - tip) / resolution.min_cells as f64).min(gap * resolution.max_cell_per_gap);
        let table = |tip_offset, lowest| {
            let terms = SectionTerms {
                alpha2_rad: alpha2,
                tip_offset,
            };
            CumulativeEnergy::new(terms, lowest, max_cell, resolution)
        };
        ToothEnergy {
            member,
            intact: table(None, tip),
            cut: cut.map(|c| {
                (
                    table(Some(c.tip_offset), tip.max(-c.alpha_g_rad)),
                    c.alpha_g_rad,
                )
            }),
        }
    }

    /// The five integrals [B0, B1, B2, S, A] from the contact at force angle alpha1 to the base.
    fn integrals(&self, alpha1_rad: f64) -> [f64; TERMS] {
        let lower = -alpha1_rad;
        match &self.cut {
            None => self.intact.above(lower),
            Some((cut, alpha_g)) => {
                // Cut sections from the base up to -alpha_g; above that (a contact beyond alpha_g,
                // crack case 1) the sections are intact. The kink at -alpha_g is a table boundary.
                let cut_lower = lower.max(-alpha_g);
                let mut total = cut.above(cut_lower);
                if lower < cut_lower {
                    let upper = self.intact.above(lower);
                    let base = self.intact.above(cut_lower);
                    for ((t, u), b) in total.iter_mut().zip(upper).zip(base) {
                        *t += u - b;
                    }
                }
                total
            }
        }
    }
}

/// The constants of a pair, material and crack, resolved once for many contact positions.
#[derive(Debug, Clone)]
struct PairModel<'a> {
    pair: &'a GearPair,
    stiffness_scale: f64,
    one_plus_nu: f64,
    hertzian_m_per_n: f64,
    pinion: ToothEnergy,
    cracked_pinion: Option<ToothEnergy>,
    gear: ToothEnergy,
}

impl<'a> PairModel<'a> {
    fn new(pair: &'a GearPair, material: &Material, crack: Option<&Crack>) -> Self {
        Self::with_resolution(pair, material, crack, &Resolution::STANDARD)
    }

    fn with_resolution(
        pair: &'a GearPair,
        material: &Material,
        crack: Option<&Crack>,
        resolution: &Resolution,
    ) -> Self {
        let cut = crack.and_then(|c| c.cut_sections(pair));
        PairModel {
            pair,
            stiffness_scale: material.youngs_modulus_pa * pair.face_width_m,
            one_plus_nu: 1.0 + material.poisson_ratio,
            hertzian_m_per_n: 1.0 / hertzian_stiffness_n_per_m(pair, material),
            pinion: ToothEnergy::new(pair, Member::Pinion, None, resolution),
            cracked_pinion: cut
                .map(|c| ToothEnergy::new(pair, Member::Pinion, Some(c), resolution)),
            gear: ToothEnergy::new(pair, Member::Gear, None, resolution),
        }
    }

    /// One pair at s; `cracked` says whether this pair's pinion tooth is the cracked one.
    fn pair_compliance(&self, s_m: f64, cracked: bool) -> PairCompliance {
        let pinion = match (&self.cracked_pinion, cracked) {
            (Some(tooth), true) => tooth,
            _ => &self.pinion,
        };
        PairCompliance {
            hertzian_m_per_n: self.hertzian_m_per_n,
            pinion: self.tooth_compliance(pinion, s_m),
            gear: self.tooth_compliance(&self.gear, s_m),
        }
    }

    fn tooth_compliance(&self, tooth: &ToothEnergy, s_m: f64) -> ToothCompliance {
        let alpha1 = self.pair.force_angle_rad(tooth.member, s_m);
        let (sin1, cos1) = alpha1.sin_cos();
        let [b0, b1, b2, shear, axial] = tooth.integrals(alpha1);
        // The squared moment arm ((1 - cos alpha1) + cos alpha1 d)^2 expanded (see
        // `tooth_energy`); 1 - cos alpha1 = sin^2 / (1 + cos) keeps its small value exact.
        let e = sin1 * sin1 / (1.0 + cos1);
        let bending = e * e * b0 + 2.0 * e * cos1 * b1 + cos1 * cos1 * b2;
        ToothCompliance {
            bending_m_per_n: bending / self.stiffness_scale,
            shear_m_per_n: shear * self.one_plus_nu * cos1 * cos1 / self.stiffness_scale,
            axial_m_per_n: axial * sin1 * sin1 / self.stiffness_scale,
        }
    }

    /// Mesh stiffness at pinion angle theta: the sum over the pairs in contact.
    fn mesh_stiffness_n_per_m(&self, pinion_angle_rad: f64) -> f64 {
        self.pair
            .contacts(pinion_angle_rad)
            .as_slice()
            .iter()
            .map(|c| {
                self.pair_compliance(c.s_m, c.tooth == 0)
                    .stiffness_n_per_m()
            })
            .sum()
    }
}

/// The mesh stiffness over one pinion revolution, sampled uniformly in pinion angle, with the
/// lookups the dynamics needs (interpolated value, exact mean over an angle interval).
#[derive(Debug, Clone)]
pub struct MeshStiffnessTable {
    samples_n_per_m: Vec<f64>,
    /// `cumulative[i]` = integral of the interpolant from 0 to i * step (N rad / m); N + 1 entries.
    cumulative: Vec<f64>,
    step_rad: f64,
    /// Samples per tooth pitch: the table holds a whole number of them (see [`Self::build`]).
    points_per_pitch: usize,
    pitch_rad: f64,
    min_n_per_m: f64,
    max_n_per_m: f64,
}

impl MeshStiffnessTable {
    /// The default resolution, at least 2^15 samples per revolution (32775 = 19 x 1725 for
    /// Table 1's pinion).
    pub const DEFAULT_POINTS_PER_REVOLUTION: usize = 1 << 15;

    /// The fewest samples accepted for a pair: 16 per mesh period, so that single and double
    /// contact are both resolved.
    pub fn min_points_per_revolution(pair: &GearPair) -> usize {
        16 * pair.pinion_teeth as usize
    }

    /// Samples the mesh stiffness at pinion angles i 2 pi / N, i = 0..N, by summing the healthy
    /// or (for tooth 0 of a cracked pinion) cracked single-pair stiffness of the pairs in contact.
    /// Validates the pair, material, crack and resolution.
    ///
    /// N is `points_per_revolution` rounded up to a whole number M of samples per tooth pitch,
    /// and sample j M + r sits at exactly j pitch + r pitch / M, the expression the contact rule
    /// uses: every tooth's engagement then falls on a sample and its disengagement at the same
    /// place in a cell, so a healthy table repeats every tooth to rounding. With N not a multiple
    /// of the tooth count, each tooth's stiffness jump sat at a different point of its cell; the
    /// interpolant moved the jump by up to half a cell (0.5 us at 30 Hz), differently for each
    /// tooth, and the simulated healthy response carried shaft orders that are not mesh
    /// harmonics (`tests/mesh_periodic.rs`).
    pub fn build(
        pair: &GearPair,
        material: &Material,
        crack: Option<&Crack>,
        points_per_revolution: usize,
    ) -> Result<Self, GearError> {
        pair.validate()?;
        material.validate()?;
        if let Some(c) = crack {
            c.validate(pair)?;
        }
        let min = Self::min_points_per_revolution(pair);
        if points_per_revolution < min {
            return Err(GearError::TooFewPoints {
                points: points_per_revolution,
                min,
            });
        }
        let model = PairModel::new(pair, material, crack);
        let teeth = pair.pinion_teeth as usize;
        let points_per_pitch = points_per_revolution.div_ceil(teeth);
        let points_per_revolution = points_per_pitch * teeth;
        let pitch_rad = pair.tooth_pitch_angle_rad();
        let mut samples = vec![0.0; points_per_revolution];
        const CHUNK: usize = 512;
        samples
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, value) in chunk.iter_mut().enumerate() {
                    let theta = sample_angle_rad(c * CHUNK + k, points_per_pitch, pitch_rad);
                    *value = model.mesh_stiffness_n_per_m(theta);
                }
            });
        Ok(Self::from_samples(samples, points_per_pitch, pitch_rad))
    }

    fn from_samples(samples_n_per_m: Vec<f64>, points_per_pitch: usize, pitch_rad: f64) -> Self {
        let n = samples_n_per_m.len();
        let step_rad = TAU / n as f64;
        let mut cumulative = Vec::with_capacity(n + 1);
        let mut total = 0.0;
        cumulative.push(total);
        for i in 0..n {
            // Trapezoid = exact integral of the linear interpolant between samples.
            total += 0.5 * step_rad * (samples_n_per_m[i] + samples_n_per_m[(i + 1) % n]);
            cumulative.push(total);
        }
        let min_n_per_m = samples_n_per_m
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let max_n_per_m = samples_n_per_m
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        MeshStiffnessTable {
            samples_n_per_m,
            cumulative,
            step_rad,
            points_per_pitch,
            pitch_rad,
            min_n_per_m,
            max_n_per_m,
        }
    }

    /// The pinion angle at which sample i was taken (i 2 pi / N up to rounding), radians.
    pub fn sample_angle_rad(&self, i: usize) -> f64 {
        sample_angle_rad(i, self.points_per_pitch, self.pitch_rad)
    }

    /// Number of samples per pinion revolution.
    pub fn points_per_revolution(&self) -> usize {
        self.samples_n_per_m.len()
    }

    /// The samples: element i is k at pinion angle i 2 pi / N, N/m.
    pub fn samples_n_per_m(&self) -> &[f64] {
        &self.samples_n_per_m
    }

    /// k at any pinion angle (radians, any real), by periodic linear interpolation, N/m.
    pub fn mesh_stiffness_n_per_m(&self, pinion_angle_rad: f64) -> f64 {
        let (i, f) = self.locate(wrap_angle_rad(pinion_angle_rad));
        let k0 = self.samples_n_per_m[i];
        let k1 = self.samples_n_per_m[(i + 1) % self.samples_n_per_m.len()];
        k0 + (k1 - k0) * f
    }

    /// Mean of k over [a, b] (any reals, possibly more than a revolution apart): the exact integral
    /// of the piecewise-linear interpolant over (b - a), in O(1) from the cumulative table; k(a)
    /// when b == a. Symmetric in a and b.
    pub fn mean_stiffness_between(&self, angle_a_rad: f64, angle_b_rad: f64) -> f64 {
        if angle_b_rad == angle_a_rad {
            return self.mesh_stiffness_n_per_m(angle_a_rad);
        }
        let (turns_a, local_a) = Self::split_turns(angle_a_rad);
        let (turns_b, local_b) = Self::split_turns(angle_b_rad);
        let per_turn = self.cumulative[self.samples_n_per_m.len()];
        // Whole turns and the in-turn parts are differenced separately, so that large angles do
        // not cancel catastrophically.
        let integral = (turns_b - turns_a) * per_turn
            + (self.integral_from_zero(local_b) - self.integral_from_zero(local_a));
        integral / (angle_b_rad - angle_a_rad)
    }

    /// Antiderivative of the interpolant from angle 0 to any real angle (N rad / m): whole turns
    /// plus the in-turn part. Differences of it over one integration step are accurate to about
    /// 1e-10 relative for runs of up to a few thousand revolutions.
    pub fn stiffness_integral(&self, angle_rad: f64) -> f64 {
        let (turns, local) = Self::split_turns(angle_rad);
        turns * self.cumulative[self.samples_n_per_m.len()] + self.integral_from_zero(local)
    }

    /// Smallest sample, N/m.
    pub fn min_n_per_m(&self) -> f64 {
        self.min_n_per_m
    }

    /// Largest sample, N/m.
    pub fn max_n_per_m(&self) -> f64 {
        self.max_n_per_m
    }

    /// Mean over a revolution (of the interpolant, equal to the mean of the samples), N/m.
    pub fn mean_n_per_m(&self) -> f64 {
        self.cumulative[self.samples_n_per_m.len()] / TAU
    }

    /// Sample index and fraction for an angle in [0, 2 pi).
    fn locate(&self, wrapped_rad: f64) -> (usize, f64) {
        let x = wrapped_rad / self.step_rad;
        // A NaN angle saturates to index 0 and propagates through the fraction.
        let i = (x.floor() as usize).min(self.samples_n_per_m.len() - 1);
        (i, x - i as f64)
    }

    /// Integral of the interpolant from 0 to an angle in [0, 2 pi).
    fn integral_from_zero(&self, wrapped_rad: f64) -> f64 {
        let (i, f) = self.locate(wrapped_rad);
        let k0 = self.samples_n_per_m[i];
        let k1 = self.samples_n_per_m[(i + 1) % self.samples_n_per_m.len()];
        self.cumulative[i] + self.step_rad * f * (k0 + 0.5 * (k1 - k0) * f)
    }

    /// An angle as whole turns and a remainder in [0, 2 pi).
    fn split_turns(angle_rad: f64) -> (f64, f64) {
        let local = wrap_angle_rad(angle_rad);
        (((angle_rad - local) / TAU).round(), local)
    }
}

/// Angle of sample i of a table with M samples per pitch: j pitch + r (pitch / M) for
/// i = j M + r, so that r = 0 is bit for bit the engagement angle of tooth j in
/// [`GearPair::tooth_contact`].
fn sample_angle_rad(i: usize, points_per_pitch: usize, pitch_rad: f64) -> f64 {
    let (tooth, r) = (i / points_per_pitch, i % points_per_pitch);
    tooth as f64 * pitch_rad + r as f64 * (pitch_rad / points_per_pitch as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn positions(pair: &GearPair) -> Vec<f64> {
        let (s0, s1) = (pair.contact_start_m(), pair.contact_end_m());
        (0..=40).map(|i| s0 + (s1 - s0) * i as f64 / 40.0).collect()
    }

    #[test]
    fn refining_the_quadrature_changes_nothing() {
        let pair = GearPair::default();
        let material = Material::default();
        let std = Resolution::STANDARD;
        let finer_cells = Resolution {
            min_cells: 2 * std.min_cells,
            max_cell_per_gap: 0.5 * std.max_cell_per_gap,
            ..std
        };
        let more_nodes = Resolution {
            nodes_per_cell: 2 * std.nodes_per_cell,
            ..std
        };
        let mut worst: f64 = 0.0;
        for q in [
            None,
            Some(0.5e-3),
            Some(1.3e-3),
            Some(3.1e-3),
            Some(3.85e-3),
        ] {
            let crack = q.map(|q| Crack::new(q, Crack::DEFAULT_ANGLE_RAD, &pair).unwrap());
            let model = PairModel::new(&pair, &material, crack.as_ref());
            let refined = [finer_cells, more_nodes]
                .map(|r| PairModel::with_resolution(&pair, &material, crack.as_ref(), &r));
            for s in positions(&pair) {
                let k = model.pair_compliance(s, true).total_m_per_n();
                for m in &refined {
                    let kf = m.pair_compliance(s, true).total_m_per_n();
                    worst = worst.max((k / kf - 1.0).abs());
                }
            }
        }
        eprintln!("worst relative change on refinement: {worst:e}");
        assert!(worst < 1e-13, "worst relative change {worst:e}");
    }

    #[test]
    fn table_samples_are_sums_of_pair_stiffness() {
        let pair = GearPair::default();
        let material = Material::default();
        let crack = Crack::new(1.3e-3, Crack::DEFAULT_ANGLE_RAD, &pair).unwrap();
        let n = 19 * 64 - 5;
        let table = MeshStiffnessTable::build(&pair, &material, Some(&crack), n).unwrap();
        assert_eq!(table.points_per_revolution(), 19 * 64);
        for i in (0..19 * 64).step_by(7) {
            let theta = table.sample_angle_rad(i);
            assert!((theta - i as f64 * TAU / (19.0 * 64.0)).abs() < 1e-14);
            let expected: f64 = pair
                .contacts(theta)
                .as_slice()
                .iter()
                .map(|c| {
                    let crack = (c.tooth == 0).then_some(&crack);
                    tooth_pair_stiffness_n_per_m(&pair, &material, crack, c.s_m)
                })
                .sum();
            let got = table.samples_n_per_m()[i];
            assert_eq!(got, expected, "sample {i}");
        }
    }
}
