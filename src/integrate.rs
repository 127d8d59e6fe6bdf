//! Adaptive Dormand–Prince 5(4) integration with dense output and located events.
//!
//! Written here rather than taken from a crate so that the state is a fixed-size
//! nalgebra vector, nothing allocates per step, and event location works on the
//! step's own dense output with our guard semantics: each guard has a crossing
//! direction, a crossing is located by bracketed root finding (Illinois) on the
//! interpolant to `event_tol` seconds, and a double crossing inside one step is
//! caught by sampling every guard at interior points of the interpolant.
//! Coefficients: Dormand & Prince (1980), dense output of Hairer, Nørsett & Wanner, II.6.

use nalgebra::SMatrix;

/// A state: `R × C` numbers (a column vector when `C = 1`; the hybrid simulator uses
/// `N × 2` matrices whose columns are q and q̇).
pub type State<const R: usize, const C: usize> = SMatrix<f64, R, C>;

/// Integration settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Largest step.
    pub h_max: f64,
    /// Smallest step before the integration counts as failed.
    pub h_min: f64,
    /// Accuracy of located event times, in seconds.
    pub event_tol: f64,
    /// Most accepted and rejected steps one integration may take before it counts as failed
    /// (bounds the work when the dynamics turn fast, e.g. a joint spinning freely).
    pub max_steps: usize,
}

impl Default for Tolerances {
    /// rtol = atol = 1e-10, steps up to 0.01 s, events to 1e-12 s, at most 100 000 steps
    /// (a passive phase of the paper's robot takes about 100, a controlled stance about 3 000).
    fn default() -> Tolerances {
        Tolerances {
            rtol: 1e-10,
            atol: 1e-10,
            h_max: 1e-2,
            h_min: 1e-12,
            event_tol: 1e-12,
            max_steps: 100_000,
        }
    }
}

/// Which way a guard crosses zero (re-exported from the phase interface).
pub use crate::phase::Crossing;

/// Why an integration stopped without reaching its end or an event.
#[derive(Clone, Debug, PartialEq)]
pub enum IntegrationError<const D: usize, const C: usize = 1> {
    /// The step size fell below `h_min`.
    StepSizeCollapse {
        /// Time reached.
        t: f64,
        /// Last attempted step.
        h: f64,
        /// State at `t`.
        state: State<D, C>,
    },
    /// More than [`Tolerances::max_steps`] steps.
    TooManySteps {
        /// Time reached.
        t: f64,
        /// Steps taken.
        steps: usize,
        /// State at `t`.
        state: State<D, C>,
    },
    /// The right-hand side returned a non-finite value.
    NonFinite {
        /// Time reached.
        t: f64,
        /// State at `t`.
        state: State<D, C>,
    },
}

/// How an integration ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Stop<const D: usize, const C: usize = 1> {
    /// Guard `index` crossed zero at `t`.
    Event {
        /// Which guard.
        index: usize,
        /// Located crossing time.
        t: f64,
        /// State at `t` (from the interpolant).
        state: State<D, C>,
    },
    /// The end time was reached.
    End {
        /// The end time.
        t: f64,
        /// State there.
        state: State<D, C>,
    },
}

/// Counters of one integration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Right-hand-side evaluations.
    pub rhs_evals: usize,
    /// Accepted steps.
    pub accepted: usize,
    /// Rejected steps.
    pub rejected: usize,
}

impl std::ops::AddAssign for Stats {
    fn add_assign(&mut self, o: Stats) {
        self.rhs_evals += o.rhs_evals;
        self.accepted += o.accepted;
        self.rejected += o.rejected;
    }
}

/// One accepted step's interpolant, `y(t0 + θh)` for θ ∈ [0, 1].
#[derive(Clone, Debug)]
pub struct DenseStep<const D: usize, const C: usize = 1> {
    /// Start of the step.
    pub t0: f64,
    /// Step size.
    pub h: f64,
    r: [State<D, C>; 5],
}

impl<const D: usize, const C: usize> DenseStep<D, C> {
    /// The interpolated state at time `t` (inside the step).
    pub fn at(&self, t: f64) -> State<D, C> {
        let th = ((t - self.t0) / self.h).clamp(0.0, 1.0);
        let th1 = 1.0 - th;
        self.r[0] + (self.r[1] + (self.r[2] + (self.r[3] + self.r[4] * th1) * th) * th1) * th
    }

    /// End of the step.
    pub fn t1(&self) -> f64 {
        self.t0 + self.h
    }
}

/// The state at `t` on a trajectory of accepted steps (in time order; `t` is clamped to
/// their span). `None` for an empty trajectory.
pub fn interpolate<const D: usize, const C: usize>(
    steps: &[DenseStep<D, C>],
    t: f64,
) -> Option<State<D, C>> {
    let last = steps.len().checked_sub(1)?;
    let i = steps.partition_point(|d| d.t1() < t).min(last);
    Some(steps[i].at(t))
}

// Dormand–Prince 5(4) tableau.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// A guard: its function of (t, y) and crossing direction.
pub struct Guard<'a, const D: usize, const C: usize = 1> {
    /// The function whose zero is the event.
    pub f: &'a dyn Fn(f64, &State<D, C>) -> f64,
    /// Required direction.
    pub direction: Crossing,
}

fn crossed(direction: Crossing, before: f64, after: f64) -> bool {
    match direction {
        Crossing::Rising => before < 0.0 && after >= 0.0,
        Crossing::Falling => before > 0.0 && after <= 0.0,
        Crossing::Either => (before < 0.0 && after >= 0.0) || (before > 0.0 && after <= 0.0),
    }
}

/// Interior points of each step where guards are sampled (catches double crossings).
const GUARD_SAMPLES: usize = 4;

/// Integrates `y' = f(t, y)` from `(t0, y0)` until `t_end` or the first guard crossing.
///
/// A guard that is exactly zero at the start does not fire until it has been
/// strictly on the other side of its crossing. `on_step` sees every accepted step's
/// interpolant (for recording trajectories); it may be a no-op.
#[allow(clippy::too_many_arguments)]
pub fn integrate<const D: usize, const C: usize>(
    mut f: impl FnMut(f64, &State<D, C>) -> State<D, C>,
    t0: f64,
    y0: State<D, C>,
    t_end: f64,
    guards: &[Guard<'_, D, C>],
    tol: &Tolerances,
    mut on_step: impl FnMut(&DenseStep<D, C>),
    stats: &mut Stats,
) -> Result<Stop<D, C>, IntegrationError<D, C>> {
    let mut t = t0;
    let mut y = y0;
    let mut k1 = f(t, &y);
    stats.rhs_evals += 1;
    if !k1.iter().all(|v| v.is_finite()) {
        return Err(IntegrationError::NonFinite { t, state: y });
    }
    // last strictly non-zero guard sign (0 = not yet known)
    let mut last: [f64; 8] = [0.0; 8];
    assert!(guards.len() <= last.len(), "at most 8 guards");
    for (i, g) in guards.iter().enumerate() {
        let v = (g.f)(t, &y);
        last[i] = if v != 0.0 { v } else { 0.0 };
    }
    // initial step (Hairer's heuristic, simplified)
    let scale0 = |y: &State<D, C>, v: &State<D, C>| -> f64 {
        (y.iter()
            .zip(v.iter())
            .map(|(y, v)| (v / (tol.atol + tol.rtol * y.abs())).powi(2))
            .sum::<f64>()
            / (D * C) as f64)
            .sqrt()
    };
    let (d0, d1) = (scale0(&y, &y), scale0(&y, &k1));
    let mut h = if d0 > 1e-5 && d1 > 1e-5 {
        (0.01 * d0 / d1).min(tol.h_max)
    } else {
        1e-6_f64.min(tol.h_max)
    };
    h = h.max(tol.h_min * 10.0);
    let mut fac_old = 1e-4f64;
    // `stats` may carry counts of earlier integrations: the budget is this one's
    let steps_before = stats.accepted + stats.rejected;
    loop {
        if t >= t_end {
            return Ok(Stop::End { t, state: y });
        }
        let steps = stats.accepted + stats.rejected - steps_before;
        if steps >= tol.max_steps {
            return Err(IntegrationError::TooManySteps { t, steps, state: y });
        }
        let h_step = h.min(t_end - t);
        let k2 = f(t + C2 * h_step, &(y + k1 * (A21 * h_step)));
        let k3 = f(t + C3 * h_step, &(y + (k1 * A31 + k2 * A32) * h_step));
        let k4 = f(
            t + C4 * h_step,
            &(y + (k1 * A41 + k2 * A42 + k3 * A43) * h_step),
        );
        let k5 = f(
            t + C5 * h_step,
            &(y + (k1 * A51 + k2 * A52 + k3 * A53 + k4 * A54) * h_step),
        );
        let k6 = f(
            t + h_step,
            &(y + (k1 * A61 + k2 * A62 + k3 * A63 + k4 * A64 + k5 * A65) * h_step),
        );
        let y1 = y + (k1 * A71 + k3 * A73 + k4 * A74 + k5 * A75 + k6 * A76) * h_step;
        let k7 = f(t + h_step, &y1);
        stats.rhs_evals += 6;
        let err_vec = (k1 * E1 + k3 * E3 + k4 * E4 + k5 * E5 + k6 * E6 + k7 * E7) * h_step;
        let mut err = 0.0;
        for i in 0..D * C {
            let sc = tol.atol + tol.rtol * y[i].abs().max(y1[i].abs());
            err += (err_vec[i] / sc).powi(2);
        }
        let err = (err / (D * C) as f64).sqrt();
        if !err.is_finite() || !y1.iter().all(|v| v.is_finite()) {
            // treat as a rejected step: shrink hard
            stats.rejected += 1;
            h = h_step * 0.1;
            if h < tol.h_min {
                return Err(IntegrationError::StepSizeCollapse { t, h, state: y });
            }
            continue;
        }
        if err > 1.0 {
            stats.rejected += 1;
            h = h_step * (0.9 * err.powf(-0.2)).max(0.2);
            if h < tol.h_min {
                return Err(IntegrationError::StepSizeCollapse { t, h, state: y });
            }
            continue;
        }
        // accepted
        stats.accepted += 1;
        let ydiff = y1 - y;
        let bspl = k1 * h_step - ydiff;
        let dense = DenseStep {
            t0: t,
            h: h_step,
            r: [
                y,
                ydiff,
                bspl,
                ydiff - k7 * h_step - bspl,
                (k1 * D1 + k3 * D3 + k4 * D4 + k5 * D5 + k6 * D6 + k7 * D7) * h_step,
            ],
        };
        // events: sample every guard at interior points of the step (one interpolation per
        // point, shared by the guards); the earliest bracketed crossing wins
        let mut first: Option<(usize, f64, f64)> = None; // (guard, bracket lo, hi)
        if !guards.is_empty() {
            let mut prev_t = t;
            let mut prev = last;
            let mut done = [false; 8];
            for s in 1..=GUARD_SAMPLES + 1 {
                let (ts, ys) = if s == GUARD_SAMPLES + 1 {
                    (t + h_step, y1)
                } else {
                    let ts = t + h_step * s as f64 / (GUARD_SAMPLES + 1) as f64;
                    (ts, dense.at(ts))
                };
                for (i, g) in guards.iter().enumerate() {
                    if done[i] {
                        continue;
                    }
                    let v = (g.f)(ts, &ys);
                    if prev[i] != 0.0 && crossed(g.direction, prev[i], v) {
                        done[i] = true;
                        if first.is_none_or(|(_, lo, _)| prev_t < lo) {
                            first = Some((i, prev_t, ts));
                        }
                    } else if v != 0.0 {
                        prev[i] = v;
                    }
                }
                if first.is_some() {
                    break;
                }
                prev_t = ts;
            }
        }
        on_step(&dense);
        if let Some((i, lo, hi)) = first {
            let g = &guards[i];
            let gv = |tt: f64| (g.f)(tt, &dense.at(tt));
            let tc = locate(&gv, lo, hi, tol.event_tol);
            return Ok(Stop::Event {
                index: i,
                t: tc,
                state: dense.at(tc),
            });
        }
        for (i, g) in guards.iter().enumerate() {
            let v = (g.f)(t + h_step, &y1);
            if v != 0.0 {
                last[i] = v;
            }
        }
        t += h_step;
        y = y1;
        k1 = k7;
        // step size control (PI, as in Hairer's dopri5)
        let fac11 = err.powf(0.2 - 0.04 * 0.75);
        let fac = (fac11 / fac_old.powf(0.04)) / 0.9;
        let fac = fac.clamp(1.0 / 10.0, 1.0 / 0.2);
        fac_old = err.max(1e-4);
        h = (h_step / fac).min(tol.h_max);
    }
}

/// Illinois-modified regula falsi on a bracket `[lo, hi]` with a sign change.
fn locate(g: &dyn Fn(f64) -> f64, mut lo: f64, mut hi: f64, tol: f64) -> f64 {
    let (mut glo, mut ghi) = (g(lo), g(hi));
    if glo == 0.0 {
        return lo;
    }
    if ghi == 0.0 {
        return hi;
    }
    let mut side = 0;
    for _ in 0..200 {
        if hi - lo <= tol {
            break;
        }
        let mut tm = (lo * ghi - hi * glo) / (ghi - glo);
        if !(tm > lo && tm < hi) {
            tm = 0.5 * (lo + hi);
        }
        let gm = g(tm);
        if gm == 0.0 {
            return tm;
        }
        if (gm > 0.0) == (ghi > 0.0) {
            hi = tm;
            ghi = gm;
            if side == 1 {
                glo *= 0.5;
            }
            side = 1;
        } else {
            lo = tm;
            glo = gm;
            if side == -1 {
                ghi *= 0.5;
            }
            side = -1;
        }
    }
    // the state reported is on the crossing side
    hi
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn oscillator(_: f64, y: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(y[1], -y[0])
    }

    #[test]
    fn harmonic_oscillator_is_accurate() {
        let tol = Tolerances {
            rtol: 1e-11,
            atol: 1e-11,
            ..Default::default()
        };
        let mut st = Stats::default();
        let out = integrate(
            oscillator,
            0.0,
            Vector2::new(1.0, 0.0),
            10.0,
            &[],
            &tol,
            |_| {},
            &mut st,
        )
        .unwrap();
        let Stop::End { t, state } = out else {
            panic!()
        };
        assert_eq!(t, 10.0);
        assert!(
            (state[0] - 10f64.cos()).abs() < 1e-9 && (state[1] + 10f64.sin()).abs() < 1e-9,
            "{state}"
        );
        assert!(st.accepted > 10 && st.rhs_evals == 1 + 6 * (st.accepted + st.rejected));
    }

    #[test]
    fn dense_output_is_fourth_order_or_better() {
        // error of the interpolant at mid-step falls like h^5 (local) as h shrinks
        let mut errs = Vec::new();
        for h in [0.2, 0.1, 0.05] {
            let tol = Tolerances {
                rtol: 1.0,
                atol: 1.0,
                h_max: h,
                h_min: 1e-14,
                event_tol: 1e-12,
                ..Default::default()
            };
            let mut worst: f64 = 0.0;
            let mut st = Stats::default();
            integrate(
                oscillator,
                0.0,
                Vector2::new(1.0, 0.0),
                1.0,
                &[],
                &tol,
                |d| {
                    for th in [0.25, 0.5, 0.75] {
                        let tt = d.t0 + th * d.h;
                        // compare against the local exact solution through the step's start
                        let y0 = d.at(d.t0);
                        let (c, s) = ((tt - d.t0).cos(), (tt - d.t0).sin());
                        let exact = Vector2::new(y0[0] * c + y0[1] * s, -y0[0] * s + y0[1] * c);
                        worst = worst.max((d.at(tt) - exact).norm());
                    }
                },
                &mut st,
            )
            .unwrap();
            errs.push(worst);
        }
        let order1 = (errs[0] / errs[1]).log2();
        let order2 = (errs[1] / errs[2]).log2();
        assert!(
            order1 > 4.5 && order2 > 4.5,
            "local interpolation error orders {order1}, {order2} from {errs:?}"
        );
    }

    #[test]
    fn global_error_converges_at_fifth_order() {
        let mut errs = Vec::new();
        for h in [0.1, 0.05, 0.025] {
            // fixed steps: tolerances loose, h_max forces the step
            let tol = Tolerances {
                rtol: 1e3,
                atol: 1e3,
                h_max: h,
                h_min: 1e-14,
                event_tol: 1e-12,
                ..Default::default()
            };
            let mut st = Stats::default();
            let Stop::End { state, .. } = integrate(
                oscillator,
                0.0,
                Vector2::new(1.0, 0.0),
                2.0,
                &[],
                &tol,
                |_| {},
                &mut st,
            )
            .unwrap() else {
                panic!()
            };
            errs.push((state - Vector2::new(2f64.cos(), -(2f64.sin()))).norm());
        }
        for w in errs.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!(order > 4.7 && order < 5.6, "order {order} from {errs:?}");
        }
    }

    #[test]
    fn bouncing_ball_impact_time_is_located() {
        // y'' = -g from height 1 at rest: lands at sqrt(2/g)
        let g = 9.81;
        let f = |_: f64, y: &Vector2<f64>| Vector2::new(y[1], -g);
        let height = |_: f64, y: &Vector2<f64>| y[0];
        let guards = [Guard {
            f: &height,
            direction: Crossing::Falling,
        }];
        let mut st = Stats::default();
        let out = integrate(
            f,
            0.0,
            Vector2::new(1.0, 0.0),
            5.0,
            &guards,
            &Tolerances::default(),
            |_| {},
            &mut st,
        )
        .unwrap();
        let Stop::Event { index, t, state } = out else {
            panic!("{out:?}")
        };
        assert_eq!(index, 0);
        assert!((t - (2.0 / g).sqrt()).abs() < 1e-12, "t = {t}");
        assert!(state[0].abs() < 1e-10);
    }

    #[test]
    fn a_crossing_pair_inside_one_step_is_not_missed() {
        // y = t (uniform motion); the guard dips below zero only for t in (0.50, 0.52):
        // a naive end-of-step sign check with steps of 0.1 s sees no sign change.
        let f = |_: f64, _: &nalgebra::Vector1<f64>| nalgebra::Vector1::new(1.0);
        let dip = |_: f64, y: &nalgebra::Vector1<f64>| (y[0] - 0.51).powi(2) - 1e-4;
        let guards = [Guard {
            f: &dip,
            direction: Crossing::Falling,
        }];
        let tol = Tolerances {
            h_max: 0.1,
            ..Default::default()
        };
        let mut st = Stats::default();
        let out = integrate(
            f,
            0.0,
            nalgebra::Vector1::new(0.0),
            2.0,
            &guards,
            &tol,
            |_| {},
            &mut st,
        )
        .unwrap();
        let Stop::Event { t, .. } = out else {
            panic!("missed the dip: {out:?}")
        };
        assert!((t - 0.50).abs() < 1e-10, "t = {t}");
        // a guard that starts at zero does not fire at once, and direction is respected
        let rising = |_: f64, y: &nalgebra::Vector1<f64>| y[0] - 0.0;
        let guards = [Guard {
            f: &rising,
            direction: Crossing::Falling,
        }];
        let out = integrate(
            f,
            0.0,
            nalgebra::Vector1::new(0.0),
            1.0,
            &guards,
            &tol,
            |_| {},
            &mut st,
        )
        .unwrap();
        assert!(matches!(out, Stop::End { .. }), "{out:?}");
    }

    #[test]
    fn step_size_collapse_is_reported() {
        // finite-time blow-up y' = y², y(0) = 1 at t = 1
        let f = |_: f64, y: &nalgebra::Vector1<f64>| nalgebra::Vector1::new(y[0] * y[0]);
        let mut st = Stats::default();
        let out = integrate(
            f,
            0.0,
            nalgebra::Vector1::new(1.0),
            2.0,
            &[],
            &Tolerances {
                h_min: 1e-9,
                ..Default::default()
            },
            |_| {},
            &mut st,
        );
        match out {
            Err(IntegrationError::StepSizeCollapse { t, .. })
            | Err(IntegrationError::NonFinite { t, .. }) => {
                assert!((t - 1.0).abs() < 1e-2, "t = {t}")
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn an_integration_past_its_step_budget_is_a_typed_failure() {
        let tol = Tolerances {
            max_steps: 25,
            ..Default::default()
        };
        let mut st = Stats {
            accepted: 1000, // counts of earlier integrations do not use up this one's budget
            ..Default::default()
        };
        let out = integrate(
            oscillator,
            0.0,
            Vector2::new(1.0, 0.0),
            100.0,
            &[],
            &tol,
            |_| {},
            &mut st,
        );
        match out {
            Err(IntegrationError::TooManySteps { steps, t, .. }) => {
                assert_eq!(steps, 25);
                assert!(t > 0.0 && t < 100.0, "{t}");
            }
            other => panic!("{other:?}"),
        }
    }
}
