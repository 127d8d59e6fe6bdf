//! Sensitivities of one running step by the variational equations: the derivative of the
//! state after a step (and of its durations and foot displacement) with respect to the
//! state at its start and to inputs held over its phases, from the generated Jacobians.
//!
//! One nominal step is run with its trajectory recorded. Along each phase, the directions
//! `δ = [δq; δq̇]` obey the linear equation `δ' = A(t) δ + F(t)`, with
//! `A = ∂f/∂x` at the recorded state (the generated derivatives through
//! [`Hybrid::stance_jacobian`] in stance and [`crate::model::linearize`] in flight) and `F` the
//! input directions' forcing `[0; M⁻¹ B ∂u/∂p]`. It is integrated on the nominal step's own
//! accepted steps (split where a held input jumps) by the four-stage Gauss–Legendre
//! collocation method: order 8, like the DOP853 steps it runs on, and A-stable, so that it
//! also follows a stiff closed loop on a Rosenbrock method's steps.
//!
//! At an event with guard `g` the time of the event moves with the state: the
//! direction just before it is `δ⁻ = Φ δ₀ + f⁻ δt` with `δt = −∇g·Φ δ₀ / ∇g·f⁻` (the
//! saltation of the flow), then the event's map (its derivative by central differences: the
//! maps are algebraic and not generated with derivatives) carries it into the next phase.
//! A grazing event (`∇g·f⁻ ≈ 0`) is not differentiable: a typed
//! [`Failure::NotDifferentiable`].
//!
//! Checked against central differences of whole steps in `tests/suite/variational.rs`.

use crate::model::phase::{Event, Phase};
use crate::model::robot::Robot;
use crate::numerics::integrate::State;
use crate::sim::hybrid::{join, split, Failure, Hybrid, Recorder, Sample, StanceControl, Step};
use nalgebra::{DMatrix, SMatrix, SVector, Vector2};
use std::sync::OnceLock;

/// Stages of the Gauss–Legendre method.
pub const GAUSS_STAGES: usize = 4;

/// A Butcher tableau `(c, A, b)` of an `s`-stage collocation method.
#[derive(Clone, Debug, PartialEq)]
pub struct Tableau {
    /// Nodes in `[0, 1]`.
    pub c: Vec<f64>,
    /// `a[i][j] = ∫₀^{cᵢ} ℓⱼ`, row-major.
    pub a: Vec<Vec<f64>>,
    /// `b[j] = ∫₀¹ ℓⱼ`.
    pub b: Vec<f64>,
}

/// The collocation tableau at `nodes`: the integrals of the Lagrange basis polynomials
/// through them.
pub fn collocation(nodes: &[f64]) -> Tableau {
    let s = nodes.len();
    // ℓⱼ's coefficients (ascending powers): the product of (τ − cₘ)/(cⱼ − cₘ) over m ≠ j
    let basis: Vec<Vec<f64>> = (0..s)
        .map(|j| {
            let mut p = vec![1.0];
            for (m, &cm) in nodes.iter().enumerate() {
                if m == j {
                    continue;
                }
                let scale = 1.0 / (nodes[j] - cm);
                let mut next = vec![0.0; p.len() + 1];
                for (k, &pk) in p.iter().enumerate() {
                    next[k + 1] += pk * scale;
                    next[k] -= pk * cm * scale;
                }
                p = next;
            }
            p
        })
        .collect();
    let integral = |p: &[f64], x: f64| {
        p.iter()
            .enumerate()
            .map(|(k, pk)| pk * x.powi(k as i32 + 1) / (k + 1) as f64)
            .sum::<f64>()
    };
    Tableau {
        c: nodes.to_vec(),
        a: nodes
            .iter()
            .map(|&ci| basis.iter().map(|p| integral(p, ci)).collect())
            .collect(),
        b: basis.iter().map(|p| integral(p, 1.0)).collect(),
    }
}

/// The four-stage Gauss–Legendre tableau (order 8): nodes at the zeros of the shifted
/// Legendre polynomial of degree 4.
pub fn gauss_legendre() -> &'static Tableau {
    static TABLEAU: OnceLock<Tableau> = OnceLock::new();
    TABLEAU.get_or_init(|| {
        let inner = (3.0 / 7.0 - 2.0 / 7.0 * (6.0f64 / 5.0).sqrt()).sqrt();
        let outer = (3.0 / 7.0 + 2.0 / 7.0 * (6.0f64 / 5.0).sqrt()).sqrt();
        let nodes = [
            0.5 * (1.0 - outer),
            0.5 * (1.0 - inner),
            0.5 * (1.0 + inner),
            0.5 * (1.0 + outer),
        ];
        collocation(&nodes)
    })
}

/// The linear field of the directions at one time. The state's right-hand side is
/// `[q̇; q̈]`, so its Jacobian is `[[0, I], [P, Q]]` with `P = ∂q̈/∂q`, `Q = ∂q̈/∂q̇`: the
/// field writes `P` and `Q`, and each direction's forcing `F = [0; a]` (its acceleration part
/// `a`) into the slice. `false` where it cannot be formed.
pub type LinearField<'a, const N: usize> = dyn FnMut(
        f64,
        &State<N, 2>,
        (&mut SMatrix<f64, N, N>, &mut SMatrix<f64, N, N>),
        &mut [SVector<f64, N>],
    ) -> bool
    + 'a;

/// Storage of one Gauss–Legendre step, allocated once per phase.
struct Work<const N: usize> {
    p: [SMatrix<f64, N, N>; GAUSS_STAGES],
    q: [SMatrix<f64, N, N>; GAUSS_STAGES],
    forcing: Vec<Vec<SVector<f64, N>>>,
    lhs: Vec<f64>,
    rhs: Vec<f64>,
    piv: Vec<usize>,
}

impl<const N: usize> Work<N> {
    fn new(directions: usize) -> Work<N> {
        let n = N * GAUSS_STAGES;
        Work {
            p: [SMatrix::zeros(); GAUSS_STAGES],
            q: [SMatrix::zeros(); GAUSS_STAGES],
            forcing: vec![vec![SVector::zeros(); directions]; GAUSS_STAGES],
            lhs: vec![0.0; n * n],
            rhs: vec![0.0; n],
            piv: vec![0; n],
        }
    }
}

/// `A²` and `bᵀA` of the Gauss–Legendre tableau: the position stages in terms of the
/// velocity stages.
fn squared() -> &'static ([[f64; GAUSS_STAGES]; GAUSS_STAGES], [f64; GAUSS_STAGES]) {
    static SQUARED: OnceLock<([[f64; GAUSS_STAGES]; GAUSS_STAGES], [f64; GAUSS_STAGES])> =
        OnceLock::new();
    SQUARED.get_or_init(|| {
        let t = gauss_legendre();
        let s = GAUSS_STAGES;
        let mut a2 = [[0.0; GAUSS_STAGES]; GAUSS_STAGES];
        let mut ba = [0.0; GAUSS_STAGES];
        for i in 0..s {
            for j in 0..s {
                a2[i][j] = (0..s).map(|k| t.a[i][k] * t.a[k][j]).sum();
                ba[j] += t.b[i] * t.a[i][j];
            }
        }
        (a2, ba)
    })
}

/// Carries `directions` over `[t0, t0 + h]` by one Gauss–Legendre step of
/// `δ' = A(t) δ + F(t)`, with the nominal state at time t from `at`. `false` where the field
/// or the collocation system could not be formed.
///
/// With `δ = [a; v]` and the stages' velocity slopes `Vᵢ`, the position slopes are
/// `v₀ + h Σⱼ aᵢⱼ Vⱼ`, so only the `V` are unknown (s·N of them, not s·2N):
/// `Vᵢ − h² Pᵢ Σⱼ (A²)ᵢⱼ Vⱼ − h Qᵢ Σⱼ aᵢⱼ Vⱼ = Pᵢ (a₀ + h cᵢ v₀) + Qᵢ v₀ + Fᵢ`, and then
/// `a₁ = a₀ + h v₀ + h² Σⱼ (bᵀA)ⱼ Vⱼ`, `v₁ = v₀ + h Σᵢ bᵢ Vᵢ`.
fn gauss_step<const N: usize>(
    (t0, h): (f64, f64),
    at: &dyn Fn(f64) -> State<N, 2>,
    field: &mut LinearField<'_, N>,
    directions: &mut [State<N, 2>],
    w: &mut Work<N>,
) -> bool {
    let tab = gauss_legendre();
    let (a2, ba) = squared();
    let s = GAUSS_STAGES;
    let n = N * s;
    for i in 0..s {
        let ti = t0 + tab.c[i] * h;
        let yi = at(ti);
        w.forcing[i].iter_mut().for_each(|f| *f = SVector::zeros());
        if !field(ti, &yi, (&mut w.p[i], &mut w.q[i]), &mut w.forcing[i]) {
            return false;
        }
    }
    // column-major: entry (row, col) at col·n + row; block (i, j) at rows i·N, columns j·N
    for i in 0..s {
        for j in 0..s {
            let (sp, sq) = (-h * h * a2[i][j], -h * tab.a[i][j]);
            for col in 0..N {
                for row in 0..N {
                    let mut v = sp * w.p[i][(row, col)] + sq * w.q[i][(row, col)];
                    if i == j && row == col {
                        v += 1.0;
                    }
                    w.lhs[(j * N + col) * n + i * N + row] = v;
                }
            }
        }
    }
    if !crate::numerics::linalg::lu_in_place(&mut w.lhs, n, &mut w.piv) {
        return false;
    }
    for (k, delta) in directions.iter_mut().enumerate() {
        let a0: SVector<f64, N> = delta.column(0).into_owned();
        let v0: SVector<f64, N> = delta.column(1).into_owned();
        for i in 0..s {
            let r = w.p[i] * (a0 + v0 * (h * tab.c[i])) + w.q[i] * v0 + w.forcing[i][k];
            w.rhs[i * N..(i + 1) * N].copy_from_slice(r.as_slice());
        }
        if !crate::numerics::linalg::lu_solve_in_place(&w.lhs, n, &w.piv, &mut w.rhs) {
            return false;
        }
        let (mut a1, mut v1) = (a0 + v0 * h, v0);
        for i in 0..s {
            let vi = SVector::<f64, N>::from_column_slice(&w.rhs[i * N..(i + 1) * N]);
            a1 += vi * (h * h * ba[i]);
            v1 += vi * (h * tab.b[i]);
        }
        delta.set_column(0, &a1);
        delta.set_column(1, &v1);
    }
    directions.iter().all(|x| x.iter().all(|v| v.is_finite()))
}

/// Carries `directions` along one phase: over each piece `(t0, t1)` of the nominal
/// trajectory (its accepted steps; the state in piece `i` at time t is `at(i, t)`), split at
/// `breakpoints` (times where the field jumps), one Gauss–Legendre step per part. Returns
/// the time where the field could not be formed, if any.
pub fn propagate<const N: usize>(
    pieces: &[(f64, f64)],
    at: &dyn Fn(usize, f64) -> State<N, 2>,
    breakpoints: &[f64],
    field: &mut LinearField<'_, N>,
    directions: &mut [State<N, 2>],
) -> Result<(), f64> {
    propagate_marked(
        pieces,
        at,
        breakpoints,
        &[],
        field,
        directions,
        &mut |_, _, _| {},
    )
}

/// [`propagate`], also splitting at the times `marks` (ascending) and handing
/// `on_mark(j, state, directions)` the nominal state and the directions at mark `j` (marks
/// before the first piece get the starting directions, marks after the last the final ones).
pub fn propagate_marked<const N: usize>(
    pieces: &[(f64, f64)],
    at: &dyn Fn(usize, f64) -> State<N, 2>,
    breakpoints: &[f64],
    marks: &[f64],
    field: &mut LinearField<'_, N>,
    directions: &mut [State<N, 2>],
    on_mark: &mut dyn FnMut(usize, &State<N, 2>, &[State<N, 2>]),
) -> Result<(), f64> {
    let mut w = Work::<N>::new(directions.len());
    let mut next_mark = 0;
    for (i, &(t0, t1)) in pieces.iter().enumerate() {
        let at_i = |t: f64| at(i, t);
        let mut start = t0;
        let mut ends: Vec<f64> = breakpoints
            .iter()
            .chain(marks)
            .copied()
            .filter(|&b| b > t0 && b < t1)
            .chain([t1])
            .collect();
        ends.sort_by(f64::total_cmp);
        for end in ends {
            while next_mark < marks.len() && marks[next_mark] <= start {
                on_mark(next_mark, &at_i(start), directions);
                next_mark += 1;
            }
            if end > start && !gauss_step((start, end - start), &at_i, field, directions, &mut w) {
                return Err(start);
            }
            start = end;
        }
    }
    if let Some(&(_, t_end)) = pieces.last() {
        let last = pieces.len() - 1;
        while next_mark < marks.len() {
            on_mark(next_mark, &at(last, t_end), directions);
            next_mark += 1;
        }
    }
    Ok(())
}

/// How the directions of a step are set up: where each starts and which inputs it moves.
pub struct Directions<'a, const NS: usize, const US: usize, const UF: usize> {
    /// Each direction's perturbation of the stance state at the step's start (zero for an
    /// input direction).
    pub start: Vec<State<NS, 2>>,
    /// `∂u/∂p` of the stance input at stance time t, for direction k (zero for a state
    /// direction).
    pub stance_input: &'a dyn Fn(usize, f64) -> SVector<f64, US>,
    /// `∂u/∂p` of the (constant) flight input, for direction k.
    pub flight_input: &'a dyn Fn(usize) -> SVector<f64, UF>,
    /// Stance times where the stance input may jump (interval boundaries of a held input).
    pub breakpoints: Vec<f64>,
    /// Fractions `s ∈ [0, 1]` of the stance duration (ascending) at which
    /// [`StepSensitivity::marks`] gives the state and its derivatives.
    pub stance_marks: Vec<f64>,
    /// A stance coordinate whose smallest value over the stance gets one more mark, at the
    /// instant of that minimum (appended after [`Directions::stance_marks`]; its derivative
    /// is the envelope's, as the coordinate's rate is zero there).
    pub mark_minimum_of: Option<usize>,
    /// Fractions `s ∈ [0, 1]` of the flight duration (ascending) at which
    /// [`StepSensitivity::flight_marks`] gives the flight state and its derivatives.
    pub flight_marks: Vec<f64>,
}

/// The state at one mark `t = s T` of a phase (a fixed fraction `s` of the phase's duration
/// `T`, in the phase's own time) and its derivatives along each direction, counting the move
/// of `t` with `T`: `δy(sT) = Φ(t) δ₀ + ẏ(t) s δT`.
#[derive(Clone, Debug)]
pub struct StanceMark<const N: usize> {
    /// The fraction `s`.
    pub fraction: f64,
    /// The time `s T`, s.
    pub t: f64,
    /// The state `[q q̇]` there.
    pub state: State<N, 2>,
    /// Its rate `[q̇ q̈]`.
    pub rate: State<N, 2>,
    /// `∂y(sT)/∂p`, per direction.
    pub directions: Vec<State<N, 2>>,
}

/// A step and the derivatives of its outcome along each direction.
#[derive(Clone, Debug)]
pub struct StepSensitivity<const NS: usize, const NF: usize> {
    /// The nominal step.
    pub step: Step<NS, NF>,
    /// `∂(q, q̇)⁺/∂p` of the next step's start (after touchdown), per direction.
    pub next: Vec<State<NS, 2>>,
    /// `∂(stance duration)/∂p`, per direction.
    pub stance_duration: Vec<f64>,
    /// `∂(flight duration)/∂p`, per direction.
    pub flight_duration: Vec<f64>,
    /// `∂(step vector)/∂p`, per direction.
    pub step_vector: Vec<Vector2<f64>>,
    /// The stance at each of [`Directions::stance_marks`].
    pub marks: Vec<StanceMark<NS>>,
    /// The flight at each of [`Directions::flight_marks`] (times from the takeoff).
    pub flight_marks: Vec<StanceMark<NF>>,
    /// `∂(q, q̇)⁻/∂p` of the flight's end at touchdown (before the touchdown's map), per
    /// direction.
    pub touchdown: Vec<State<NF, 2>>,
}

/// The accepted steps of both phases, with their interpolants.
#[derive(Default)]
pub(crate) struct Collect<const NS: usize, const NF: usize> {
    pub(crate) stance: Vec<crate::numerics::integrate::DenseStep<NS, 2>>,
    pub(crate) flight: Vec<crate::numerics::integrate::DenseStep<NF, 2>>,
}

impl<const NS: usize, const NF: usize> Recorder<NS, NF> for Collect<NS, NF> {
    fn stance(&mut self, s: &Sample<'_, NS>) {
        self.stance.push(s.dense.clone());
    }
    fn flight(&mut self, s: &Sample<'_, NF>) {
        self.flight.push(s.dense.clone());
    }
}

/// The stance time where coordinate `i` is smallest on the recorded steps: the smallest of
/// 16 samples per step, refined by golden-section search on its interpolant.
fn minimum_time<const N: usize>(
    steps: &[crate::numerics::integrate::DenseStep<N, 2>],
    i: usize,
) -> f64 {
    let mut best = (f64::INFINITY, 0.0, 0usize);
    for (k, d) in steps.iter().enumerate() {
        for j in 0..=16 {
            let t = d.t0 + (d.t1() - d.t0) * j as f64 / 16.0;
            let v = d.at(t)[(i, 0)];
            if v < best.0 {
                best = (v, t, k);
            }
        }
    }
    let Some(d) = steps.get(best.2) else {
        return 0.0;
    };
    let h = (d.t1() - d.t0) / 16.0;
    let (mut a, mut b) = ((best.1 - h).max(d.t0), (best.1 + h).min(d.t1()));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..60 {
        let (c, e) = (b - g * (b - a), a + g * (b - a));
        if d.at(c)[(i, 0)] < d.at(e)[(i, 0)] {
            b = e;
        } else {
            a = c;
        }
    }
    0.5 * (a + b)
}

/// Relative step of the central differences of the event maps: about ε^(1/3), where their
/// truncation and rounding errors balance.
pub const EVENT_MAP_STEP: f64 = 6e-6;

/// The derivative (by central differences) of an event's map at `y` (2NA state) into
/// `[q⁺; q̇⁺; frame shift]` (2NB + 2 rows).
fn event_map_jacobian<E: Event<NA, NB>, const NA: usize, const NB: usize>(
    model: &E::Model,
    y: &State<NA, 2>,
) -> Option<DMatrix<f64>> {
    let out = |y: &State<NA, 2>| -> Option<Vec<f64>> {
        let (q, qd) = split::<NA>(y);
        let o = E::apply(model, &q, &qd).ok()?;
        Some(
            o.q.iter()
                .chain(o.qd.iter())
                .copied()
                .chain([o.frame_shift.x, o.frame_shift.y])
                .collect(),
        )
    };
    let jac = crate::numerics::jacobian::central_differences(
        y.as_slice(),
        2 * NB + 2,
        |_, yk| EVENT_MAP_STEP * yk.abs().max(1.0),
        |v| out(&State::<NA, 2>::from_column_slice(v)).ok_or(()),
    )
    .ok()?;
    jac.iter().all(|v| v.is_finite()).then_some(jac)
}

/// `∇g·f⁻` below this (relative to |∇g| |f⁻|) counts as a grazing event.
pub const GRAZING: f64 = 1e-9;

/// Moves the directions at a phase's end at fixed time to the event: `δ += f⁻ δt` with
/// `δt = −∇g·δ / ∇g·f⁻`. Returns each direction's δt, or `None` for a grazing event.
fn saltation<const N: usize>(
    grad: &State<N, 2>,
    rate: &State<N, 2>,
    directions: &mut [State<N, 2>],
) -> Option<Vec<f64>> {
    let along = grad.dot(rate);
    if !(along.abs() > GRAZING * grad.norm() * rate.norm()) {
        return None;
    }
    Some(
        directions
            .iter_mut()
            .map(|d| {
                let dt = -grad.dot(d) / along;
                *d += rate * dt;
                dt
            })
            .collect(),
    )
}

/// The event map's derivative applied to each direction: the new phase's directions and
/// the frame shift's.
fn through_event<const NA: usize, const NB: usize>(
    jac: &DMatrix<f64>,
    directions: &[State<NA, 2>],
) -> (Vec<State<NB, 2>>, Vec<Vector2<f64>>) {
    directions
        .iter()
        .map(|d| {
            let x = nalgebra::DVector::from_column_slice(d.as_slice());
            let y = jac * x;
            (
                State::<NB, 2>::from_column_slice(&y.as_slice()[..2 * NB]),
                Vector2::new(y[2 * NB], y[2 * NB + 1]),
            )
        })
        .unzip()
}

/// The failure of a step that is not differentiable at run time `t` (state `y`).
fn not_differentiable(t: f64, reason: &str, y: &[f64]) -> Failure {
    Failure::NotDifferentiable {
        t,
        reason: reason.to_string(),
        state: y.to_vec(),
    }
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    Hybrid<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// One step from `(q0, q̇0)` like [`Hybrid::step_with_flight`] (stance input from
    /// `control`, flight input `flight_input`), with the derivatives of its outcome along
    /// `dirs` (module docs). `control` must have its input's Jacobian in closed form (or be
    /// passive, or open loop) and must not be sampled.
    pub fn step_sensitivity(
        &self,
        (q0, qd0): (SVector<f64, NS>, SVector<f64, NS>),
        control: &mut dyn StanceControl<NS, US>,
        flight_input: SVector<f64, UF>,
        dirs: &Directions<'_, NS, US, UF>,
    ) -> Result<StepSensitivity<NS, NF>, Failure> {
        let model = &self.model;
        let y_start = join::<NS>(&q0, &qd0);
        let closed_form =
            control.is_passive() || control.open_loop() || control.has_input_jacobian();
        if !closed_form || control.samples_state() {
            return Err(not_differentiable(
                0.0,
                "the stance controller's input has no closed-form Jacobian (or is sampled)",
                y_start.as_slice(),
            ));
        }
        let mut rec = Collect::<NS, NF>::default();
        let step = self.step_with_flight((q0, qd0), control, flight_input, 0.0, 0.0, &mut rec)?;
        let mut directions = dirs.start.clone();
        let (stance_duration, marks) =
            self.stance_directions(control, dirs, (&rec, &step), &mut directions)?;
        // ---- takeoff
        let (qs, qds) = step.takeoff_stance;
        let y_to = join::<NS>(&qs, &qds);
        let t_to = step.stance_duration;
        let lift = event_map_jacobian::<R::Takeoff, NS, NF>(model, &y_to).ok_or_else(|| {
            not_differentiable(t_to, "the takeoff map's derivative", y_to.as_slice())
        })?;
        let (mut flight, shift_to) = through_event::<NS, NF>(&lift, &directions);
        let (flight_duration, flight_marks) =
            self.flight_directions(flight_input, dirs, (&rec, &step), &mut flight)?;
        // ---- touchdown
        let (qf, qdf) = step.touchdown_flight;
        let y_td = join::<NF>(&qf, &qdf);
        let t_end = t_to + step.flight_duration;
        let land = event_map_jacobian::<R::Touchdown, NF, NS>(model, &y_td).ok_or_else(|| {
            not_differentiable(t_end, "the touchdown map's derivative", y_td.as_slice())
        })?;
        let (next, shift_td) = through_event::<NF, NS>(&land, &flight);
        let step_vector = shift_to.iter().zip(&shift_td).map(|(a, b)| a + b).collect();
        Ok(StepSensitivity {
            step,
            next,
            stance_duration,
            flight_duration,
            step_vector,
            marks,
            flight_marks,
            touchdown: flight,
        })
    }

    /// Carries `directions` along the recorded stance of `step` and through the takeoff's
    /// saltation (to just before the takeoff map): each direction's `∂(stance duration)/∂p`,
    /// and the stance at the marks of `dirs` (in the caller's order, each moved with the
    /// stance duration).
    fn stance_directions(
        &self,
        control: &mut dyn StanceControl<NS, US>,
        dirs: &Directions<'_, NS, US, UF>,
        (rec, step): (&Collect<NS, NF>, &Step<NS, NF>),
        directions: &mut [State<NS, 2>],
    ) -> Result<(Vec<f64>, Vec<StanceMark<NS>>), Failure> {
        let model = &self.model;
        let mut jac = DMatrix::zeros(2 * NS, 2 * NS);
        let mut stance_field = |t: f64,
                                y: &State<NS, 2>,
                                (p, q): (&mut SMatrix<f64, NS, NS>, &mut SMatrix<f64, NS, NS>),
                                forcing: &mut [SVector<f64, NS>]| {
            // [[0, I], [P, Q]]: the lower blocks
            self.stance_jacobian(control, t, y, &mut jac);
            p.copy_from(&jac.view((NS, 0), (NS, NS)));
            q.copy_from(&jac.view((NS, NS), (NS, NS)));
            let (qs, qds) = split::<NS>(y);
            let mut dynamics = None;
            for (k, f) in forcing.iter_mut().enumerate() {
                let du = (dirs.stance_input)(k, t);
                if du.iter().any(|v| *v != 0.0) {
                    let d = dynamics.get_or_insert_with(|| R::Stance::dynamics(model, &qs, &qds));
                    match crate::numerics::linalg::solve_spd(&d.mass, &(d.input * du)) {
                        Some(acc) => *f = acc,
                        None => return false,
                    }
                }
            }
            p.iter().chain(q.iter()).all(|v| v.is_finite())
        };
        let pieces: Vec<(f64, f64)> = rec.stance.iter().map(|d| (d.t0, d.t1())).collect();
        let mut fractions = dirs.stance_marks.clone();
        if let Some(i) = dirs.mark_minimum_of {
            fractions.push(minimum_time(&rec.stance, i) / step.stance_duration);
        }
        let mut order: Vec<usize> = (0..fractions.len()).collect();
        order.sort_by(|a, b| fractions[*a].total_cmp(&fractions[*b]));
        let sorted: Vec<f64> = order.iter().map(|&k| fractions[k]).collect();
        let mark_times: Vec<f64> = sorted.iter().map(|s| s * step.stance_duration).collect();
        let mut marks: Vec<StanceMark<NS>> = Vec::with_capacity(mark_times.len());
        propagate_marked(
            &pieces,
            &|i, t| rec.stance[i].at(t),
            &dirs.breakpoints,
            &mark_times,
            &mut stance_field,
            directions,
            &mut |j, y, d| {
                marks.push(StanceMark {
                    fraction: sorted[j],
                    t: mark_times[j],
                    state: *y,
                    rate: State::zeros(),
                    directions: d.to_vec(),
                })
            },
        )
        .map_err(|t| not_differentiable(t, "the stance's Jacobian is not finite", &[]))?;
        // the takeoff's saltation
        let (qs, qds) = step.takeoff_stance;
        let y_to = join::<NS>(&qs, &qds);
        let t_to = step.stance_duration;
        let rate = self.stance_rhs(control, t_to, &y_to);
        let g = R::Takeoff::guard_gradient(model, &qs, &qds);
        let stance_duration = saltation(&join::<NS>(&g.q, &g.qd), &rate, directions)
            .ok_or_else(|| not_differentiable(t_to, "the takeoff grazes", y_to.as_slice()))?;
        // back in the caller's order (the minimum's mark last)
        let mut by_caller: Vec<Option<StanceMark<NS>>> = vec![None; marks.len()];
        for (m, &k) in marks.into_iter().zip(&order) {
            by_caller[k] = Some(m);
        }
        let mut marks: Vec<StanceMark<NS>> = by_caller.into_iter().flatten().collect();
        // each mark moves with the stance duration: δy(sT) += ẏ(sT) s δT
        for m in &mut marks {
            m.rate = self.stance_rhs(control, m.t, &m.state);
            for (d, dt) in m.directions.iter_mut().zip(&stance_duration) {
                *d += m.rate * (m.fraction * dt);
            }
        }
        Ok((stance_duration, marks))
    }

    /// Carries the flight's `directions` along the recorded flight of `step` under the held
    /// `flight_input` and through the touchdown's saltation (to just before the touchdown
    /// map): each direction's `∂(flight duration)/∂p`, and the flight at the flight marks of
    /// `dirs` (each moved with the flight duration).
    fn flight_directions(
        &self,
        flight_input: SVector<f64, UF>,
        dirs: &Directions<'_, NS, US, UF>,
        (rec, step): (&Collect<NS, NF>, &Step<NS, NF>),
        flight: &mut [State<NF, 2>],
    ) -> Result<(Vec<f64>, Vec<StanceMark<NF>>), Failure> {
        let model = &self.model;
        let mut flight_field = |_t: f64,
                                y: &State<NF, 2>,
                                (p, q): (&mut SMatrix<f64, NF, NF>, &mut SMatrix<f64, NF, NF>),
                                forcing: &mut [SVector<f64, NF>]| {
            let (qf, qdf) = split::<NF>(y);
            let (d, der) = R::Flight::derivatives(model, &qf, &qdf);
            let Ok(acc) =
                crate::model::linearize::acceleration_jacobians(&d, &der, &qdf, &flight_input)
            else {
                return false;
            };
            *p = acc.d_q;
            *q = acc.d_qd;
            for (k, f) in forcing.iter_mut().enumerate() {
                *f = acc.d_u * (dirs.flight_input)(k);
            }
            true
        };
        let pieces_f: Vec<(f64, f64)> = rec.flight.iter().map(|d| (d.t0, d.t1())).collect();
        let t_fl = step.stance_duration;
        let mark_times: Vec<f64> = dirs
            .flight_marks
            .iter()
            .map(|s| s * step.flight_duration)
            .collect();
        let mut marks: Vec<StanceMark<NF>> = Vec::with_capacity(mark_times.len());
        propagate_marked(
            &pieces_f,
            &|i, t| rec.flight[i].at(t),
            &[],
            &mark_times,
            &mut flight_field,
            flight,
            &mut |j, y, d| {
                marks.push(StanceMark {
                    fraction: dirs.flight_marks[j],
                    t: mark_times[j],
                    state: *y,
                    rate: State::zeros(),
                    directions: d.to_vec(),
                })
            },
        )
        .map_err(|t| not_differentiable(t_fl + t, "the flight's Jacobian is not finite", &[]))?;
        // the touchdown's saltation
        let (qf, qdf) = step.touchdown_flight;
        let y_td = join::<NF>(&qf, &qdf);
        let qdd = R::Flight::dynamics(model, &qf, &qdf)
            .acceleration(&qdf, &flight_input)
            .ok_or_else(|| not_differentiable(t_fl, "the flight's dynamics", y_td.as_slice()))?;
        let rate_f = join::<NF>(&qdf, &qdd);
        let g = R::Touchdown::guard_gradient(model, &qf, &qdf);
        let t_end = t_fl + step.flight_duration;
        let flight_duration = saltation(&join::<NF>(&g.q, &g.qd), &rate_f, flight)
            .ok_or_else(|| not_differentiable(t_end, "the touchdown grazes", y_td.as_slice()))?;
        // each mark moves with the flight duration: δy(sT) += ẏ(sT) s δT
        for m in &mut marks {
            let (q, qd) = split::<NF>(&m.state);
            m.rate = match R::Flight::dynamics(model, &q, &qd).acceleration(&qd, &flight_input) {
                Some(qdd) => join::<NF>(&qd, &qdd),
                None => State::from_element(f64::NAN),
            };
            for (d, dt) in m.directions.iter_mut().zip(&flight_duration) {
                *d += m.rate * (m.fraction * dt);
            }
        }
        Ok((flight_duration, marks))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gauss_tableau_has_order_eight() {
        let t = gauss_legendre();
        // quadrature order 8: Σ bⱼ cⱼ^(k−1) = 1/k for k ≤ 8
        for k in 1..=8 {
            let sum: f64 = t.b.iter().zip(&t.c).map(|(b, c)| b * c.powi(k - 1)).sum();
            assert!((sum - 1.0 / k as f64).abs() < 1e-14, "k = {k}: {sum}");
        }
        // stage order 4: Σⱼ aᵢⱼ cⱼ^(k−1) = cᵢ^k / k for k ≤ 4
        for i in 0..GAUSS_STAGES {
            for k in 1..=4 {
                let sum: f64 = t.a[i]
                    .iter()
                    .zip(&t.c)
                    .map(|(a, c)| a * c.powi(k - 1))
                    .sum();
                assert!((sum - t.c[i].powi(k) / k as f64).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn an_oscillator_s_flow_and_forcing_are_followed_to_high_order() {
        // q̈ = −ω² q + u: Φ(t) = [[cos ωt, sin ωt / ω], [−ω sin ωt, cos ωt]], and the
        // response to a unit u from rest is q = (1 − cos ωt)/ω², q̇ = sin ωt / ω
        let w = 3.0f64;
        let at = |_i: usize, _t: f64| State::<1, 2>::zeros();
        let mut field = |_t: f64,
                         _y: &State<1, 2>,
                         (p, q): (&mut SMatrix<f64, 1, 1>, &mut SMatrix<f64, 1, 1>),
                         f: &mut [SVector<f64, 1>]| {
            p[(0, 0)] = -w * w;
            q[(0, 0)] = 0.0;
            f[2] = SVector::<f64, 1>::new(1.0);
            true
        };
        let t_end = 2.0;
        let error = |steps: usize, field: &mut LinearField<'_, 1>| {
            let h = t_end / steps as f64;
            let pieces: Vec<(f64, f64)> = (0..steps)
                .map(|i| (i as f64 * h, (i + 1) as f64 * h))
                .collect();
            let mut d = vec![
                State::<1, 2>::new(1.0, 0.0),
                State::<1, 2>::new(0.0, 1.0),
                State::<1, 2>::zeros(),
            ];
            propagate(&pieces, &at, &[], field, &mut d).unwrap();
            let (c, s) = ((w * t_end).cos(), (w * t_end).sin());
            let exact = [
                State::<1, 2>::new(c, -w * s),
                State::<1, 2>::new(s / w, c),
                State::<1, 2>::new((1.0 - c) / (w * w), s / w),
            ];
            d.iter()
                .zip(&exact)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max)
        };
        let (coarse, fine) = (error(10, &mut field), error(20, &mut field));
        assert!(fine < 1e-9, "{fine}");
        // eighth order: halving the step divides the error by about 2⁸
        assert!(coarse / fine > 150.0, "{coarse} / {fine}");
    }

    #[test]
    fn a_damped_direction_s_velocity_block_is_followed() {
        // q̈ = −λ q̇ + u (P = 0, Q = −λ), stiff against the step: from (a0, v0) = (0, 1) with
        // u = 1, v = e^(−λt) + (1 − e^(−λt))/λ and a = (1 − e^(−λt))/λ + t/λ − (1 − e^(−λt))/λ²
        let lambda = 50.0f64;
        let at = |_i: usize, _t: f64| State::<1, 2>::zeros();
        let mut field = |_t: f64,
                         _y: &State<1, 2>,
                         (p, q): (&mut SMatrix<f64, 1, 1>, &mut SMatrix<f64, 1, 1>),
                         f: &mut [SVector<f64, 1>]| {
            p[(0, 0)] = 0.0;
            q[(0, 0)] = -lambda;
            f[0] = SVector::<f64, 1>::new(1.0);
            true
        };
        let t_end = 0.5;
        let steps = 25;
        let h = t_end / steps as f64;
        let pieces: Vec<(f64, f64)> = (0..steps)
            .map(|i| (i as f64 * h, (i + 1) as f64 * h))
            .collect();
        let mut d = vec![State::<1, 2>::new(0.0, 1.0)];
        propagate(&pieces, &at, &[], &mut field, &mut d).unwrap();
        let e = (-lambda * t_end).exp();
        let v = e + (1.0 - e) / lambda;
        let a = (1.0 - e) / lambda + t_end / lambda - (1.0 - e) / (lambda * lambda);
        assert!((d[0][(0, 1)] - v).abs() < 1e-9, "{} vs {v}", d[0][(0, 1)]);
        assert!((d[0][(0, 0)] - a).abs() < 1e-9, "{} vs {a}", d[0][(0, 0)]);
    }

    #[test]
    fn saltation_moves_directions_onto_the_guard_and_refuses_a_grazing_event() {
        let grad = State::<1, 2>::new(1.0, 0.5);
        let rate = State::<1, 2>::new(-2.0, 1.0);
        let mut d = vec![State::<1, 2>::new(0.3, -0.7), State::<1, 2>::new(0.0, 1.0)];
        let before = d.clone();
        let dt = saltation(&grad, &rate, &mut d).unwrap();
        for ((after, was), dt) in d.iter().zip(&before).zip(&dt) {
            // the event's state moves along the guard: ∇g · δ⁻ = 0
            assert!(grad.dot(after).abs() < 1e-15);
            assert!((after - was - rate * *dt).norm() < 1e-15);
        }
        // a flow tangent to the guard: no derivative
        let tangent = State::<1, 2>::new(-0.5, 1.0);
        assert!(saltation(&grad, &tangent, &mut d).is_none());
    }
}
