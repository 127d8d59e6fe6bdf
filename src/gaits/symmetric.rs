//! Seeds from the robot's symmetry: passive gaits that are time-reversal symmetric about
//! mid-stance, found by shooting from mid-stance states.
//!
//! A robot whose stance configuration mirrors about the vertical through the stance foot
//! ([`Mirror`]: each stance coordinate is either odd about the mid-stance pose, like the leg
//! angles, or even, like the spring coordinate) has a reversing symmetry
//! `R(q, q̇) = (S q, −S′ q̇)` of its passive stance: mirror and run time backwards. A
//! trajectory through a state fixed by `R` (odd coordinates at the mid-stance pose, even
//! coordinates' rates zero) is its own mirror image in time, so the stance before mid-stance
//! is the mirror of the stance after it. Shooting forward from such a state through takeoff,
//! flight and touchdown, the step repeats exactly when the stance state after touchdown equals
//! `R` of the state at takeoff: then `P(x*) = x*` with `x*` that touchdown state. At one hip
//! speed at mid-stance that leaves the even coordinates' values and the odd coordinates' rates
//! (for the paper's biped `b`, `q̇1`, `q̇2`, less one for the hip speed) as unknowns: a small,
//! well-conditioned least-squares problem (`SectionMap::symmetric_gaits`), whose solutions
//! seed the full fixed-point search (`SectionMap::find_gait`) that checks them.

use crate::gaits::poincare::{Gait, PoincareMap};
use crate::model::phase::Phase;
use crate::model::robot::Robot;
use nalgebra::{DMatrix, DVector, SVector, Vector2};

/// The mirror symmetry of a robot's stance: `S q = c + σ ∘ (q − c)` with `σᵢ = −1` for the
/// odd coordinates and `+1` for the even ones.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mirror<const NS: usize> {
    /// The mid-stance pose `c`: the model file's touchdown pose at zero lean, with the
    /// coordinates the touchdown fixes at their values.
    pub center: SVector<f64, NS>,
    /// Which coordinates change sign about `c` under the mirror.
    pub odd: [bool; NS],
    /// The odd coordinates that are also symmetric half a turn away (`c + π`: a swing leg
    /// pointing up at mid-stance, as in gaits with long flights): angles, whose differences
    /// count modulo 2π.
    pub turns: [bool; NS],
}

impl<const NS: usize> Mirror<NS> {
    /// `R(q, q̇)`: the mirror image run backwards in time.
    pub fn reverse(
        &self,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
    ) -> (SVector<f64, NS>, SVector<f64, NS>) {
        let mut q2 = *q;
        let mut qd2 = *qd;
        for i in 0..NS {
            if self.odd[i] {
                q2[i] = 2.0 * self.center[i] - q[i];
            } else {
                qd2[i] = -qd[i];
            }
        }
        (q2, qd2)
    }
}

/// Largest distance (m) between a mirrored point and its image for the stance to count as
/// mirror-symmetric.
pub const MIRROR_TOL: f64 = 1e-9;

/// The hip's horizontal speeds at mid-stance (m/s) that `SectionMap::symmetric_gaits`
/// shoots from by default. Negative ones count: in the gaits with long flights the swing leg
/// whirls past the stance leg (44 rad/s in a 2 m/s gait of the paper's robot with k = 4000
/// N/m) and the hip moves backwards at mid-stance while the robot runs forwards.
pub const HIP_SPEEDS: [f64; 14] = [
    -4.0, -2.0, -1.0, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0,
];

/// The energies (in units of `m g L`) that `SectionMap::symmetric_gaits` shoots at by
/// default: the paper's robot's 3 m/s gait has 1.21, its k = 4000 N/m gait with 2 s flights
/// 4.9.
pub const ENERGIES: [f64; 14] = [
    0.9, 1.0, 1.1, 1.2, 1.35, 1.5, 1.75, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.5,
];

/// The spring coordinate at mid-stance that seeds the shooting, as fractions of its value at
/// touchdown.
pub const SPRING_FRACTIONS: [f64; 10] = [0.12, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.88, 0.95];

/// The rates along the null-space directions after the first (whose rate the energy sets),
/// in units of the leg's pendulum rate √(g / L).
pub const RATES_COARSE: [f64; 5] = [-6.0, -2.0, 0.0, 2.0, 6.0];

/// Settings of the symmetric search.
#[derive(Clone, Debug, PartialEq)]
pub struct SymmetricOptions {
    /// Energies to shoot at, in units of `m g L` (the robot's weight times the hip's height
    /// at the mid-stance pose).
    pub energies: Vec<f64>,
    /// Best grid candidates per energy and pose that the least-squares solve starts from.
    pub starts_per_level: usize,
    /// Gauss–Newton iterations of that solve.
    pub max_iterations: usize,
}

impl Default for SymmetricOptions {
    /// [`ENERGIES`], the best 4 candidates per energy and pose, 20 iterations.
    fn default() -> Self {
        SymmetricOptions {
            energies: ENERGIES.to_vec(),
            starts_per_level: 4,
            max_iterations: 20,
        }
    }
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    PoincareMap<'_, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// The stance's mirror symmetry, if it has one: each coordinate is tried odd and even
    /// about the mid-stance pose, by whether every point of the stance phase (masses, named
    /// points, the centre of mass) lands on the mirror image (`x → −x` about the foot) of its
    /// partner; then all coordinates are moved at once as a check. `None` for a robot whose
    /// stance does not mirror (an asymmetric edit), or whose mid-stance pose does not.
    pub fn mirror(&self) -> Option<Mirror<NS>> {
        let model = &self.robot.model;
        let (is_fixed, fixed) = self.robot.section_fixed();
        let mut center = R::seed_pose(model, 0.0);
        for i in 0..NS {
            if is_fixed[i] {
                center[i] = fixed[i];
            }
        }
        // the phase's points (masses, named points, then the centre of mass)
        let points = R::Stance::POINTS.len() + 1;
        let positions = |q: &SVector<f64, NS>| -> Option<Vec<Vector2<f64>>> {
            let p: Vec<Vector2<f64>> = (0..points)
                .filter_map(|j| R::Stance::position(model, q, j))
                .collect();
            p.iter()
                .all(|v| v.x.is_finite() && v.y.is_finite())
                .then_some(p)
        };
        // every point of `a` has a partner in `b` at its mirror image (a toe's is the heel)
        let mirrored = |a: &[Vector2<f64>], b: &[Vector2<f64>]| {
            a.len() == b.len()
                && a.iter().all(|p| {
                    b.iter().any(|r| {
                        (p.x + r.x).abs() <= MIRROR_TOL * (1.0 + p.x.abs())
                            && (p.y - r.y).abs() <= MIRROR_TOL * (1.0 + p.y.abs())
                    })
                })
        };
        let base = positions(&center)?;
        if !mirrored(&base, &base) {
            return None;
        }
        let mut odd = [false; NS];
        let delta = 0.05;
        for i in 0..NS {
            let mut up = center;
            up[i] += delta;
            let mut down = center;
            down[i] -= delta;
            let (pu, pd) = (positions(&up)?, positions(&down)?);
            if mirrored(&pu, &pd) {
                odd[i] = true;
            } else if !mirrored(&pu, &pu) {
                return None;
            }
        }
        let mut turns = [false; NS];
        for i in (0..NS).filter(|&i| odd[i]) {
            let mut turned = center;
            turned[i] += std::f64::consts::PI;
            turns[i] = positions(&turned).is_some_and(|p| mirrored(&p, &p));
        }
        let mirror = Mirror { center, odd, turns };
        // every coordinate moved at once: the image of q must be the mirror of q
        let q: SVector<f64, NS> =
            SVector::from_fn(|i, _| center[i] + 0.03 * (1.0 + i as f64) * (-1f64).powi(i as i32));
        let (sq, _) = mirror.reverse(&q, &SVector::zeros());
        mirrored(&positions(&q)?, &positions(&sq)?).then_some(mirror)
    }

    /// The mid-stance poses of `m`: its centre and the centre with one of its angles
    /// half-turned ([`Mirror::turns`]), those with the fall point (the hip) above the ground.
    pub fn mid_stance_poses(&self, m: &Mirror<NS>) -> Vec<SVector<f64, NS>> {
        let turned = (0..NS).filter(|&i| m.turns[i]).map(|i| {
            let mut c = m.center;
            c[i] += std::f64::consts::PI;
            c
        });
        std::iter::once(m.center)
            .chain(turned)
            .filter(|c| {
                R::Stance::position(&self.robot.model, c, R::ROLES.fall_point)
                    .is_some_and(|p| p.y > 0.0)
            })
            .collect()
    }

    /// The section states of passive gaits symmetric about mid-stance, as the shooting solves
    /// them (the full search polishes them: [`crate::gaits::search`]). At each energy of `o` and each mid-stance
    /// pose, a grid of mid-stance states (the spring coordinate at [`SPRING_FRACTIONS`] of its
    /// touchdown value, the hip at each of [`HIP_SPEEDS`], the first null-space rate of the
    /// hip's Jacobian solved from the energy) is shot to the apex once each; the best few are
    /// solved by Levenberg–Marquardt with forward-difference Jacobians. Empty for a robot
    /// without a [`Mirror`].
    pub fn symmetric_starts(&self, o: &SymmetricOptions) -> Vec<Vec<f64>> {
        use rayon::prelude::*;
        let Some(mirror) = self.mirror() else {
            return Vec::new();
        };
        let poses = self.mid_stance_poses(&mirror);
        // energies in units of m g L, L the hip's height over the foot at touchdown
        let scale = poses
            .first()
            .and_then(|p| R::Stance::position(&self.robot.model, p, R::ROLES.fall_point))
            .map_or(f64::NAN, |h| {
                h.y * self.robot.total_mass() * self.robot.gravity()
            });
        if !scale.is_finite() {
            return Vec::new();
        }
        let jobs: Vec<(SVector<f64, NS>, f64)> = poses
            .iter()
            .flat_map(|&p| o.energies.iter().map(move |&e| (p, e * scale)))
            .collect();
        let lowest = jobs.first().map_or(f64::NAN, |j| j.1);
        let starts: Vec<(Level<NS>, Vec<f64>)> = jobs
            .par_iter()
            .flat_map_iter(|&(pose, energy)| {
                let mut c = self.symmetric_candidates(&mirror, pose, energy, lowest);
                c.truncate(o.starts_per_level);
                c.into_iter().map(|(_, l, u)| (l, u)).collect::<Vec<_>>()
            })
            .collect();
        starts
            .into_par_iter()
            .filter_map(|(level, u)| {
                let u = self.solve_symmetric(&level, u, o.max_iterations)?;
                self.symmetric_fixed_point(&level, &u)
            })
            .collect()
    }

    /// The section state of the mirror image of `x`: the mirror without the time reversal
    /// (every rate changes sign once more), the same motion run the other way.
    pub fn mirror_image(&self, x: &[f64]) -> Option<Vec<f64>> {
        let mirror = self.mirror()?;
        let (q, qd) = self.state(x);
        let (mq, mqd) = mirror.reverse(&q, &qd);
        Some(self.section(&mq, &(-mqd)))
    }

    /// The shooting problem at hip speed `v`: the odd rates that move the hip forward at `v`
    /// (least norm through its Jacobian) and the null space of that Jacobian.
    fn level(&self, m: &Mirror<NS>, pose: SVector<f64, NS>, v: f64) -> Option<Level<NS>> {
        let model = &self.robot.model;
        let odd: Vec<usize> = (0..NS).filter(|&i| m.odd[i]).collect();
        let zero = SVector::<f64, NS>::zeros();
        let hip = R::Stance::point(model, &pose, &zero, R::ROLES.fall_point)?;
        let foot = R::Stance::position(model, &pose, R::ROLES.stance_foot)?;
        let leg = (hip.position - foot).norm();
        if !(leg.is_finite() && leg > 0.0) {
            return None;
        }
        let j = DMatrix::from_fn(2, odd.len(), |r, c| hip.jacobian[(r, odd[c])]);
        let eig = (j.transpose() * &j).symmetric_eigen();
        let top = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
        let null_odd: Vec<DVector<f64>> = (0..odd.len())
            .filter(|&k| eig.eigenvalues[k].abs() <= 1e-9 * top.max(1e-300))
            .map(|k| eig.eigenvectors.column(k).into_owned())
            .collect();
        let base_odd = j.pseudo_inverse(1e-12).ok()? * DVector::from_vec(vec![v, 0.0]);
        let widen = |d: &DVector<f64>| {
            let mut full = SVector::<f64, NS>::zeros();
            for (k, &i) in odd.iter().enumerate() {
                full[i] = d[k];
            }
            full
        };
        Some(Level {
            mirror: *m,
            pose,
            base: widen(&base_odd),
            null: null_odd.iter().map(widen).collect(),
            unit: (self.robot.gravity() / leg).sqrt(),
            time_scale: (leg / self.robot.gravity()).sqrt(),
        })
    }

    /// The mid-stance state of unknowns `u` (the even coordinates, then the null-space
    /// coefficients of the rates).
    fn mid_stance(&self, l: &Level<NS>, u: &[f64]) -> (SVector<f64, NS>, SVector<f64, NS>) {
        let mut q = l.pose;
        let mut k = 0;
        for i in (0..NS).filter(|&i| !l.mirror.odd[i]) {
            q[i] = u[k];
            k += 1;
        }
        let mut qd = l.base;
        for n in &l.null {
            qd += n * u[k];
            k += 1;
        }
        (q, qd)
    }

    /// The symmetric residual at `u`: how far the flight's apex is from mirroring onto
    /// itself about the vertical through the centre of mass. Each point of the flight phase
    /// (masses, named points, the centre of mass) is paired with the point nearest its mirror
    /// image (the swing leg's with the other leg's); the residual lists, for each, the
    /// partner's position minus that image and its velocity minus the mirrored, reversed
    /// velocity `(vx, −vy)` (times √(L/g), to be commensurate).
    fn symmetric_residual(&self, l: &Level<NS>, u: &[f64]) -> Option<DVector<f64>> {
        let (q, qd) = self.mid_stance(l, u);
        let apex = self.robot.stance_to_apex(q, qd).ok()?;
        let model = &self.robot.model;
        let (fq, fqd) = apex.apex;
        let pts: Vec<(Vector2<f64>, Vector2<f64>)> = (0..R::Flight::POINTS.len() + 1)
            .filter_map(|j| {
                let k = R::Flight::point(model, &fq, &fqd, j)?;
                Some((k.position, k.jacobian * fqd))
            })
            .collect();
        let com = R::Flight::position(model, &fq, R::ROLES.com)?;
        let mut r = Vec::with_capacity(4 * pts.len());
        for (p, v) in &pts {
            let image = Vector2::new(2.0 * com.x - p.x, p.y);
            let (pp, pv) = pts
                .iter()
                .min_by(|a, b| (a.0 - image).norm().total_cmp(&(b.0 - image).norm()))?;
            let dp = pp - image;
            let dv = (pv - Vector2::new(v.x, -v.y)) * l.time_scale;
            r.extend([dp.x, dp.y, dv.x, dv.y]);
        }
        let r = DVector::from_vec(r);
        r.iter().all(|x| x.is_finite()).then_some(r)
    }

    /// The fixed point of a symmetric solution `u`: the section state of `R(takeoff state)`,
    /// where the stance before mid-stance starts.
    fn symmetric_fixed_point(&self, l: &Level<NS>, u: &[f64]) -> Option<Vec<f64>> {
        let (q, qd) = self.mid_stance(l, u);
        let apex = self.robot.stance_to_apex(q, qd).ok()?;
        let (rq, rqd) = l.mirror.reverse(&apex.takeoff.0, &apex.takeoff.1);
        let mut x = self.section(&rq, &rqd);
        // the section's angles as the touchdown would leave them: within half a turn of
        // the centre
        let turns = self.section_turns(&l.mirror);
        let c = self.section(&l.mirror.center, &SVector::zeros());
        for i in 0..x.len() {
            if turns[i] {
                let tau = std::f64::consts::TAU;
                x[i] -= tau * ((x[i] - c[i]) / tau).round();
            }
        }
        Some(x)
    }

    /// Which section components are angles counted modulo 2π ([`Mirror::turns`]).
    fn section_turns(&self, m: &Mirror<NS>) -> Vec<bool> {
        let mut q = SVector::<f64, NS>::zeros();
        for i in 0..NS {
            q[i] = if m.turns[i] { 1.0 } else { 0.0 };
        }
        self.section(&q, &SVector::zeros())
            .iter()
            .map(|&v| v == 1.0)
            .collect()
    }

    /// Grid starts at mid-stance `pose` with total energy `energy` (J), best first, each with
    /// its residual norm, its level and unknowns: the spring coordinate at
    /// [`SPRING_FRACTIONS`], the hip at each of [`HIP_SPEEDS`], the first null-space rate
    /// solved from the energy (both roots), the others on [`RATES_COARSE`].
    fn symmetric_candidates(
        &self,
        m: &Mirror<NS>,
        pose: SVector<f64, NS>,
        energy: f64,
        lowest: f64,
    ) -> Vec<(f64, Level<NS>, Vec<f64>)> {
        let model = &self.robot.model;
        let spring = R::ROLES.spring;
        let even_grids: Vec<Vec<f64>> = (0..NS)
            .filter(|&i| !m.odd[i])
            .map(|i| {
                if Some(i) == spring {
                    SPRING_FRACTIONS.iter().map(|f| f * m.center[i]).collect()
                } else {
                    vec![pose[i]]
                }
            })
            .collect();
        let even_combos: usize = even_grids.iter().map(Vec::len).product();
        let mut out = Vec::new();
        for &v in &HIP_SPEEDS {
            let Some(level) = self.level(m, pose, v) else {
                continue;
            };
            let Some((first, others)) = level.null.split_first() else {
                // no rate left to set the energy (a one-legged hopper): every spring value at
                // this hip speed, once
                if energy == lowest {
                    for e in 0..even_combos {
                        let u = grid_point(&even_grids, e);
                        if let Some(r) = self.symmetric_residual(&level, &u) {
                            out.push((r.norm(), level.clone(), u));
                        }
                    }
                }
                continue;
            };
            let rest_combos = RATES_COARSE.len().pow(others.len() as u32);
            for e in 0..even_combos {
                let u = grid_point(&even_grids, e);
                for k in 0..rest_combos {
                    let mut coef = vec![0.0];
                    let mut rest = k;
                    for _ in others {
                        coef.push(RATES_COARSE[rest % RATES_COARSE.len()] * level.unit);
                        rest /= RATES_COARSE.len();
                    }
                    let mut trial = u.clone();
                    trial.extend(&coef);
                    let (q, qd0) = self.mid_stance(&level, &trial);
                    // kinetic energy along the first null direction: A c² + B c + C
                    let ke = |c: f64| R::Stance::kinetic_energy(model, &q, &(qd0 + first * c));
                    let c0 = ke(0.0);
                    let (kp, km) = (ke(1.0), ke(-1.0));
                    let (qa, qb) = (0.5 * (kp + km) - c0, 0.5 * (kp - km));
                    let need = energy - R::Stance::potential_energy(model, &q) - c0;
                    let disc = qb * qb + 4.0 * qa * need;
                    if !(qa > 0.0 && disc >= 0.0) {
                        continue;
                    }
                    for root in [
                        (-qb + disc.sqrt()) / (2.0 * qa),
                        (-qb - disc.sqrt()) / (2.0 * qa),
                    ] {
                        let mut full = trial.clone();
                        full[u.len()] = root;
                        if let Some(r) = self.symmetric_residual(&level, &full) {
                            out.push((r.norm(), level.clone(), full));
                        }
                    }
                }
            }
        }
        out.sort_by(|a, b| a.0.total_cmp(&b.0));
        out
    }

    /// Levenberg–Marquardt on the symmetric residual from `u`; the solution if its residual
    /// falls under 1e-7 (relative to 1 + |u|).
    fn solve_symmetric(
        &self,
        l: &Level<NS>,
        mut u: Vec<f64>,
        max_iterations: usize,
    ) -> Option<Vec<f64>> {
        let n = u.len();
        let mut r = self.symmetric_residual(l, &u)?;
        let mut lambda = 1e-3;
        let scale = |u: &[f64]| 1.0 + u.iter().map(|x| x * x).sum::<f64>().sqrt();
        for _ in 0..max_iterations {
            if r.norm() <= 1e-10 * scale(&u) {
                break;
            }
            let mut jac = DMatrix::zeros(r.len(), n);
            for k in 0..n {
                let h = 1e-7 * u[k].abs().max(1.0);
                let mut up = u.clone();
                up[k] += h;
                let ru = self.symmetric_residual(l, &up)?;
                jac.set_column(k, &((ru - &r) / h));
            }
            let trial = |un: &[f64]| {
                let rn = self.symmetric_residual(l, un)?;
                Some((rn.norm(), rn))
            };
            let improved =
                match crate::gaits::poincare::damped_step(&jac, &r, &u, &mut lambda, 10, trial) {
                    Some((un, rn)) => {
                        u = un;
                        r = rn;
                        true
                    }
                    None => false,
                };
            if !improved {
                break;
            }
        }
        (r.norm() <= 1e-7 * scale(&u)).then_some(u)
    }
}

/// One shooting problem: the mirror, and the mid-stance rates at one hip speed.
#[derive(Clone, Debug)]
struct Level<const NS: usize> {
    mirror: Mirror<NS>,
    /// The mid-stance pose (the mirror's centre, or a half-turned one).
    pose: SVector<f64, NS>,
    /// The rates that move the hip forward at the level's speed (least norm).
    base: SVector<f64, NS>,
    /// The rates that do not move the hip (the Jacobian's null space).
    null: Vec<SVector<f64, NS>>,
    /// The scale of the null-space grid: the pendulum rate √(g / L) of the leg, rad/s.
    unit: f64,
    /// √(L / g), s: velocities times it compare with positions.
    time_scale: f64,
}

/// The `index`-th point of the product of `grids` (the first varying fastest).
fn grid_point(grids: &[Vec<f64>], index: usize) -> Vec<f64> {
    let mut rest = index;
    grids
        .iter()
        .map(|g| {
            let v = g[rest % g.len()];
            rest /= g.len();
            v
        })
        .collect()
}

/// `gaits` without repeats (section states within 1e-6 relative of each other), slowest first.
pub fn distinct(mut gaits: Vec<Gait>) -> Vec<Gait> {
    gaits.sort_by(|a, b| a.step.speed.total_cmp(&b.step.speed));
    let mut out: Vec<Gait> = Vec::new();
    for g in gaits {
        let scale = 1.0 + g.x.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !out
            .iter()
            .any(|o| crate::sim::deviation::dist(&o.x, &g.x) < 1e-6 * scale)
        {
            out.push(g);
        }
    }
    out
}
