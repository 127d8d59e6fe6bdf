//! Pseudo-arclength continuation of a passive gait family, with its bordered linear systems
//! solved by faer.
//!
//! A passive family is a curve of fixed points of `P(x) = x` (energy is conserved, so the
//! Jacobian `∂P/∂x − I` has rank n − 1 along it and its null vector is the curve's tangent).
//! `SectionMap::continue_family` follows the curve in steps of the speed,
//! which cannot pass a point where the speed turns back (a fold) and cannot move at all along
//! a family of constant speed (the hops in place). Here the step is along the curve itself:
//! from `x` with unit tangent `t` (the smallest right singular vector of `∂P/∂x − I`, from
//! faer's SVD), the predictor is `x + h t`, and the corrector solves the bordered system
//! `[P(x) − x; tᵀ(x − x_pred)] = 0` by Gauss–Newton, each step the least-squares solution of
//! `[∂P/∂x − I; tᵀ] Δx = −r` ((n + 1) × n, full column rank where the family is regular) by
//! faer's QR. The tangent keeps its orientation from one point to the next (`t_new · t > 0`),
//! so the curve is followed through folds in the speed.

use crate::gaits::poincare::{FamilyEnd, Gait, SearchOptions, STALL_FACTOR};
use crate::gaits::section::SectionMap;
use faer::linalg::solvers::SolveLstsq;
use faer::Mat;
use nalgebra::{DMatrix, DVector};

/// Speed changes between neighbouring points smaller than this (m/s) do not count when
/// looking for folds (the speed's own precision along a family is about 1e-12).
pub const FOLD_SPEED_CHANGE: f64 = 1e-9;

/// Settings of the arclength continuation (steps are in the section state's Euclidean norm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArclengthOptions {
    /// First and largest step along the curve.
    pub step: f64,
    /// Smallest step before the continuation counts as stalled.
    pub min_step: f64,
    /// Most points (bounds the work).
    pub max_points: usize,
    /// Gauss–Newton iterations per point.
    pub max_corrections: usize,
}

impl Default for ArclengthOptions {
    /// Steps of 0.1 down to 0.1/256, at most 200 points, 8 corrections per point.
    fn default() -> ArclengthOptions {
        ArclengthOptions {
            step: 0.1,
            min_step: 0.1 / 256.0,
            max_points: 200,
            max_corrections: 8,
        }
    }
}

/// Why an arclength continuation stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ArcEnd {
    /// The family ends physically there ([`FamilyEnd`], not `Stalled`).
    Family(FamilyEnd),
    /// The step fell below [`ArclengthOptions::min_step`] (a failed step or a singular
    /// bordered system nearby: a branch point or the edge of where steps succeed).
    Stalled,
    /// The last gait's stance or flight is within 1 % of the simulator's time limit
    /// ([`crate::sim::hybrid::Limits`]): steps beyond it fail as too long.
    PhaseTimeLimit,
    /// [`ArclengthOptions::max_points`] reached.
    MaxPoints,
    /// The curve starts at a branch point of another family (a branch's end there).
    BranchPoint,
}

impl ArcEnd {
    /// A few words for people.
    pub fn describe(&self) -> &'static str {
        match self {
            ArcEnd::Family(e) => e.describe(),
            ArcEnd::Stalled => "the arclength continuation stalls",
            ArcEnd::PhaseTimeLimit => "a phase reaches the simulator's time limit",
            ArcEnd::MaxPoints => "the point budget is spent",
            ArcEnd::BranchPoint => "it meets another family at a branch point",
        }
    }
}

/// The curve followed one way from a gait.
#[derive(Clone, Debug)]
pub struct Arc {
    /// The gaits along the curve, the start first.
    pub gaits: Vec<Gait>,
    /// The arclength of each from the start.
    pub arclength: Vec<f64>,
    /// Why it stopped.
    pub end: ArcEnd,
    /// Where the speed turned back along the way (folds), m/s.
    pub folds: Vec<f64>,
    /// Where a second multiplier crossed +1 (branch points, where another family of gaits
    /// meets this one): the index in `gaits` of the first gait past each crossing.
    pub branch_points: Vec<usize>,
}

/// The first step onto a new branch from a branch point, in the section state's norm.
pub const BRANCH_STEP: f64 = 0.05;

/// Another family of gaits, met at a branch point.
#[derive(Clone, Debug)]
pub struct Branch {
    /// The gait of the first family next to the branch point: speed (m/s) and energy (J).
    pub at: [f64; 2],
    /// The new family, followed away from it.
    pub arc: Arc,
}

impl Branch {
    /// The speeds the branch covers (slowest, fastest), m/s.
    pub fn range(&self) -> (f64, f64) {
        let v = self.arc.gaits.iter().map(|g| g.step.speed);
        (
            v.clone().fold(f64::INFINITY, f64::min),
            v.fold(f64::NEG_INFINITY, f64::max),
        )
    }
}

/// A family followed along its curve (`SectionMap::family_arclength`).
#[derive(Clone, Debug)]
pub struct ArcFamily {
    /// The family, in the order of the curve.
    pub family: crate::gaits::poincare::Family,
    /// Speeds where the speed turns back along the curve, m/s.
    pub folds: Vec<f64>,
    /// Why the curve stopped at each end (its first gait's end, then its last's).
    pub ends: [ArcEnd; 2],
    /// Speed (m/s) and energy (J) of the gaits next to its branch points.
    pub branch_points: Vec<[f64; 2]>,
    /// The families met there.
    pub branches: Vec<Branch>,
}

/// Where the curve must stop at `g`: its flight under 0.2 % of the step, its spring
/// coordinate's minimum under 2 mm, or the ground pulling more than 1 % of the weight (the
/// simulator's contact tolerance). Closer to the edge than [`FamilyEnd::of`]'s thresholds, so
/// that a family is followed as far as its gaits exist; a curve that stalls before these is
/// classified by [`FamilyEnd::of`].
fn hard_end(g: &Gait, weight: f64) -> Option<FamilyEnd> {
    let period = g.step.stance_duration + g.step.flight_duration;
    if g.step.flight_duration < 0.002 * period {
        Some(FamilyEnd::FlightVanishes)
    } else if g.step.min_leg_length.is_finite() && g.step.min_leg_length < 0.002 {
        Some(FamilyEnd::LegCollapses)
    } else if g.step.min_normal_force < -0.01 * weight {
        Some(FamilyEnd::ContactLost)
    } else {
        None
    }
}

/// `Π (μᵢ − 1)` over the multipliers of `g` but the one nearest 1 (the family's own): its
/// sign changes where another multiplier crosses +1.
pub fn branch_test(g: &Gait) -> f64 {
    let dist = |m: &(f64, f64)| (m.0 - 1.0).hypot(m.1);
    let Some(unit) = (0..g.multipliers.len())
        .min_by(|&a, &b| dist(&g.multipliers[a]).total_cmp(&dist(&g.multipliers[b])))
    else {
        return f64::NAN;
    };
    let (mut re, mut im) = (1.0_f64, 0.0_f64);
    for (k, &(mr, mi)) in g.multipliers.iter().enumerate() {
        if k != unit {
            let (a, b) = (mr - 1.0, mi);
            (re, im) = (re * a - im * b, re * b + im * a);
        }
    }
    re
}

/// The unit null vector of `∂P/∂x − I` (its smallest right singular vector), or `None` if the
/// SVD fails.
pub fn tangent(jacobian: &DMatrix<f64>) -> Option<DVector<f64>> {
    let n = jacobian.nrows();
    let a = Mat::<f64>::from_fn(n, n, |i, j| {
        jacobian[(i, j)] - if i == j { 1.0 } else { 0.0 }
    });
    let svd = a.svd().ok()?;
    // faer orders the singular values from the largest
    let v = svd.V();
    let t = DVector::from_fn(n, |i, _| v[(i, n - 1)]);
    let norm = t.norm();
    (norm.is_finite() && norm > 0.0).then(|| t / norm)
}

/// The least-squares solution of the bordered system `[J − I; tᵀ] Δx = −r`.
fn bordered_step(jacobian: &DMatrix<f64>, t: &DVector<f64>, r: &DVector<f64>) -> DVector<f64> {
    let n = jacobian.nrows();
    let a = Mat::<f64>::from_fn(n + 1, n, |i, j| {
        if i < n {
            jacobian[(i, j)] - if i == j { 1.0 } else { 0.0 }
        } else {
            t[j]
        }
    });
    let b = Mat::<f64>::from_fn(n + 1, 1, |i, _| -r[i]);
    let dx = a.qr().solve_lstsq(&b);
    DVector::from_fn(n, |i, _| dx[(i, 0)])
}

impl dyn SectionMap + '_ {
    /// Follows the family through `start` along its curve, towards increasing speed if
    /// `faster` (else decreasing; along a family of constant speed, increasing energy), until
    /// it ends ([`ArcEnd`]). `progress` sees each gait found.
    pub fn continue_arclength(
        &self,
        start: &Gait,
        faster: bool,
        o: &ArclengthOptions,
        opts: &SearchOptions,
        progress: impl FnMut(&Gait),
    ) -> Arc {
        let mut arc = Arc {
            gaits: vec![start.clone()],
            arclength: vec![0.0],
            end: ArcEnd::MaxPoints,
            folds: Vec::new(),
            branch_points: Vec::new(),
        };
        let Some(mut t) = tangent(&start.jacobian) else {
            arc.end = ArcEnd::Stalled;
            return arc;
        };
        // orient: the speed's (or the energy's) change along t
        let sign = match self.jacobian_with(&start.x, opts) {
            Ok((_, dv, _)) if dv.dot(&t).abs() > 1e-9 => dv.dot(&t),
            _ => self.energy_slope(start, &t, opts),
        };
        if (sign > 0.0) != faster {
            t = -t;
        }
        self.continue_along(start, t, o, opts, progress)
    }

    /// `SectionMap::continue_arclength` from `start` with the first tangent `t` given (a
    /// branch switch starts along the new branch's direction, not the old family's).
    pub fn continue_along(
        &self,
        start: &Gait,
        mut t: DVector<f64>,
        o: &ArclengthOptions,
        opts: &SearchOptions,
        mut progress: impl FnMut(&Gait),
    ) -> Arc {
        let weight = self.weight();
        let mut arc = Arc {
            gaits: vec![start.clone()],
            arclength: vec![0.0],
            end: ArcEnd::MaxPoints,
            folds: Vec::new(),
            branch_points: Vec::new(),
        };
        t /= t.norm();
        let mut h = o.step;
        let mut last_speed_change = 0.0_f64;
        while arc.gaits.len() < o.max_points {
            let last = arc.gaits.last().expect("the start is there");
            let x0 = DVector::from_column_slice(&last.x);
            let predicted = &x0 + &t * h;
            match self.correct(&predicted, &t, o, opts) {
                Some(g) => {
                    let Some(mut t_new) = tangent(&g.jacobian) else {
                        arc.end = ArcEnd::Stalled;
                        break;
                    };
                    if t_new.dot(&t) < 0.0 {
                        t_new = -t_new;
                    }
                    // along a family of constant speed (hops in place) the speed only
                    // jitters at the search's precision: no folds there
                    let dv = g.step.speed - last.step.speed;
                    if dv.abs() > FOLD_SPEED_CHANGE {
                        if dv * last_speed_change < 0.0 {
                            arc.folds.push(last.step.speed);
                        }
                        last_speed_change = dv;
                    }
                    if branch_test(&g) * branch_test(last) < 0.0 {
                        arc.branch_points.push(arc.gaits.len());
                    }
                    let s = arc.arclength.last().copied().unwrap_or(0.0)
                        + (DVector::from_column_slice(&g.x) - &x0).norm();
                    progress(&g);
                    let end = hard_end(&g, weight);
                    arc.gaits.push(g);
                    arc.arclength.push(s);
                    t = t_new;
                    if let Some(end) = end {
                        arc.end = ArcEnd::Family(end);
                        break;
                    }
                    h = (h * 1.5).min(o.step);
                }
                None => {
                    h /= 2.0;
                    if h < o.min_step {
                        let lim = self.limits();
                        arc.end = if last.step.flight_duration >= 0.99 * lim.max_flight
                            || last.step.stance_duration >= 0.99 * lim.max_stance
                        {
                            ArcEnd::PhaseTimeLimit
                        } else {
                            // the steps beyond fail: near a physical end, name it
                            match FamilyEnd::of(last, weight) {
                                FamilyEnd::Stalled => ArcEnd::Stalled,
                                e => ArcEnd::Family(e),
                            }
                        };
                        break;
                    }
                }
            }
        }
        arc
    }

    /// The whole family through `start` followed along its curve both ways
    /// (`SectionMap::continue_arclength`), as a [`crate::gaits::poincare::Family`] in the order of the
    /// curve (slower end first), with the folds and the branch points found on the way, and
    /// the families that meet it there (`SectionMap::switch_branch`, each followed along
    /// its curve away from the branch point; one level: their own branch points are
    /// reported, not followed). An end that is not a physical one counts as
    /// [`FamilyEnd::Stalled`] in the family; [`ArcFamily::ends`] says what it was.
    pub fn family_arclength(
        &self,
        start: &Gait,
        o: &ArclengthOptions,
        opts: &SearchOptions,
        mut progress: impl FnMut(&Gait),
    ) -> ArcFamily {
        let down = self.continue_arclength(start, false, o, opts, &mut progress);
        let up = self.continue_arclength(start, true, o, opts, &mut progress);
        let end = |a: &Arc| match a.end {
            ArcEnd::Family(e) => e,
            _ => FamilyEnd::Stalled,
        };
        let (low_end, high_end) = (end(&down), end(&up));
        let ends = [down.end, up.end];
        let mut folds = down.folds.clone();
        folds.extend(&up.folds);
        let mut branches = Vec::new();
        let mut branch_points = Vec::new();
        for arc in [&down, &up] {
            for &i in &arc.branch_points {
                let near = &arc.gaits[i];
                branch_points.push([near.step.speed, near.step.energy_start]);
                let Some(t) = tangent(&near.jacobian) else {
                    continue;
                };
                for (g, dir) in self.switch_branch(near, &t, BRANCH_STEP, o, opts) {
                    progress(&g);
                    let arc = self.continue_along(&g, dir, o, opts, &mut progress);
                    branches.push(Branch {
                        at: [near.step.speed, near.step.energy_start],
                        arc,
                    });
                }
            }
        }
        let mut gaits: Vec<Gait> = down.gaits.into_iter().skip(1).rev().collect();
        gaits.extend(up.gaits);
        ArcFamily {
            family: crate::gaits::poincare::Family {
                gaits,
                low_end,
                high_end,
            },
            folds,
            ends,
            branch_points,
            branches,
        }
    }

    /// The gaits of the other family through a branch point next to `near` (a gait of a
    /// family where a second multiplier is close to +1, `t` that family's tangent): from
    /// `near` a step of `h` each way along the eigenvector of that multiplier (made
    /// orthogonal to `t`), each corrected with it as the bordered row. A gait counts when it
    /// lies off the old family (further than `h / 4` from `near` along the new direction).
    /// Returns each gait found with the direction to continue it in.
    pub fn switch_branch(
        &self,
        near: &Gait,
        t: &DVector<f64>,
        h: f64,
        o: &ArclengthOptions,
        opts: &SearchOptions,
    ) -> Vec<(Gait, DVector<f64>)> {
        let Ok(modes) = crate::numerics::floquet::floquet_modes(&near.jacobian) else {
            return Vec::new();
        };
        let t = t / t.norm();
        // the real mode nearest +1 whose direction is not the family's own
        let candidate = modes
            .iter()
            .filter(|m| m.multiplier_im == 0.0)
            .filter_map(|m| {
                let v = DVector::from_column_slice(&m.right_re);
                let w = &v - &t * t.dot(&v);
                (w.norm() > 0.5 * v.norm()).then(|| ((m.multiplier_re - 1.0).abs(), w))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let Some((_, w)) = candidate else {
            return Vec::new();
        };
        let w = &w / w.norm();
        let x0 = DVector::from_column_slice(&near.x);
        let mut out = Vec::new();
        for sign in [1.0, -1.0] {
            let dir = &w * sign;
            let predicted = &x0 + &dir * h;
            if let Some(g) = self.correct(&predicted, &dir, o, opts) {
                let off = (DVector::from_column_slice(&g.x) - &x0).dot(&dir);
                if off > 0.25 * h {
                    out.push((g, dir));
                }
            }
        }
        out
    }

    /// The sign of the energy's change along `t` at `g` (one step each way).
    fn energy_slope(&self, g: &Gait, t: &DVector<f64>, opts: &SearchOptions) -> f64 {
        let e = |s: f64| {
            let x: Vec<f64> = g.x.iter().zip(t.iter()).map(|(a, b)| a + s * b).collect();
            self.apply(&x).map_or(f64::NAN, |st| st.energy_start)
        };
        let h = opts.fd_step.max(1e-6);
        e(h) - e(-h)
    }

    /// Gauss–Newton on the bordered system from `predicted`; the gait if it converges.
    fn correct(
        &self,
        predicted: &DVector<f64>,
        t: &DVector<f64>,
        o: &ArclengthOptions,
        opts: &SearchOptions,
    ) -> Option<Gait> {
        let n = predicted.len();
        let mut x = predicted.clone();
        let scale = 1.0 + predicted.norm();
        let stall = (STALL_FACTOR * opts.residual_tol).max(100.0 * self.rtol() * scale);
        let mut previous = f64::INFINITY;
        for iterations in 0..=o.max_corrections {
            let (jac, _, step) = self.jacobian_with(x.as_slice(), opts).ok()?;
            let mut r = DVector::zeros(n + 1);
            for i in 0..n {
                r[i] = step.x_next[i] - x[i];
            }
            r[n] = t.dot(&(&x - predicted));
            let norm = r.norm();
            if !norm.is_finite() {
                return None;
            }
            let done = norm <= opts.residual_tol || (norm >= 0.5 * previous && norm <= stall);
            if done {
                let residual = r.rows(0, n).norm();
                return Some(Gait::new(
                    x.iter().copied().collect(),
                    residual,
                    step,
                    jac,
                    iterations,
                ));
            }
            if iterations == o.max_corrections {
                return None;
            }
            previous = norm;
            let dx = bordered_step(&jac, t, &r);
            if !dx.iter().all(|v| v.is_finite()) {
                return None;
            }
            x += dx;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tangent_is_the_null_vector_of_j_minus_i() {
        // J − I = diag(2, 0, −1) rotated: its null vector is the rotated e2
        let c = 0.6_f64;
        let s = 0.8_f64;
        let rot = DMatrix::from_row_slice(3, 3, &[c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0]);
        let d = DMatrix::from_diagonal(&DVector::from_vec(vec![2.0, 0.0, -1.0]));
        let j = &rot * d * rot.transpose() + DMatrix::identity(3, 3);
        let t = tangent(&j).unwrap();
        let e = DVector::from_vec(vec![-s, c, 0.0]);
        assert!((t.dot(&e).abs() - 1.0).abs() < 1e-12, "{t}");
    }

    #[test]
    fn the_bordered_step_solves_a_consistent_system_exactly() {
        // [J − I; tᵀ] Δx = −r with r made from a known Δx
        let j = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]);
        let t = DVector::from_vec(vec![1.0, 0.0]);
        let want = DVector::from_vec(vec![0.3, -0.2]);
        let a = DMatrix::from_row_slice(3, 2, &[0.0, 1.0, 0.0, 0.0, 1.0, 0.0]);
        let r = -(a * &want);
        let dx = bordered_step(&j, &t, &r);
        assert!((dx - want).norm() < 1e-14);
    }
}
