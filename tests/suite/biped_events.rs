//! The paper's biped through its typed generated API: the touchdown law of eqs. (10)–(12)
//! recomputed from point kinematics, the relabeling of eqs. (7)–(9), the takeoff map of
//! eq. (6), and the compactness the codegen promises (stance M free of q1).

use nalgebra::{SVector, Vector2, Vector3, Vector4};
use stride::models::telescopic_biped::{flight, stance, takeoff, touchdown, Model, Params, MASSES};

fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

fn idx<const N: usize>(points: &[&str; N], name: &str) -> usize {
    points.iter().position(|p| *p == name).unwrap()
}

/// A flight state with the swing foot (ankle2) on the ground, descending.
fn touchdown_state(model: &Model, q1: f64, q2: f64) -> (Vector4<f64>, Vector4<f64>) {
    let mut q = Vector4::new(q1, q2, 0.0, 0.0);
    let a2 = idx(&flight::POINTS, "ankle2");
    let p = flight::position(model, &q, a2).unwrap();
    q[3] = -p.y; // lift the robot so that ankle2 is at y = 0
    let qd = Vector4::new(-1.3, 2.1, 9.5, -1.2);
    (q, qd)
}

#[test]
fn touchdown_conserves_the_papers_momenta_computed_from_the_masses() {
    let model = Model::default();
    for (q1, q2) in [(1.2, 0.6), (1.35, 0.4), (1.0, 1.1)] {
        let (q, qd) = touchdown_state(&model, q1, q2);
        let out = touchdown::apply(&model, &q, &qd).unwrap();
        let masses = model.point_masses();
        // before: flight labels; F = ankle2, H = hip, the other leg is leg 1
        let kin_f =
            |name: &str| flight::point(&model, &q, &qd, idx(&flight::POINTS, name)).unwrap();
        let kin_s = |name: &str| {
            stance::point(&model, &out.q, &out.qd, idx(&stance::POINTS, name)).unwrap()
        };
        let (f_b, h_b) = (kin_f("ankle2").position, kin_f("hip").position);
        let (f_a, h_a) = (kin_s("ankle1").position, kin_s("hip").position);
        let dir_b = (h_b - f_b).normalize();
        let dir_a = (h_a - f_a).normalize();
        let (mut hf_b, mut l_b, mut hf_a, mut l_a) = (0.0, 0.0, 0.0, 0.0);
        for (i, name) in MASSES.iter().enumerate() {
            let kb = kin_f(name);
            let vb = kb.jacobian * qd;
            hf_b += masses[i] * cross(kb.position - f_b, vb);
            l_b += masses[i] * vb.dot(&dir_b);
            // after: the same physical mass carries the other leg's label
            let after_name = match *name {
                "thigh_mass1" => "thigh_mass2",
                "thigh_mass2" => "thigh_mass1",
                n => n,
            };
            let ka = kin_s(after_name);
            let va = ka.jacobian * out.qd;
            hf_a += masses[i] * cross(ka.position - f_a, va);
            l_a += masses[i] * va.dot(&dir_a);
        }
        let leg_b = {
            let k = kin_f("thigh_mass1");
            masses[1] * cross(k.position - h_b, k.jacobian * qd)
        };
        let leg_a = {
            let k = kin_s("thigh_mass2");
            masses[1] * cross(k.position - h_a, k.jacobian * out.qd)
        };
        let tol = |x: f64| 1e-12 * x.abs().max(1.0);
        assert!((hf_b - hf_a).abs() <= tol(hf_b), "H_F: {hf_b} -> {hf_a}");
        assert!((l_b - l_a).abs() <= tol(l_b), "L_FH: {l_b} -> {l_a}");
        assert!(
            (leg_b - leg_a).abs() <= tol(leg_b),
            "H_H of leg AH: {leg_b} -> {leg_a}"
        );
        // the generated momenta are these quantities
        let (mb, ma) = out.momenta.unwrap();
        assert!(
            (mb[0] - hf_b).abs() <= tol(hf_b)
                && (mb[1] - l_b).abs() <= tol(l_b)
                && (mb[2] - leg_b).abs() <= tol(leg_b)
        );
        assert!((ma - mb).norm() <= 1e-12 * mb.norm());
        // an inelastic impact loses kinetic energy
        let ke_b = flight::kinetic_energy(&model, &q, &qd);
        let ke_a = stance::kinetic_energy(&model, &out.q, &out.qd);
        assert!(ke_a < ke_b, "touchdown must dissipate: {ke_b} -> {ke_a}");
        // the new stance foot is where the swing foot touched
        assert!((out.frame_shift - f_b).norm() < 1e-12);
        assert!(out.frame_shift.y.abs() < 1e-12);
    }
}

#[test]
fn touchdown_relabels_legs_as_eqs_7_to_9() {
    let model = Model::default();
    let p = Params::default();
    let (q, qd) = touchdown_state(&model, 1.25, 0.55);
    let out = touchdown::apply(&model, &q, &qd).unwrap();
    assert!((out.q[0] - (q[0] + q[1])).abs() < 1e-15, "q1+ = q1- + q2-");
    assert!((out.q[1] + q[1]).abs() < 1e-15, "q2+ = -q2-");
    assert!((out.q[2] - p.b0).abs() < 1e-15, "b+ = b0");
}

#[test]
fn takeoff_keeps_positions_and_velocities_of_every_mass() {
    let model = Model::default();
    let p = Params::default();
    let q = Vector3::new(1.3, 0.45, p.b0);
    let qd = Vector3::new(-1.8, 1.2, 0.7);
    assert!(takeoff::guard(&model, &q, &qd).abs() < 1e-15);
    let out = takeoff::apply(&model, &q, &qd).unwrap();
    assert_eq!(out.frame_shift, Vector2::zeros());
    for (i, name) in MASSES.iter().enumerate() {
        let ks = stance::point(&model, &q, &qd, i).unwrap();
        let kf = flight::point(&model, &out.q, &out.qd, idx(&flight::POINTS, name)).unwrap();
        assert!(
            (ks.position - kf.position).norm() < 1e-12,
            "{name} position"
        );
        assert!(
            (ks.jacobian * qd - kf.jacobian * out.qd).norm() < 1e-12,
            "{name} velocity"
        );
    }
    // the centre of mass becomes the flight coordinates
    let com = stance::point(&model, &q, &qd, idx(&stance::POINTS, "com")).unwrap();
    assert!((com.position - Vector2::new(out.q[2], out.q[3])).norm() < 1e-12);
    assert!((com.jacobian * qd - Vector2::new(out.qd[2], out.qd[3])).norm() < 1e-12);
}

#[test]
fn stance_mass_matrix_does_not_depend_on_q1() {
    let model = Model::default();
    let qd = Vector3::new(0.4, -0.2, 0.1);
    let a = stance::dynamics(&model, &Vector3::new(0.3, 0.7, 0.8), &qd);
    let b = stance::dynamics(&model, &Vector3::new(1.9, 0.7, 0.8), &qd);
    assert_eq!(a.mass, b.mass, "q1 is cyclic in M");
    assert_eq!(a.coriolis, b.coriolis);
    // flight: M is constant in the CoM block and depends on q2 only
    let qf = Vector4::new(0.3, 0.7, 0.0, 1.0);
    let qg = Vector4::new(1.1, 0.7, 5.0, 2.0);
    let (fa, fb) = (
        flight::dynamics(&model, &qf, &Vector4::zeros()),
        flight::dynamics(&model, &qg, &Vector4::zeros()),
    );
    assert_eq!(fa.mass, fb.mass);
    let total = p_total();
    assert_eq!(fa.mass[(2, 2)], total);
    assert_eq!(
        fa.mass[(0, 2)],
        0.0,
        "the CoM decouples from the leg angles exactly"
    );
}

fn p_total() -> f64 {
    let p = Params::default();
    p.m_h + 2.0 * p.m
}

#[test]
fn stance_matrices_match_a_hand_derivation_at_one_state() {
    // Hand derivation for point masses: hip (a + b) e(q1), stance thigh (a/2 + b) e(q1),
    // swing thigh (a + b) e(q1) − (a/2) e(q1 + q2).
    let p = Params::default();
    let model = Model::new(p.clone());
    let (q1, q2, b) = (1.2, 0.6, 0.78);
    let d = stance::dynamics(&model, &Vector3::new(q1, q2, b), &SVector::zeros());
    let (m, mh, a) = (p.m, p.m_h, p.a);
    let m11 = mh * (a + b).powi(2)
        + m * (a / 2.0 + b).powi(2)
        + m * ((a + b).powi(2) + a * a / 4.0 - a * (a + b) * q2.cos());
    let m12 = m * (a * a / 4.0 - a / 2.0 * (a + b) * q2.cos());
    let m13 = m * (a / 2.0) * q2.sin();
    let expect = [
        [m11, m12, m13],
        [m12, m * a * a / 4.0, m13],
        [m13, m13, mh + 2.0 * m],
    ];
    for i in 0..3 {
        for j in 0..3 {
            assert!(
                (d.mass[(i, j)] - expect[i][j]).abs() < 1e-12,
                "M[{i}][{j}] = {} vs {}",
                d.mass[(i, j)],
                expect[i][j]
            );
        }
    }
    assert_eq!(
        d.input,
        nalgebra::Matrix3::identity(),
        "B = I for u = [tau1, tau2, F1]"
    );
    // G: gravity on y = (a+b) sin q1 for hip and swing thigh, spring on b
    let g3 = (mh + 2.0 * m) * p.g * q1.sin() + p.k * (b - p.b0);
    assert!((d.gravity[2] - g3).abs() < 1e-12);
}

#[test]
fn a_different_parameter_set_gives_a_different_robot() {
    let mut p = Params::default();
    let base = Model::new(p.clone());
    assert!(p.set("m", 5.5));
    assert!(!p.set("no_such_parameter", 1.0));
    let heavier = Model::new(p);
    let q = Vector3::new(1.2, 0.6, 0.78);
    let (a, b) = (
        stance::dynamics(&base, &q, &SVector::zeros()),
        stance::dynamics(&heavier, &q, &SVector::zeros()),
    );
    assert!(
        (b.mass[(2, 2)] - a.mass[(2, 2)] - 1.0).abs() < 1e-12,
        "two thighs 0.5 kg heavier"
    );
}
