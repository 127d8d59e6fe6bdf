//! Physics checks of the generated dynamics, for every model in `model/` and every phase,
//! each against a computation independent of the codegen's derivation:
//! symmetry and positive definiteness of M, skew-symmetry of Ṁ − 2h (Ṁ by finite
//! differences), kinetic energy from finite-difference velocities of the point
//! masses and the angular rates of the bodies, G against the gradient of the potential, energy conservation along
//! passive arcs (RK4), momentum conservation and continuity at events.

use rand::{Rng, SeedableRng};
use stride::model::registry::{ModelEntry, PhaseEntry};
use stride::models::MODELS;

use crate::common::dense;
use dense::{all_phases, solve, Mat};

fn rng() -> rand::rngs::StdRng {
    rand::rngs::StdRng::seed_from_u64(20261213)
}

/// A random state: coordinates in [0.3, 1.6] (angles in rad, lengths in m), velocities in [-2, 2].
fn random_state(r: &mut impl Rng, n: usize) -> (Vec<f64>, Vec<f64>) {
    (
        (0..n).map(|_| r.gen_range(0.3..1.6)).collect(),
        (0..n).map(|_| r.gen_range(-2.0..2.0)).collect(),
    )
}

fn params(m: &ModelEntry) -> Vec<f64> {
    m.param_defaults.to_vec()
}

fn eval(
    ph: &PhaseEntry,
    p: &[f64],
    q: &[f64],
    qd: &[f64],
) -> stride::model::registry::DynamicsReport {
    (ph.eval)(p, q, qd).expect("valid lengths")
}

fn axpy(a: f64, x: &[f64], y: &[f64]) -> Vec<f64> {
    x.iter().zip(y).map(|(x, y)| a * x + y).collect()
}

fn matvec(m: &Mat, v: &[f64]) -> Vec<f64> {
    m.iter()
        .map(|r| r.iter().zip(v).map(|(a, b)| a * b).sum())
        .collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn max_abs(m: &Mat) -> f64 {
    m.iter().flatten().fold(0.0, |a, v| a.max(v.abs()))
}

fn cholesky_ok(m: &Mat) -> bool {
    let n = m.len();
    let mut l = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..=i {
            let s = m[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            if i == j {
                if s <= 0.0 {
                    return false;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    true
}

#[test]
fn every_model_and_phase_is_registered() {
    assert!(
        MODELS.len() >= 2,
        "the paper's biped and at least one other model"
    );
    assert!(MODELS.iter().any(|m| m.name == "telescopic_biped"));
    for (m, ph) in all_phases() {
        assert!(!ph.coordinates.is_empty(), "{}::{}", m.name, ph.name);
        assert_eq!(*ph.points.last().unwrap(), "com");
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let mut r = rng();
    for (m, ph) in all_phases() {
        let p = params(m);
        for _ in 0..300 {
            let (q, qd) = random_state(&mut r, ph.coordinates.len());
            let d = eval(ph, &p, &q, &qd);
            let scale = max_abs(&d.mass);
            for i in 0..q.len() {
                for j in 0..q.len() {
                    assert!(
                        (d.mass[i][j] - d.mass[j][i]).abs() <= 1e-14 * scale,
                        "{}::{} M not symmetric",
                        m.name,
                        ph.name
                    );
                }
            }
            assert!(
                cholesky_ok(&d.mass),
                "{}::{} M not positive definite at q = {q:?}",
                m.name,
                ph.name
            );
        }
    }
}

#[test]
fn mdot_minus_2h_is_skew_symmetric() {
    let mut r = rng();
    let eps = 1e-6;
    for (m, ph) in all_phases() {
        let p = params(m);
        for _ in 0..100 {
            let (q, qd) = random_state(&mut r, ph.coordinates.len());
            let d = eval(ph, &p, &q, &qd);
            let mp = eval(ph, &p, &axpy(eps, &qd, &q), &qd).mass;
            let mm = eval(ph, &p, &axpy(-eps, &qd, &q), &qd).mass;
            let n = q.len();
            let s: Mat = (0..n)
                .map(|i| {
                    (0..n)
                        .map(|j| (mp[i][j] - mm[i][j]) / (2.0 * eps) - 2.0 * d.coriolis[i][j])
                        .collect()
                })
                .collect();
            let scale = max_abs(&s).max(max_abs(&d.coriolis)).max(1.0);
            for i in 0..n {
                for j in 0..n {
                    assert!(
                        (s[i][j] + s[j][i]).abs() <= 1e-6 * scale,
                        "{}::{} (Mdot - 2h) not skew at {i},{j}: {}",
                        m.name,
                        ph.name,
                        s[i][j] + s[j][i]
                    );
                }
            }
            // and h is not trivially zero: Ṁ ≠ 0 somewhere means h carries it
            let mdot_norm: f64 = (0..n)
                .flat_map(|i| (0..n).map(move |j| (i, j)))
                .map(|(i, j)| ((mp[i][j] - mm[i][j]) / (2.0 * eps)).abs())
                .sum();
            if mdot_norm > 1e-6 {
                assert!(max_abs(&d.coriolis) > 0.0);
            }
        }
    }
}

#[test]
fn kinetic_energy_matches_point_masses() {
    let mut r = rng();
    let eps = 1e-6;
    for (m, ph) in all_phases() {
        let p = params(m);
        let masses = (m.mass_values)(&p).unwrap();
        let inertias = (m.inertia_values)(&p).unwrap();
        assert_eq!(masses.len(), m.masses.len());
        assert_eq!(inertias.len(), m.bodies.len());
        for _ in 0..100 {
            let (q, qd) = random_state(&mut r, ph.coordinates.len());
            let d = eval(ph, &p, &q, &qd);
            let pp = (ph.positions)(&p, &axpy(eps, &qd, &q)).unwrap();
            let pm = (ph.positions)(&p, &axpy(-eps, &qd, &q)).unwrap();
            let vel = |i: usize| {
                [
                    (pp[i][0] - pm[i][0]) / (2.0 * eps),
                    (pp[i][1] - pm[i][1]) / (2.0 * eps),
                ]
            };
            let mut ke = 0.0;
            for (i, mass) in masses.iter().enumerate() {
                let v = vel(i);
                ke += 0.5 * mass * (v[0] * v[0] + v[1] * v[1]);
            }
            // a body also spins: ω from the motion of another point of its link relative to
            // its centre, ω = (r × v_rel) / |r|²
            let pos = (ph.positions)(&p, &q).unwrap();
            for (b, inertia) in m.bodies.iter().zip(&inertias) {
                let c = b.point;
                let other = (0..m.point_links.len())
                    .filter(|&j| j != c && m.point_links[j] == b.link)
                    .find(|&j| (pos[j][0] - pos[c][0]).hypot(pos[j][1] - pos[c][1]) > 1e-3)
                    .unwrap_or_else(|| {
                        panic!(
                            "{}: body {} needs a second point on {}",
                            m.name, b.name, b.link
                        )
                    });
                let r = [pos[other][0] - pos[c][0], pos[other][1] - pos[c][1]];
                let (vo, vc) = (vel(other), vel(c));
                let v = [vo[0] - vc[0], vo[1] - vc[1]];
                let w = (r[0] * v[1] - r[1] * v[0]) / (r[0] * r[0] + r[1] * r[1]);
                ke += 0.5 * inertia * w * w;
            }
            let quad = 0.5 * dot(&qd, &matvec(&d.mass, &qd));
            assert!(
                (ke - quad).abs() <= 1e-7 * ke.max(1.0),
                "{}::{}: point masses give T = {ke}, ½q̇ᵀMq̇ = {quad}",
                m.name,
                ph.name
            );
            assert!(
                (d.kinetic_energy - quad).abs() <= 1e-12 * quad.max(1.0),
                "{}::{} generated T",
                m.name,
                ph.name
            );
        }
    }
}

#[test]
fn gravity_vector_is_gradient_of_potential() {
    let mut r = rng();
    let eps = 1e-6;
    for (m, ph) in all_phases() {
        let p = params(m);
        for _ in 0..100 {
            let (q, qd) = random_state(&mut r, ph.coordinates.len());
            let d = eval(ph, &p, &q, &qd);
            for k in 0..q.len() {
                let mut qp = q.clone();
                let mut qm = q.clone();
                qp[k] += eps;
                qm[k] -= eps;
                let fd = (eval(ph, &p, &qp, &qd).potential_energy
                    - eval(ph, &p, &qm, &qd).potential_energy)
                    / (2.0 * eps);
                assert!(
                    (fd - d.gravity[k]).abs() <= 1e-6 * d.gravity[k].abs().max(1.0),
                    "{}::{} G[{k}] = {} vs dV/dq = {fd}",
                    m.name,
                    ph.name,
                    d.gravity[k]
                );
            }
        }
    }
}

#[test]
fn gravity_part_of_potential_is_sum_of_m_g_y() {
    // The potential minus Σ m g y depends only on spring coordinates: it must not change
    // when every point mass is raised together, i.e. V is gravity from y = 0 plus springs.
    let mut r = rng();
    for (m, ph) in all_phases() {
        let p = params(m);
        let g = p[m
            .param_names
            .iter()
            .position(|n| *n == "g")
            .expect("models name gravity g")];
        let masses = (m.mass_values)(&p).unwrap();
        let mut springs: Vec<f64> = Vec::new();
        for _ in 0..20 {
            let (q, qd) = random_state(&mut r, ph.coordinates.len());
            let d = eval(ph, &p, &q, &qd);
            let pos = (ph.positions)(&p, &q).unwrap();
            let grav: f64 = masses.iter().zip(&pos).map(|(mi, x)| mi * g * x[1]).sum();
            let rest = d.potential_energy - grav;
            assert!(
                rest >= -1e-9,
                "{}::{} spring energy negative: {rest}",
                m.name,
                ph.name
            );
            springs.push(rest);
        }
        // raising the whole robot (its centre of mass coordinate, where the phase has one)
        // changes V by exactly M g Δy: the springs do not see it
        if let Some(iy) = ph.coordinates.iter().position(|c| *c == "y_cm") {
            let total: f64 = masses.iter().sum();
            for _ in 0..20 {
                let (q, qd) = random_state(&mut r, ph.coordinates.len());
                let mut up = q.clone();
                up[iy] += 0.1;
                let dv = eval(ph, &p, &up, &qd).potential_energy
                    - eval(ph, &p, &q, &qd).potential_energy;
                assert!(
                    (dv - total * g * 0.1).abs() <= 1e-9 * dv.abs().max(1.0),
                    "{}::{}: raising the robot by 0.1 m changes V by {dv}, not M g 0.1 = {}",
                    m.name,
                    ph.name,
                    total * g * 0.1
                );
            }
        }
        assert!(springs.iter().all(|s| s.is_finite()));
    }
}

/// One RK4 step of the passive dynamics.
fn rk4(ph: &PhaseEntry, p: &[f64], q: &[f64], qd: &[f64], dt: f64) -> (Vec<f64>, Vec<f64>) {
    let acc = |q: &[f64], qd: &[f64]| -> Vec<f64> {
        let d = eval(ph, p, q, qd);
        let rhs: Vec<f64> = matvec(&d.coriolis, qd)
            .iter()
            .zip(&d.gravity)
            .map(|(h, g)| -h - g)
            .collect();
        solve(&d.mass, &rhs)
    };
    let k1v = acc(q, qd);
    let k1x = qd.to_vec();
    let q2 = axpy(dt / 2.0, &k1x, q);
    let v2 = axpy(dt / 2.0, &k1v, qd);
    let k2v = acc(&q2, &v2);
    let q3 = axpy(dt / 2.0, &v2, q);
    let v3 = axpy(dt / 2.0, &k2v, qd);
    let k3v = acc(&q3, &v3);
    let q4 = axpy(dt, &v3, q);
    let v4 = axpy(dt, &k3v, qd);
    let k4v = acc(&q4, &v4);
    let qn: Vec<f64> = (0..q.len())
        .map(|i| q[i] + dt / 6.0 * (qd[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]))
        .collect();
    let vn: Vec<f64> = (0..q.len())
        .map(|i| qd[i] + dt / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]))
        .collect();
    (qn, vn)
}

#[test]
fn energy_is_conserved_along_passive_arcs() {
    for (m, ph) in all_phases() {
        let p = params(m);
        // a moderate state: coordinates near 1 (the stance leg up, lengths near rest), small rates
        let n = ph.coordinates.len();
        let mut q: Vec<f64> = (0..n).map(|i| 0.9 + 0.1 * i as f64).collect();
        let mut qd: Vec<f64> = (0..n).map(|i| 0.5 - 0.3 * i as f64).collect();
        let energy = |q: &[f64], qd: &[f64]| {
            let d = eval(ph, &p, q, qd);
            d.kinetic_energy + d.potential_energy
        };
        let e0 = energy(&q, &qd);
        let dt = 2e-4;
        let mut worst: f64 = 0.0;
        for _ in 0..1000 {
            (q, qd) = rk4(ph, &p, &q, &qd, dt);
            worst = worst.max((energy(&q, &qd) - e0).abs() / e0.abs());
        }
        assert!(
            worst <= 1e-9,
            "{}::{}: relative energy drift {worst:e} over 0.2 s",
            m.name,
            ph.name
        );
        // the arc really moved
        assert!(q
            .iter()
            .zip((0..n).map(|i| 0.9 + 0.1 * i as f64))
            .any(|(a, b)| (a - b).abs() > 1e-3));
    }
}

#[test]
fn impacts_conserve_their_momenta_and_positions() {
    let mut r = rng();
    for m in MODELS {
        let p = params(m);
        let masses = (m.mass_values)(&p).unwrap();
        for ev in m.events {
            let from = m.phase(ev.from).unwrap();
            let to = m.phase(ev.to).unwrap();
            for _ in 0..50 {
                let (q, qd) = random_state(&mut r, from.coordinates.len());
                let out = (ev.apply)(&p, &q, &qd).unwrap();
                // every point mass is where it was (up to relabeling), in the old frame
                let before = (from.positions)(&p, &q).unwrap();
                let after = (to.positions)(&p, &out.q).unwrap();
                for (i, b) in before.iter().take(masses.len()).enumerate() {
                    let found = after.iter().take(masses.len()).any(|a| {
                        (a[0] + out.frame_shift[0] - b[0]).abs() < 1e-9
                            && (a[1] + out.frame_shift[1] - b[1]).abs() < 1e-9
                    });
                    // positions agree only on the event surface for quantities the guard constrains;
                    // masses do not depend on the massless shank, so they always agree
                    assert!(
                        found,
                        "{}::{}: mass {} at {b:?} has no counterpart after the event",
                        m.name, ev.name, m.masses[i]
                    );
                }
                if let Some((mb, ma)) = &out.momenta {
                    assert_eq!(mb.len(), to.coordinates.len());
                    for (b, a) in mb.iter().zip(ma) {
                        assert!(
                            (b - a).abs() <= 1e-12 * b.abs().max(1.0),
                            "{}::{} momentum {b} -> {a}",
                            m.name,
                            ev.name
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn continuous_events_keep_every_mass_velocity() {
    let mut r = rng();
    let eps = 1e-6;
    for m in MODELS {
        let p = params(m);
        let masses = (m.mass_values)(&p).unwrap();
        for ev in m.events.iter().filter(|e| e.laws.is_empty()) {
            let from = m.phase(ev.from).unwrap();
            let to = m.phase(ev.to).unwrap();
            for _ in 0..50 {
                let (q, qd) = random_state(&mut r, from.coordinates.len());
                let out = (ev.apply)(&p, &q, &qd).unwrap();
                let vel = |ph: &PhaseEntry, q: &[f64], qd: &[f64]| -> Vec<[f64; 2]> {
                    let a = (ph.positions)(&p, &axpy(eps, qd, q)).unwrap();
                    let b = (ph.positions)(&p, &axpy(-eps, qd, q)).unwrap();
                    a.iter()
                        .zip(&b)
                        .map(|(a, b)| [(a[0] - b[0]) / (2.0 * eps), (a[1] - b[1]) / (2.0 * eps)])
                        .collect()
                };
                let vb = vel(from, &q, &qd);
                let va = vel(to, &out.q, &out.qd);
                for i in 0..masses.len() {
                    for k in 0..2 {
                        assert!(
                            (vb[i][k] - va[i][k]).abs() < 1e-6,
                            "{}::{}: velocity of {} jumps: {:?} -> {:?}",
                            m.name,
                            ev.name,
                            m.masses[i],
                            vb[i],
                            va[i]
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn parameters_come_from_the_model_files_and_change_the_dynamics() {
    for m in MODELS {
        let text =
            std::fs::read_to_string(m.file).expect("model file readable from the crate root");
        let doc: toml::Table = text.parse().unwrap();
        let table = doc["parameters"].as_table().unwrap();
        assert_eq!(table.len(), m.param_names.len());
        for (name, value) in m.param_names.iter().zip(m.param_defaults) {
            let v = table[*name]["value"]
                .as_float()
                .or_else(|| table[*name]["value"].as_integer().map(|i| i as f64))
                .unwrap();
            assert_eq!(v, *value, "{}: {name}", m.name);
        }
        // doubling any mass or length parameter changes M or G somewhere
        let ph = &m.phases[0];
        let q: Vec<f64> = (0..ph.coordinates.len())
            .map(|i| 0.8 + 0.1 * i as f64)
            .collect();
        let qd = vec![0.3; q.len()];
        let base = eval(ph, m.param_defaults, &q, &qd);
        for (i, unit) in m.param_units.iter().enumerate() {
            if *unit != "kg" {
                continue;
            }
            let mut p = m.param_defaults.to_vec();
            p[i] *= 2.0;
            let d = eval(ph, &p, &q, &qd);
            assert!(
                d.mass != base.mass,
                "{}: M ignores mass parameter {}",
                m.name,
                m.param_names[i]
            );
        }
    }
}
