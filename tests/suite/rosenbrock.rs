//! The Rosenbrock methods (Rodas4, Rodas5P) in the shared driver: their convergence order on
//! a nonlinear non-autonomous problem, a stiff problem where explicit DP5(4) needs many more
//! steps, events located with their directions, a closed-form Jacobian giving the same
//! solution as forward differences, the step budget, and a controlled stance of the paper's
//! robot agreeing with DP5(4).

use nalgebra::{DMatrix, Vector1, Vector2};
use stride::control::ftc::FiniteTime;
use stride::experiments::controlled::{FtcOptions, Setup};
use stride::models::telescopic_biped::{PoincareMap, Robot};
use stride::numerics::integrate::{
    Crossing, Guard, Integration, IntegrationError, Integrator, JacobianSource, Method, State,
    Stats, Stop, Tolerances,
};
use stride::sim::deviation::deviate_along;
use stride::sim::hybrid::{Failure, NoRecord, PhaseKind};

const ROSENBROCK: [Method; 2] = [Method::Rodas4, Method::Rodas5p];

/// Fixed steps of `h`: tolerances too loose to bind, `h_max` forcing the step.
fn fixed(h: f64) -> Tolerances {
    Tolerances {
        rtol: 1e3,
        atol: 1e3,
        h_max: h,
        h_min: 1e-14,
        ..Tolerances::default()
    }
}

fn tolerances(rtol: f64) -> Tolerances {
    Tolerances {
        rtol,
        atol: rtol,
        ..Tolerances::default()
    }
}

/// `y' = −2 t y²`, `y(0) = 1`: `y = 1 / (1 + t²)` (nonlinear, and f depends on t, so the
/// ∂f/∂t terms count).
fn nonautonomous(t: f64, y: &Vector1<f64>) -> Vector1<f64> {
    Vector1::new(-2.0 * t * y[0] * y[0])
}

fn end_state<const D: usize>(out: Result<Stop<D, 1>, IntegrationError<D, 1>>) -> State<D, 1> {
    match out {
        Ok(Stop::End { state, .. }) => state,
        other => panic!("{other:?}"),
    }
}

#[test]
fn both_methods_converge_at_their_order_on_a_nonlinear_non_autonomous_problem() {
    let exact = 1.0 / (1.0 + 9.0);
    for (m, order) in [(Method::Rodas4, 4.0), (Method::Rodas5p, 5.0)] {
        let errs: Vec<f64> = [0.2, 0.1, 0.05]
            .iter()
            .map(|&h| {
                let mut st = Stats::default();
                let y = end_state(
                    Integration {
                        method: m,
                        jacobian: &JacobianSource::ForwardDifferences,
                        t0: 0.0,
                        y0: Vector1::new(1.0),
                        t_end: 3.0,
                        guards: &[],
                        tol: &fixed(h),
                        dense: false,
                    }
                    .run(nonautonomous, |_| {}, &mut st),
                );
                (y[0] - exact).abs()
            })
            .collect();
        for w in errs.windows(2) {
            let o = (w[0] / w[1]).log2();
            assert!(
                o > order - 0.4 && o < order + 0.8,
                "{m:?}: order {o} from {errs:?}"
            );
        }
    }
}

/// Prothero–Robinson: `y' = λ (y − sin t) + cos t`, `y(0) = 0`, exact `y = sin t`; with
/// λ = −10⁴ the explicit method's step is held to its stability bound, about 3.3 / |λ|.
fn prothero_robinson(t: f64, y: &Vector1<f64>) -> Vector1<f64> {
    Vector1::new(-1e4 * (y[0] - t.sin()) + t.cos())
}

#[test]
fn on_a_stiff_problem_dp5_is_held_to_its_stability_bound_and_the_rosenbrock_methods_are_not() {
    let tol = tolerances(1e-6);
    let run = |m| {
        let mut st = Stats::default();
        let y = end_state(
            Integration {
                method: m,
                jacobian: &JacobianSource::ForwardDifferences,
                t0: 0.0,
                y0: Vector1::new(0.0),
                t_end: 10.0,
                guards: &[],
                tol: &tol,
                dense: false,
            }
            .run(prothero_robinson, |_| {}, &mut st),
        );
        ((y[0] - 10f64.sin()).abs(), st)
    };
    let (err_dp5, dp5) = run(Method::Dp5);
    assert!(err_dp5 < 1e-5, "DP5: {err_dp5:e}");
    // 10 s at about 3.3e-4 s per step, whatever the tolerance (at 1e-8: 33 177 steps)
    assert!(dp5.accepted > 25_000, "{dp5:?}");
    for m in ROSENBROCK {
        let (err, st) = run(m);
        assert!(err < 1e-5, "{m:?}: {err:e}");
        assert!(
            10 * st.accepted < dp5.accepted && 5 * st.rhs_evals < dp5.rhs_evals,
            "{m:?}: {st:?} vs DP5 {dp5:?}"
        );
    }
}

/// A stiff spring-damper `ẍ = −10⁴ x − 10001 ẋ` as `y' = A y` (eigenvalues −1 and −10⁴),
/// with the closed-form Jacobian `A`.
const STIFF: [[f64; 2]; 2] = [[0.0, 1.0], [-1e4, -1e4 - 1.0]];

fn stiff_spring(_: f64, y: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(
        STIFF[0][0] * y[0] + STIFF[0][1] * y[1],
        STIFF[1][0] * y[0] + STIFF[1][1] * y[1],
    )
}

#[test]
fn a_closed_form_jacobian_gives_the_forward_differences_solution_with_fewer_evaluations() {
    // from (1, 0): x = (10⁴ e^(−t) − e^(−10⁴ t)) / 9999
    let slow = 1e4 * (-2.0f64).exp() / 9999.0;
    let closed = |_: f64, _: &Vector2<f64>, j: &mut DMatrix<f64>| {
        for r in 0..2 {
            for c in 0..2 {
                j[(r, c)] = STIFF[r][c];
            }
        }
    };
    let tol = tolerances(1e-9);
    for m in ROSENBROCK {
        let run = |source: &JacobianSource<'_, 2>| {
            let mut st = Stats::default();
            let y = end_state(
                Integration {
                    method: m,
                    jacobian: source,
                    t0: 0.0,
                    y0: Vector2::new(1.0, 0.0),
                    t_end: 2.0,
                    guards: &[],
                    tol: &tol,
                    dense: false,
                }
                .run(stiff_spring, |_| {}, &mut st),
            );
            (y, st)
        };
        let (fd, st_fd) = run(&JacobianSource::ForwardDifferences);
        let (exact, st_exact) = run(&JacobianSource::Given(&closed));
        // both sources agree with the exact solution and with each other to the tolerance
        assert!((exact - fd).amax() < 1e-8, "{m:?}: {exact} vs {fd}");
        for y in [exact, fd] {
            assert!((y[0] - slow).abs() < 1e-8, "{m:?}: {} vs {slow}", y[0]);
        }
        assert_eq!(st_fd.jacobians, st_fd.accepted, "{m:?}: {st_fd:?}");
        // forward differences: 2 more evaluations per Jacobian
        assert_eq!(
            st_fd.rhs_evals - st_exact.rhs_evals,
            2 * st_fd.jacobians,
            "{m:?}: {st_fd:?} vs {st_exact:?}"
        );
    }
}

#[test]
fn events_are_located_to_event_tol_with_their_directions_on_a_stiff_problem() {
    // y = sin t rises through 1/2 at π/6 and falls through it at 5π/6
    let level = |_: f64, y: &Vector1<f64>| y[0] - 0.5;
    let tol = tolerances(1e-10);
    for m in ROSENBROCK {
        for (direction, expected) in [
            (Crossing::Rising, std::f64::consts::PI / 6.0),
            (Crossing::Falling, 5.0 * std::f64::consts::PI / 6.0),
        ] {
            let guards = [Guard::new(&level, direction)];
            let mut st = Stats::default();
            let mut last_t1 = 0.0;
            let out = Integration {
                method: m,
                jacobian: &JacobianSource::ForwardDifferences,
                t0: 0.0,
                y0: Vector1::new(0.0),
                t_end: 10.0,
                guards: &guards,
                tol: &tol,
                dense: false,
            }
            .run(
                prothero_robinson,
                |a| last_t1 = a.dense.expect("free with these methods").t1(),
                &mut st,
            );
            let Ok(Stop::Event { index, t, state }) = out else {
                panic!("{m:?}: {out:?}")
            };
            assert_eq!(index, 0);
            // the time to the integration's accuracy; the guard's zero on the interpolant
            // to event_tol (|dy/dt| ≤ 1 there), the last step's trajectory ending there
            assert!((t - expected).abs() < 1e-8, "{m:?} {direction:?}: t = {t}");
            assert!((state[0] - 0.5).abs() < 1e-11, "{m:?}: {state}");
            assert_eq!(last_t1, t);
        }
    }
}

#[test]
fn an_integration_past_its_step_budget_is_a_typed_failure() {
    let tol = Tolerances {
        max_steps: 30,
        ..tolerances(1e-10)
    };
    for m in ROSENBROCK {
        let mut st = Stats::default();
        let out = Integration {
            method: m,
            jacobian: &JacobianSource::ForwardDifferences,
            t0: 0.0,
            y0: Vector1::new(0.0),
            t_end: 1e3,
            guards: &[],
            tol: &tol,
            dense: false,
        }
        .run(prothero_robinson, |_| {}, &mut st);
        match out {
            Err(IntegrationError::TooManySteps { steps, t, state }) => {
                assert_eq!(steps, 30, "{m:?}");
                assert!(t > 0.0 && t < 1e3 && state[0].is_finite(), "{m:?}: {t}");
            }
            other => panic!("{m:?}: {other:?}"),
        }
    }
}

fn setup() -> Setup<Robot, 3, 3, 4, 1> {
    let o = FtcOptions::paper_case(0.04, 1);
    let entry = stride::catalog::find_model("telescopic_biped").unwrap();
    Setup::from_options(entry, &o).expect("the default set-up")
}

#[test]
fn a_controlled_stance_of_the_papers_robot_agrees_with_dp5() {
    let s = setup();
    let x4 = deviate_along(&s.gait.x, 0.04);
    let (q, qd) = PoincareMap::new(&s.plant()).state(&x4);
    let stance = |integrator, max_steps| {
        let mut p = s.plant();
        p.integrator = integrator;
        p.tol.max_steps = max_steps;
        let mut c = FiniteTime::start(&s.reference, &s.controller_model, &s.gains, &q, &qd);
        p.stance(q, qd, &mut c, 0.0, 0.0, &mut NoRecord)
    };
    let dp5 = stance(Integrator::Dp5, 100_000).unwrap();
    for integrator in [Integrator::Rodas4, Integrator::Rodas5p] {
        let r = stance(integrator, 100_000).unwrap();
        // both at rtol = atol = 1e-10: each about 1e-10 from a tight solution
        let diff = (r.q - dp5.q).amax().max((r.qd - dp5.qd).amax());
        assert!(
            diff < 1e-8,
            "{integrator:?}: takeoff states differ by {diff:e}"
        );
        assert!((r.duration - dp5.duration).abs() < 1e-9);
        assert!((r.min_normal_force - dp5.min_normal_force).abs() < 1e-3);
        assert!(r.stats.jacobians > 0 && r.stats.factorizations >= r.stats.accepted);
        // the step budget of the stance gives the typed failure
        match stance(integrator, 40) {
            Err(Failure::TooManySteps { steps, phase, .. }) => {
                assert_eq!((steps, phase), (40, PhaseKind::Stance))
            }
            other => panic!("{integrator:?}: {other:?}"),
        }
    }
}
