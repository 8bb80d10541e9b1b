//! Integration tests of the gear stage: geometry against Table 1, contact kinematics, the mesh
//! stiffness table, the crack model, an independent check of Tian's alpha-form integrals against
//! the beam energies integrated along the tooth height, and input validation.
//!
//! `cargo test --release --test gear table_1_numbers -- --nocapture` prints the numbers quoted in
//! docs/stiffness.md.

use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::time::Instant;

use gearbox_diag::gear::{
    hertzian_stiffness_n_per_m, tooth_pair_compliance, Crack, CrackCase, GearError, GearPair,
    Material, Member, MeshStiffnessTable,
};

const MM: f64 = 1e-3;

fn crack(depth_mm: f64) -> Crack {
    Crack::new(
        depth_mm * MM,
        Crack::DEFAULT_ANGLE_RAD,
        &GearPair::default(),
    )
    .unwrap()
}

fn table(crack: Option<&Crack>, points: usize) -> MeshStiffnessTable {
    MeshStiffnessTable::build(&GearPair::default(), &Material::default(), crack, points).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

// ---------------------------------------------------------------- geometry

#[test]
fn contact_ratio_and_base_radii_match_table_1() {
    let pair = GearPair::default();
    pair.validate().unwrap();
    assert!(
        (pair.contact_ratio() - 1.6456).abs() < 1e-3,
        "{}",
        pair.contact_ratio()
    );
    let rb1_mm = pair.base_radius_m(Member::Pinion) / MM;
    let rb2_mm = pair.base_radius_m(Member::Gear) / MM;
    assert!((rb1_mm - 28.3435).abs() < 1e-3, "rb1 {rb1_mm}");
    assert!((rb2_mm - 71.6046).abs() < 1e-3, "rb2 {rb2_mm}");
    // The contact ratio is also the engagement span over the tooth pitch.
    let ratio = pair.engagement_span_rad() / pair.tooth_pitch_angle_rad();
    assert!(rel(ratio, pair.contact_ratio()) < 1e-12);
}

#[test]
fn contact_runs_from_gear_tip_to_pinion_tip_with_the_printed_kinematics() {
    let pair = GearPair::default();
    let rb1 = pair.base_radius_m(Member::Pinion);
    // Tooth 0 enters at theta = 0 at s_start and moves rb1 per radian.
    let c0 = pair.tooth_contact(0, 0.0).unwrap();
    assert_eq!(c0.s_m, pair.contact_start_m());
    let c = pair.tooth_contact(0, 0.3).unwrap();
    assert!((c.s_m - (pair.contact_start_m() + 0.3 * rb1)).abs() < 1e-15);
    assert!(pair
        .tooth_contact(0, pair.engagement_span_rad() + 1e-9)
        .is_none());
    assert!(pair.tooth_contact(0, -1e-9).is_none());
    // Tooth j is tooth 0 delayed by j pitches.
    let p = pair.tooth_pitch_angle_rad();
    let c3 = pair.tooth_contact(3, 3.0 * p + 0.1).unwrap();
    assert!((c3.s_m - pair.tooth_contact(0, 0.1).unwrap().s_m).abs() < 1e-15);
    // At the ends of the path the contact is at the tips: radius on the pinion sqrt(rb1^2 + s^2).
    let r_end = (rb1 * rb1 + pair.contact_end_m().powi(2)).sqrt();
    assert!((r_end - pair.addendum_radius_m(Member::Pinion)).abs() < 1e-15);
    let rb2 = pair.base_radius_m(Member::Gear);
    let s2 = pair.line_of_action_length_m() - pair.contact_start_m();
    assert!(((rb2 * rb2 + s2 * s2).sqrt() - pair.addendum_radius_m(Member::Gear)).abs() < 1e-15);
    // Force angle alpha1 = tan(contact pressure angle) - alpha2 on each member.
    for member in [Member::Pinion, Member::Gear] {
        let s = 0.01;
        let expected = pair.contact_pressure_angle_rad(member, s).tan()
            - pair.base_half_tooth_angle_rad(member);
        assert!((pair.force_angle_rad(member, s) - expected).abs() < 1e-14);
    }
    // At the pitch point both contact pressure angles equal the pressure angle.
    let s_pitch = rb1 * pair.pressure_angle_rad.tan();
    for member in [Member::Pinion, Member::Gear] {
        let a = pair.contact_pressure_angle_rad(member, s_pitch);
        assert!((a - pair.pressure_angle_rad).abs() < 1e-12, "{member}");
    }
}

#[test]
fn half_thickness_follows_the_involute() {
    let pair = GearPair::default();
    let m = Member::Pinion;
    // At the pitch circle the arc thickness is half the circular pitch: pi m / 2.
    let rp = pair.pitch_radius_m(m);
    let half_arc = rp * (PI / (2.0 * 19.0));
    let chord = pair.half_thickness_m(m, rp).unwrap();
    assert!((chord - rp * (half_arc / rp).sin()).abs() < 1e-15);
    // At the base circle it is rb sin(alpha2).
    let rb = pair.base_radius_m(m);
    let at_base = pair.half_thickness_m(m, rb).unwrap();
    assert!((at_base - rb * pair.base_half_tooth_angle_rad(m).sin()).abs() < 1e-15);
}

#[test]
fn pairs_in_contact_alternate_one_and_two_with_double_fraction_cr_minus_1() {
    let pair = GearPair::default();
    let n = 200_000;
    let counts: Vec<usize> = (0..n)
        .map(|i| pair.pairs_in_contact(i as f64 * TAU / n as f64))
        .collect();
    assert!(counts.iter().all(|&c| c == 1 || c == 2));
    let double = counts.iter().filter(|&&c| c == 2).count() as f64 / n as f64;
    assert!(
        (double - (pair.contact_ratio() - 1.0)).abs() < 1e-3,
        "double-contact fraction {double}"
    );
    // Each tooth engages and leaves once per revolution: 2 N1 changes, alternating.
    let changes: Vec<usize> = (0..n)
        .filter(|&i| counts[i] != counts[(i + 1) % n])
        .collect();
    assert_eq!(changes.len(), 2 * pair.pinion_teeth as usize);
    for w in changes.windows(2) {
        assert_ne!(counts[w[0]], counts[w[1]], "changes must alternate");
    }
    // Double contact starts when a tooth engages, at multiples of the pitch.
    let p = pair.tooth_pitch_angle_rad();
    for j in 0..19 {
        assert_eq!(pair.pairs_in_contact(j as f64 * p + 1e-9), 2);
        assert_eq!(pair.pairs_in_contact(j as f64 * p - 1e-9), 1);
    }
}

// ---------------------------------------------------------------- stiffness table

#[test]
fn hertzian_term_is_constant_and_matches_table_1() {
    let pair = GearPair::default();
    let material = Material::default();
    let kh = PI * 2.068e11 * 0.016 / (4.0 * (1.0 - 0.09));
    assert!(rel(kh, 2.856e9) < 1e-3, "{kh}");
    for i in 0..=10 {
        let s = pair.contact_start_m() + pair.path_of_contact_m() * i as f64 / 10.0;
        let c = tooth_pair_compliance(&pair, &material, Some(&crack(1.3)), s);
        assert!(rel(1.0 / c.hertzian_m_per_n, kh) < 1e-14);
        assert!(rel(1.0 / c.total_m_per_n(), c.stiffness_n_per_m()) < 1e-15);
    }
}

#[test]
fn table_is_periodic_and_interpolates_linearly() {
    let t = table(None, 19 * 64);
    let n = t.points_per_revolution();
    let step = TAU / n as f64;
    for &theta in &[0.0, 0.1234, 3.0, 6.2] {
        let k = t.mesh_stiffness_n_per_m(theta);
        for turns in [-3.0, 1.0, 7.0] {
            let other = t.mesh_stiffness_n_per_m(theta + turns * TAU);
            assert!(rel(other, k) < 1e-9, "theta {theta} turns {turns}");
        }
    }
    let s = t.samples_n_per_m();
    assert_eq!(t.mesh_stiffness_n_per_m(5.0 * step), s[5]);
    let mid = t.mesh_stiffness_n_per_m(5.5 * step);
    assert!(rel(mid, 0.5 * (s[5] + s[6])) < 1e-12);
    // Between the last sample and 2 pi the interpolant runs back to sample 0.
    let last = t.mesh_stiffness_n_per_m(TAU - 0.5 * step);
    assert!(rel(last, 0.5 * (s[n - 1] + s[0])) < 1e-12);
    assert!(t.mesh_stiffness_n_per_m(f64::NAN).is_nan());
    let mean: f64 = s.iter().sum::<f64>() / n as f64;
    assert!(rel(t.mean_n_per_m(), mean) < 1e-12);
    let min = s.iter().copied().fold(f64::INFINITY, f64::min);
    let max = s.iter().copied().fold(0.0, f64::max);
    assert_eq!((t.min_n_per_m(), t.max_n_per_m()), (min, max));
}

/// Samples within 1e-9 rad of an instant where a tooth engages or leaves (which rounding may put
/// on either side).
fn near_engagement_instant(pair: &GearPair, theta: f64) -> bool {
    let p = pair.tooth_pitch_angle_rad();
    let span = pair.engagement_span_rad();
    (0..pair.pinion_teeth).any(|j| {
        [j as f64 * p, j as f64 * p + span].iter().any(|&instant| {
            let d = (theta - instant).rem_euclid(TAU);
            d < 1e-9 || TAU - d < 1e-9
        })
    })
}

#[test]
fn every_healthy_tooth_gives_the_same_curve() {
    // 512 samples per tooth pitch, so a shift by 2 pi / 19 is a whole number of samples.
    let pair = GearPair::default();
    let per_pitch = 512;
    let n = 19 * per_pitch;
    let t = table(None, n);
    let s = t.samples_n_per_m();
    let step = TAU / n as f64;
    let mut compared = 0;
    for i in 0..n {
        if near_engagement_instant(&pair, i as f64 * step) {
            continue;
        }
        let j = (i + per_pitch) % n;
        assert!(rel(s[j], s[i]) < 1e-12, "sample {i}: {} vs {}", s[i], s[j]);
        compared += 1;
    }
    assert!(compared > n - 100);
    // The healthy mean is a mesh-period mean: the same over any pitch window.
    let p = pair.tooth_pitch_angle_rad();
    let m0 = t.mean_stiffness_between(0.3, 0.3 + p);
    let m1 = t.mean_stiffness_between(4.1, 4.1 + p);
    assert!(rel(m0, m1) < 1e-9, "{m0} vs {m1}");
}

#[test]
fn crack_lowers_only_tooth_0_samples_and_more_as_it_grows() {
    let pair = GearPair::default();
    let n = 19 * 256;
    let step = TAU / n as f64;
    let healthy = table(None, n);
    let zero = table(Some(&crack(0.0)), n);
    assert_eq!(
        zero.samples_n_per_m(),
        healthy.samples_n_per_m(),
        "q = 0 must be healthy"
    );
    let depths_mm = [0.5, 1.3, 2.0, 3.1, 3.8];
    let cracked: Vec<_> = depths_mm
        .iter()
        .map(|&q| table(Some(&crack(q)), n))
        .collect();
    let mut tooth0_samples = 0;
    for i in 0..n {
        let theta = i as f64 * step;
        let tooth0 = pair.contacts(theta).as_slice().iter().any(|c| c.tooth == 0);
        let k_healthy = healthy.samples_n_per_m()[i];
        if !tooth0 {
            for (t, q) in cracked.iter().zip(depths_mm) {
                assert_eq!(t.samples_n_per_m()[i], k_healthy, "q {q} mm, sample {i}");
            }
            continue;
        }
        tooth0_samples += 1;
        let mut previous = k_healthy;
        for (t, q) in cracked.iter().zip(depths_mm) {
            let k = t.samples_n_per_m()[i];
            assert!(
                k < previous,
                "q {q} mm, sample {i}: {k} not below {previous}"
            );
            previous = k;
        }
    }
    // Tooth 0 is engaged for its span out of the revolution.
    let expected = pair.engagement_span_rad() / TAU * n as f64;
    assert!((tooth0_samples as f64 - expected).abs() <= 2.0);
    for (t, q) in cracked.iter().zip(depths_mm) {
        assert!(t.min_n_per_m() < healthy.min_n_per_m(), "q {q}");
        assert!(t.mean_n_per_m() < healthy.mean_n_per_m(), "q {q}");
    }
}

#[test]
fn paper_cracks_fall_in_their_cases() {
    let pair = GearPair::default();
    let (c1, c2) = (crack(1.3), crack(3.1));
    assert_eq!(c1.case(&pair), CrackCase::Case1);
    assert_eq!(c2.case(&pair), CrackCase::Case2);
    let hr = pair.tip_half_thickness_m(Member::Pinion);
    assert!(c1.tip_distance_from_centre_line_m(&pair) >= hr);
    assert!(c2.tip_distance_from_centre_line_m(&pair) < hr);
    let q_max = Crack::max_depth_m(&pair, Crack::DEFAULT_ANGLE_RAD);
    assert!(
        rel(
            q_max,
            28.3435 * (PI / 38.0 + 0.014904383867336).sin() / 0.5f64.sqrt() * MM
        ) < 1e-5
    );
}

#[test]
fn depths_up_to_the_centre_line_work() {
    let pair = GearPair::default();
    let q_max = Crack::max_depth_m(&pair, Crack::DEFAULT_ANGLE_RAD);
    let mut previous = f64::INFINITY;
    for fraction in [0.0, 0.25, 0.5, 0.9, 0.99, 0.999_999] {
        let c = Crack::new(fraction * q_max, Crack::DEFAULT_ANGLE_RAD, &pair).unwrap();
        let t = MeshStiffnessTable::build(&pair, &Material::default(), Some(&c), 19 * 64).unwrap();
        assert!(t
            .samples_n_per_m()
            .iter()
            .all(|k| k.is_finite() && *k > 0.0));
        assert!(t.min_n_per_m() <= previous);
        previous = t.min_n_per_m();
    }
    // Other crack angles are accepted too.
    for v_deg in [10.0, 30.0, 60.0, 80.0] {
        let v = f64::to_radians(v_deg);
        let c = Crack::new(0.5 * Crack::max_depth_m(&pair, v), v, &pair).unwrap();
        assert!(MeshStiffnessTable::build(&pair, &Material::default(), Some(&c), 19 * 16).is_ok());
    }
}

#[test]
fn mean_between_equals_numeric_average_of_the_interpolant() {
    let t = table(Some(&crack(1.3)), 19 * 256);
    let numeric = |a: f64, b: f64| {
        // Composite trapezoid on a grid 400 times finer than the table.
        let m = (((b - a).abs() / (TAU / (19.0 * 256.0))) * 400.0).ceil() as usize + 1;
        let h = (b - a) / m as f64;
        let mut sum = 0.5 * (t.mesh_stiffness_n_per_m(a) + t.mesh_stiffness_n_per_m(b));
        for i in 1..m {
            sum += t.mesh_stiffness_n_per_m(a + i as f64 * h);
        }
        sum * h / (b - a)
    };
    for (a, b) in [
        (0.1, 0.35),
        (0.0, 0.001),
        (6.0, 6.6),         // wraps across 2 pi
        (-0.4, 0.2),        // starts below zero
        (-3.0, 10.0),       // more than two revolutions
        (1000.0, 1000.013), // far from zero
        (2.0, 2.0 + TAU),   // exactly one revolution
    ] {
        let got = t.mean_stiffness_between(a, b);
        let want = numeric(a, b);
        assert!(rel(got, want) < 1e-7, "[{a}, {b}]: {got} vs {want}");
        assert!(
            rel(t.mean_stiffness_between(b, a), got) < 1e-12,
            "symmetric"
        );
    }
    assert!(rel(t.mean_stiffness_between(2.0, 2.0 + TAU), t.mean_n_per_m()) < 1e-9);
    assert_eq!(
        t.mean_stiffness_between(1.7, 1.7),
        t.mesh_stiffness_n_per_m(1.7)
    );
}

// ---------------------------------------------------------------- independent energy check

/// One involute tooth in its own frame: y along the centre line from the gear centre, x towards
/// the loaded flank. Built from the polar form of the involute, not from Tian's parametrisation.
struct Tooth {
    rb: f64,
    alpha2: f64,
    ra: f64,
}

impl Tooth {
    fn new(teeth: f64, pair: &GearPair) -> Tooth {
        let rp = 0.5 * pair.module_m * teeth;
        let a0 = pair.pressure_angle_rad;
        Tooth {
            rb: rp * a0.cos(),
            alpha2: PI / (2.0 * teeth) + a0.tan() - a0,
            ra: rp + pair.addendum_coefficient * pair.module_m,
        }
    }

    /// Profile point at radius r: polar angle from the centre line alpha2 - inv(phi).
    fn point(&self, r: f64) -> (f64, f64) {
        let phi = (self.rb / r).min(1.0).acos();
        let polar = self.alpha2 - (phi.tan() - phi);
        (r * polar.sin(), r * polar.cos())
    }

    /// Height of the built-in section (the chord through the involute's start on the base circle).
    fn y_base(&self) -> f64 {
        self.point(self.rb).1
    }

    /// Half-thickness at height x above the base chord, by bisection on the radius.
    fn half_thickness(&self, x: f64) -> f64 {
        let y = self.y_base() + x;
        let (mut lo, mut hi) = (self.rb, self.ra * 1.01);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if self.point(mid).1 < y {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        self.point(0.5 * (lo + hi)).0
    }
}

/// Composite Simpson on [a, b] with n (even) intervals.
fn simpson(a: f64, b: f64, n: usize, f: impl Fn(f64) -> [f64; 3]) -> [f64; 3] {
    let h = (b - a) / n as f64;
    let mut sum = [0.0; 3];
    for i in 0..=n {
        let w = if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let v = f(a + i as f64 * h);
        for k in 0..3 {
            sum[k] += w * v[k];
        }
    }
    sum.map(|s| s * h / 3.0)
}

/// Bending, shear and axial compliance of a tooth loaded at roll distance `roll_m` (contact at
/// radius sqrt(rb^2 + roll^2)) by a unit force along the profile normal, from
/// U_b = int M^2 / (2 E I) dx, U_s = int 1.2 F_b^2 / (2 G A) dx, U_a = int F_a^2 / (2 E A) dx and
/// 1/k = 2 U / F^2. `crack_tip` is h_c for the cracked tooth: sections with h_x > h_c keep
/// thickness h_c + h_x for bending and shear.
fn beam_energy_compliance(
    tooth: &Tooth,
    roll_m: f64,
    material: &Material,
    face_width_m: f64,
    crack_tip: Option<f64>,
) -> [f64; 3] {
    let e = material.youngs_modulus_pa;
    let g = e / (2.0 * (1.0 + material.poisson_ratio));
    let rc = (tooth.rb * tooth.rb + roll_m * roll_m).sqrt();
    let (h_contact, y_contact) = tooth.point(rc);
    let d = y_contact - tooth.y_base();
    // Unit normal into the tooth, from a central difference of the profile.
    let eps = 1e-6 * rc;
    let (x1, y1) = tooth.point(rc + eps);
    let (x0, y0) = tooth.point(rc - eps);
    let (tx, ty) = (x1 - x0, y1 - y0);
    let norm = (tx * tx + ty * ty).sqrt();
    let (nx, ny) = (-ty / norm, tx / norm);
    assert!(
        nx < 0.0,
        "the normal must point from the flank into the tooth"
    );
    // The force (nx, ny) acts at (h_contact, y_contact). F_b pushes towards -x, F_a towards the root.
    let (f_b, f_a) = (-nx, -ny);
    let integrand = |x: f64| {
        let hx = tooth.half_thickness(x);
        let cut = crack_tip.is_some_and(|hc| hx > hc);
        let t = if cut {
            crack_tip.unwrap() + hx
        } else {
            2.0 * hx
        };
        let i = t.powi(3) * face_width_m / 12.0;
        let a_bending_shear = t * face_width_m;
        let a_axial = 2.0 * hx * face_width_m;
        // Moment about the section centre (0, y): r x F with r = (h_contact, y_contact - y) and
        // F = (-F_b, -F_a) gives M = F_b (d - x) - F_a h_contact.
        let m = f_b * (d - x) - f_a * h_contact;
        [
            m * m / (2.0 * e * i),
            1.2 * f_b * f_b / (2.0 * g * a_bending_shear),
            f_a * f_a / (2.0 * e * a_axial),
        ]
    };
    // x = u^2 removes the x^(3/2) term of h_x near the base circle, so Simpson converges fast.
    let in_u = |u: f64| integrand(u * u).map(|v| v * 2.0 * u);
    // Split at the height where the limiting line leaves the flank (the integrand kinks there).
    let mut breaks = vec![0.0];
    if let Some(hc) = crack_tip {
        if tooth.half_thickness(d) < hc {
            let (mut lo, mut hi) = (0.0, d);
            for _ in 0..100 {
                let mid = 0.5 * (lo + hi);
                if tooth.half_thickness(mid) > hc {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            breaks.push((0.5 * (lo + hi)).sqrt());
        }
    }
    breaks.push(d.sqrt());
    let mut total = [0.0; 3];
    for w in breaks.windows(2) {
        let part = simpson(w[0], w[1], 2000, in_u);
        for k in 0..3 {
            total[k] += 2.0 * part[k];
        }
    }
    total
}

/// Worst relative difference between the alpha-form compliances and the beam energies of one
/// pair, over cracks (depth in mm, `None`: healthy) and contact positions (mm from T1).
fn alpha_form_vs_beam_energy(pair: &GearPair, cases: &[(Option<f64>, &[f64])]) -> f64 {
    let material = Material::default();
    let pinion = Tooth::new(f64::from(pair.pinion_teeth), pair);
    let gear = Tooth::new(f64::from(pair.gear_teeth), pair);
    let loa = pair.line_of_action_length_m();
    let mut worst: f64 = 0.0;
    for &(depth_mm, positions_mm) in cases {
        let crack = depth_mm.map(|q| Crack::new(q * MM, Crack::DEFAULT_ANGLE_RAD, pair).unwrap());
        let hc = depth_mm
            .map(|q| pinion.rb * pinion.alpha2.sin() - q * MM * Crack::DEFAULT_ANGLE_RAD.sin());
        for &s_mm in positions_mm {
            let s = s_mm * MM;
            assert!(s >= pair.contact_start_m() && s <= pair.contact_end_m());
            let alpha = tooth_pair_compliance(pair, &material, crack.as_ref(), s);
            let p = beam_energy_compliance(&pinion, s, &material, pair.face_width_m, hc);
            let g = beam_energy_compliance(&gear, loa - s, &material, pair.face_width_m, None);
            let pairs = [
                (alpha.pinion.bending_m_per_n, p[0], "pinion bending"),
                (alpha.pinion.shear_m_per_n, p[1], "pinion shear"),
                (alpha.pinion.axial_m_per_n, p[2], "pinion axial"),
                (alpha.gear.bending_m_per_n, g[0], "gear bending"),
                (alpha.gear.shear_m_per_n, g[1], "gear shear"),
                (alpha.gear.axial_m_per_n, g[2], "gear axial"),
            ];
            for (a, b, what) in pairs {
                let r = rel(a, b);
                worst = worst.max(r);
                assert!(
                    r < 1e-6,
                    "q {depth_mm:?} s {s_mm} mm {what}: {a:e} vs {b:e}"
                );
            }
        }
    }
    worst
}

#[test]
fn alpha_form_equals_direct_integration_of_beam_energies() {
    let cases: [(Option<f64>, &[f64]); 4] = [
        (None, &[2.2, 5.0, 9.0, 12.0, 15.0, 17.5]),
        // 1.3 mm (case 1): contacts below and above -alpha_g (at s = 14.65 mm).
        (Some(1.3), &[3.0, 8.0, 12.0, 14.0, 15.5, 17.5]),
        (Some(3.1), &[3.0, 10.0, 17.5]),
        (Some(3.8), &[4.0, 16.0]),
    ];
    let worst = alpha_form_vs_beam_energy(&GearPair::default(), &cases);
    eprintln!("worst relative difference alpha form vs beam energy: {worst:e}");
}

/// An industrial pair unlike the paper's: 23/87 teeth, module 4 mm, 20 degrees, 40 mm face.
fn industrial_pair() -> GearPair {
    GearPair {
        pinion_teeth: 23,
        gear_teeth: 87,
        module_m: 4e-3,
        face_width_m: 0.040,
        ..GearPair::default()
    }
}

#[test]
fn second_pair_alpha_form_equals_direct_integration_of_beam_energies() {
    let pair = industrial_pair();
    pair.validate().unwrap();
    let (s0, s1) = (pair.contact_start_m() / MM, pair.contact_end_m() / MM);
    let along: Vec<f64> = (0..=6)
        .map(|i| s0 + (s1 - s0) * f64::from(i) / 6.0)
        .collect();
    let q_max = Crack::max_depth_m(&pair, Crack::DEFAULT_ANGLE_RAD) / MM;
    // One crack in each of Tian's cases, and one close to the centre line.
    let shallow = 0.25 * q_max;
    let deep = 0.8 * q_max;
    let cases: [(Option<f64>, &[f64]); 4] = [
        (None, &along),
        (Some(shallow), &along),
        (Some(deep), &along),
        (Some(0.97 * q_max), &along),
    ];
    let case_of = |q: f64| {
        Crack::new(q * MM, Crack::DEFAULT_ANGLE_RAD, &pair)
            .unwrap()
            .case(&pair)
    };
    assert_eq!(case_of(shallow), CrackCase::Case1);
    assert_eq!(case_of(deep), CrackCase::Case2);
    let worst = alpha_form_vs_beam_energy(&pair, &cases);
    eprintln!("23/87 pair: worst relative difference alpha form vs beam energy: {worst:e}");
}

// ---------------------------------------------------------------- scaling laws

/// Healthy and cracked (a crack at the same fraction of the largest depth) tables of a pair.
fn scaled_tables(pair: &GearPair, material: &Material) -> [MeshStiffnessTable; 2] {
    let q = 0.6 * Crack::max_depth_m(pair, Crack::DEFAULT_ANGLE_RAD);
    let crack = Crack::new(q, Crack::DEFAULT_ANGLE_RAD, pair).unwrap();
    let points = 64 * pair.pinion_teeth as usize;
    [None, Some(&crack)].map(|c| MeshStiffnessTable::build(pair, material, c, points).unwrap())
}

/// Largest relative difference between `scale` times one table's samples and another's.
fn worst_scaled_difference(a: &MeshStiffnessTable, b: &MeshStiffnessTable, scale: f64) -> f64 {
    a.samples_n_per_m()
        .iter()
        .zip(b.samples_n_per_m())
        .map(|(x, y)| rel(scale * x, *y))
        .fold(0.0, f64::max)
}

#[test]
fn stiffness_is_proportional_to_face_width_and_youngs_modulus() {
    // Every energy term is a dimensionless integral over E L (Hertz: pi E L / 4 (1 - nu^2)), so
    // k scales exactly with E at fixed nu and with L.
    for pair in [GearPair::default(), industrial_pair()] {
        let material = Material::default();
        let base = scaled_tables(&pair, &material);
        let wider = GearPair {
            face_width_m: 2.5 * pair.face_width_m,
            ..pair.clone()
        };
        let stiffer = Material {
            youngs_modulus_pa: 1.37 * material.youngs_modulus_pa,
            ..material
        };
        for (table, scaled, factor) in [
            (&base, scaled_tables(&wider, &material), 2.5),
            (&base, scaled_tables(&pair, &stiffer), 1.37),
        ] {
            for (a, b) in table.iter().zip(&scaled) {
                let d = worst_scaled_difference(a, b, factor);
                assert!(d < 1e-12, "x{factor}: relative difference {d:e}");
            }
        }
    }
}

#[test]
fn stiffness_does_not_change_when_the_module_scales() {
    // At fixed tooth counts and coefficients the tooth shape is similar: lengths scale with m and
    // the energy integrals are dimensionless, so k(theta) is the same (contact ratio too).
    for pair in [GearPair::default(), industrial_pair()] {
        let material = Material::default();
        let base = scaled_tables(&pair, &material);
        for factor in [0.3, 4.0] {
            let scaled_pair = GearPair {
                module_m: factor * pair.module_m,
                ..pair.clone()
            };
            assert!(rel(scaled_pair.contact_ratio(), pair.contact_ratio()) < 1e-13);
            for (a, b) in base.iter().zip(&scaled_tables(&scaled_pair, &material)) {
                let d = worst_scaled_difference(a, b, 1.0);
                assert!(d < 1e-10, "module x{factor}: relative difference {d:e}");
            }
        }
    }
}

#[test]
fn contact_ratio_matches_its_closed_form_for_any_pair() {
    // eps = [N1 (tan alpha_a1 - tan alpha0) + N2 (tan alpha_a2 - tan alpha0)] / (2 pi), with the
    // tip pressure angles cos alpha_a = rb / ra (a different closed form from the path of contact
    // over the base pitch that the geometry code uses), and the double-contact fraction eps - 1.
    let pairs = [
        GearPair::default(),
        industrial_pair(),
        GearPair {
            pinion_teeth: 31,
            gear_teeth: 31,
            pressure_angle_rad: 25f64.to_radians(),
            ..GearPair::default()
        },
        GearPair {
            pinion_teeth: 17,
            gear_teeth: 120,
            module_m: 2e-3,
            pressure_angle_rad: 22.5f64.to_radians(),
            addendum_coefficient: 0.9,
            dedendum_coefficient: 1.2,
            ..GearPair::default()
        },
    ];
    for pair in pairs {
        pair.validate().unwrap();
        let a0 = pair.pressure_angle_rad;
        let term = |teeth: u32| {
            let z = f64::from(teeth);
            let rp = 0.5 * pair.module_m * z;
            let ra = rp + pair.addendum_coefficient * pair.module_m;
            let tip_angle = (rp * a0.cos() / ra).acos();
            z * (tip_angle.tan() - a0.tan())
        };
        let closed = (term(pair.pinion_teeth) + term(pair.gear_teeth)) / TAU;
        assert!(
            rel(pair.contact_ratio(), closed) < 1e-12,
            "{}/{}: {} vs {closed}",
            pair.pinion_teeth,
            pair.gear_teeth,
            pair.contact_ratio()
        );
        let n = 100_000;
        let double = (0..n)
            .filter(|&i| pair.pairs_in_contact(i as f64 * TAU / n as f64) == 2)
            .count() as f64
            / n as f64;
        assert!(
            (double - (closed - 1.0)).abs() < 1e-3,
            "double fraction {double}"
        );
    }
}

// ---------------------------------------------------------------- published values

#[test]
fn healthy_stiffness_magnitudes() {
    // No published number for this pair could be retrieved (see docs/stiffness.md). The values of
    // this implementation, whose integrals the test above checks independently, are pinned here;
    // the shape checks are model facts: double contact is the sum of two pairs, so max < 2 x the
    // stiffest pair, and the single-contact minimum lies between the weakest and stiffest pair.
    let pair = GearPair::default();
    let material = Material::default();
    let t = table(None, MeshStiffnessTable::DEFAULT_POINTS_PER_REVOLUTION);
    assert!(
        rel(t.min_n_per_m(), 5.78936e8) < 1e-5,
        "min {:e}",
        t.min_n_per_m()
    );
    assert!(
        rel(t.max_n_per_m(), 1.05549e9) < 1e-5,
        "max {:e}",
        t.max_n_per_m()
    );
    assert!(
        rel(t.mean_n_per_m(), 8.85427e8) < 1e-5,
        "mean {:e}",
        t.mean_n_per_m()
    );
    let pair_k: Vec<f64> = (0..=200)
        .map(|i| {
            let s = pair.contact_start_m() + pair.path_of_contact_m() * i as f64 / 200.0;
            tooth_pair_compliance(&pair, &material, None, s).stiffness_n_per_m()
        })
        .collect();
    let (weakest, stiffest) = pair_k.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &k| {
        (lo.min(k), hi.max(k))
    });
    assert!(t.max_n_per_m() < 2.0 * stiffest);
    assert!(t.min_n_per_m() > weakest && t.min_n_per_m() < stiffest);
    // Every pair is softer than its Hertzian contact alone.
    assert!(stiffest < 2.856e9);
}

#[test]
fn table_1_numbers() {
    let pair = GearPair::default();
    let material = Material::default();
    let n = MeshStiffnessTable::DEFAULT_POINTS_PER_REVOLUTION;
    println!("contact ratio            {:.6}", pair.contact_ratio());
    println!(
        "base radii               {:.4} / {:.4} mm",
        pair.base_radius_m(Member::Pinion) / MM,
        pair.base_radius_m(Member::Gear) / MM
    );
    println!(
        "contact path             s from {:.4} to {:.4} mm, span {:.5} rad of pinion rotation",
        pair.contact_start_m() / MM,
        pair.contact_end_m() / MM,
        pair.engagement_span_rad()
    );
    println!(
        "alpha2 pinion / gear     {:.6} / {:.6} rad",
        pair.base_half_tooth_angle_rad(Member::Pinion),
        pair.base_half_tooth_angle_rad(Member::Gear)
    );
    println!(
        "tip half-thickness h_r   {:.4} mm",
        pair.tip_half_thickness_m(Member::Pinion) / MM
    );
    let kh = hertzian_stiffness_n_per_m(&pair, &material);
    println!("kh                       {kh:.5e} N/m");
    println!(
        "q_max (v = 45 deg)       {:.4} mm",
        Crack::max_depth_m(&pair, Crack::DEFAULT_ANGLE_RAD) / MM
    );
    let (weakest, stiffest) = (0..=1000)
        .map(|i| {
            let s = pair.contact_start_m() + pair.path_of_contact_m() * i as f64 / 1000.0;
            tooth_pair_compliance(&pair, &material, None, s).stiffness_n_per_m()
        })
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), k| {
            (lo.min(k), hi.max(k))
        });
    println!("one healthy pair          {weakest:.4e} to {stiffest:.4e} N/m along the path");
    let healthy = table(None, n);
    for depth in [None, Some(1.3), Some(3.1)] {
        let c = depth.map(crack);
        let start = Instant::now();
        let t = table(c.as_ref(), n);
        let elapsed = start.elapsed();
        let label = match (&c, depth) {
            (Some(c), Some(q)) => format!(
                "q = {q} mm ({:?}, h_c {:.4} mm, alpha_g {:.4} rad)",
                c.case(&pair),
                c.tip_distance_from_centre_line_m(&pair) / MM,
                c.limiting_angle_rad(&pair)
            ),
            _ => "healthy".to_string(),
        };
        // Tooth 0 is engaged for theta in [0, span).
        let span = pair.engagement_span_rad();
        let window = t.mean_stiffness_between(0.0, span);
        let healthy_window = healthy.mean_stiffness_between(0.0, span);
        println!(
            "{label}: min {:.5e} max {:.5e} mean {:.5e} N/m; min {:+.2} %, mean over tooth 0's engagement {:+.2} % vs healthy; build {:.1} ms ({} points)",
            t.min_n_per_m(),
            t.max_n_per_m(),
            t.mean_n_per_m(),
            100.0 * (t.min_n_per_m() / healthy.min_n_per_m() - 1.0),
            100.0 * (window / healthy_window - 1.0),
            elapsed.as_secs_f64() * 1e3,
            t.points_per_revolution()
        );
        // Generous bound: the build is ~10 ms in release on two cores; tests may share the machine.
        assert!(elapsed.as_secs_f64() < 2.0);
    }
    // A vanishing crack approaches the healthy curve (q = 0 itself is exactly healthy).
    let tiny = table(Some(&crack(1e-6)), n);
    let worst = tiny
        .samples_n_per_m()
        .iter()
        .zip(healthy.samples_n_per_m())
        .map(|(a, b)| rel(*a, *b))
        .fold(0.0, f64::max);
    println!(
        "q = 1 nm: largest change vs healthy {worst:.2e} (limiting-line trim of the base bulge)"
    );
    assert!(worst < 1e-4);
}

// ---------------------------------------------------------------- validation

#[test]
fn bad_cracks_are_typed_errors() {
    let pair = GearPair::default();
    let v = Crack::DEFAULT_ANGLE_RAD;
    let q_max = Crack::max_depth_m(&pair, v);
    assert!(matches!(
        Crack::new(-1e-4, v, &pair),
        Err(GearError::InvalidCrackDepth { .. })
    ));
    assert!(matches!(
        Crack::new(f64::NAN, v, &pair),
        Err(GearError::InvalidCrackDepth { .. })
    ));
    assert!(matches!(
        Crack::new(f64::INFINITY, v, &pair),
        Err(GearError::InvalidCrackDepth { .. })
    ));
    for q in [q_max, 4.0 * MM, 1.0] {
        assert!(
            matches!(
                Crack::new(q, v, &pair),
                Err(GearError::CrackPastCentreLine { max_depth_m, .. }) if max_depth_m == q_max
            ),
            "q {q}"
        );
    }
    for angle in [0.0, -0.1, FRAC_PI_2, 2.0, f64::NAN] {
        assert!(matches!(
            Crack::new(1e-3, angle, &pair),
            Err(GearError::CrackAngleOutOfRange { .. })
        ));
    }
    // A crack built without `new` is checked by the table.
    let sneaky = Crack {
        depth_m: 5e-3,
        angle_rad: v,
    };
    let built = MeshStiffnessTable::build(&pair, &Material::default(), Some(&sneaky), 1 << 10);
    assert!(matches!(built, Err(GearError::CrackPastCentreLine { .. })));
}

#[test]
fn bad_pairs_materials_and_resolutions_are_typed_errors() {
    let good = GearPair::default();
    let material = Material::default();
    let check = |pair: GearPair| MeshStiffnessTable::build(&pair, &material, None, 1 << 12);
    assert!(matches!(
        check(GearPair {
            pinion_teeth: 5,
            ..good.clone()
        }),
        Err(GearError::TooFewTeeth {
            member: Member::Pinion,
            ..
        })
    ));
    for module_m in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            check(GearPair {
                module_m,
                ..good.clone()
            }),
            Err(GearError::NotPositiveFinite {
                name: "module_m",
                ..
            })
        ));
    }
    assert!(matches!(
        check(GearPair {
            face_width_m: -0.016,
            ..good.clone()
        }),
        Err(GearError::NotPositiveFinite { .. })
    ));
    for pressure_angle_rad in [0.0, 1.0, f64::NAN] {
        assert!(matches!(
            check(GearPair {
                pressure_angle_rad,
                ..good.clone()
            }),
            Err(GearError::PressureAngleOutOfRange { .. })
        ));
    }
    // A long addendum on a small pinion makes a pointed tooth.
    assert!(matches!(
        check(GearPair {
            pinion_teeth: 12,
            addendum_coefficient: 1.8,
            ..good.clone()
        }),
        Err(GearError::PointedTooth { .. })
    ));
    // A 12-tooth pinion against a large gear: the gear tip digs below the pinion base circle.
    assert!(matches!(
        check(GearPair {
            pinion_teeth: 12,
            gear_teeth: 200,
            ..good.clone()
        }),
        Err(GearError::Interference {
            member: Member::Pinion
        })
    ));
    // Large, low pressure-angle gears with long addenda reach three pairs in contact.
    let too_many_pairs = GearPair {
        pinion_teeth: 100,
        gear_teeth: 100,
        pressure_angle_rad: 14.5f64.to_radians(),
        addendum_coefficient: 1.2,
        dedendum_coefficient: 1.4,
        ..good.clone()
    };
    assert!(too_many_pairs.contact_ratio() > 2.0);
    assert!(matches!(
        check(too_many_pairs),
        Err(GearError::ContactRatioOutOfRange { .. })
    ));
    let bad_material = Material {
        youngs_modulus_pa: -1.0,
        ..material
    };
    assert!(matches!(
        MeshStiffnessTable::build(&good, &bad_material, None, 1 << 12),
        Err(GearError::NotPositiveFinite { .. })
    ));
    let bad_poisson = Material {
        poisson_ratio: 0.5,
        ..material
    };
    assert!(matches!(
        MeshStiffnessTable::build(&good, &bad_poisson, None, 1 << 12),
        Err(GearError::PoissonRatioOutOfRange { .. })
    ));
    assert!(matches!(
        MeshStiffnessTable::build(&good, &material, None, 100),
        Err(GearError::TooFewPoints { min: 304, .. })
    ));
    // The error messages are readable.
    let msg = check(GearPair {
        pinion_teeth: 5,
        ..good
    })
    .unwrap_err()
    .to_string();
    assert_eq!(msg, "the pinion has 5 teeth; at least 12 are needed");
}

#[test]
fn gear_pair_round_trips_through_serde() {
    let pair = GearPair::default();
    let json = serde_json::to_string(&pair).unwrap();
    let back: GearPair = serde_json::from_str(&json).unwrap();
    assert_eq!(back, pair);
}
