//! The generated derivatives and the closed-form Jacobians assembled from them
//! (`stride::model::linearize`), for every model in `model/`, every phase and every event, against
//! central finite differences of the generated dynamics and guards: ∂M/∂q_k against M,
//! ∂(h q̇)/∂q and ∂(h q̇)/∂q̇ against h q̇, ∂G/∂q against G, ∂B/∂q_k against B; ∂q̈/∂q,
//! ∂q̈/∂q̇ and ∂q̈/∂u against q̈ solved here from M, h, G and B; the guards' gradients
//! against the guards; and, through each robot's typed phases, the 2N × 2N Jacobian of the
//! first-order right-hand side `[q̇; q̈]` against differences of that right-hand side.

use nalgebra::SVector;
use rand::{Rng, SeedableRng};
use stride::model::phase::Phase;
use stride::model::registry::{DynamicsReport, ModelEntry, PhaseEntry};
use stride::model::robot::{Robot, RobotVisitor};
use stride::models::MODELS;

use crate::common::dense;
use dense::{all_phases, solve, Mat};

/// Relative agreement required between a generated derivative and its central difference
/// (the difference's own error is about 1e-9 with the steps below).
const TOLERANCE: f64 = 1e-6;

/// Random states per phase.
const STATES: usize = 12;

fn rng() -> rand::rngs::StdRng {
    rand::rngs::StdRng::seed_from_u64(20261214)
}

/// A random state and input: coordinates in [0.3, 1.6], velocities in [-2, 2], inputs in [-20, 20].
fn random_state(r: &mut impl Rng, n: usize, u: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    (
        (0..n).map(|_| r.gen_range(0.3..1.6)).collect(),
        (0..n).map(|_| r.gen_range(-2.0..2.0)).collect(),
        (0..u).map(|_| r.gen_range(-20.0..20.0)).collect(),
    )
}

/// Central-difference step for a value `x`.
fn step(x: f64) -> f64 {
    1e-5 * x.abs().max(1.0)
}

fn eval(ph: &PhaseEntry, p: &[f64], q: &[f64], qd: &[f64]) -> DynamicsReport {
    (ph.eval)(p, q, qd).expect("valid lengths")
}

fn matvec(m: &Mat, v: &[f64]) -> Vec<f64> {
    m.iter()
        .map(|r| r.iter().zip(v).map(|(a, b)| a * b).sum())
        .collect()
}

/// q̈ = M⁻¹ (B u − h q̇ − G) from the generated M, h, G and B.
fn acceleration(ph: &PhaseEntry, p: &[f64], q: &[f64], qd: &[f64], u: &[f64]) -> Vec<f64> {
    let d = eval(ph, p, q, qd);
    let bu = matvec(&d.input, u);
    let hq = matvec(&d.coriolis, qd);
    let rhs: Vec<f64> = (0..q.len()).map(|i| bu[i] - hq[i] - d.gravity[i]).collect();
    solve(&d.mass, &rhs)
}

/// Column `k` of a central difference of `f` in `x[k]`, for every `k`: `result[i][k]`.
fn central(x: &[f64], mut f: impl FnMut(&[f64]) -> Vec<f64>) -> Mat {
    let cols: Vec<Vec<f64>> = (0..x.len())
        .map(|k| {
            let h = step(x[k]);
            let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
            xp[k] += h;
            xm[k] -= h;
            let (fp, fm) = (f(&xp), f(&xm));
            fp.iter()
                .zip(&fm)
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect()
        })
        .collect();
    let rows = cols.first().map_or(0, |c| c.len());
    (0..rows)
        .map(|i| cols.iter().map(|c| c[i]).collect())
        .collect()
}

/// Fails unless `got` and `want` agree to [`TOLERANCE`] relative to the larger of their
/// largest entry and 1.
fn assert_close(got: &Mat, want: &Mat, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: rows");
    let scale = got
        .iter()
        .chain(want)
        .flatten()
        .fold(1.0f64, |a, v| a.max(v.abs()));
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert_eq!(g.len(), w.len(), "{what}: columns");
        for (j, (a, b)) in g.iter().zip(w).enumerate() {
            assert!(a.is_finite(), "{what}[{i}][{j}] = {a}");
            let err = (a - b).abs() / scale;
            assert!(
                err <= TOLERANCE,
                "{what}[{i}][{j}]: generated {a}, central difference {b} (relative error {err:e})"
            );
        }
    }
}

#[test]
fn derivatives_of_m_h_g_and_b_match_finite_differences() {
    let mut r = rng();
    let mut checked = 0;
    for (m, ph) in all_phases() {
        let p = m.param_defaults;
        let (n, nu) = (ph.coordinates.len(), ph.inputs.len());
        for _ in 0..STATES {
            let (q, qd, u) = random_state(&mut r, n, nu);
            let der = (ph.derivatives)(p, &q, &qd, &u).expect("valid lengths");
            let name = format!("{}::{}", m.name, ph.name);
            // ∂M/∂q_k: column k of the difference of entry (i, j)
            for i in 0..n {
                for j in 0..n {
                    let fd = central(&q, |x| vec![eval(ph, p, x, &qd).mass[i][j]]);
                    let got: Mat = vec![(0..n).map(|k| der.mass_q[k][i][j]).collect()];
                    assert_close(&got, &fd, &format!("{name} dM[{i}][{j}]/dq"));
                }
            }
            let hqd = |x: &[f64], v: &[f64]| matvec(&eval(ph, p, x, v).coriolis, v);
            assert_close(
                &der.coriolis_q,
                &central(&q, |x| hqd(x, &qd)),
                &format!("{name} d(h qd)/dq"),
            );
            assert_close(
                &der.coriolis_qd,
                &central(&qd, |v| hqd(&q, v)),
                &format!("{name} d(h qd)/dqd"),
            );
            assert_close(
                &der.gravity_q,
                &central(&q, |x| eval(ph, p, x, &qd).gravity),
                &format!("{name} dG/dq"),
            );
            for c in 0..nu {
                for i in 0..n {
                    let fd = central(&q, |x| vec![eval(ph, p, x, &qd).input[i][c]]);
                    let got: Mat = vec![(0..n).map(|k| der.input_q[k][i][c]).collect()];
                    assert_close(&got, &fd, &format!("{name} dB[{i}][{c}]/dq"));
                }
            }
            checked += 1;
        }
    }
    assert!(
        checked >= 8 * STATES,
        "every phase of every model: {checked}"
    );
}

#[test]
fn acceleration_jacobians_match_finite_differences_of_the_acceleration() {
    let mut r = rng();
    // the largest relative size of the ∂M/∂q_k q̈ term of ∂q̈/∂q in the paper's stance phase:
    // a Jacobian without it must fail the comparison, so the tolerance is discriminating
    let mut mass_term = 0.0f64;
    for (m, ph) in all_phases() {
        let p = m.param_defaults;
        let (n, nu) = (ph.coordinates.len(), ph.inputs.len());
        let name = format!("{}::{}", m.name, ph.name);
        for _ in 0..STATES {
            let (q, qd, u) = random_state(&mut r, n, nu);
            let der = (ph.derivatives)(p, &q, &qd, &u).expect("valid lengths");
            let acc = der
                .acceleration
                .unwrap_or_else(|| panic!("{name}: M positive definite at {q:?}"));
            assert_close(
                &vec![acc.qdd.clone()],
                &vec![acceleration(ph, p, &q, &qd, &u)],
                &format!("{name} qdd"),
            );
            let fd_q = central(&q, |x| acceleration(ph, p, x, &qd, &u));
            assert_close(&acc.d_q, &fd_q, &format!("{name} dqdd/dq"));
            if name == "telescopic_biped::stance" {
                let mass = eval(ph, p, &q, &qd).mass;
                let scale = fd_q.iter().flatten().fold(1.0f64, |a, v| a.max(v.abs()));
                for k in 0..n {
                    let term = solve(&mass, &matvec(&der.mass_q[k], &acc.qdd));
                    let size = term.iter().fold(0.0f64, |a, v| a.max(v.abs())) / scale;
                    mass_term = mass_term.max(size);
                }
            }
            assert_close(
                &acc.d_qd,
                &central(&qd, |v| acceleration(ph, p, &q, v, &u)),
                &format!("{name} dqdd/dqd"),
            );
            if nu > 0 {
                assert_close(
                    &acc.d_u,
                    &central(&u, |w| acceleration(ph, p, &q, &qd, w)),
                    &format!("{name} dqdd/du"),
                );
            }
        }
    }
    assert!(
        mass_term > 1e3 * TOLERANCE,
        "the ∂M/∂q q̈ term is {mass_term:e} of ∂q̈/∂q: too small to test the tolerance"
    );
}

#[test]
fn guard_gradients_match_finite_differences_of_the_guards() {
    let mut r = rng();
    let mut checked = 0;
    for m in MODELS {
        for ev in m.events {
            let from = m.phase(ev.from).expect("an event's phase");
            let n = from.coordinates.len();
            let p = m.param_defaults;
            for _ in 0..STATES {
                let (q, qd, _) = random_state(&mut r, n, 0);
                let (gq, gqd) = (ev.guard_gradient)(p, &q, &qd).expect("valid lengths");
                let guard = |x: &[f64], v: &[f64]| vec![(ev.guard)(p, x, v).unwrap()];
                let name = format!("{}::{}", m.name, ev.name);
                assert_close(
                    &vec![gq],
                    &central(&q, |x| guard(x, &qd)),
                    &format!("{name} dg/dq"),
                );
                assert_close(
                    &vec![gqd],
                    &central(&qd, |v| guard(&q, v)),
                    &format!("{name} dg/dqd"),
                );
                checked += 1;
            }
        }
    }
    assert!(
        checked >= 8 * STATES,
        "every event of every model: {checked}"
    );
}

/// The typed right-hand-side Jacobian of a robot's stance and flight phases.
struct RhsJacobians;

fn check_rhs<P: Phase<N, U>, const N: usize, const U: usize>(model: &P::Model, r: &mut impl Rng) {
    for _ in 0..STATES {
        let (q, qd, u) = random_state(r, N, U);
        let (q, qd, u) = (
            SVector::<f64, N>::from_column_slice(&q),
            SVector::<f64, N>::from_column_slice(&qd),
            SVector::<f64, U>::from_column_slice(&u),
        );
        let jac = stride::model::linearize::rhs_jacobian::<P, N, U>(model, &q, &qd, &u)
            .unwrap_or_else(|e| panic!("{}: {e}", P::NAME));
        // f(x, u) = [q̇; q̈] through the generated dynamics and stride's own solve
        let f = |x: &[f64], w: &[f64]| -> Vec<f64> {
            let (xq, xv) = (
                SVector::<f64, N>::from_column_slice(&x[..N]),
                SVector::<f64, N>::from_column_slice(&x[N..]),
            );
            let a = P::dynamics(model, &xq, &xv)
                .acceleration(&xv, &SVector::<f64, U>::from_column_slice(w))
                .expect("M positive definite");
            xv.iter().chain(a.iter()).copied().collect()
        };
        let x: Vec<f64> = q.iter().chain(qd.iter()).copied().collect();
        let uv: Vec<f64> = u.iter().copied().collect();
        let rows = |m: &nalgebra::DMatrix<f64>| -> Mat {
            (0..m.nrows())
                .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
                .collect()
        };
        // the in-place variant writes every entry, into storage holding garbage
        let (mut js, mut ju) = (
            nalgebra::DMatrix::from_element(2 * N, 2 * N, f64::NAN),
            nalgebra::DMatrix::from_element(2 * N, U, f64::NAN),
        );
        let qdd = stride::model::linearize::rhs_jacobian_into::<P, N, U>(
            model, &q, &qd, &u, &mut js, &mut ju,
        )
        .unwrap();
        assert_eq!((&js, &ju), (&jac.state, &jac.input));
        assert_eq!(qdd.as_slice(), &jac.rhs.as_slice()[N..]);
        assert_eq!(jac.state.shape(), (2 * N, 2 * N));
        assert_eq!(jac.input.shape(), (2 * N, U));
        assert_close(
            &vec![jac.rhs.iter().copied().collect()],
            &vec![f(&x, &uv)],
            &format!("{} rhs", P::NAME),
        );
        assert_close(
            &rows(&jac.state),
            &central(&x, |y| f(y, &uv)),
            &format!("{} drhs/dx", P::NAME),
        );
        if U > 0 {
            assert_close(
                &rows(&jac.input),
                &central(&uv, |w| f(&x, w)),
                &format!("{} drhs/du", P::NAME),
            );
        }
    }
}

impl RobotVisitor for RhsJacobians {
    type Output = ();
    fn visit<
        R: Robot<NS, US, NF, UF>,
        const NS: usize,
        const US: usize,
        const NF: usize,
        const UF: usize,
    >(
        self,
        entry: &'static ModelEntry,
    ) {
        use stride::model::phase::ModelParams;
        let model = R::Model::from_values(entry.param_defaults).expect("defaults");
        let mut r = rng();
        check_rhs::<R::Stance, NS, US>(&model, &mut r);
        check_rhs::<R::Flight, NF, UF>(&model, &mut r);
    }
}

#[test]
fn rhs_jacobian_of_every_robot_matches_finite_differences() {
    assert!(stride::models::ROBOTS.len() >= 2);
    for name in stride::models::ROBOTS {
        assert!(stride::models::visit_robot(name, RhsJacobians).is_ok());
    }
}
