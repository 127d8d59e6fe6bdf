//! Adaptive one-step integration with dense output and located events: the driver
//! (step-size control, guards, event location, step budget) shared by the explicit
//! Runge–Kutta pairs in `dp5` (Dormand–Prince 5(4)) and `dop853` (Hairer's Dormand–Prince
//! 8(5,3)) and the stiff-capable Rosenbrock methods in `rodas` (Rodas4, Rodas5P), which take
//! their Jacobian from a [`JacobianSource`] (forward differences unless a caller passes a
//! closed form to [`Integration`]).
//!
//! Written here rather than taken from a crate so that the state is a fixed-size
//! nalgebra matrix, nothing allocates per step (the Rosenbrock methods factor their
//! `(D·C) × (D·C)` iteration matrix in a buffer allocated once per integration), and event
//! location works on the
//! step's own dense output with our guard semantics: each guard has a crossing
//! direction, a crossing is located by bracketed root finding (Illinois) on the
//! interpolant to `event_tol` seconds, and a double crossing inside one step is
//! caught by sampling the guards inside the step. Each step first evaluates every guard at
//! its midpoint and end; only where a guard's first and second differences over the step
//! are not small against its distance from zero (near an event) is the step sampled
//! `guard_spacing` apart. A guard far from zero that dips through it and back within one
//! step without showing that curvature at the midpoint is missed; the dynamics' own time
//! scale, which the step-size control resolves, makes that a guard much more nonlinear in
//! the state than a height, a length or a force.

use nalgebra::SMatrix;

mod dop853;
mod dp5;
mod rodas;

pub use rodas::JacobianSource;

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
    /// DOP853 runs with `rtol` and `atol` times this. At equal tolerances its error per
    /// step is larger than DP5(4)'s, and on the paper's robot its Poincaré map is then too
    /// noisy for the gait search to reach a residual of 1e-10; at a tenth of DP5(4)'s
    /// tolerances it is more accurate than DP5(4) (passive step error 3e-10 against 1e-9)
    /// with 58 % of its evaluations (`cargo bench --bench integrate`, which runs both
    /// methods at the tolerances it prints, with this factor 1).
    pub dop853_scale: f64,
    /// Largest step.
    pub h_max: f64,
    /// Largest distance between the points of a step where guards are sampled, on steps
    /// where a guard comes close to zero (see the module docs): a guard that crosses zero and
    /// back within such a step is caught when it stays across for longer than about this.
    pub guard_spacing: f64,
    /// Smallest step before the integration counts as failed.
    pub h_min: f64,
    /// Accuracy of located event times, in seconds.
    pub event_tol: f64,
    /// Most accepted and rejected steps one integration may take before it counts as failed
    /// (bounds the work when the dynamics turn fast, e.g. a joint spinning freely).
    pub max_steps: usize,
}

impl Default for Tolerances {
    /// rtol = atol = 1e-10 (1e-11 for DOP853), steps up to 0.1 s, guards sampled every 2 ms
    /// or closer near their zeros, events to 1e-12 s, at most 100 000 steps (a controlled
    /// stance of the paper's robot takes about 3 000 with DP5(4), 593 with Rodas5P, a whole
    /// passive step 449 evaluations of DOP853: README, "Known limits").
    fn default() -> Tolerances {
        Tolerances {
            rtol: 1e-10,
            atol: 1e-10,
            dop853_scale: 0.1,
            h_max: 0.1,
            guard_spacing: 2e-3,
            h_min: 1e-12,
            event_tol: 1e-12,
            max_steps: 100_000,
        }
    }
}

/// Which way a guard crosses zero (re-exported from the phase interface).
/// Which way a guard must cross zero for its event to happen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Crossing {
    /// From negative to positive.
    Rising,
    /// From positive to negative.
    Falling,
    /// Either way.
    Either,
}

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
    /// Jacobians formed (Rosenbrock methods: one per accepted step's start; the right-hand
    /// side evaluations of a finite-difference Jacobian are counted in `rhs_evals`).
    pub jacobians: usize,
    /// LU factorizations of `I / (h γ) − J` (Rosenbrock methods: one per attempted step).
    pub factorizations: usize,
}

impl std::ops::AddAssign for Stats {
    fn add_assign(&mut self, o: Stats) {
        self.rhs_evals += o.rhs_evals;
        self.accepted += o.accepted;
        self.rejected += o.rejected;
        self.jacobians += o.jacobians;
        self.factorizations += o.factorizations;
    }
}

/// A method the driver can step with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Dormand–Prince 5(4): 6 evaluations per step, a free 4th-order interpolant.
    Dp5,
    /// Dormand–Prince 8(5,3) (Hairer's DOP853): 12 evaluations per step and 3 more for its
    /// 7th-order interpolant, which is built only where it is needed.
    Dop853,
    /// Rodas4 (Hairer & Wanner's RODAS), a Rosenbrock method of order 4(3) for stiff
    /// problems: per step one Jacobian, one LU factorization, 6 evaluations and a free
    /// 3rd-order interpolant.
    Rodas4,
    /// Rodas5P (Steinebach 2023), a Rosenbrock method of order 5(4): per step one Jacobian,
    /// one LU factorization, 8 evaluations and a free 4th-order interpolant.
    Rodas5p,
}

/// Which method a simulation uses, per phase.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// DP5(4) everywhere.
    Dp5,
    /// DOP853 everywhere.
    Dop853,
    /// Rodas4 everywhere.
    Rodas4,
    /// Rodas5P everywhere.
    Rodas5p,
    /// DOP853 for passive phases (flight, unactuated stance, inputs fixed in advance as the
    /// event-based LQR's or held by a sampled-data controller), where at its default
    /// tolerances it is both more accurate than DP5(4) and about twice as fast (`cargo bench
    /// --bench integrate`, `--bench gait`); Rodas5P for stances under feedback (the
    /// finite-time law), whose closed loop is stiff: inside the law's boundary layer the
    /// error s decays at K1 + K2 ε^(γ−1), up to about 2 200 /s with the paper's gains, and
    /// the explicit methods' steps are spread evenly over the stance at their stability
    /// bound (DP5(4) about 3 000 steps, DOP853 about 1 750; with K2 ten times smaller DP5(4)
    /// needs a third of them). On the controlled step from 4 % (`cargo bench --bench ftc`)
    /// Rodas5P at the default tolerances, with the closed loop's Jacobian in closed form
    /// ([`crate::sim::hybrid::Hybrid::stance_jacobian`]), takes 2.5 ms against 4.6 ms for DP5(4)
    /// and 5.9 ms for DOP853, its next touchdown 1.5e-10 from x* against their 1.3e-10 and
    /// 1.2e-10 (the exact-model law returns exactly: that is the integration error). The
    /// stance's extremes (ZMP, N, friction, inputs) are refined between samples and do not
    /// depend on the method's steps.
    #[default]
    Auto,
}

impl Integrator {
    /// The method for a phase: `passive` when no feedback controller acts in it (flight,
    /// an unactuated stance, inputs fixed in advance).
    pub fn method(self, passive: bool) -> Method {
        match self {
            Integrator::Dp5 => Method::Dp5,
            Integrator::Dop853 => Method::Dop853,
            Integrator::Rodas4 => Method::Rodas4,
            Integrator::Rodas5p => Method::Rodas5p,
            Integrator::Auto if passive => Method::Dop853,
            Integrator::Auto => Method::Rodas5p,
        }
    }
}

/// One accepted step's interpolant, `y(t0 + θh)` for θ ∈ [0, 1]: Hairer's nested form
/// `r0 + θ(r1 + θ'(r2 + θ(r3 + θ'(r4 + θ(r5 + θ'(r6 + θ r7))))))`, θ' = 1 − θ, with five
/// terms for DP5(4) (4th order), Rodas4 (3rd order, `r4 = 0`) and Rodas5P (4th order), and
/// eight for DOP853 (7th order).
#[derive(Clone, Debug)]
pub struct DenseStep<const D: usize, const C: usize = 1> {
    /// Start of the step.
    pub t0: f64,
    /// Step size.
    pub h: f64,
    /// The part of the step on the trajectory: `h`, or up to the event on the step where
    /// one was located.
    pub span: f64,
    terms: u8,
    r: [State<D, C>; 8],
}

impl<const D: usize, const C: usize> DenseStep<D, C> {
    /// The interpolated state at time `t` (inside the step).
    pub fn at(&self, t: f64) -> State<D, C> {
        let th = ((t - self.t0) / self.h).clamp(0.0, 1.0);
        let th1 = 1.0 - th;
        let r = &self.r;
        let inner = if self.terms == 5 {
            r[4]
        } else {
            r[4] + (r[5] + (r[6] + r[7] * th) * th1) * th
        };
        r[0] + (r[1] + (r[2] + (r[3] + inner * th1) * th) * th1) * th
    }

    /// The interpolated state and its time derivative at `t` (inside the step).
    pub(crate) fn at_with_rate(&self, t: f64) -> (State<D, C>, State<D, C>) {
        let th = ((t - self.t0) / self.h).clamp(0.0, 1.0);
        let th1 = 1.0 - th;
        let r = &self.r;
        // each level of the nesting as (value, d/dθ); d θ'/dθ = −1
        let (v, dv) = if self.terms == 5 {
            (r[4], State::zeros())
        } else {
            let (a, da) = (r[6] + r[7] * th, r[7]);
            let (b, db) = (r[5] + a * th1, da * th1 - a);
            (r[4] + b * th, b + db * th)
        };
        let (a, da) = (r[3] + v * th1, dv * th1 - v);
        let (b, db) = (r[2] + a * th, a + da * th);
        let (c, dc) = (r[1] + b * th1, db * th1 - b);
        (r[0] + c * th, (c + dc * th) / self.h)
    }

    /// End of the step's part on the trajectory (the event time on the last step).
    pub fn t1(&self) -> f64 {
        self.t0 + self.span
    }
}

/// The state at `t` on a trajectory of accepted steps (in time order; `t` is clamped to
/// their span). `None` for an empty trajectory.
pub(crate) fn interpolate<const D: usize, const C: usize>(
    steps: &[DenseStep<D, C>],
    t: f64,
) -> Option<State<D, C>> {
    let last = steps.len().checked_sub(1)?;
    let i = steps.partition_point(|d| d.t1() < t).min(last);
    Some(steps[i].at(t))
}

/// What `on_step` is told about an accepted step.
pub struct Accepted<'a, const D: usize, const C: usize = 1> {
    /// Start of the step.
    pub t0: f64,
    /// State there.
    pub y0: &'a State<D, C>,
    /// `f(t0, y0)`.
    pub dy0: &'a State<D, C>,
    /// End of the step (on the step where an event was located: past the event).
    pub t: f64,
    /// State there.
    pub y: &'a State<D, C>,
    /// `f(t, y)` there (the next step's first stage: no extra evaluation).
    pub dy: &'a State<D, C>,
    /// The step's interpolant: always with DP5(4) and the Rosenbrock methods; with DOP853
    /// (three more evaluations) only when [`Integration::dense`] asks for it, or on the step where
    /// an event was located (its [`DenseStep::t1`] is then the event time).
    pub dense: Option<&'a DenseStep<D, C>>,
}

/// A guard: its function of (t, y) and crossing direction.
pub struct Guard<'a, const D: usize, const C: usize = 1> {
    /// The function whose zero is the event.
    pub f: &'a dyn Fn(f64, &State<D, C>) -> f64,
    /// Required direction.
    pub direction: Crossing,
    /// Optionally the same function given also `f(t, y)`, the right-hand side there: the
    /// driver uses it at each step's end, where it has that derivative at no cost (a guard
    /// on a force then needs no dynamics evaluation of its own there). It must agree with
    /// `f` to rounding.
    pub with_rate: Option<&'a dyn Fn(f64, &State<D, C>, &State<D, C>) -> f64>,
}

impl<'a, const D: usize, const C: usize> Guard<'a, D, C> {
    /// A guard of `(t, y)` alone.
    pub fn new(f: &'a dyn Fn(f64, &State<D, C>) -> f64, direction: Crossing) -> Self {
        Guard {
            f,
            direction,
            with_rate: None,
        }
    }
}

fn crossed(direction: Crossing, before: f64, after: f64) -> bool {
    match direction {
        Crossing::Rising => before < 0.0 && after >= 0.0,
        Crossing::Falling => before > 0.0 && after <= 0.0,
        Crossing::Either => (before < 0.0 && after >= 0.0) || (before > 0.0 && after <= 0.0),
    }
}

/// The most interior points of one step where guards are sampled.
const MAX_GUARD_SAMPLES: usize = 64;

/// Stage storage shared by the methods (DOP853 with its interpolant uses all 16).
const STAGES: usize = 16;

/// The cubic Hermite interpolant through the step's ends and slopes: what guards are
/// sampled on where the method's own interpolant costs evaluations (DOP853). A crossing it
/// shows is then confirmed and located on the method's interpolant.
fn hermite<const D: usize, const C: usize>(
    th: f64,
    h: f64,
    (y0, f0): (&State<D, C>, &State<D, C>),
    (y1, f1): (&State<D, C>, &State<D, C>),
) -> State<D, C> {
    let th2 = th * th;
    let th3 = th2 * th;
    y0 * (2.0 * th3 - 3.0 * th2 + 1.0)
        + f0 * (h * (th3 - 2.0 * th2 + th))
        + y1 * (3.0 * th2 - 2.0 * th3)
        + f1 * (h * (th3 - th2))
}

/// How many times a guard's second difference over a step (plus its first) must stay below
/// its distance from zero for the step's interior to need no more samples of it.
const SCREEN_SAFETY: f64 = 4.0;

/// The earliest bracketed crossing `(guard, lo, hi)` among the sampled points of a step from
/// `t` to `t + h`, the state at a sample time from `at`; `last` holds each guard's last
/// non-zero value before the step, and `end` receives every guard's value at `t + h`.
///
/// Every guard is first evaluated at the step's midpoint and end. A guard whose variation
/// over the step (its first difference and [`SCREEN_SAFETY`] times its second, exact for a
/// quadratic in time) is smaller than its distance from zero at all three points cannot dip
/// through zero inside it; when every guard is like that (most steps: far from an event)
/// these are the samples. Otherwise the step is sampled at most `spacing` apart.
fn scan<const D: usize, const C: usize>(
    guards: &[Guard<'_, D, C>],
    last: &[f64; 8],
    end: &mut [f64; 8],
    (t, h, spacing): (f64, f64, f64),
    (y1, dy1): (&State<D, C>, &State<D, C>),
    at: &dyn Fn(f64) -> State<D, C>,
) -> Option<(usize, f64, f64)> {
    let tm = t + 0.5 * h;
    let ym = at(tm);
    let mut mid = [0.0f64; 8];
    let mut close = false;
    for (i, g) in guards.iter().enumerate() {
        mid[i] = (g.f)(tm, &ym);
        end[i] = match g.with_rate {
            Some(r) => r(t + h, y1, dy1),
            None => (g.f)(t + h, y1),
        };
        let g0 = last[i];
        if g0 != 0.0 {
            let near = g0.abs().min(mid[i].abs()).min(end[i].abs());
            let variation =
                SCREEN_SAFETY * (g0 - 2.0 * mid[i] + end[i]).abs() + (end[i] - g0).abs();
            // (NaN counts as close)
            let far = near > variation;
            close |= !far;
        }
    }
    let mut prev_t = t;
    let mut prev = *last;
    // one sample of every guard: the first bracketed crossing, if any
    let mut sample = |ts: f64, value: &mut dyn FnMut(usize) -> f64| {
        let mut first = None;
        for (i, g) in guards.iter().enumerate() {
            let v = value(i);
            if prev[i] != 0.0 && crossed(g.direction, prev[i], v) {
                if first.is_none() {
                    first = Some((i, prev_t, ts));
                }
            } else if v != 0.0 {
                prev[i] = v;
            }
        }
        prev_t = ts;
        first
    };
    if !close {
        return sample(tm, &mut |i| mid[i]).or_else(|| sample(t + h, &mut |i| end[i]));
    }
    let interior = if spacing > 0.0 {
        ((h / spacing).ceil() as usize)
            .saturating_sub(1)
            .min(MAX_GUARD_SAMPLES)
    } else {
        0
    };
    for s in 1..=interior {
        let ts = t + h * s as f64 / (interior + 1) as f64;
        let ys = at(ts);
        let found = sample(ts, &mut |i| (guards[i].f)(ts, &ys));
        if found.is_some() {
            return found;
        }
    }
    sample(t + h, &mut |i| end[i])
}

/// One integration of `y' = f(t, y)` with `method` from `(t0, y0)` until `t_end` or the
/// first guard crossing: everything but the right-hand side, the step observer and the
/// counters, which [`Integration::run`] takes.
///
/// A guard that is exactly zero at the start does not fire until it has been strictly on
/// the other side of its crossing. The step observer sees every accepted step (for
/// recording trajectories); with `dense` it gets every step's interpolant (which costs
/// DOP853 three evaluations per step), otherwise only where the method has it for free. The
/// Rosenbrock methods take their Jacobian from `jacobian`
/// ([`JacobianSource::ForwardDifferences`] or a closed form).
pub struct Integration<'a, const D: usize, const C: usize = 1> {
    /// The method.
    pub method: Method,
    /// Where the Rosenbrock methods take their Jacobian (the explicit methods ignore it).
    pub jacobian: &'a JacobianSource<'a, D, C>,
    /// Start time.
    pub t0: f64,
    /// State at `t0`.
    pub y0: State<D, C>,
    /// End time.
    pub t_end: f64,
    /// The guards (at most 8); the first crossing ends the integration.
    pub guards: &'a [Guard<'a, D, C>],
    /// Tolerances, step limits and the step budget.
    pub tol: &'a Tolerances,
    /// Whether `on_step` gets every step's interpolant (which costs DOP853 three
    /// evaluations per step), not only where the method has it for free.
    pub dense: bool,
}

impl<const D: usize, const C: usize> Integration<'_, D, C> {
    /// Integrates (see [`Integration`]): `on_step` sees every accepted step, `stats` counts the
    /// work (added to what it holds).
    pub fn run(
        &self,
        mut f: impl FnMut(f64, &State<D, C>) -> State<D, C>,
        mut on_step: impl FnMut(&Accepted<'_, D, C>),
        stats: &mut Stats,
    ) -> Result<Stop<D, C>, IntegrationError<D, C>> {
        let driver = Driver::new(self);
        let mut at = driver.start(&mut f, self.t0, self.y0, stats)?;
        // the Jacobian, stages and buffers of a Rosenbrock method (nothing for the others)
        let mut rosenbrock = driver.implicit.then(rodas::Workspace::<D, C>::new);
        // `stats` may carry counts of earlier integrations: the budget is this one's
        let steps_before = stats.accepted + stats.rejected;
        loop {
            if at.t >= driver.t_end {
                return Ok(Stop::End {
                    t: at.t,
                    state: at.y,
                });
            }
            let steps = stats.accepted + stats.rejected - steps_before;
            if steps >= driver.tol.max_steps {
                return Err(IntegrationError::TooManySteps {
                    t: at.t,
                    steps,
                    state: at.y,
                });
            }
            let h_step = at.h.min(driver.t_end - at.t);
            let step = driver.attempt(&mut f, &mut at, h_step, rosenbrock.as_mut(), stats)?;
            if let Some(h) = driver.after_rejection(&step) {
                stats.rejected += 1;
                at.rejected_last = true;
                at.h = h;
                if h < driver.tol.h_min {
                    return Err(IntegrationError::StepSizeCollapse {
                        t: at.t,
                        h,
                        state: at.y,
                    });
                }
                continue;
            }
            stats.accepted += 1;
            let mut interp =
                driver.interpolant(&mut f, &mut at, &step, rosenbrock.as_ref(), stats)?;
            let GuardScan { first, end } =
                driver.first_crossing(&mut f, &mut at, &step, &mut interp, stats)?;
            let accepted = |dense| Accepted {
                t0: at.t,
                y0: &at.y,
                dy0: &at.k[0],
                t: at.t + step.h,
                y: &step.y1,
                dy: &at.k[driver.fsal],
                dense,
            };
            if let Some((i, lo, hi)) = first {
                let mut d = interp.expect("built where a crossing was found");
                let g = &driver.guards[i];
                let gv = |tt: f64| (g.f)(tt, &d.at(tt));
                let tc = locate(&gv, lo, hi, driver.tol.event_tol);
                let state = d.at(tc);
                // the trajectory ends at the event
                d.span = tc - d.t0;
                on_step(&accepted(Some(&d)));
                return Ok(Stop::Event {
                    index: i,
                    t: tc,
                    state,
                });
            }
            on_step(&accepted(interp.as_ref()));
            at.advance(&step, &end[..driver.guards.len()], driver.fsal);
            if let Some(ws) = rosenbrock.as_mut() {
                ws.advance();
            }
            at.h = driver.next_step_size(&step, &mut at);
        }
    }
}

/// The fixed part of one integration's loop: its settings and the method's constants.
struct Driver<'a, const D: usize, const C: usize> {
    method: Method,
    jacobian: &'a JacobianSource<'a, D, C>,
    guards: &'a [Guard<'a, D, C>],
    /// The tolerances the method runs with (DOP853's scaled by `dop853_scale`).
    tol: Tolerances,
    dense: bool,
    t_end: f64,
    /// The integration's length (the scale of the Rosenbrock methods' time difference).
    span: f64,
    /// The error exponent of the step-size control.
    exponent: f64,
    /// The stage that holds the derivative at a step's end.
    fsal: usize,
    /// A Rosenbrock method (a Jacobian, an LU factorization and a workspace).
    implicit: bool,
}

/// Where one integration is: the time, the state and the stages (`k[0] = f(t, y)`), each
/// guard's last non-zero value, and the step-size control's memory.
struct Position<const D: usize, const C: usize> {
    t: f64,
    y: State<D, C>,
    k: [State<D, C>; STAGES],
    /// Each guard's last strictly non-zero value (0 = not yet known).
    last: [f64; 8],
    /// The next step to attempt.
    h: f64,
    /// DP5(4)'s PI control: the last accepted error (at least 1e-4).
    fac_old: f64,
    /// Whether the attempt before this one was rejected.
    rejected_last: bool,
}

impl<const D: usize, const C: usize> Position<D, C> {
    /// Moves to the end of the accepted `step`, with the guards' values `end` there.
    fn advance(&mut self, step: &Attempt<D, C>, end: &[f64], fsal: usize) {
        for (i, v) in end.iter().enumerate() {
            if *v != 0.0 {
                self.last[i] = *v;
            }
        }
        self.t += step.h;
        self.y = step.y1;
        self.k[0] = self.k[fsal];
    }
}

/// An attempted step: its size, the state at its end and its scaled error norm (≤ 1
/// accepts; NaN where it failed).
struct Attempt<const D: usize, const C: usize> {
    h: f64,
    y1: State<D, C>,
    err: f64,
}

/// The guards over an accepted step: the earliest bracketed crossing `(guard, lo, hi)`, if
/// any, and every guard's value at the step's end.
struct GuardScan {
    first: Option<(usize, f64, f64)>,
    end: [f64; 8],
}

fn all_finite<const D: usize, const C: usize>(s: &State<D, C>) -> bool {
    s.iter().all(|v| v.is_finite())
}

impl<'a, const D: usize, const C: usize> Driver<'a, D, C> {
    fn new(run: &Integration<'a, D, C>) -> Self {
        let tol = match run.method {
            Method::Dp5 | Method::Rodas4 | Method::Rodas5p => *run.tol,
            Method::Dop853 => Tolerances {
                rtol: run.tol.rtol * run.tol.dop853_scale,
                atol: run.tol.atol * run.tol.dop853_scale,
                ..*run.tol
            },
        };
        let (exponent, fsal) = match run.method {
            Method::Dp5 => (dp5::EXPONENT, dp5::FSAL),
            Method::Dop853 => (dop853::EXPONENT, dop853::FSAL),
            // the end derivative after the start's (the stages live in the workspace)
            Method::Rodas4 => (rodas::RODAS4.exponent, 1),
            Method::Rodas5p => (rodas::RODAS5P.exponent, 1),
        };
        assert!(run.guards.len() <= 8, "at most 8 guards");
        Driver {
            method: run.method,
            jacobian: run.jacobian,
            guards: run.guards,
            tol,
            dense: run.dense,
            t_end: run.t_end,
            span: run.t_end - run.t0,
            exponent,
            fsal,
            implicit: matches!(run.method, Method::Rodas4 | Method::Rodas5p),
        }
    }

    /// The start: `f(t0, y0)`, the guards' values there and the first step (Hairer's
    /// heuristic, simplified).
    fn start(
        &self,
        f: &mut impl FnMut(f64, &State<D, C>) -> State<D, C>,
        t: f64,
        y: State<D, C>,
        stats: &mut Stats,
    ) -> Result<Position<D, C>, IntegrationError<D, C>> {
        let tol = &self.tol;
        let mut k = [State::<D, C>::zeros(); STAGES];
        k[0] = f(t, &y);
        stats.rhs_evals += 1;
        if !all_finite(&k[0]) {
            return Err(IntegrationError::NonFinite { t, state: y });
        }
        let mut last: [f64; 8] = [0.0; 8];
        for (i, g) in self.guards.iter().enumerate() {
            let v = (g.f)(t, &y);
            last[i] = if v != 0.0 { v } else { 0.0 };
        }
        let scale0 = |y: &State<D, C>, v: &State<D, C>| -> f64 {
            (y.iter()
                .zip(v.iter())
                .map(|(y, v)| (v / (tol.atol + tol.rtol * y.abs())).powi(2))
                .sum::<f64>()
                / (D * C) as f64)
                .sqrt()
        };
        let (d0, d1) = (scale0(&y, &y), scale0(&y, &k[0]));
        let h = if d0 > 1e-5 && d1 > 1e-5 {
            (0.01 * d0 / d1).min(tol.h_max)
        } else {
            1e-6_f64.min(tol.h_max)
        };
        Ok(Position {
            t,
            y,
            k,
            last,
            h: h.max(tol.h_min * 10.0),
            fac_old: 1e-4,
            rejected_last: false,
        })
    }

    /// One attempted step of size `h` from `at`, with the derivative at its end in
    /// `at.k[fsal]` where it is accepted (DP5(4) has it among its stages); a Rosenbrock
    /// method steps in `ws`.
    fn attempt(
        &self,
        f: &mut impl FnMut(f64, &State<D, C>) -> State<D, C>,
        at: &mut Position<D, C>,
        h: f64,
        ws: Option<&mut rodas::Workspace<D, C>>,
        stats: &mut Stats,
    ) -> Result<Attempt<D, C>, IntegrationError<D, C>> {
        let Position { t, y, k, .. } = at;
        let (t, tol) = (*t, &self.tol);
        let (y1, mut err) = match self.method {
            Method::Dp5 => {
                stats.rhs_evals += dp5::EVALS_PER_ATTEMPT;
                dp5::attempt(f, t, y, h, k, tol)
            }
            Method::Dop853 => {
                stats.rhs_evals += dop853::EVALS_PER_ATTEMPT;
                dop853::attempt(f, t, y, h, k, tol)
            }
            Method::Rodas4 | Method::Rodas5p => {
                let ws = ws.expect("made for the Rosenbrock methods");
                let point = (t, &*y, &k[0]);
                let context = rodas::Context {
                    source: self.jacobian,
                    tol,
                    span: self.span,
                };
                let out = if self.method == Method::Rodas4 {
                    rodas::attempt(&rodas::RODAS4, f, &context, point, h, ws, stats)
                } else {
                    rodas::attempt(&rodas::RODAS5P, f, &context, point, h, ws, stats)
                };
                out.map_err(|_| IntegrationError::NonFinite { t, state: *y })?
            }
        };
        if err <= 1.0 && (self.method == Method::Dop853 || self.implicit) && all_finite(&y1) {
            // the end derivative, which DP5(4) has among its stages
            k[self.fsal] = f(t + h, &y1);
            stats.rhs_evals += 1;
            if !all_finite(&k[self.fsal]) {
                err = f64::NAN;
            }
        }
        Ok(Attempt { h, y1, err })
    }

    /// The next step size after `step` is rejected, or `None` when it is accepted.
    fn after_rejection(&self, step: &Attempt<D, C>) -> Option<f64> {
        let (h, err) = (step.h, step.err);
        if !err.is_finite() || !all_finite(&step.y1) {
            // a failed attempt: shrink hard
            return Some(h * 0.1);
        }
        if err <= 1.0 {
            return None;
        }
        Some(match self.method {
            // as before DOP853 was added (reproduced results stay put)
            Method::Dp5 => h * (0.9 * err.powf(-0.2)).max(0.2),
            // Hairer's dop853: h / min(1 / fac1, err^(1/8) / safe)
            Method::Dop853 => h / (err.powf(self.exponent) / 0.9).min(3.0),
            // Hairer's rodas: at most 5 times smaller
            Method::Rodas4 | Method::Rodas5p => h / (err.powf(self.exponent) / 0.9).min(5.0),
        })
    }

    /// The accepted step's interpolant where the method has it (DOP853's costs three
    /// evaluations: only with `dense`).
    fn interpolant(
        &self,
        f: &mut impl FnMut(f64, &State<D, C>) -> State<D, C>,
        at: &mut Position<D, C>,
        step: &Attempt<D, C>,
        ws: Option<&rodas::Workspace<D, C>>,
        stats: &mut Stats,
    ) -> Result<Option<DenseStep<D, C>>, IntegrationError<D, C>> {
        let (t, h, y1) = (at.t, step.h, &step.y1);
        Ok(match self.method {
            Method::Dp5 => Some(dp5::dense(t, h, &at.y, y1, &at.k)),
            Method::Dop853 if self.dense => {
                stats.rhs_evals += dop853::EVALS_PER_DENSE;
                let d = dop853::dense(f, t, h, &at.y, y1, &mut at.k);
                if d.is_none() {
                    return Err(IntegrationError::NonFinite { t, state: at.y });
                }
                d
            }
            Method::Dop853 => None,
            Method::Rodas4 | Method::Rodas5p => {
                let ws = ws.expect("made for the Rosenbrock methods");
                let ends = (&at.y, y1);
                Some(if self.method == Method::Rodas4 {
                    rodas::dense(&rodas::RODAS4, t, h, ends, ws)
                } else {
                    rodas::dense(&rodas::RODAS5P, t, h, ends, ws)
                })
            }
        })
    }

    /// The earliest bracketed guard crossing `(guard, lo, hi)` of the accepted step, and
    /// every guard's value at its end. Every guard is sampled at interior points of the
    /// step (one interpolation per point, shared by the guards); without the method's
    /// interpolant (DOP853) on the cubic Hermite one, a crossing there confirmed on the
    /// method's, which is then built into `interp`.
    fn first_crossing(
        &self,
        f: &mut impl FnMut(f64, &State<D, C>) -> State<D, C>,
        at: &mut Position<D, C>,
        step: &Attempt<D, C>,
        interp: &mut Option<DenseStep<D, C>>,
        stats: &mut Stats,
    ) -> Result<GuardScan, IntegrationError<D, C>> {
        let mut end = [0.0f64; 8];
        if self.guards.is_empty() {
            return Ok(GuardScan { first: None, end });
        }
        let (t, h, y1) = (at.t, step.h, &step.y1);
        let sampling = (t, h, self.tol.guard_spacing);
        let fsal = self.fsal;
        let mut first = match &*interp {
            Some(d) => scan(
                self.guards,
                &at.last,
                &mut end,
                sampling,
                (y1, &at.k[fsal]),
                &|ts| d.at(ts),
            ),
            None => {
                let ends = ((&at.y, &at.k[0]), (y1, &at.k[fsal]));
                let cheap = |ts| hermite((ts - t) / h, h, ends.0, ends.1);
                scan(
                    self.guards,
                    &at.last,
                    &mut end,
                    sampling,
                    (y1, &at.k[fsal]),
                    &cheap,
                )
            }
        };
        if first.is_some() && interp.is_none() {
            // confirm on the method's own interpolant
            stats.rhs_evals += dop853::EVALS_PER_DENSE;
            let d = dop853::dense(f, t, h, &at.y, y1, &mut at.k)
                .ok_or(IntegrationError::NonFinite { t, state: at.y })?;
            first = scan(
                self.guards,
                &at.last,
                &mut end,
                sampling,
                (y1, &at.k[fsal]),
                &|ts| d.at(ts),
            );
            *interp = Some(d);
        }
        Ok(GuardScan { first, end })
    }

    /// The step after the accepted `step` (at most `h_max`), with the control's memory in `at`.
    fn next_step_size(&self, step: &Attempt<D, C>, at: &mut Position<D, C>) -> f64 {
        let (h_step, err) = (step.h, step.err);
        let h = match self.method {
            // PI control, as in Hairer's dopri5
            Method::Dp5 => {
                let fac11 = err.powf(0.2 - 0.04 * 0.75);
                let fac = (fac11 / at.fac_old.powf(0.04)) / 0.9;
                let fac = fac.clamp(1.0 / 10.0, 1.0 / 0.2);
                at.fac_old = err.max(1e-4);
                h_step / fac
            }
            // as in Hairer's dop853 and rodas (without rodas's predictive term): the next
            // step at most 6 times longer and 3 (dop853) or 5 (rodas) times shorter, no growth
            // right after a rejection
            Method::Dop853 | Method::Rodas4 | Method::Rodas5p => {
                let shrink = if self.method == Method::Dop853 {
                    3.0
                } else {
                    5.0
                };
                let fac = (err.powf(self.exponent) / 0.9).clamp(1.0 / 6.0, shrink);
                let h_new = h_step / fac;
                if at.rejected_last {
                    h_new.min(h_step)
                } else {
                    h_new
                }
            }
        }
        .min(self.tol.h_max);
        at.rejected_last = false;
        h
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
    use nalgebra::{Vector1, Vector2};

    const METHODS: [Method; 4] = [Method::Dp5, Method::Dop853, Method::Rodas4, Method::Rodas5p];

    fn oscillator(_: f64, y: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(y[1], -y[0])
    }

    /// Fixed steps of `h` (the tolerances too loose to bind, `h_max` forcing the step).
    fn fixed(h: f64) -> Tolerances {
        Tolerances {
            rtol: 1e3,
            atol: 1e3,
            dop853_scale: 1.0,
            h_max: h,
            guard_spacing: 2e-3,
            h_min: 1e-14,
            event_tol: 1e-12,
            max_steps: 100_000,
        }
    }

    /// An integration with no recording and forward-difference Jacobians.
    fn run<const D: usize>(
        method: Method,
        f: impl FnMut(f64, &State<D, 1>) -> State<D, 1>,
        y0: State<D, 1>,
        t_end: f64,
        guards: &[Guard<'_, D, 1>],
        tol: &Tolerances,
        stats: &mut Stats,
    ) -> Result<Stop<D, 1>, IntegrationError<D, 1>> {
        Integration {
            method,
            jacobian: &JacobianSource::ForwardDifferences,
            t0: 0.0,
            y0,
            t_end,
            guards,
            tol,
            dense: false,
        }
        .run(f, |_| {}, stats)
    }

    #[test]
    fn harmonic_oscillator_is_accurate() {
        let tol = Tolerances {
            rtol: 1e-11,
            atol: 1e-11,
            ..Default::default()
        };
        for m in METHODS {
            let mut st = Stats::default();
            let out = run(
                m,
                oscillator,
                Vector2::new(1.0, 0.0),
                10.0,
                &[],
                &tol,
                &mut st,
            )
            .unwrap();
            let Stop::End { t, state } = out else {
                panic!()
            };
            assert_eq!(t, 10.0);
            assert!(
                (state[0] - 10f64.cos()).abs() < 1e-9 && (state[1] + 10f64.sin()).abs() < 1e-9,
                "{m:?}: {state}"
            );
            let attempts = st.accepted + st.rejected;
            let per_attempt = match m {
                Method::Dp5 => 6 * attempts,
                Method::Dop853 => 11 * attempts + st.accepted,
                // the stages after the first, the end derivative, and per Jacobian one
                // evaluation per state component and one in t
                Method::Rodas4 => 5 * attempts + st.accepted + 3 * st.jacobians,
                Method::Rodas5p => 7 * attempts + st.accepted + 3 * st.jacobians,
            };
            if matches!(m, Method::Rodas4 | Method::Rodas5p) {
                // a Jacobian per accepted step, reused after a rejection; a factorization
                // per attempt
                assert_eq!(st.jacobians, st.accepted, "{m:?}: {st:?}");
                assert_eq!(st.factorizations, attempts, "{m:?}: {st:?}");
            } else {
                assert_eq!((st.jacobians, st.factorizations), (0, 0));
            }
            assert!(
                st.accepted > 10 && st.rhs_evals == 1 + per_attempt,
                "{m:?}: {st:?}"
            );
        }
    }

    #[test]
    fn dop853_needs_fewer_evaluations_at_tight_tolerances() {
        let tol = Tolerances {
            rtol: 1e-12,
            atol: 1e-12,
            h_max: 10.0,
            ..Default::default()
        };
        let evals = [Method::Dp5, Method::Dop853].map(|m| {
            let mut st = Stats::default();
            run(
                m,
                oscillator,
                Vector2::new(1.0, 0.0),
                20.0,
                &[],
                &tol,
                &mut st,
            )
            .unwrap();
            st.rhs_evals
        });
        assert!(
            2 * evals[1] < evals[0],
            "evaluations DP5, DOP853: {evals:?}"
        );
    }

    /// Largest local interpolation error at three interior points of each step, with fixed
    /// steps of `h` on the oscillator (against the exact solution through the step's start).
    fn interpolation_error(m: Method, h: f64) -> f64 {
        let mut worst: f64 = 0.0;
        let mut st = Stats::default();
        Integration {
            method: m,
            jacobian: &JacobianSource::ForwardDifferences,
            t0: 0.0,
            y0: Vector2::new(1.0, 0.0),
            t_end: 2.0,
            guards: &[],
            tol: &fixed(h),
            dense: true,
        }
        .run(
            oscillator,
            |a| {
                let d = a.dense.expect("asked for");
                for th in [0.25, 0.5, 0.75] {
                    let tt = d.t0 + th * d.h;
                    let y0 = d.at(d.t0);
                    let (c, s) = ((tt - d.t0).cos(), (tt - d.t0).sin());
                    let exact = Vector2::new(y0[0] * c + y0[1] * s, -y0[0] * s + y0[1] * c);
                    worst = worst.max((d.at(tt) - exact).norm());
                }
                // the interpolant passes through the step's ends
                assert!((d.at(d.t1()) - a.y).norm() < 1e-14);
            },
            &mut st,
        )
        .unwrap();
        worst
    }

    #[test]
    fn dense_output_has_the_order_of_each_method() {
        // local error of a p-th order interpolant falls like h^(p+1)
        for (m, h0, order) in [
            (Method::Dp5, 0.2, 5.0),
            (Method::Dop853, 0.8, 8.0),
            (Method::Rodas4, 0.2, 4.0),
            (Method::Rodas5p, 0.2, 5.0),
        ] {
            let errs: Vec<f64> = [h0, h0 / 2.0, h0 / 4.0]
                .iter()
                .map(|&h| interpolation_error(m, h))
                .collect();
            for w in errs.windows(2) {
                let o = (w[0] / w[1]).log2();
                assert!(
                    o > order - 0.5,
                    "{m:?}: local interpolation order {o} from {errs:?}"
                );
            }
        }
    }

    #[test]
    fn global_error_converges_at_each_methods_order() {
        // error at t = 4 when halving h: ratio 2^p (DOP853 from longer steps, to stay
        // clear of rounding errors; Rodas5P's stability function matches e^z to order 6, so
        // this linear problem cannot show its order 5: tests/suite/rosenbrock.rs does, on a
        // nonlinear one)
        for (m, h0, order) in [
            (Method::Dp5, 0.1, 5.0),
            (Method::Dop853, 0.8, 8.0),
            (Method::Rodas4, 0.1, 4.0),
        ] {
            let errs: Vec<f64> = [h0, h0 / 2.0, h0 / 4.0]
                .iter()
                .map(|&h| {
                    let mut st = Stats::default();
                    let out = run(
                        m,
                        oscillator,
                        Vector2::new(1.0, 0.0),
                        4.0,
                        &[],
                        &fixed(h),
                        &mut st,
                    );
                    let Ok(Stop::End { state, .. }) = out else {
                        panic!("{out:?}")
                    };
                    (state - Vector2::new(4f64.cos(), -(4f64.sin()))).norm()
                })
                .collect();
            for w in errs.windows(2) {
                let o = (w[0] / w[1]).log2();
                assert!(
                    o > order - 0.3 && o < order + 0.6,
                    "{m:?}: order {o} from {errs:?}"
                );
            }
        }
    }

    #[test]
    fn dop853_converges_at_eighth_order_on_a_nonlinear_problem() {
        // the logistic equation y' = y (1 − y), y(0) = 0.1: y = 1 / (1 + 9 e^(−t))
        let f = |_: f64, y: &Vector1<f64>| Vector1::new(y[0] * (1.0 - y[0]));
        let exact = 1.0 / (1.0 + 9.0 * (-6f64).exp());
        let errs: Vec<f64> = [1.0, 0.5, 0.25]
            .iter()
            .map(|&h| {
                let mut st = Stats::default();
                let Ok(Stop::End { state, .. }) = run(
                    Method::Dop853,
                    f,
                    Vector1::new(0.1),
                    6.0,
                    &[],
                    &fixed(h),
                    &mut st,
                ) else {
                    panic!()
                };
                (state[0] - exact).abs()
            })
            .collect();
        for w in errs.windows(2) {
            let o = (w[0] / w[1]).log2();
            assert!(o > 7.3, "order {o} from {errs:?}");
        }
    }

    #[test]
    fn events_are_located_to_event_tol_with_either_method() {
        // y = cos t falls through zero at π/2, rises at 3π/2
        let pos = |_: f64, y: &Vector2<f64>| y[0];
        for m in METHODS {
            for (direction, expected) in [
                (Crossing::Falling, std::f64::consts::FRAC_PI_2),
                (Crossing::Rising, 1.5 * std::f64::consts::PI),
            ] {
                let guards = [Guard::new(&pos, direction)];
                for dense in [false, true] {
                    let mut st = Stats::default();
                    let out = Integration {
                        method: m,
                        jacobian: &JacobianSource::ForwardDifferences,
                        t0: 0.0,
                        y0: Vector2::new(1.0, 0.0),
                        t_end: 10.0,
                        guards: &guards,
                        tol: &Tolerances::default(),
                        dense,
                    }
                    .run(oscillator, |_| {}, &mut st)
                    .unwrap();
                    let Stop::Event { index, t, state } = out else {
                        panic!("{m:?}: {out:?}")
                    };
                    assert_eq!(index, 0);
                    // the time to the integration's own accuracy, the guard's zero on the
                    // interpolant to event_tol (|dy/dt| = 1 there)
                    assert!((t - expected).abs() < 1e-9, "{m:?} {direction:?}: t = {t}");
                    assert!(state[0].abs() < 2e-12, "{m:?}: {state}");
                }
            }
        }
    }

    #[test]
    fn bouncing_ball_impact_time_is_located() {
        // y'' = -g from height 1 at rest: lands at sqrt(2/g)
        let g = 9.81;
        let f = |_: f64, y: &Vector2<f64>| Vector2::new(y[1], -g);
        let height = |_: f64, y: &Vector2<f64>| y[0];
        let guards = [Guard::new(&height, Crossing::Falling)];
        for m in METHODS {
            let mut st = Stats::default();
            let out = run(
                m,
                f,
                Vector2::new(1.0, 0.0),
                5.0,
                &guards,
                &Tolerances::default(),
                &mut st,
            )
            .unwrap();
            let Stop::Event { index, t, state } = out else {
                panic!("{out:?}")
            };
            assert_eq!(index, 0);
            assert!((t - (2.0 / g).sqrt()).abs() < 1e-12, "{m:?}: t = {t}");
            assert!(state[0].abs() < 1e-10);
        }
    }

    #[test]
    fn a_crossing_pair_inside_one_step_is_not_missed() {
        // y = t (uniform motion); the guard dips below zero only for t in (0.50, 0.52):
        // a naive end-of-step sign check with steps of 0.1 s sees no sign change.
        let f = |_: f64, _: &Vector1<f64>| Vector1::new(1.0);
        let dip = |_: f64, y: &Vector1<f64>| (y[0] - 0.51).powi(2) - 1e-4;
        let guards = [Guard::new(&dip, Crossing::Falling)];
        let tol = Tolerances {
            h_max: 0.1,
            ..Default::default()
        };
        for m in METHODS {
            let mut st = Stats::default();
            let out = run(m, f, Vector1::new(0.0), 2.0, &guards, &tol, &mut st).unwrap();
            let Stop::Event { t, .. } = out else {
                panic!("{m:?} missed the dip: {out:?}")
            };
            assert!((t - 0.50).abs() < 1e-10, "{m:?}: t = {t}");
            // a guard that starts at zero does not fire at once, and direction is respected
            let rising = |_: f64, y: &Vector1<f64>| y[0] - 0.0;
            let guards = [Guard::new(&rising, Crossing::Falling)];
            let out = run(m, f, Vector1::new(0.0), 1.0, &guards, &tol, &mut st).unwrap();
            assert!(matches!(out, Stop::End { .. }), "{out:?}");
        }
    }

    #[test]
    fn step_size_collapse_is_reported() {
        // finite-time blow-up y' = y², y(0) = 1 at t = 1
        let f = |_: f64, y: &Vector1<f64>| Vector1::new(y[0] * y[0]);
        let tol = Tolerances {
            h_min: 1e-9,
            ..Default::default()
        };
        for m in METHODS {
            let mut st = Stats::default();
            match run(m, f, Vector1::new(1.0), 2.0, &[], &tol, &mut st) {
                Err(IntegrationError::StepSizeCollapse { t, .. })
                | Err(IntegrationError::NonFinite { t, .. }) => {
                    assert!((t - 1.0).abs() < 1e-2, "{m:?}: t = {t}")
                }
                other => panic!("{m:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn a_non_finite_right_hand_side_is_a_typed_failure() {
        // the dynamics blow up for y > 1.5 (NaN, as a singular mass matrix gives)
        let f = |_: f64, y: &Vector1<f64>| Vector1::new(if y[0] > 1.5 { f64::NAN } else { 1.0 });
        for m in METHODS {
            let mut st = Stats::default();
            let out = run(
                m,
                f,
                Vector1::new(0.0),
                3.0,
                &[],
                &Tolerances::default(),
                &mut st,
            );
            match out {
                Err(IntegrationError::StepSizeCollapse { t, state, .. }) => {
                    assert!(state[0].is_finite() && t < 1.5 + 1e-6, "{m:?}: {t} {state}")
                }
                other => panic!("{m:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn an_integration_past_its_step_budget_is_a_typed_failure() {
        let tol = Tolerances {
            max_steps: 25,
            ..Default::default()
        };
        for m in METHODS {
            let mut st = Stats {
                accepted: 1000, // counts of earlier integrations do not use up this one's budget
                ..Default::default()
            };
            let out = run(
                m,
                oscillator,
                Vector2::new(1.0, 0.0),
                1e4,
                &[],
                &tol,
                &mut st,
            );
            match out {
                Err(IntegrationError::TooManySteps { steps, t, .. }) => {
                    assert_eq!(steps, 25, "{m:?}");
                    assert!(t > 0.0 && t < 1e4, "{m:?}: {t}");
                }
                other => panic!("{m:?}: {other:?}"),
            }
        }
    }
}
