//! The input schedule of an active step: each stance input piecewise linear in stance time
//! (hat functions on `nodes` equally spaced points of `[0, horizon]`, held at the last value
//! after it), each flight input constant over the flight.
//!
//! Piecewise linear in time, because its largest |u| is at a node (an actuator limit is a
//! bound on the coefficients), its kinks are known times (the variational equations split
//! there), and its integral of `uᵀ W u` is exact with a two-point Gauss rule per piece. Time
//! rather than a phase variable, because a time schedule is open loop: the step under it is
//! as smooth as a passive one, and its input has no state Jacobian to carry.

/// Stance and flight inputs of one step.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Schedule {
    /// The stance time of the last node, s; after it the stance input is held.
    pub horizon: f64,
    /// Nodes per stance input (at least 2).
    pub nodes: usize,
    /// Number of stance inputs.
    pub stance_inputs: usize,
    /// Stance coefficients, node-major: the value of input `i` at node `k` is
    /// `stance[k * stance_inputs + i]`.
    pub stance: Vec<f64>,
    /// The constant flight inputs.
    pub flight: Vec<f64>,
}

impl Schedule {
    /// Zero inputs (a passive step) on `nodes` nodes over `[0, horizon]`.
    pub fn zero(
        horizon: f64,
        nodes: usize,
        stance_inputs: usize,
        flight_inputs: usize,
    ) -> Schedule {
        Schedule {
            horizon,
            nodes: nodes.max(2),
            stance_inputs,
            stance: vec![0.0; nodes.max(2) * stance_inputs],
            flight: vec![0.0; flight_inputs],
        }
    }

    /// Whether it is a schedule of a robot with `stance_inputs` and `flight_inputs`: at least
    /// two nodes, and as many coefficients as its nodes and inputs ask.
    pub fn fits(&self, stance_inputs: usize, flight_inputs: usize) -> bool {
        self.nodes >= 2
            && self.stance_inputs == stance_inputs
            && self.stance.len() == self.nodes * stance_inputs
            && self.flight.len() == flight_inputs
    }

    /// Whether its horizon is positive and finite and every coefficient finite.
    pub fn is_finite(&self) -> bool {
        self.horizon.is_finite()
            && self.horizon > 0.0
            && self
                .stance
                .iter()
                .chain(&self.flight)
                .all(|v| v.is_finite())
    }

    /// Time of node `k`, s.
    pub fn node_time(&self, k: usize) -> f64 {
        self.horizon * k as f64 / (self.nodes - 1) as f64
    }

    /// The interior node times (where the stance input has a kink).
    pub fn kinks(&self) -> Vec<f64> {
        (1..self.nodes).map(|k| self.node_time(k)).collect()
    }

    /// The hat functions at stance time `t`: `(k, w_k, w_{k+1})`, so that input `i` is
    /// `w_k c[k][i] + w_{k+1} c[k+1][i]` (beyond the horizon `(nodes − 2, 0, 1)`).
    pub fn weights(&self, t: f64) -> (usize, f64, f64) {
        let last = self.nodes - 2;
        if !(t < self.horizon) || self.horizon <= 0.0 {
            return (last, 0.0, 1.0);
        }
        let x = (t.max(0.0) / self.horizon) * (self.nodes - 1) as f64;
        let k = (x.floor() as usize).min(last);
        let frac = x - k as f64;
        (k, 1.0 - frac, frac)
    }

    /// Stance input `i` at stance time `t`.
    pub fn stance_input(&self, i: usize, t: f64) -> f64 {
        let (k, a, b) = self.weights(t);
        let m = self.stance_inputs;
        a * self.stance[k * m + i] + b * self.stance[(k + 1) * m + i]
    }

    /// Its rate `du_i/dt` (zero past the horizon; the right rate at a node).
    pub fn stance_rate(&self, i: usize, t: f64) -> f64 {
        if !(t < self.horizon) {
            return 0.0;
        }
        let (k, _, _) = self.weights(t);
        let m = self.stance_inputs;
        let h = self.horizon / (self.nodes - 1) as f64;
        (self.stance[(k + 1) * m + i] - self.stance[k * m + i]) / h
    }

    /// The same inputs on `nodes` nodes over a new horizon (each node takes the old
    /// schedule's value at its time): used to follow a stance whose duration changed.
    pub fn regrid(&self, horizon: f64, nodes: usize) -> Schedule {
        let nodes = nodes.max(2);
        let mut out = Schedule::zero(horizon, nodes, self.stance_inputs, self.flight.len());
        for k in 0..nodes {
            let t = out.node_time(k);
            for i in 0..self.stance_inputs {
                out.stance[k * self.stance_inputs + i] = self.stance_input(i, t);
            }
        }
        out.flight.clone_from(&self.flight);
        out
    }

    /// `∫₀^T Σᵢ wᵢ uᵢ(t)² dt` over a stance of duration `t_end`, with its gradient in the
    /// stance coefficients (added into `grad`, same layout as [`Schedule::stance`]) and its
    /// derivative in `t_end` (`Σ wᵢ uᵢ(T)²`). Exact: two Gauss points per linear piece.
    pub fn stance_effort(&self, w: &[f64], t_end: f64, grad: &mut [f64]) -> (f64, f64) {
        let m = self.stance_inputs;
        let mut total = 0.0;
        // the pieces of [0, t_end]: node intervals, then the held tail
        let mut cuts: Vec<f64> = (0..self.nodes)
            .map(|k| self.node_time(k))
            .filter(|&t| t < t_end)
            .collect();
        cuts.push(t_end);
        let gauss = [0.5 - 0.5 / 3f64.sqrt(), 0.5 + 0.5 / 3f64.sqrt()];
        for pair in cuts.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            let h = b - a;
            for g in gauss {
                let t = a + g * h;
                let (k, wa, wb) = self.weights(t);
                for i in 0..m {
                    let u = wa * self.stance[k * m + i] + wb * self.stance[(k + 1) * m + i];
                    total += 0.5 * h * w[i] * u * u;
                    grad[k * m + i] += h * w[i] * u * wa;
                    grad[(k + 1) * m + i] += h * w[i] * u * wb;
                }
            }
        }
        let rate: f64 = (0..m)
            .map(|i| w[i] * self.stance_input(i, t_end).powi(2))
            .sum();
        (total, rate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_schedule_fits_its_sizes_and_holds_finite_numbers() {
        let s = Schedule::zero(0.2, 3, 2, 1);
        assert!(s.fits(2, 1) && s.is_finite());
        assert!(!s.fits(3, 1) && !s.fits(2, 0));
        let mut short = s.clone();
        short.stance.pop();
        assert!(!short.fits(2, 1));
        let mut nan = s.clone();
        nan.flight[0] = f64::NAN;
        assert!(nan.fits(2, 1) && !nan.is_finite());
        let mut still = s.clone();
        still.horizon = 0.0;
        assert!(!still.is_finite());
    }

    fn sample() -> Schedule {
        let mut s = Schedule::zero(0.2, 5, 2, 1);
        for (j, c) in s.stance.iter_mut().enumerate() {
            *c = (j as f64 * 0.7).sin() * 10.0;
        }
        s
    }

    #[test]
    fn the_hats_interpolate_the_nodes_and_hold_the_last() {
        let s = sample();
        for k in 0..s.nodes {
            for i in 0..2 {
                let t = s.node_time(k);
                assert!((s.stance_input(i, t) - s.stance[k * 2 + i]).abs() < 1e-12);
            }
        }
        assert_eq!(s.stance_input(1, 0.5), s.stance[4 * 2 + 1]);
        let mid = 0.5 * (s.node_time(1) + s.node_time(2));
        let avg = 0.5 * (s.stance[2] + s.stance[4]);
        assert!((s.stance_input(0, mid) - avg).abs() < 1e-12);
    }

    #[test]
    fn the_effort_and_its_derivatives_match_quadrature_and_differences() {
        let s = sample();
        let w = [1.0, 0.3];
        for t_end in [0.13, 0.2, 0.31] {
            let mut grad = vec![0.0; s.stance.len()];
            let (total, rate) = s.stance_effort(&w, t_end, &mut grad);
            // a fine midpoint rule
            let n = 200_000;
            let h = t_end / n as f64;
            let fine: f64 = (0..n)
                .map(|j| {
                    let t = (j as f64 + 0.5) * h;
                    (0..2)
                        .map(|i| w[i] * s.stance_input(i, t).powi(2))
                        .sum::<f64>()
                        * h
                })
                .sum();
            assert!(
                (total - fine).abs() < 1e-6 * fine.abs().max(1.0),
                "{total} {fine}"
            );
            for j in 0..s.stance.len() {
                let mut p = s.clone();
                p.stance[j] += 1e-6;
                let mut m = s.clone();
                m.stance[j] -= 1e-6;
                let mut g = vec![0.0; s.stance.len()];
                let fd = (p.stance_effort(&w, t_end, &mut g).0
                    - m.stance_effort(&w, t_end, &mut g).0)
                    / 2e-6;
                assert!(
                    (fd - grad[j]).abs() < 1e-6 * fd.abs().max(1.0),
                    "{j}: {fd} {}",
                    grad[j]
                );
            }
            let d = 1e-7;
            let mut g = vec![0.0; s.stance.len()];
            let fd = (s.stance_effort(&w, t_end + d, &mut g).0
                - s.stance_effort(&w, t_end - d, &mut g).0)
                / (2.0 * d);
            assert!(
                (fd - rate).abs() < 1e-5 * rate.abs().max(1.0),
                "{fd} {rate}"
            );
        }
    }
}
