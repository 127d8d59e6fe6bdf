//! Multi-step passive runs of a robot from a (deviated) section state: how a passive gait's
//! instability shows (the paper's divergence run).

use crate::gaits::poincare::PoincareMap;
use crate::model::robot::Robot;
use crate::sim::deviation::dist;
use crate::sim::hybrid::{Failure, Passive};
use crate::sim::trajectory::Trajectory;

/// One completed step of a run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StepRecord {
    /// Step number, from 1.
    pub step: usize,
    /// Section state at the touchdown that ends the step.
    pub touchdown_state: Vec<f64>,
    /// ‖x_k − x*‖ at that touchdown.
    pub error_norm: f64,
    /// Stance duration, s.
    pub stance_duration: f64,
    /// Flight duration, s.
    pub flight_duration: f64,
    /// Step length, m.
    pub step_length: f64,
}

/// A run's steps and how it ended.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Run {
    /// Section state at the start.
    pub start: Vec<f64>,
    /// ‖x_0 − x*‖.
    pub start_error_norm: f64,
    /// The completed steps.
    pub steps: Vec<StepRecord>,
    /// The failure that ended the run early, if any.
    pub failure: Option<Failure>,
}

/// Runs up to `steps` passive steps from `x0`, recording the trajectory.
pub fn run_passive<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    x0: &[f64],
    x_star: &[f64],
    steps: usize,
    traj: &mut Trajectory<'_, R, NS, US, NF, UF>,
) -> Run
where
    R: Robot<NS, US, NF, UF>,
{
    let robot = map.robot;
    let (mut q, mut qd) = map.state(x0);
    let (mut origin, mut t) = (0.0, 0.0);
    let mut out = Run {
        start: x0.to_vec(),
        start_error_norm: dist(x0, x_star),
        steps: Vec::new(),
        failure: None,
    };
    for k in 1..=steps {
        match robot.step(q, qd, &mut Passive, origin, t, traj) {
            Ok(s) => {
                let x = map.section(&s.next.0, &s.next.1);
                out.steps.push(StepRecord {
                    step: k,
                    error_norm: dist(&x, x_star),
                    touchdown_state: x,
                    stance_duration: s.stance_duration,
                    flight_duration: s.flight_duration,
                    step_length: s.step_vector.x,
                });
                t += s.stance_duration + s.flight_duration;
                origin += s.step_vector.x;
                (q, qd) = s.next;
                traj.touchdown();
            }
            Err(f) => {
                out.failure = Some(f);
                break;
            }
        }
    }
    out
}
