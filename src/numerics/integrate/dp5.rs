//! Dormand–Prince 5(4): seven stages (the last is the next step's first), an embedded
//! fourth-order error estimate and a free fourth-order interpolant.
//! Coefficients: Dormand & Prince (1980); dense output of Hairer, Nørsett & Wanner, vol. I, II.6.

use super::{DenseStep, State, Tolerances};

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

/// Right-hand-side evaluations of one attempted step (the first stage is reused).
pub(super) const EVALS_PER_ATTEMPT: usize = 6;
/// Where the derivative at the step's end lands in the stage array.
pub(super) const FSAL: usize = 6;
/// Exponent of the error in the step-size controller (1 / (order of the estimate + 1)).
pub(super) const EXPONENT: f64 = 0.2;

/// One attempted step of size `h` from `(t, y)`, with `k[0] = f(t, y)`: fills `k[1..=6]`
/// (`k[6] = f(t + h, y1)`) and returns `y1` and the scaled error norm (≤ 1 accepts).
pub(super) fn attempt<const D: usize, const C: usize>(
    f: &mut impl FnMut(f64, &State<D, C>) -> State<D, C>,
    t: f64,
    y: &State<D, C>,
    h: f64,
    k: &mut [State<D, C>; super::STAGES],
    tol: &Tolerances,
) -> (State<D, C>, f64) {
    k[1] = f(t + C2 * h, &(y + k[0] * (A21 * h)));
    k[2] = f(t + C3 * h, &(y + (k[0] * A31 + k[1] * A32) * h));
    k[3] = f(
        t + C4 * h,
        &(y + (k[0] * A41 + k[1] * A42 + k[2] * A43) * h),
    );
    k[4] = f(
        t + C5 * h,
        &(y + (k[0] * A51 + k[1] * A52 + k[2] * A53 + k[3] * A54) * h),
    );
    k[5] = f(
        t + h,
        &(y + (k[0] * A61 + k[1] * A62 + k[2] * A63 + k[3] * A64 + k[4] * A65) * h),
    );
    let y1 = y + (k[0] * A71 + k[2] * A73 + k[3] * A74 + k[4] * A75 + k[5] * A76) * h;
    k[6] = f(t + h, &y1);
    let err_vec = (k[0] * E1 + k[2] * E3 + k[3] * E4 + k[4] * E5 + k[5] * E6 + k[6] * E7) * h;
    let mut err = 0.0;
    for i in 0..D * C {
        let sc = tol.atol + tol.rtol * y[i].abs().max(y1[i].abs());
        err += (err_vec[i] / sc).powi(2);
    }
    (y1, (err / (D * C) as f64).sqrt())
}

/// The accepted step's interpolant (no further evaluations).
pub(super) fn dense<const D: usize, const C: usize>(
    t: f64,
    h: f64,
    y: &State<D, C>,
    y1: &State<D, C>,
    k: &[State<D, C>; super::STAGES],
) -> DenseStep<D, C> {
    let ydiff = y1 - y;
    let bspl = k[0] * h - ydiff;
    let z = State::zeros();
    DenseStep {
        t0: t,
        h,
        span: h,
        terms: 5,
        r: [
            *y,
            ydiff,
            bspl,
            ydiff - k[6] * h - bspl,
            (k[0] * D1 + k[2] * D3 + k[3] * D4 + k[4] * D5 + k[5] * D6 + k[6] * D7) * h,
            z,
            z,
            z,
        ],
    }
}
