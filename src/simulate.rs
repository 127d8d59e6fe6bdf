//! Multi-step runs of the paper's biped from a (deviated) section state, and deviations.
//!
//! A deviation `p` means `x0 = x* + δ` with `‖δ‖ = p·‖x*‖` (Euclidean norm on the section
//! state `x = [q1, q2, q̇1, q̇2, ḃ]`); by default `δ` points along `x*`.

use crate::gait::BipedMap;
use crate::hybrid::{Failure, Passive};
use crate::trajectory::BipedTrajectory;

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

/// Parses a deviation: `0.04`, `4%` and `4 %` all mean 4 %. Refuses negatives and non-numbers.
pub fn parse_deviation(s: &str) -> Result<f64, String> {
    let t = s.trim();
    let (num, scale) = match t.strip_suffix('%') {
        Some(n) => (n.trim(), 0.01),
        None => (t, 1.0),
    };
    let v: f64 = num.parse().map_err(|_| format!("`{s}` is not a deviation (write 0.04 or 4%)"))?;
    let v = v * scale;
    if !(v.is_finite() && v >= 0.0) {
        return Err(format!("a deviation must be a non-negative number, got `{s}`"));
    }
    Ok(v)
}

/// `x* + δ` with `‖δ‖ = p‖x*‖` along `x*`.
pub fn deviate_along(x_star: &[f64], p: f64) -> Vec<f64> {
    x_star.iter().map(|v| v * (1.0 + p)).collect()
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt()
}

/// Runs up to `steps` passive steps from `x0`, recording the trajectory.
pub fn run_passive(map: &BipedMap<'_>, x0: &[f64], x_star: &[f64], steps: usize, traj: &mut BipedTrajectory<'_>) -> Run {
    let robot = map.robot;
    let (mut q, mut qd) = map.state(x0);
    let (mut origin, mut t) = (0.0, 0.0);
    let mut out = Run { start: x0.to_vec(), start_error_norm: dist(x0, x_star), steps: Vec::new(), failure: None };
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
                traj.swapped = !traj.swapped;
            }
            Err(f) => {
                out.failure = Some(f);
                break;
            }
        }
    }
    out
}
