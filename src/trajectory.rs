//! Recorded trajectories of the paper's biped in world coordinates, and their CSV form.
//!
//! Every accepted integration step contributes its end point and `per_step` interior
//! points of its interpolant: time, phase, coordinates and velocities, and the world
//! positions of the hip, both ankles and the centre of mass, and the total energy.

use crate::hybrid::{PhaseKind, Recorder, Sample};
use crate::models::telescopic_biped::{flight, stance, Model};
use nalgebra::{SVector, Vector2};
use std::fmt::Write as _;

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
    /// World positions: hip, ankle of leg 1, ankle of leg 2, centre of mass.
    pub points: [Vector2<f64>; 4],
    /// Total energy, J.
    pub energy: f64,
    /// Absolute angle and rate of physical leg 1 (the run's first stance leg), rad and rad/s.
    pub leg1: [f64; 2],
}

/// Collects [`Row`]s for the biped.
pub struct BipedTrajectory<'a> {
    model: &'a Model,
    /// Interior samples per integrator step (besides its end).
    pub per_step: usize,
    /// The rows so far.
    pub rows: Vec<Row>,
    /// Whether leg labels are swapped relative to the run's start (they swap at each touchdown).
    pub swapped: bool,
}

impl<'a> BipedTrajectory<'a> {
    /// An empty trajectory.
    pub fn new(model: &'a Model, per_step: usize) -> Self {
        BipedTrajectory {
            model,
            per_step,
            rows: Vec::new(),
            swapped: false,
        }
    }

    fn push_stance(&mut self, t: f64, origin: f64, y: &SVector<f64, 6>) {
        let q = y.fixed_rows::<3>(0).into_owned();
        let qd = y.fixed_rows::<3>(3).into_owned();
        let pos = |name: &str| {
            let i = stance::POINTS.iter().position(|p| *p == name).unwrap();
            stance::position(self.model, &q, i).unwrap() + Vector2::new(origin, 0.0)
        };
        let (a1, a2) = (pos("ankle1"), pos("ankle2"));
        let (l1, l2) = if self.swapped { (a2, a1) } else { (a1, a2) };
        let energy =
            stance::kinetic_energy(self.model, &q, &qd) + stance::potential_energy(self.model, &q);
        let leg1 = if self.swapped {
            [q[0] + q[1], qd[0] + qd[1]]
        } else {
            [q[0], qd[0]]
        };
        self.rows.push(Row {
            t,
            phase: PhaseKind::Stance,
            q: q.iter().copied().collect(),
            qd: qd.iter().copied().collect(),
            points: [pos("hip"), l1, l2, pos("com")],
            energy,
            leg1,
        });
    }

    fn push_flight(&mut self, t: f64, origin: f64, y: &SVector<f64, 8>) {
        let q = y.fixed_rows::<4>(0).into_owned();
        let qd = y.fixed_rows::<4>(4).into_owned();
        let pos = |name: &str| {
            let i = flight::POINTS.iter().position(|p| *p == name).unwrap();
            flight::position(self.model, &q, i).unwrap() + Vector2::new(origin, 0.0)
        };
        let (a1, a2) = (pos("ankle1"), pos("ankle2"));
        let (l1, l2) = if self.swapped { (a2, a1) } else { (a1, a2) };
        let energy =
            flight::kinetic_energy(self.model, &q, &qd) + flight::potential_energy(self.model, &q);
        let leg1 = if self.swapped {
            [q[0] + q[1], qd[0] + qd[1]]
        } else {
            [q[0], qd[0]]
        };
        self.rows.push(Row {
            t,
            phase: PhaseKind::Flight,
            q: q.iter().copied().collect(),
            qd: qd.iter().copied().collect(),
            points: [pos("hip"), l1, l2, pos("com")],
            energy,
            leg1,
        });
    }

    /// The CSV text: one header line, then one line per row. Leg 1 and leg 2 are the
    /// physical legs of the run's first stance (labels in `q` follow the paper: leg 1 stands).
    pub fn csv(&self) -> String {
        let mut s = String::from("t,phase,q1,q2,b,x_cm,y_cm,q1_dot,q2_dot,b_dot,x_cm_dot,y_cm_dot,hip_x,hip_y,foot1_x,foot1_y,foot2_x,foot2_y,com_x,com_y,energy,leg1_angle,leg1_rate\n");
        for r in &self.rows {
            let (q, qd): (Vec<String>, Vec<String>) = match r.phase {
                PhaseKind::Stance => (
                    vec![
                        r.q[0].to_string(),
                        r.q[1].to_string(),
                        r.q[2].to_string(),
                        String::new(),
                        String::new(),
                    ],
                    vec![
                        r.qd[0].to_string(),
                        r.qd[1].to_string(),
                        r.qd[2].to_string(),
                        String::new(),
                        String::new(),
                    ],
                ),
                PhaseKind::Flight => (
                    vec![
                        r.q[0].to_string(),
                        r.q[1].to_string(),
                        String::new(),
                        r.q[2].to_string(),
                        r.q[3].to_string(),
                    ],
                    vec![
                        r.qd[0].to_string(),
                        r.qd[1].to_string(),
                        String::new(),
                        r.qd[2].to_string(),
                        r.qd[3].to_string(),
                    ],
                ),
            };
            let phase = if r.phase == PhaseKind::Stance {
                "stance"
            } else {
                "flight"
            };
            let pts: Vec<String> = r
                .points
                .iter()
                .flat_map(|p| [p.x.to_string(), p.y.to_string()])
                .collect();
            let _ = writeln!(
                s,
                "{},{phase},{},{},{},{},{},{}",
                r.t,
                q.join(","),
                qd.join(","),
                pts.join(","),
                r.energy,
                r.leg1[0],
                r.leg1[1]
            );
        }
        s
    }
}

impl Recorder<6, 8> for BipedTrajectory<'_> {
    fn stance(&mut self, s: &Sample<'_, 6>) {
        let n = self.per_step + 1;
        for k in 1..=n {
            let t = s.dense.t0 + s.dense.h * k as f64 / n as f64;
            self.push_stance(s.phase_start + t, s.origin_x, &s.dense.at(t));
        }
    }
    fn flight(&mut self, s: &Sample<'_, 8>) {
        let n = self.per_step + 1;
        for k in 1..=n {
            let t = s.dense.t0 + s.dense.h * k as f64 / n as f64;
            self.push_flight(s.phase_start + t, s.origin_x, &s.dense.at(t));
        }
    }
}
