//! The step's derivatives from its variational equations (`stride::sim::variational`) against
//! central differences of whole steps and against the Taylor remainder of the nonlinear map,
//! for the paper's robot at its gait and away from it.

use stride::gaits::poincare::{JacobianMethod, SearchOptions};
use stride::models::telescopic_biped::{Hybrid as Biped, Model, Params, PoincareMap as BipedMap};

fn robot() -> Biped {
    let mut b = Biped::new(Model::new(Params::default()));
    b.limits.min_normal_fraction = f64::NEG_INFINITY;
    b
}

/// Largest entry of |a − b| over the largest entry of |b|.
fn relative(a: &nalgebra::DMatrix<f64>, b: &nalgebra::DMatrix<f64>) -> f64 {
    (a - b).amax() / b.amax()
}

#[test]
fn the_poincare_jacobian_matches_central_differences() {
    let robot = robot();
    let map = BipedMap::new(&robot);
    let g = map.gait_at(3.0, &SearchOptions::default()).unwrap();
    // at the gait and 3 % away from it (the map is then not at a fixed point)
    let away: Vec<f64> =
        g.x.iter()
            .enumerate()
            .map(|(i, v)| v * (1.0 + 0.03 * (i as f64 - 2.0) / 2.0))
            .collect();
    for x in [g.x.clone(), away] {
        let (jv, dvv, sv) = map.variational_jacobian(&x).unwrap();
        // central differences at two steps: their difference bounds their own error
        let (j6, dv6, s6) = map.jacobian(&x, 1e-6).unwrap();
        let (j5, _, _) = map.jacobian(&x, 1e-5).unwrap();
        let fd_error = relative(&j5, &j6);
        let error = relative(&jv, &j6);
        eprintln!("variational vs FD 1e-6: {error:e}; FD 1e-5 vs 1e-6: {fd_error:e}");
        assert!(error < 1e-6, "{error:e} (FD's own {fd_error:e})");
        assert!((&dvv - &dv6).amax() < 1e-6 * dv6.amax());
        assert_eq!(sv.x_next.len(), s6.x_next.len());
        let miss = stride::sim::deviation::dist(&sv.x_next, &s6.x_next);
        assert!(miss < 1e-9, "the recorded step is the same step: {miss:e}");
    }
}

#[test]
fn the_gait_search_reaches_the_same_gait_with_either_jacobian() {
    let robot = robot();
    let map = BipedMap::new(&robot);
    let var = map.gait_at(3.0, &SearchOptions::default()).unwrap();
    let fd = map
        .gait_at(
            3.0,
            &SearchOptions {
                jacobian: JacobianMethod::CentralDifferences,
                ..SearchOptions::default()
            },
        )
        .unwrap();
    let miss = stride::sim::deviation::dist(&var.x, &fd.x);
    assert!(miss < 1e-8, "{miss:e}");
    for (a, b) in var.multipliers.iter().zip(&fd.multipliers) {
        assert!((a.0 - b.0).hypot(a.1 - b.1) < 1e-6, "{a:?} {b:?}");
    }
}

#[test]
fn the_lqr_s_a_and_b_match_central_differences() {
    use stride::control::lqr::{
        linearize, linearize_variational, ControlledMap, FdSteps, Parametrization,
    };
    use stride::models::telescopic_biped::Robot;
    let robot = robot();
    let map = BipedMap::new(&robot);
    let g = map.gait_at(3.0, &SearchOptions::default()).unwrap();
    // constant inputs, and two stance intervals (the input jumps inside the stance)
    for intervals in [1, 2] {
        let cmap = ControlledMap {
            map: &map,
            param: Parametrization::new::<Robot, 3, 3, 4, 1>(intervals, g.step.stance_duration),
        };
        let var = linearize_variational(&cmap, &g.x).unwrap();
        let fd = linearize(&cmap, &g.x, &FdSteps::default()).unwrap();
        let fd_coarse = linearize(
            &cmap,
            &g.x,
            &FdSteps {
                x_rel: 1e-4,
                u_abs: 1e-2,
            },
        )
        .unwrap();
        let (ea, eb) = (relative(&var.a, &fd.a), relative(&var.b, &fd.b));
        let (fa, fb) = (relative(&fd_coarse.a, &fd.a), relative(&fd_coarse.b, &fd.b));
        eprintln!("{intervals} intervals: A {ea:e} (FD's own {fa:e}), B {eb:e} (FD's own {fb:e})");
        // where the input jumps inside an integration step the differences are noisy: their
        // own error (coarse against default steps) is then the bound
        let bound = (10.0 * fb).max(1e-6);
        assert!(
            ea < 1e-6 && eb < bound,
            "A {ea:e}, B {eb:e} (bound {bound:e})"
        );
        assert!((var.fixed_point_residual - fd.fixed_point_residual).abs() < 1e-9);
        // the Taylor remainder of the nonlinear map along every input at once falls like ε²
        let m = cmap.param.dim();
        let w: Vec<f64> = (0..m).map(|j| [1.0, -2.0, 0.5, 1.5, -1.0][j % 5]).collect();
        let p0 = cmap.apply(&g.x, &vec![0.0; m]).unwrap().x_next;
        let bw = &var.b * nalgebra::DVector::from_vec(w.clone());
        let remainder = |eps: f64| {
            let u: Vec<f64> = w.iter().map(|v| eps * v).collect();
            let p = cmap.apply(&g.x, &u).unwrap().x_next;
            let lin: Vec<f64> = p0.iter().zip(bw.iter()).map(|(a, b)| a + eps * b).collect();
            stride::sim::deviation::dist(&p, &lin)
        };
        let (r1, r2, r3) = (remainder(0.4), remainder(0.2), remainder(0.1));
        eprintln!("remainders {r1:e} {r2:e} {r3:e}");
        assert!(r1 / r2 > 3.5 && r2 / r3 > 3.5, "{r1:e} {r2:e} {r3:e}");
    }
}

#[test]
fn the_cli_s_jacobian_flag_chooses_the_method_and_both_agree() {
    use crate::common::stride;
    let multipliers = |args: &[&str]| -> Vec<f64> {
        let (code, out, err) = stride(args);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        v["multipliers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["re"].as_f64().unwrap().hypot(m["im"].as_f64().unwrap()))
            .collect()
    };
    let var = multipliers(&["gait", "--json"]);
    let cd = multipliers(&["--jacobian", "central-differences", "gait", "--json"]);
    assert_eq!(var.len(), 5);
    for (a, b) in var.iter().zip(&cd) {
        assert!((a - b).abs() < 1e-6 * a.max(1.0), "{var:?} against {cd:?}");
    }
    let (code, _, err) = stride(&["--jacobian", "finite", "gait"]);
    assert_ne!(code, 0);
    assert!(err.contains("variational"), "{err}");
}
