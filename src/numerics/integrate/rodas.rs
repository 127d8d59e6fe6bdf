//! Rosenbrock methods of the Rodas family for stiff right-hand sides (the controlled stance's
//! closed loop): linearly implicit, L-stable and stiffly accurate, with an embedded error
//! estimate and a continuous extension, stepping in the driver of `integrate` like the
//! explicit pairs. Also the methods' Jacobian source: forward differences of the right-hand
//! side by default, or a closed form the caller passes.
//!
//! Each step solves, for its stages `i = 1..s` (Hairer's transformed form, *Solving ODEs II*,
//! IV.7, eq. (7.25)),
//!
//! ```text
//! (I / (h γ) − J) uᵢ = f(t + cᵢ h, y₀ + Σⱼ<ᵢ aᵢⱼ uⱼ) + Σⱼ<ᵢ (cᵢⱼ / h) uⱼ + h dᵢ ∂f/∂t
//! ```
//!
//! with one LU factorization of `I / (h γ) − J` per attempt, `J = ∂f/∂y` and `∂f/∂t` at
//! `(t, y₀)`. Both methods are stiffly accurate: the solution is the last stage's argument
//! plus its increment, `y₁ = y₀ + Σⱼ<ₛ aₛⱼ uⱼ + uₛ`, and the embedded solution is that
//! argument alone, so `uₛ` is the error estimate. The continuous extension is
//! `y(t₀ + θh) = (1 − θ) y₀ + θ (y₁ + (1 − θ)(k₁ + θ (k₂ + θ k₃)))`, `kₘ = Σᵢ Hₘᵢ uᵢ`
//! (`k₃ = 0` for Rodas4), held in [`DenseStep`]'s nested form.
//!
//! Coefficients:
//! - **Rodas4**: Hairer & Wanner, *Solving Ordinary Differential Equations II* (2nd ed.,
//!   1996), IV.7, the method RODAS (6 stages, order 4, embedded order 3, γ = 1/4, dense output
//!   of order 3), with the 16 digits of Hairer's Fortran code `rodas.f` (`METH = 1`), as
//!   tabulated in OrdinaryDiffEq.jl (`lib/OrdinaryDiffEqRosenbrockTableaus/src/
//!   rosenbrock_tableaus.jl`, `RODAS4A`, `RODAS4C`, `RODAS4c`, `RODAS4d`, `RODAS4H`).
//! - **Rodas5P**: G. Steinebach, *Construction of Rosenbrock–Wanner method Rodas5P and
//!   numerical benchmarks within the Julia Differential Equations package*, BIT Numer. Math.
//!   63, 27 (2023): 8 stages, order 5, embedded order 4, γ ≈ 0.2119, dense output of order 4;
//!   the numbers as tabulated in OrdinaryDiffEq.jl (`RODAS5PA`, `RODAS5PC`, `RODAS5Pc`,
//!   `RODAS5Pd`, `RODAS5PH` in `lib/OrdinaryDiffEqRosenbrock/src/rosenbrock_tableaus.jl`).
//!
//! The unit tests recover the untransformed coefficients (α, Γ, b, b̂) from these and check
//! every order condition up to each method's order, for the solution and its embedded
//! estimate, plus the conditions that make the `dᵢ` (∂f/∂t) and `cᵢ` consistent.
//!
//! The Jacobian: by default forward differences of the right-hand side at the step's start,
//! one evaluation per state component (`D × C`), column `j` perturbed by
//! `δⱼ = √ε · max(|yⱼ|, atol / rtol)` (the error weight's own scale: below `atol / rtol` a
//! component counts as small); a perturbation whose right-hand side is not finite is retried
//! on the other side. `∂f/∂t` is always one forward difference in `t` with
//! `δt = √ε · max(|t|, span)`, `span` the integration's length. A rejected step retries from
//! the same point with the same Jacobian (only the factorization is redone); an accepted
//! step computes a new one, because these methods keep their order only with the exact
//! Jacobian: with one frozen across steps Rodas4 falls to order 1 (`bᵀ Γ 1 ≠ 0`); Rodas5P
//! keeps at least order 2 (it has `bᵀ Γ 1 = 0`, the second-order condition for an inexact
//! Jacobian; the higher ones are not checked here), where the exact Jacobian gives 5.

// the published coefficients, 16 digits each
#![allow(clippy::excessive_precision)]

use super::{DenseStep, State, Stats, Tolerances};
use nalgebra::DMatrix;

/// Where a Rosenbrock method takes `J = ∂f/∂y` from.
pub enum JacobianSource<'a, const D: usize, const C: usize = 1> {
    /// Forward differences of the right-hand side: `D × C` more evaluations per Jacobian
    /// (see the module docs for the steps).
    ForwardDifferences,
    /// A closed form: writes `∂f/∂y` at `(t, y)` into the `(D·C) × (D·C)` matrix, rows and
    /// columns in the state's storage order (column-major: entry `(i, c)` of a state is
    /// index `i + D c`).
    Given(&'a dyn Fn(f64, &State<D, C>, &mut DMatrix<f64>)),
}

/// A Rodas tableau with `S` stages in Hairer's transformed form (module docs).
pub(super) struct Tableau<const S: usize> {
    /// The diagonal coefficient γ.
    gamma: f64,
    /// `aᵢⱼ`, strictly lower triangular.
    a: [[f64; S]; S],
    /// `cᵢⱼ`, strictly lower triangular.
    c: [[f64; S]; S],
    /// The stage times `cᵢ`.
    nodes: [f64; S],
    /// The coefficients `dᵢ` of `h ∂f/∂t`.
    d: [f64; S],
    /// The continuous extension's `Hₘᵢ` (a zero third row for Rodas4).
    dense: [[f64; S]; 3],
    /// Exponent of the error in the step-size controller: 1 / (order of the estimate + 1).
    pub(super) exponent: f64,
}

/// Rodas4 (module docs).
pub(super) const RODAS4: Tableau<6> = Tableau {
    gamma: 0.25,
    a: [
        [0.0; 6],
        [1.544, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.9466785280815826, 0.2557011698983284, 0.0, 0.0, 0.0, 0.0],
        [
            3.314825187068521,
            2.896124015972201,
            0.9986419139977817,
            0.0,
            0.0,
            0.0,
        ],
        [
            1.221224509226641,
            6.019134481288629,
            12.53708332932087,
            -0.687886036105895,
            0.0,
            0.0,
        ],
        [
            1.221224509226641,
            6.019134481288629,
            12.53708332932087,
            -0.687886036105895,
            1.0,
            0.0,
        ],
    ],
    c: [
        [0.0; 6],
        [-5.6688, 0.0, 0.0, 0.0, 0.0, 0.0],
        [-2.430093356833875, -0.2063599157091915, 0.0, 0.0, 0.0, 0.0],
        [
            -0.1073529058151375,
            -9.594562251023355,
            -20.47028614809616,
            0.0,
            0.0,
            0.0,
        ],
        [
            7.496443313967647,
            -10.24680431464352,
            -33.99990352819905,
            11.7089089320616,
            0.0,
            0.0,
        ],
        [
            8.083246795921522,
            -7.981132988064893,
            -31.52159432874371,
            16.31930543123136,
            -6.058818238834054,
            0.0,
        ],
    ],
    nodes: [0.0, 0.386, 0.21, 0.63, 1.0, 1.0],
    d: [0.25, -0.1043, 0.1035, -0.0362, 0.0, 0.0],
    dense: [
        [
            10.12623508344586,
            -7.487995877610167,
            -34.80091861555747,
            -7.992771707568823,
            1.025137723295662,
            0.0,
        ],
        [
            -0.6762803392801253,
            6.087714651680015,
            16.43084320892478,
            24.76722511418386,
            -6.594389125716872,
            0.0,
        ],
        [0.0; 6],
    ],
    exponent: 0.25,
};

/// Rodas5P (module docs).
pub(super) const RODAS5P: Tableau<8> = Tableau {
    gamma: 0.21193756319429014,
    a: [
        [0.0; 8],
        [3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [
            2.849394379747939,
            0.45842242204463923,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            -6.954028509809101,
            2.489845061869568,
            -10.358996098473584,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            2.8029986275628964,
            0.5072464736228206,
            -0.3988312541770524,
            -0.04721187230404641,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            -7.502846399306121,
            2.561846144803919,
            -11.627539656261098,
            -0.18268767659942256,
            0.030198172008377946,
            0.0,
            0.0,
            0.0,
        ],
        [
            -7.502846399306121,
            2.561846144803919,
            -11.627539656261098,
            -0.18268767659942256,
            0.030198172008377946,
            1.0,
            0.0,
            0.0,
        ],
        [
            -7.502846399306121,
            2.561846144803919,
            -11.627539656261098,
            -0.18268767659942256,
            0.030198172008377946,
            1.0,
            1.0,
            0.0,
        ],
    ],
    c: [
        [0.0; 8],
        [-14.155112264123755, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [
            -17.97296035885952,
            -2.859693295451294,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            147.12150275711716,
            -1.41221402718213,
            71.68940251302358,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            165.43517024871676,
            -0.4592823456491126,
            42.90938336958603,
            -5.961986721573306,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            24.854864614690072,
            -3.0009227002832186,
            47.4931110020768,
            5.5814197821558125,
            -0.6610691825249471,
            0.0,
            0.0,
            0.0,
        ],
        [
            30.91273214028599,
            -3.1208243349937974,
            77.79954646070892,
            34.28646028294783,
            -19.097331116725623,
            -28.087943162872662,
            0.0,
            0.0,
        ],
        [
            37.80277123390563,
            -3.2571969029072276,
            112.26918849496327,
            66.9347231244047,
            -40.06618937091002,
            -54.66780262877968,
            -9.48861652309627,
            0.0,
        ],
    ],
    nodes: [
        0.0,
        0.6358126895828704,
        0.4095798393397535,
        0.9769306725060716,
        0.4288403609558664,
        1.0,
        1.0,
        1.0,
    ],
    d: [
        0.21193756319429014,
        -0.42387512638858027,
        -0.3384627126235924,
        1.8046452872882734,
        2.325825639765069,
        0.0,
        0.0,
        0.0,
    ],
    dense: [
        [
            25.948786856663858,
            -2.5579724845846235,
            10.433815404888879,
            -2.3679251022685204,
            0.524948541321073,
            1.1241088310450404,
            0.4272876194431874,
            -0.17202221070155493,
        ],
        [
            -9.91568850695171,
            -0.9689944594115154,
            3.0438037242978453,
            -24.495224566215796,
            20.176138334709044,
            15.98066361424651,
            -6.789040303419874,
            -6.710236069923372,
        ],
        [
            11.419903575922262,
            2.8879645146136994,
            72.92137995996029,
            80.12511834622643,
            -52.072871366152654,
            -59.78993625266729,
            -0.15582684282751913,
            4.883087185713722,
        ],
    ],
    exponent: 0.2,
};

/// √ε of f64.
const SQRT_EPS: f64 = 1.4901161193847656e-8;

/// What one Rosenbrock integration keeps between steps: the Jacobian at the current point
/// (reused by the attempts that follow a rejection there), the stages of the last attempt
/// (the accepted step's interpolant is built from them) and the solver's buffers.
pub(super) struct Workspace<const D: usize, const C: usize> {
    jac: DMatrix<f64>,
    ft: State<D, C>,
    /// Whether `jac` and `ft` belong to the current step's start.
    current: bool,
    /// The LU factors of `I / (h γ) − J` (column-major) and their row swaps.
    lu: Vec<f64>,
    pivots: Vec<usize>,
    /// Whether `jac` is that of a second-order system, `[[0, I], [P, Q]]` (a state of two
    /// columns, q and q̇): then only the `D × D` matrix `α² I − α Q − P`, α = 1 / (h γ), is
    /// factored, into `lu`'s first `D²` entries (see [`solve_stage`]).
    second_order: bool,
    u: [State<D, C>; 8],
}

impl<const D: usize, const C: usize> Workspace<D, C> {
    pub(super) fn new() -> Self {
        Workspace {
            jac: DMatrix::zeros(D * C, D * C),
            ft: State::zeros(),
            current: false,
            lu: vec![0.0; D * C * D * C],
            pivots: vec![0; D * C],
            second_order: false,
            u: [State::zeros(); 8],
        }
    }

    /// The step was accepted: the next one starts elsewhere and needs a new Jacobian.
    pub(super) fn advance(&mut self) {
        self.current = false;
    }
}

/// The Jacobian could not be formed: a right-hand side not finite on either side of the
/// point, or a closed form with non-finite entries.
pub(super) struct NonFiniteJacobian;

fn finite<const D: usize, const C: usize>(s: &State<D, C>) -> bool {
    s.iter().all(|v| v.is_finite())
}

/// What a step of a Rosenbrock method needs of its integration besides the point: the
/// Jacobian's source, the tolerances (the forward differences' scale and the error norm's
/// weights) and the integration's length (the time difference's scale).
pub(super) struct Context<'a, const D: usize, const C: usize> {
    /// Where `∂f/∂y` comes from.
    pub(super) source: &'a JacobianSource<'a, D, C>,
    /// The integration's tolerances.
    pub(super) tol: &'a Tolerances,
    /// The integration's length.
    pub(super) span: f64,
}

/// `∂f/∂y` (unless `context.source` gives it) and `∂f/∂t` at `(t, y)`, `f0 = f(t, y)`, into
/// `ws`.
fn jacobian<const D: usize, const C: usize>(
    f: &mut impl FnMut(f64, &State<D, C>) -> State<D, C>,
    context: &Context<'_, D, C>,
    (t, y, f0): (f64, &State<D, C>, &State<D, C>),
    ws: &mut Workspace<D, C>,
    stats: &mut Stats,
) -> Result<(), NonFiniteJacobian> {
    let Context { source, tol, span } = *context;
    // one forward difference, retried backwards where the right-hand side is not finite
    let difference =
        |perturbed: &mut dyn FnMut(f64) -> State<D, C>, x: f64, delta: f64, stats: &mut Stats| {
            for delta in [delta, -delta] {
                // a step exactly representable in x
                let step = (x + delta) - x;
                let fp = perturbed(x + delta);
                stats.rhs_evals += 1;
                if finite(&fp) && step != 0.0 {
                    return Ok((fp - f0) / step);
                }
            }
            Err(NonFiniteJacobian)
        };
    match source {
        JacobianSource::ForwardDifferences => {
            let floor = if tol.rtol > 0.0 {
                tol.atol / tol.rtol
            } else {
                1.0
            };
            for j in 0..D * C {
                let delta = SQRT_EPS * y[j].abs().max(floor);
                let col = difference(
                    &mut |yj| {
                        let mut yp = *y;
                        yp[j] = yj;
                        f(t, &yp)
                    },
                    y[j],
                    delta,
                    stats,
                )?;
                ws.jac.column_mut(j).copy_from_slice(col.as_slice());
            }
        }
        JacobianSource::Given(jac) => {
            jac(t, y, &mut ws.jac);
            if !ws.jac.iter().all(|v| v.is_finite()) {
                return Err(NonFiniteJacobian);
            }
        }
    }
    let dt = SQRT_EPS * t.abs().max(span);
    ws.ft = difference(&mut |tt| f(tt, y), t, dt, stats)?;
    stats.jacobians += 1;
    ws.current = true;
    ws.second_order = C == 2
        && D <= MAX_SECOND_ORDER
        && (0..D).all(|i| {
            (0..D).all(|j| ws.jac[(i, j)] == 0.0 && ws.jac[(i, D + j)] == (i == j) as u8 as f64)
        });
    Ok(())
}

/// The most coordinates the reduced solve of a second-order system handles (its buffer is on
/// the stack); larger systems factor the whole `W`.
const MAX_SECOND_ORDER: usize = 64;

/// Factors `W = I / (h γ) − J` into `ws` (false where it is singular). For a second-order
/// system, `W = [[α I, −I], [−P, α I − Q]]`, and `W [x; y] = [a; b]` becomes
/// `S x = b + (α I − Q) a` and `S y = α b + P a` with `S = α² I − α Q − P`: one `D × D`
/// factorization instead of one of `2D × 2D`.
fn factor<const D: usize, const C: usize>(ws: &mut Workspace<D, C>, alpha: f64) -> bool {
    if ws.second_order {
        for j in 0..D {
            for i in 0..D {
                let (p, q) = (ws.jac[(D + i, j)], ws.jac[(D + i, D + j)]);
                let diagonal = if i == j { alpha * alpha } else { 0.0 };
                ws.lu[j * D + i] = diagonal - alpha * q - p;
            }
        }
        return crate::numerics::linalg::lu_in_place(&mut ws.lu[..D * D], D, &mut ws.pivots[..D]);
    }
    let n = D * C;
    for (w, j) in ws.lu.iter_mut().zip(ws.jac.iter()) {
        *w = -j;
    }
    for i in 0..n {
        ws.lu[i + i * n] += alpha;
    }
    crate::numerics::linalg::lu_in_place(&mut ws.lu, n, &mut ws.pivots)
}

/// Solves `W x = rhs` in place with the factors of [`factor`] (false where the solution is
/// not finite).
fn solve_stage<const D: usize, const C: usize>(
    ws: &Workspace<D, C>,
    alpha: f64,
    rhs: &mut State<D, C>,
) -> bool {
    if ws.second_order {
        let v = rhs.as_mut_slice();
        let (a, b) = v.split_at_mut(D);
        // S x = b + (α I − Q) a and S y = α b + P a: each half solved for directly, since
        // recovering one from the other (y = α x − a, or x = (a + y) / α) cancels digits
        // at small or at large steps
        let mut x = [0.0f64; MAX_SECOND_ORDER];
        let mut y = [0.0f64; MAX_SECOND_ORDER];
        let (x, y) = (&mut x[..D], &mut y[..D]);
        for i in 0..D {
            let (mut rx, mut ry) = (b[i] + alpha * a[i], alpha * b[i]);
            for (j, aj) in a.iter().enumerate() {
                rx -= ws.jac[(D + i, D + j)] * aj;
                ry += ws.jac[(D + i, j)] * aj;
            }
            x[i] = rx;
            y[i] = ry;
        }
        let lu = &ws.lu[..D * D];
        let piv = &ws.pivots[..D];
        if !(crate::numerics::linalg::lu_solve_in_place(lu, D, piv, x)
            && crate::numerics::linalg::lu_solve_in_place(lu, D, piv, y))
        {
            return false;
        }
        a.copy_from_slice(x);
        b.copy_from_slice(y);
        return true;
    }
    crate::numerics::linalg::lu_solve_in_place(&ws.lu, D * C, &ws.pivots, rhs.as_mut_slice())
}

/// One attempted step of size `h` from `(t, y)` with `f0 = f(t, y)`: the new state and the
/// scaled error norm (≤ 1 accepts; NaN where `I / (h γ) − J` is singular or a stage is not
/// finite). The Jacobian is formed first unless `ws` holds the one at this point.
pub(super) fn attempt<const D: usize, const C: usize, const S: usize>(
    tab: &Tableau<S>,
    f: &mut impl FnMut(f64, &State<D, C>) -> State<D, C>,
    context: &Context<'_, D, C>,
    (t, y, f0): (f64, &State<D, C>, &State<D, C>),
    h: f64,
    ws: &mut Workspace<D, C>,
    stats: &mut Stats,
) -> Result<(State<D, C>, f64), NonFiniteJacobian> {
    let tol = context.tol;
    if !ws.current {
        jacobian(f, context, (t, y, f0), ws, stats)?;
    }
    let alpha = 1.0 / (h * tab.gamma);
    stats.factorizations += 1;
    if !factor(ws, alpha) {
        return Ok((*y, f64::NAN));
    }
    let mut arg = *y;
    for i in 0..S {
        let fi = if i == 0 {
            *f0
        } else {
            arg = *y;
            for j in 0..i {
                arg += ws.u[j] * tab.a[i][j];
            }
            stats.rhs_evals += 1;
            f(t + tab.nodes[i] * h, &arg)
        };
        let mut rhs = fi + ws.ft * (h * tab.d[i]);
        for j in 0..i {
            rhs += ws.u[j] * (tab.c[i][j] / h);
        }
        if !solve_stage(ws, alpha, &mut rhs) {
            return Ok((*y, f64::NAN));
        }
        ws.u[i] = rhs;
    }
    // stiffly accurate: the last stage's argument plus its increment; the increment is the
    // difference to the embedded solution
    let y1 = arg + ws.u[S - 1];
    let mut err = 0.0;
    for i in 0..D * C {
        let sc = tol.atol + tol.rtol * y[i].abs().max(y1[i].abs());
        err += (ws.u[S - 1][i] / sc).powi(2);
    }
    Ok((y1, (err / (D * C) as f64).sqrt()))
}

/// The accepted step's interpolant, from the stages of its attempt (no evaluations).
pub(super) fn dense<const D: usize, const C: usize, const S: usize>(
    tab: &Tableau<S>,
    t: f64,
    h: f64,
    (y, y1): (&State<D, C>, &State<D, C>),
    ws: &Workspace<D, C>,
) -> DenseStep<D, C> {
    let mut k = [State::<D, C>::zeros(); 3];
    for (m, km) in k.iter_mut().enumerate() {
        for i in 0..S {
            *km += ws.u[i] * tab.dense[m][i];
        }
    }
    // (1 − θ) y₀ + θ (y₁ + (1 − θ)(k₁ + θ (k₂ + θ k₃))) in the nested form
    // r₀ + θ (r₁ + θ' (r₂ + θ (r₃ + θ' r₄))): k₂ + θ k₃ = (k₂ + k₃) − θ' k₃
    let z = State::zeros();
    DenseStep {
        t0: t,
        h,
        span: h,
        terms: 5,
        r: [*y, y1 - y, k[0], k[1] + k[2], -k[2], z, z, z],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn the_second_order_solve_matches_the_full_one_at_every_step_size() {
        // J = [[0, I], [P, Q]] with P, Q of mixed scales; at small, moderate and huge
        // α = 1 / (hγ) both halves of the reduced solve match the 6 × 6 LU's to rounding
        let p = DMatrix::from_row_slice(
            3,
            3,
            &[-2e3, 40.0, 1.0, 35.0, -900.0, 3.0, 2.0, 5.0, -1.5e4],
        );
        let q = DMatrix::from_row_slice(3, 3, &[-30.0, 2.0, 0.1, 1.0, -8.0, 0.2, 0.5, 0.3, -2.2e3]);
        let mut ws = Workspace::<3, 2>::new();
        for i in 0..3 {
            ws.jac[(i, 3 + i)] = 1.0;
            for j in 0..3 {
                ws.jac[(3 + i, j)] = p[(i, j)];
                ws.jac[(3 + i, 3 + j)] = q[(i, j)];
            }
        }
        let rhs = State::<3, 2>::from_column_slice(&[1.0, -2.0, 0.5, 3.0, 0.25, -4.0]);
        for alpha in [1e-3, 1.0, 50.0, 1e4, 1e12] {
            ws.second_order = false;
            assert!(factor(&mut ws, alpha));
            let mut full = rhs;
            assert!(solve_stage(&ws, alpha, &mut full));
            ws.second_order = true;
            assert!(factor(&mut ws, alpha));
            let mut reduced = rhs;
            assert!(solve_stage(&ws, alpha, &mut reduced));
            for half in 0..2 {
                let (a, b) = (full.column(half), reduced.column(half));
                let gap = (a - b).norm() / a.norm();
                assert!(gap < 1e-12, "α = {alpha:e}, half {half}: {gap:e}");
            }
        }
    }

    /// The untransformed coefficients: α (strictly lower), Γ (lower, γ on the diagonal),
    /// and the weights of the solution and of the embedded one.
    struct Classical {
        alpha: DMatrix<f64>,
        gamma: DMatrix<f64>,
        b: Vec<f64>,
        b_hat: Vec<f64>,
    }

    /// Γ⁻¹ = diag(1/γ) − (cᵢⱼ), α = (aᵢⱼ) Γ, b = m Γ with m = (aₛ₁ … aₛ,ₛ₋₁, 1) and the
    /// embedded m̂ = (aₛ₁ … aₛ,ₛ₋₁, 0) (Hairer & Wanner II, IV.7, (7.24)–(7.26)).
    fn classical<const S: usize>(tab: &Tableau<S>) -> Classical {
        let a = DMatrix::from_fn(S, S, |i, j| tab.a[i][j]);
        let gamma_inv = DMatrix::from_fn(S, S, |i, j| {
            if i == j {
                1.0 / tab.gamma
            } else {
                -tab.c[i][j]
            }
        });
        let gamma = gamma_inv.try_inverse().expect("triangular with γ ≠ 0");
        let alpha = &a * &gamma;
        let mut m = DMatrix::from_fn(1, S, |_, j| tab.a[S - 1][j]);
        let m_hat = m.clone();
        m[(0, S - 1)] = 1.0;
        let b = (m * &gamma).iter().copied().collect();
        let b_hat = (m_hat * &gamma).iter().copied().collect();
        Classical {
            alpha,
            gamma,
            b,
            b_hat,
        }
    }

    /// A rooted tree as the list of its children.
    #[derive(Clone, Debug)]
    struct Tree(Vec<Tree>);

    impl Tree {
        fn order(&self) -> usize {
            1 + self.0.iter().map(Tree::order).sum::<usize>()
        }
        /// γ(t) = |t| Π γ(children): the exact solution's weight is 1 / γ(t).
        fn density(&self) -> f64 {
            self.order() as f64 * self.0.iter().map(Tree::density).product::<f64>()
        }
        /// The Rosenbrock elementary weights Φᵢ(t) of every stage: a vertex with one child
        /// weights it by β = α + Γ (f(g) and J Σ γ k both contribute), a vertex with several
        /// children by α (only f(g) has higher derivatives).
        fn weights(&self, k: &Classical) -> DMatrix<f64> {
            let s = k.alpha.nrows();
            let mut phi = DMatrix::from_element(s, 1, 1.0);
            match self.0.len() {
                0 => {}
                1 => phi = (&k.alpha + &k.gamma) * self.0[0].weights(k),
                _ => {
                    for child in &self.0 {
                        phi.component_mul_assign(&(&k.alpha * child.weights(k)));
                    }
                }
            }
            phi
        }
    }

    /// Every rooted tree with `n` vertices (each once: children in non-increasing order of
    /// a canonical key).
    fn trees(n: usize) -> Vec<Tree> {
        fn key(t: &Tree) -> String {
            let mut parts: Vec<String> = t.0.iter().map(key).collect();
            parts.sort();
            format!("[{}]", parts.concat())
        }
        fn forests(n: usize, max_key: Option<&str>) -> Vec<Vec<Tree>> {
            // forests of total order n whose trees' keys are ≤ max_key, keys non-increasing
            if n == 0 {
                return vec![vec![]];
            }
            let mut out = Vec::new();
            for first in 1..=n {
                for t in trees(first) {
                    let k = key(&t);
                    if max_key.is_some_and(|m| k.as_str() > m) {
                        continue;
                    }
                    for mut rest in forests(n - first, Some(&k)) {
                        rest.insert(0, t.clone());
                        out.push(rest);
                    }
                }
            }
            out
        }
        forests(n - 1, None).into_iter().map(Tree).collect()
    }

    #[test]
    fn the_tree_counts_are_the_known_ones() {
        let counts: Vec<usize> = (1..=6).map(|n| trees(n).len()).collect();
        assert_eq!(counts, [1, 1, 2, 4, 9, 20]);
    }

    /// Largest residual of the order conditions of the trees of orders `1..=p` for the
    /// weights `b`.
    fn residual(k: &Classical, b: &[f64], p: usize) -> f64 {
        let mut worst: f64 = 0.0;
        for n in 1..=p {
            for t in trees(n) {
                let phi = t.weights(k);
                let sum: f64 = b.iter().zip(phi.iter()).map(|(b, p)| b * p).sum();
                worst = worst.max((sum - 1.0 / t.density()).abs());
            }
        }
        worst
    }

    fn check_order_conditions<const S: usize>(tab: &Tableau<S>, order: usize, w_order_2: bool) {
        let k = classical(tab);
        // the coefficients as published are 16 digits
        let tol = 1e-10;
        assert!(
            residual(&k, &k.b, order) < tol,
            "order {order}: {:e}",
            residual(&k, &k.b, order)
        );
        assert!(
            residual(&k, &k.b_hat, order - 1) < tol,
            "embedded order {}: {:e}",
            order - 1,
            residual(&k, &k.b_hat, order - 1)
        );
        // the conditions fail one order up (the trees are the right ones)
        assert!(residual(&k, &k.b, order + 1) > 1e-4);
        assert!(residual(&k, &k.b_hat, order) > 1e-4);
        for i in 0..S {
            // stage times cᵢ = Σⱼ αᵢⱼ, and the ∂f/∂t coefficients dᵢ = Σⱼ Γᵢⱼ (the
            // conditions under which the method treats t like a state component)
            let alpha_i: f64 = k.alpha.row(i).iter().sum();
            let gamma_i: f64 = k.gamma.row(i).iter().sum();
            assert!((alpha_i - tab.nodes[i]).abs() < tol, "c[{i}]: {alpha_i}");
            assert!((gamma_i - tab.d[i]).abs() < 1e-10, "d[{i}]: {gamma_i}");
            // α strictly lower triangular
            for j in i..S {
                assert!(k.alpha[(i, j)].abs() < 1e-12);
            }
        }
        // with an inexact J (one frozen across steps, say) order 2 needs bᵀ Γ 1 = Σ bⱼ dⱼ = 0
        // besides bᵀ α 1 = 1/2: Rodas5P has it, Rodas4 not (module docs)
        let b_gamma: f64 = (0..S).map(|j| k.b[j] * tab.d[j]).sum();
        if w_order_2 {
            assert!(b_gamma.abs() < 1e-12, "bᵀ Γ 1 = {b_gamma}");
        } else {
            assert!(b_gamma.abs() > 1e-2, "bᵀ Γ 1 = {b_gamma}");
        }
        // stiffly accurate: b is the last row of α + Γ
        for j in 0..S {
            let last = k.alpha[(S - 1, j)] + k.gamma[(S - 1, j)];
            assert!((k.b[j] - last).abs() < tol, "b[{j}] {} vs {last}", k.b[j]);
        }
    }

    #[test]
    fn rodas4_satisfies_the_conditions_of_order_4_and_its_estimate_of_order_3() {
        check_order_conditions(&RODAS4, 4, false);
    }

    #[test]
    fn rodas5p_satisfies_the_conditions_of_order_5_and_its_estimate_of_order_4() {
        check_order_conditions(&RODAS5P, 5, true);
    }

    /// The stability function R(z) = 1 + z bᵀ (I − z (α + Γ))⁻¹ 1 at z → −∞ (L-stability:
    /// 0) and on the imaginary axis (A-stability: |R| ≤ 1).
    fn stability(k: &Classical, z: nalgebra::Complex<f64>) -> nalgebra::Complex<f64> {
        let s = k.b.len();
        let beta = (&k.alpha + &k.gamma).map(|v| nalgebra::Complex::new(v, 0.0));
        let m = DMatrix::<nalgebra::Complex<f64>>::identity(s, s) - beta * z;
        let ones = DMatrix::from_element(s, 1, nalgebra::Complex::new(1.0, 0.0));
        let x = m.lu().solve(&ones).unwrap();
        let mut sum = nalgebra::Complex::new(0.0, 0.0);
        for i in 0..s {
            sum += x[i] * k.b[i];
        }
        nalgebra::Complex::new(1.0, 0.0) + z * sum
    }

    #[test]
    fn both_methods_are_l_stable() {
        for k in [classical(&RODAS4), classical(&RODAS5P)] {
            let far = stability(&k, nalgebra::Complex::new(-1e8, 0.0)).norm();
            assert!(far < 1e-6, "|R(-1e8)| = {far}");
            for y in [0.1, 1.0, 10.0, 100.0, 1e4] {
                let r = stability(&k, nalgebra::Complex::new(0.0, y)).norm();
                assert!(r <= 1.0 + 1e-9, "|R({y}i)| = {r}");
            }
        }
    }
}
