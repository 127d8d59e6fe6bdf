//! The passive-gait search on any robot's map, written once on `dyn SectionMap`: the
//! fixed point at a speed (Levenberg–Marquardt on `[P(x) − x; w (v(x) − v*)]`), the family by
//! speed continuation, the branches at a speed, the first gait of the speed scan, and the
//! symmetric seeds polished into gaits.

use crate::gaits::poincare::{
    damped_step, scan_speeds, Family, FamilyEnd, Gait, GaitError, SearchOptions, StepSummary,
    LONG_FLIGHT_SINKS, SHORT_FLIGHT_SINKS, STALL_FACTOR,
};
use crate::gaits::section::SectionMap;
use crate::gaits::symmetric::{distinct, SymmetricOptions};
use crate::sim::hybrid::Failure;
use nalgebra::{DMatrix, DVector};

impl dyn SectionMap + '_ {
    /// Finds a fixed point with forward speed `speed`, starting from `guess`.
    pub fn find_gait(
        &self,
        speed: f64,
        guess: &[f64],
        opts: &SearchOptions,
    ) -> Result<Gait, GaitError> {
        let n = guess.len();
        let mut x = guess.to_vec();
        let fail = |x: &[f64], failure: Failure| GaitError::StepFailed {
            x: x.to_vec(),
            failure,
        };
        let residual_vec = |s: &StepSummary, x: &[f64]| -> DVector<f64> {
            let mut r = DVector::zeros(n + 1);
            for i in 0..n {
                r[i] = s.x_next[i] - x[i];
            }
            r[n] = opts.speed_weight * (s.speed - speed);
            r
        };
        let mut step = self.apply(&x).map_err(|f| fail(&x, f))?;
        let mut r = residual_vec(&step, &x);
        let mut lambda = 1e-3;
        let mut iterations = 0;
        let mut stalled = false;
        while iterations < opts.max_iterations {
            let fixed_res = r.rows(0, n).norm();
            if fixed_res <= opts.residual_tol && r[n].abs() <= opts.residual_tol {
                break;
            }
            iterations += 1;
            let (jp, dv, _) = self.jacobian_with(&x, opts).map_err(|f| fail(&x, f))?;
            let mut jac = DMatrix::zeros(n + 1, n);
            for i in 0..n {
                for j in 0..n {
                    jac[(i, j)] = jp[(i, j)] - if i == j { 1.0 } else { 0.0 };
                }
            }
            for j in 0..n {
                jac[(n, j)] = opts.speed_weight * dv[j];
            }
            let trial = |xn: &[f64]| {
                let sn = self.apply(xn).ok()?;
                let rn = residual_vec(&sn, xn);
                Some((rn.norm(), (sn, rn)))
            };
            let improved = match damped_step(&jac, &r, &x, &mut lambda, 12, trial) {
                Some((xn, (sn, rn))) => {
                    x = xn;
                    step = sn;
                    r = rn;
                    true
                }
                None => false,
            };
            if !improved {
                stalled = true;
                break;
            }
        }
        let residual = r.rows(0, n).norm();
        // Where no step improves any more, the integrator's own error over a step is what
        // stops the residual: within STALL_FACTOR of the target, or of the integration's
        // accuracy (100 rtol (1 + |x|)), counts.
        let target = if stalled {
            let xn = x.iter().map(|v| v * v).sum::<f64>().sqrt();
            (STALL_FACTOR * opts.residual_tol).max(100.0 * self.rtol() * (1.0 + xn))
        } else {
            opts.residual_tol
        };
        if !(residual <= target && r[n].abs() <= target.max(1e-9)) {
            return Err(GaitError::NoConvergence {
                residual: r.norm(),
                iterations,
                x,
            });
        }
        let (jac, _, _) = self.jacobian_with(&x, opts).map_err(|f| fail(&x, f))?;
        Ok(Gait::new(x, residual, step, jac, iterations))
    }

    /// Continues the gait family from `start` towards speed `to`, in steps of at most `dv`
    /// (halved on failure, down to `dv / 64`), extrapolating each guess linearly from the
    /// last two gaits. Returns the gaits found, in order; the last one is as far as the
    /// family reaches towards `to`.
    pub fn continue_family(
        &self,
        start: &Gait,
        to: f64,
        dv: f64,
        opts: &SearchOptions,
        mut progress: impl FnMut(&Gait),
    ) -> Vec<Gait> {
        let dir = (to - start.step.speed).signum();
        let mut out: Vec<Gait> = vec![start.clone()];
        let mut h = dv.abs();
        let min_h = dv.abs() / 64.0;
        while (to - out.last().unwrap().step.speed) * dir > 1e-12 {
            let last = out.last().unwrap();
            let v0 = last.step.speed;
            let target = if (to - v0).abs() <= h {
                to
            } else {
                v0 + dir * h
            };
            let guess: Vec<f64> = if out.len() >= 2 {
                let prev = &out[out.len() - 2];
                let t = (target - v0) / (v0 - prev.step.speed);
                last.x
                    .iter()
                    .zip(&prev.x)
                    .map(|(a, b)| a + t * (a - b))
                    .collect()
            } else {
                last.x.clone()
            };
            // a continuation guess is close: if it needs many iterations, a smaller step is better
            let opts = &SearchOptions {
                max_iterations: opts.max_iterations.min(20),
                ..*opts
            };
            match self
                .find_gait(target, &guess, opts)
                .or_else(|_| self.find_gait(target, &last.x, opts))
            {
                Ok(g) => {
                    progress(&g);
                    out.push(g);
                    h = (h * 1.5).min(dv.abs());
                }
                Err(_) => {
                    h /= 2.0;
                    if h < min_h {
                        break;
                    }
                }
            }
        }
        out
    }

    /// A gait at `speed` from the best few seeds at that speed.
    pub fn gait_from_seeds(&self, speed: f64, opts: &SearchOptions) -> Option<Gait> {
        self.seeds_sinking(speed, &SHORT_FLIGHT_SINKS)
            .into_iter()
            .take(4)
            .find_map(|(_, x)| self.find_gait(speed, &x, opts).ok())
    }

    /// Every distinct passive gait at `speed` that the searches from the best `tries` seeds of
    /// both seed sets ([`SHORT_FLIGHT_SINKS`], [`LONG_FLIGHT_SINKS`]) converge to, ordered by
    /// flight duration (shortest first). Two gaits are the same when their section states
    /// differ by less than 1e-6 (relative to |x|). Empty if the robot declares no passive gait.
    pub fn branches_at(&self, speed: f64, tries: usize, opts: &SearchOptions) -> Vec<Gait> {
        use rayon::prelude::*;
        if !self.roles().passive_gait {
            return Vec::new();
        }
        let mut seeds: Vec<Vec<f64>> = Vec::new();
        for sinks in [&SHORT_FLIGHT_SINKS[..], &LONG_FLIGHT_SINKS[..]] {
            seeds.extend(
                self.seeds_sinking(speed, sinks)
                    .into_iter()
                    .take(tries)
                    .map(|(_, x)| x),
            );
        }
        let found: Vec<Gait> = seeds
            .par_iter()
            .filter_map(|x| self.find_gait(speed, x, opts).ok())
            .collect();
        let mut distinct: Vec<Gait> = Vec::new();
        for g in found {
            let scale = 1.0 + g.x.iter().map(|v| v * v).sum::<f64>().sqrt();
            let same = |o: &Gait| crate::sim::deviation::dist(&o.x, &g.x) < 1e-6 * scale;
            if !distinct.iter().any(same) {
                distinct.push(g);
            }
        }
        distinct.sort_by(|a, b| a.step.flight_duration.total_cmp(&b.step.flight_duration));
        distinct
    }

    /// The first gait found: at the model's default speed if it declares one, else scanning
    /// [`scan_speeds`]. Returns the speeds tried when none converges.
    pub fn any_gait(&self, opts: &SearchOptions) -> Result<Gait, Vec<f64>> {
        use rayon::prelude::*;
        if !self.roles().passive_gait {
            return Err(Vec::new());
        }
        let speeds: Vec<f64> = self
            .roles()
            .default_speed
            .into_iter()
            .chain(scan_speeds())
            .collect();
        speeds
            .par_iter()
            .find_map_first(|&v| self.gait_from_seeds(v, opts))
            .ok_or(speeds)
    }

    /// The whole family through `start`, continued both ways (steps of at most `dv`) until it
    /// ends, and why it ends at each side.
    pub fn family_through(
        &self,
        start: &Gait,
        dv: f64,
        opts: &SearchOptions,
        mut progress: impl FnMut(&Gait),
    ) -> Family {
        let weight = self.weight();
        let down = self.continue_family(start, 0.0, dv, opts, &mut progress);
        let up = self.continue_family(start, 1e3, dv, opts, &mut progress);
        let low_end = FamilyEnd::of(down.last().unwrap_or(start), weight);
        let high_end = FamilyEnd::of(up.last().unwrap_or(start), weight);
        let mut gaits: Vec<Gait> = down.into_iter().skip(1).rev().collect();
        gaits.extend(up);
        Family {
            gaits,
            low_end,
            high_end,
        }
    }

    /// Passive gaits symmetric about mid-stance ([`crate::gaits::symmetric`]): each start the
    /// shooting solves ([`SectionMap::symmetric_starts`]) checked and polished by the full
    /// fixed-point search at its own speed, and each gait's mirror image (the same gait run
    /// the other way) too; distinct (section states 1e-6 apart relative to |x|), slowest
    /// first. Empty for a robot without a mirror.
    pub fn symmetric_gaits(&self, o: &SymmetricOptions, opts: &SearchOptions) -> Vec<Gait> {
        use rayon::prelude::*;
        let found: Vec<Gait> = self
            .symmetric_starts(o)
            .into_par_iter()
            .filter_map(|x| {
                let speed = self.apply(&x).ok()?.speed;
                self.find_gait(speed, &x, opts).ok()
            })
            .collect();
        let mirrored: Vec<Gait> = found
            .par_iter()
            .filter_map(|g| {
                let x = self.mirror_image(&g.x)?;
                self.find_gait(-g.step.speed, &x, opts).ok()
            })
            .collect();
        let mut all = found;
        all.extend(mirrored);
        distinct(all)
    }
}
