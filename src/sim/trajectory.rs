//! Recorded trajectories of a running robot in world coordinates, and their CSV form.
//!
//! Every accepted integration step contributes its end point and `per_step` interior
//! points of its interpolant: time, phase, coordinates and velocities, the world position
//! of every named point under the run's first labeling (a touchdown swaps legs; the
//! recorder follows each physical point through the touchdown's relabeling), the total
//! energy, and the angle and rate of the first stance leg (from its foot to the fall point).

use crate::model::phase::{Event, Phase, PointKinematics};
use crate::model::robot::Robot;
use crate::sim::hybrid::{split, PhaseKind, Recorder, Sample};
use nalgebra::{SVector, Vector2};
use std::fmt::Write as _;
use std::marker::PhantomData;

/// One sample of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Time since the start of the run, s.
    pub t: f64,
    /// Stance or flight.
    pub phase: PhaseKind,
    /// Coordinates of that phase.
    pub q: Vec<f64>,
    /// Velocities of that phase.
    pub qd: Vec<f64>,
    /// World position of every point, in the phases' `POINTS` order under the run's first
    /// labeling (the physical points of the first stance).
    pub points: Vec<Vector2<f64>>,
    /// Total energy, J.
    pub energy: f64,
    /// Absolute angle and rate of the first stance's leg (foot to fall point), rad and rad/s.
    pub leg1: [f64; 2],
}

/// Collects [`Row`]s for a robot.
pub struct Trajectory<'a, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    model: &'a R::Model,
    /// Interior samples per integrator step (besides its end).
    pub per_step: usize,
    /// The rows so far.
    pub rows: Vec<Row>,
    /// `label[i]`: the current index of the point that was point `i` at the run's start.
    label: Vec<usize>,
    _r: PhantomData<fn() -> R>,
}

/// Angle from +x of `to − from`, and its rate.
fn angle_and_rate<const N: usize>(
    from: &PointKinematics<N>,
    to: &PointKinematics<N>,
    qd: &SVector<f64, N>,
) -> [f64; 2] {
    let d = to.position - from.position;
    let v = (to.jacobian - from.jacobian) * qd;
    [d.y.atan2(d.x), (d.x * v.y - d.y * v.x) / d.norm_squared()]
}

impl<'a, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    Trajectory<'a, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// An empty trajectory.
    pub fn new(model: &'a R::Model, per_step: usize) -> Self {
        Trajectory {
            model,
            per_step,
            rows: Vec::new(),
            label: (0..R::Stance::POINTS.len()).collect(),
            _r: PhantomData,
        }
    }

    /// Follows the touchdown's relabeling: call after each completed step.
    pub fn touchdown(&mut self) {
        let relabel = R::Touchdown::RELABEL;
        for l in &mut self.label {
            *l = relabel.get(*l).copied().unwrap_or(*l);
        }
    }

    fn row<P: Phase<N, U, Model = R::Model>, const N: usize, const U: usize>(
        &self,
        t: f64,
        phase: PhaseKind,
        origin: f64,
        q: SVector<f64, N>,
        qd: SVector<f64, N>,
    ) -> Row {
        let shift = Vector2::new(origin, 0.0);
        let points = self
            .label
            .iter()
            .map(|&i| {
                P::position(self.model, &q, i)
                    .map_or(Vector2::from_element(f64::NAN), |p| p + shift)
            })
            .collect();
        let foot = self.label[R::ROLES.stance_foot];
        let leg1 = match (
            P::point(self.model, &q, &qd, foot),
            P::point(self.model, &q, &qd, R::ROLES.fall_point),
        ) {
            (Some(f), Some(h)) => angle_and_rate(&f, &h, &qd),
            _ => [f64::NAN; 2],
        };
        Row {
            t,
            phase,
            q: q.iter().copied().collect(),
            qd: qd.iter().copied().collect(),
            points,
            energy: P::kinetic_energy(self.model, &q, &qd) + P::potential_energy(self.model, &q),
            leg1,
        }
    }

    /// The CSV text: a header line, then one line per row. Coordinates of both phases get
    /// a column each (empty in the other phase); points are named as at the run's start.
    pub fn csv(&self) -> String {
        let mut names: Vec<&str> = R::Stance::COORDINATES.to_vec();
        for c in R::Flight::COORDINATES {
            if !names.contains(&c) {
                names.push(c);
            }
        }
        let mut s = String::from("t,phase");
        for n in &names {
            let _ = write!(s, ",{n}");
        }
        for n in &names {
            let _ = write!(s, ",{n}_dot");
        }
        for p in R::Stance::POINTS {
            let _ = write!(s, ",{p}_x,{p}_y");
        }
        s.push_str(",energy,leg1_angle,leg1_rate\n");
        for r in &self.rows {
            let coords: &[&str] = match r.phase {
                PhaseKind::Stance => &R::Stance::COORDINATES,
                PhaseKind::Flight => &R::Flight::COORDINATES,
            };
            let cell = |vals: &[f64], n: &str| {
                coords
                    .iter()
                    .position(|c| *c == n)
                    .map_or(String::new(), |i| vals[i].to_string())
            };
            let _ = write!(s, "{},{}", r.t, r.phase);
            for n in &names {
                let _ = write!(s, ",{}", cell(&r.q, n));
            }
            for n in &names {
                let _ = write!(s, ",{}", cell(&r.qd, n));
            }
            for p in &r.points {
                let _ = write!(s, ",{},{}", p.x, p.y);
            }
            let _ = writeln!(s, ",{},{},{}", r.energy, r.leg1[0], r.leg1[1]);
        }
        s
    }
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> Recorder<NS, NF>
    for Trajectory<'_, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn stance(&mut self, s: &Sample<'_, NS>) {
        let n = self.per_step + 1;
        for k in 1..=n {
            let t = s.dense.t0 + s.dense.span * k as f64 / n as f64;
            let (q, qd) = split(&s.dense.at(t));
            let row = self.row::<R::Stance, NS, US>(
                s.phase_start + t,
                PhaseKind::Stance,
                s.origin_x,
                q,
                qd,
            );
            self.rows.push(row);
        }
    }
    fn flight(&mut self, s: &Sample<'_, NF>) {
        let n = self.per_step + 1;
        for k in 1..=n {
            let t = s.dense.t0 + s.dense.span * k as f64 / n as f64;
            let (q, qd) = split(&s.dense.at(t));
            let row = self.row::<R::Flight, NF, UF>(
                s.phase_start + t,
                PhaseKind::Flight,
                s.origin_x,
                q,
                qd,
            );
            self.rows.push(row);
        }
    }
}
