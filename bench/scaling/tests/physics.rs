//! The generated code of both backends, compiled and run through the runtime's `Phase`:
//! the backends agree to 1e-12 (M, h, G, the derivatives, T, V, the centre of mass's
//! kinematics, the impact matrices), and every recursive model passes the physics checks of
//! the runtime's `tests/suite/generated_dynamics.rs`: M symmetric positive definite,
//! Ṁ − 2h skew-symmetric, T = ½ q̇ᵀ M q̇, G = ∇V, ∂(h q̇)/∂q and ∂G/∂q against central
//! differences, and energy conserved along a passive arc.
use stride_scaling_bench::{Case, Sample, CASES};

fn state(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut s = seed.wrapping_mul(0x9E3779B97F4A7C15) | 1;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let q = (0..n).map(|_| 2.0 * next() - 1.0).collect();
    let qd = (0..n).map(|_| 2.0 * next() - 1.0).collect();
    (q, qd)
}

fn flat(s: &Sample) -> Vec<f64> {
    let mut v = Vec::new();
    v.extend(&s.mass);
    v.extend(&s.coriolis);
    v.extend(&s.gravity);
    for d in &s.dmass {
        v.extend(d);
    }
    v.extend(&s.coriolis_q);
    v.extend(&s.gravity_q);
    v.push(s.kinetic);
    v.push(s.potential);
    v.extend(&s.com);
    if let Some((a, b)) = &s.impact {
        v.extend(a);
        v.extend(b);
    }
    v
}

#[test]
fn backends_agree_through_the_runtime() {
    let mut pairs = 0;
    for e in CASES.iter().filter(|c| c.backend == "expanded") {
        let Some(r) = CASES
            .iter()
            .find(|c| c.backend == "recursive" && c.family == e.family && c.n == e.n)
        else {
            continue;
        };
        pairs += 1;
        for seed in 0..3 {
            let (q, qd) = state(e.n, seed);
            let (a, b) = (flat(&(e.sample)(&q, &qd)), flat(&(r.sample)(&q, &qd)));
            assert_eq!(a.len(), b.len());
            let scale = a.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            for (i, (x, y)) in a.iter().zip(&b).enumerate() {
                assert!(
                    (x - y).abs() <= 1e-12 * scale,
                    "{}{}: value {i}: expanded {x}, recursive {y}",
                    e.family,
                    e.n
                );
            }
        }
    }
    assert!(pairs >= 2, "{pairs} pairs compared");
}

fn at(m: &[f64], n: usize, r: usize, c: usize) -> f64 {
    m[c * n + r]
}

fn cholesky_ok(m: &[f64], n: usize) -> bool {
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = at(m, n, i, j);
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                if s <= 0.0 {
                    return false;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    true
}

/// q̈ = M⁻¹ (−h q̇ − G) by Gaussian elimination with partial pivoting.
fn acceleration(case: &Case, q: &[f64], qd: &[f64]) -> Vec<f64> {
    let n = case.n;
    let s = (case.sample)(q, qd);
    let mut a: Vec<Vec<f64>> = (0..n)
        .map(|r| {
            let mut row: Vec<f64> = (0..n).map(|c| at(&s.mass, n, r, c)).collect();
            let hq: f64 = (0..n).map(|c| at(&s.coriolis, n, r, c) * qd[c]).sum();
            row.push(-hq - s.gravity[r]);
            row
        })
        .collect();
    for k in 0..n {
        let p = (k..n).max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs())).unwrap();
        a.swap(k, p);
        for i in k + 1..n {
            let f = a[i][k] / a[k][k];
            for j in k..=n {
                a[i][j] -= f * a[k][j];
            }
        }
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let s: f64 = (i + 1..n).map(|j| a[i][j] * x[j]).sum();
        x[i] = (a[i][n] - s) / a[i][i];
    }
    x
}

#[test]
fn recursive_models_pass_the_physics_checks() {
    let mut checked = 0;
    for case in CASES.iter().filter(|c| c.backend == "recursive") {
        let n = case.n;
        checked += 1;
        let (q, qd) = state(n, 7);
        let s = (case.sample)(&q, &qd);
        let scale = s.mass.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let name = format!("{}{}", case.family, case.n);
        assert!(cholesky_ok(&s.mass, n), "{name}: M not positive definite");
        let mut quad = 0.0;
        for r in 0..n {
            for c in 0..n {
                assert!((at(&s.mass, n, r, c) - at(&s.mass, n, c, r)).abs() <= 1e-13 * scale);
                quad += 0.5 * qd[r] * at(&s.mass, n, r, c) * qd[c];
                // (Ṁ − 2h) skew: Ṁ = Σ_k ∂M/∂q_k q̇_k
                let md = |r: usize, c: usize| -> f64 {
                    (0..n).map(|k| at(&s.dmass[k], n, r, c) * qd[k]).sum()
                };
                let w = |r: usize, c: usize| md(r, c) - 2.0 * at(&s.coriolis, n, r, c);
                assert!((w(r, c) + w(c, r)).abs() <= 1e-11 * scale, "{name}: Ṁ − 2h not skew at {r},{c}");
            }
        }
        assert!((s.kinetic - quad).abs() <= 1e-12 * quad.max(1.0), "{name}: T");
        // G = ∇V, ∂(h q̇)/∂q and ∂G/∂q against central differences
        let h = 1e-6;
        for k in 0..n {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[k] += h;
            qm[k] -= h;
            let (sp, sm) = ((case.sample)(&qp, &qd), (case.sample)(&qm, &qd));
            let fd = (sp.potential - sm.potential) / (2.0 * h);
            assert!((fd - s.gravity[k]).abs() <= 1e-6 * s.gravity[k].abs().max(1.0), "{name}: G_{k}");
            for r in 0..n {
                let hq = |s: &Sample| -> f64 { (0..n).map(|c| at(&s.coriolis, n, r, c) * qd[c]).sum() };
                let fd = (hq(&sp) - hq(&sm)) / (2.0 * h);
                let got = at(&s.coriolis_q, n, r, k);
                assert!((fd - got).abs() <= 1e-6 * got.abs().max(1.0), "{name}: ∂(h q̇)_{r}/∂q_{k}: {got} vs {fd}");
                let fd = (sp.gravity[r] - sm.gravity[r]) / (2.0 * h);
                let got = at(&s.gravity_q, n, r, k);
                assert!((fd - got).abs() <= 1e-6 * got.abs().max(1.0), "{name}: ∂G_{r}/∂q_{k}");
            }
        }
        if let Some((a, b)) = &s.impact {
            // the strike maps the swing phase to itself without a swap: A⁺(q) = A⁻(q)
            let sc = a.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            assert!(a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-12 * sc), "{name}: A⁻ ≠ A⁺");
        }
        // energy along a passive arc: RK4, 0.1 s in steps of 0.5 ms
        if n <= 16 {
            let energy = |q: &[f64], qd: &[f64]| {
                let s = (case.sample)(q, qd);
                s.kinetic + s.potential
            };
            let (mut q, mut qd) = (q.clone(), qd.clone());
            let e0 = energy(&q, &qd);
            let dt = 5e-4;
            let axpy = |a: f64, x: &[f64], y: &[f64]| -> Vec<f64> { x.iter().zip(y).map(|(x, y)| y + a * x).collect() };
            for _ in 0..200 {
                let k1v = acceleration(case, &q, &qd);
                let k1q = qd.clone();
                let (q2, v2) = (axpy(dt / 2.0, &k1q, &q), axpy(dt / 2.0, &k1v, &qd));
                let k2v = acceleration(case, &q2, &v2);
                let (q3, v3) = (axpy(dt / 2.0, &v2, &q), axpy(dt / 2.0, &k2v, &qd));
                let k3v = acceleration(case, &q3, &v3);
                let (q4, v4) = (axpy(dt, &v3, &q), axpy(dt, &k3v, &qd));
                let k4v = acceleration(case, &q4, &v4);
                for i in 0..n {
                    q[i] += dt / 6.0 * (k1q[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]);
                    qd[i] += dt / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]);
                }
            }
            let drift = (energy(&q, &qd) - e0).abs() / e0.abs().max(1.0);
            assert!(drift < 1e-6, "{name}: relative energy drift {drift:e}");
        }
    }
    assert!(checked >= 4, "{checked} recursive models checked");
}
