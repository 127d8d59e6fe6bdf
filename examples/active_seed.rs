//! A rough seed for `stride optimize --from` at a speed the family of optimal gaits does not
//! reach from the passive gaits: the paper's robot at 10 m/s.
//!
//! The seed is a stance under a designed motion, turned into an input schedule by the
//! generated stance dynamics (`M q̈ + h q̇ + G = B u`): the swing leg's absolute angle follows a
//! cubic from its touchdown angle and rate to a chosen angle and rate at takeoff (the hip
//! torque realizes it), the ankle torque and the leg force are constants, and the stance
//! leg's angle and length move as the dynamics make them. A Levenberg–Marquardt search on the
//! design's nine numbers (lean, touchdown velocity, swing duration, the swing's end, the
//! touchdown's leg rate, the force and the ankle torque) brings the step close to periodic at
//! the speed. What comes out is a start, not a gait: `stride optimize --from` solves from it
//! (under loose path constraints first) and re-simulates the result.
//!
//! ```sh
//! cargo run --release --example active_seed -- 10 > seed10.json
//! stride optimize --speed 10 --passive-flight --from seed10.json
//! ```

use nalgebra::{DMatrix, DVector, Matrix3, SVector, Vector3};
use std::f64::consts::FRAC_PI_2;
use stride::active::optimize::Start;
use stride::active::schedule::Schedule;
use stride::catalog::RobotHandle;
use stride::codegen_api::{ModelParams, Phase};
use stride::models::telescopic_biped::{stance, Model};

/// Nodes of the seed's schedule.
const NODES: usize = 17;
/// Integration steps of the designed stance per node interval.
const SUBSTEPS: usize = 20;

/// The cubic Hermite from `(p0, v0)` at 0 to `(p1, v1)` at `t1`: value, rate and acceleration at `t`.
fn hermite(t: f64, t1: f64, (p0, v0): (f64, f64), (p1, v1): (f64, f64)) -> [f64; 3] {
    let s = t / t1;
    let (a, b) = (p1 - p0 - v0 * t1, (v1 - v0) * t1);
    // p(s) = p0 + v0 t1 s + (3a − b) s² + (b − 2a) s³
    let (c2, c3) = (3.0 * a - b, b - 2.0 * a);
    [
        p0 + v0 * t1 * s + c2 * s * s + c3 * s.powi(3),
        v0 + (2.0 * c2 * s + 3.0 * c3 * s * s) / t1,
        (2.0 * c2 + 6.0 * c3 * s) / (t1 * t1),
    ]
}

/// The design: `[lean, vx, vy, swing duration, swing end (from the vertical), swing end rate,
/// touchdown leg rate q2_dot, leg force, ankle torque]`.
type Design = [f64; 9];

/// The start the design gives: the touchdown state and the schedule that realizes the motion.
fn start_of(model: &Model, p: &Design) -> Option<Start> {
    let value = |name: &str| {
        Model::PARAM_NAMES
            .iter()
            .position(|n| *n == name)
            .map(|i| model.values()[i])
    };
    let (a, b0) = (value("a")?, value("b0")?);
    let [lean, vx, vy, ts, swing_end, swing_rate, q2d0, force, ankle] = *p;
    let l = a + b0;
    // the hip's velocity (vx, vy) over the foot, as leg rate and length rate
    let q1d0 = -(lean.sin() * vy + lean.cos() * vx) / l;
    let bd0 = -lean.sin() * vx + lean.cos() * vy;
    let x = vec![FRAC_PI_2 + lean, -2.0 * lean, q1d0, q2d0, bd0];
    let swing = |t: f64| {
        hermite(
            t.min(ts),
            ts,
            (FRAC_PI_2 - lean, q1d0 + q2d0),
            (FRAC_PI_2 + swing_end, swing_rate),
        )
    };
    // y = (q1, b, q1_dot, b_dot): (q1_ddot, b_ddot, hip torque) from the stance dynamics
    let solve = |t: f64, y: [f64; 4]| -> Option<[f64; 3]> {
        let [ph, phd, phdd] = swing(t);
        let q = SVector::<f64, 3>::new(y[0], ph - y[0], y[1]);
        let qd = SVector::<f64, 3>::new(y[2], phd - y[2], y[3]);
        let d = stance::Phase::dynamics(model, &q, &qd);
        let rhs: Vector3<f64> = d.input.column(0) * ankle + d.input.column(2) * force
            - d.mass.column(1) * phdd
            - d.coriolis * qd
            - d.gravity;
        let m = Matrix3::from_columns(&[
            d.mass.column(0) - d.mass.column(1),
            d.mass.column(2).into_owned(),
            -d.input.column(1),
        ]);
        let z = m.lu().solve(&rhs)?;
        Some([z[0], z[1], z[2]])
    };
    let rate = |t: f64, y: [f64; 4]| solve(t, y).map(|z| [y[2], y[3], z[0], z[1]]);
    let add = |y: [f64; 4], k: [f64; 4], c: f64| std::array::from_fn(|i| y[i] + c * k[i]);
    let horizon = 0.98 * ts;
    let h = horizon / ((NODES - 1) * SUBSTEPS) as f64;
    let (mut y, mut t, mut stance) = ([x[0], b0, q1d0, bd0], 0.0, Vec::new());
    for k in 0..NODES {
        stance.extend([ankle, solve(t, y)?[2], force]);
        if k + 1 == NODES {
            break;
        }
        for _ in 0..SUBSTEPS {
            let k1 = rate(t, y)?;
            let k2 = rate(t + 0.5 * h, add(y, k1, 0.5 * h))?;
            let k3 = rate(t + 0.5 * h, add(y, k2, 0.5 * h))?;
            let k4 = rate(t + h, add(y, k3, h))?;
            y = std::array::from_fn(|i| {
                y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            });
            t += h;
        }
    }
    Some(Start {
        x,
        schedule: Schedule {
            horizon,
            nodes: NODES,
            stance_inputs: 3,
            stance,
            flight: vec![0.0],
        },
    })
}

/// The seed at `speed`: the design searched from a first guess (a 0.49 rad lean, a leg force of
/// 190 N) until the step under it is close to periodic at `speed`, or no search step helps.
pub fn seed(speed: f64) -> Result<Start, String> {
    let robot = RobotHandle::load("telescopic_biped").map_err(|e| e.to_string())?;
    let map = robot.active();
    let model = Model::default();
    let first: Design = [0.49, speed, -0.6, 0.13, 0.6, -2.0, 0.0, 190.0, 0.0];
    // residuals: periodicity, speed, a flight of at least 40 ms, a touchdown at 0.5 m/s or
    // more, the hip torque's peak under 90 N m, and a light pull towards the first guess
    let residual = |p: &Design| -> Option<Vec<f64>> {
        let s = start_of(&model, p)?;
        let c = map.check(&s.x, &s.schedule, 20).ok()?;
        let mut r: Vec<f64> = c.x_next.iter().zip(&s.x).map(|(a, b)| a - b).collect();
        r.push(c.step_length / (c.stance_duration + c.flight_duration) - speed);
        r.push(10.0 * (0.04 - c.flight_duration).max(0.0));
        r.push(10.0 * (0.5 - c.touchdown_speed).max(0.0));
        let hip = c.stance.iter().map(|s| s.u[1].abs()).fold(0.0, f64::max);
        r.push(0.01 * (hip - 90.0).max(0.0));
        r.extend(p.iter().zip(&first).map(|(a, b)| 1e-3 * (a - b)));
        Some(r)
    };
    let mut p = first;
    let mut r = residual(&p).ok_or("the first guess's step fails")?;
    let mut lambda = 1e-2;
    for _ in 0..300 {
        let jac = jacobian(&residual, &p, &r).ok_or("the search's differences fail")?;
        let rv = DVector::from_vec(r.clone());
        let (g, jtj) = (jac.transpose() * &rv, jac.transpose() * &jac);
        let mut better = None;
        for _ in 0..25 {
            let mut a = jtj.clone();
            for k in 0..p.len() {
                a[(k, k)] += lambda * (1e-6 + jtj[(k, k)]);
            }
            let Some(d) = a.lu().solve(&(-&g)) else { break };
            let q: Design = std::array::from_fn(|k| p[k] + d[k]);
            if let Some(rq) = residual(&q) {
                if rq.iter().map(|v| v * v).sum::<f64>() < rv.norm_squared() {
                    better = Some((q, rq));
                    lambda = (lambda * 0.3).max(1e-12);
                    break;
                }
            }
            lambda *= 4.0;
        }
        let Some((q, rq)) = better else { break };
        (p, r) = (q, rq);
        if r[..6].iter().all(|v| v.abs() < 1e-10) {
            break;
        }
    }
    let gap = r[..6].iter().map(|v| v.abs()).fold(0.0, f64::max);
    eprintln!("seed at {speed} m/s: design {p:.4?}, periodicity and speed off by {gap:.3e}");
    start_of(&model, &p).ok_or_else(|| "the design's stance fails".into())
}

/// Central differences of `residual` at `p` (one-sided where a side's step fails).
fn jacobian(
    residual: &impl Fn(&Design) -> Option<Vec<f64>>,
    p: &Design,
    r: &[f64],
) -> Option<DMatrix<f64>> {
    let mut j = DMatrix::zeros(r.len(), p.len());
    for k in 0..p.len() {
        let h = 1e-6 * p[k].abs().max(0.1);
        let (mut a, mut b) = (*p, *p);
        a[k] += h;
        b[k] -= h;
        let column: Vec<f64> = match (residual(&a), residual(&b)) {
            (Some(ra), Some(rb)) => ra
                .iter()
                .zip(&rb)
                .map(|(x, y)| (x - y) / (2.0 * h))
                .collect(),
            (Some(ra), None) => ra.iter().zip(r).map(|(x, y)| (x - y) / h).collect(),
            (None, Some(rb)) => r.iter().zip(&rb).map(|(x, y)| (x - y) / h).collect(),
            (None, None) => return None,
        };
        j.set_column(k, &DVector::from_vec(column));
    }
    Some(j)
}

#[allow(dead_code)]
fn main() {
    let speed: f64 = match std::env::args().nth(1).map(|s| s.parse()) {
        None => 10.0,
        Some(Ok(v)) if v > 0.0 && v <= 20.0 => v,
        Some(_) => {
            eprintln!("usage: active_seed [SPEED in (0, 20] m/s, default 10]");
            std::process::exit(2);
        }
    };
    match seed(speed).and_then(|s| serde_json::to_string_pretty(&s).map_err(|e| e.to_string())) {
        Ok(json) => println!("{json}"),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
