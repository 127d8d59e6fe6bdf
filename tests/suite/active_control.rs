//! The event-based LQR about an active gait (`stride::control::lqr::design_about`): the
//! controlled map applies the gait's schedule plus the correction `u`, the gait is its fixed
//! point at `u = 0`, its `A` and `B` from the variational equations equal central differences
//! of the map, and the closed loop about the 4 m/s optimal gait is stable and brings a 0.5 %
//! deviation back; `--active-gait` of `stride lqr` refuses a gait that is not periodic.

use std::sync::OnceLock;
use stride::active::optimize::{continue_to, passive_start, ActiveGait, ActiveOptions};
use stride::catalog::RobotHandle;
use stride::control::lqr::{
    design_about, linearize, linearize_variational, run_lqr, ControlledMap, FdSteps, LqrSettings,
    Parametrization,
};
use stride::gaits::poincare::SearchOptions;
use stride::models::telescopic_biped::{Hybrid as Biped, Model, PoincareMap as BipedMap, Robot};
use stride::sim::deviation::{deviate_along, dist};

/// The optimal active gait at 4 m/s, followed from the passive 3.5 m/s gait (two solves), once
/// for every test of this file.
fn gait4() -> &'static ActiveGait {
    static GAIT: OnceLock<ActiveGait> = OnceLock::new();
    GAIT.get_or_init(|| {
        let robot = RobotHandle::load("telescopic_biped").unwrap();
        let passive = robot.gait_at(3.5, &SearchOptions::default()).unwrap();
        let map = robot.active();
        let o = ActiveOptions::default();
        let start = passive_start(map, &passive.x, &o).unwrap();
        let family = continue_to(map, passive.step.speed, start, 4.0, &o, |_| {});
        assert!(family.stopped.is_none(), "{:?}", family.stopped);
        let g = family.gaits.last().unwrap().clone();
        assert!((g.speed - 4.0).abs() < 1e-8 && g.cost > 1e-5);
        g
    })
}

fn robot() -> Biped {
    Biped::new(Model::default()).without_contact_check()
}

fn relative(a: &nalgebra::DMatrix<f64>, b: &nalgebra::DMatrix<f64>) -> f64 {
    (a - b).amax() / b.amax()
}

#[test]
fn the_active_gait_is_a_fixed_point_of_the_controlled_map_at_zero_correction() {
    let g = gait4();
    let plant = robot();
    let map = BipedMap::new(&plant);
    let about = ControlledMap {
        map: &map,
        param: Parametrization::new::<Robot, 3, 3, 4, 1>(1, g.stance_duration)
            .about(g.schedule.clone()),
    };
    let m = about.param.dim();
    let step = about.apply(&g.x, &vec![0.0; m]).unwrap();
    let residual = dist(&step.x_next, &g.x);
    eprintln!("|P(x*, 0) - x*| = {residual:e}");
    assert!(residual < 1e-8, "{residual:e}");
    // without the schedule (the passive gait's controlled map) the same state is far from
    // periodic, or its step fails
    let passive = ControlledMap {
        map: &map,
        param: Parametrization::new::<Robot, 3, 3, 4, 1>(1, g.stance_duration),
    };
    match passive.apply(&g.x, &vec![0.0; m]) {
        Ok(s) => {
            let off = dist(&s.x_next, &g.x);
            eprintln!("without the schedule: {off:e}");
            assert!(off > 1e-3, "{off:e}");
        }
        Err(f) => eprintln!("without the schedule the step fails: {f}"),
    }
    // a constant correction moves the step off the gait (the parameters are applied)
    let mut u = vec![0.0; m];
    u[0] = 1.0;
    let moved = dist(&about.apply(&g.x, &u).unwrap().x_next, &g.x);
    assert!(moved > 1e-4, "{moved:e}");
}

#[test]
fn a_and_b_about_the_active_gait_equal_central_differences() {
    let g = gait4();
    let plant = robot();
    let map = BipedMap::new(&plant);
    for intervals in [1, 2] {
        let cmap = ControlledMap {
            map: &map,
            param: Parametrization::new::<Robot, 3, 3, 4, 1>(intervals, g.stance_duration)
                .about(g.schedule.clone()),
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
        // where a held input jumps inside an integration step the differences are noisy:
        // their own error (coarse against default steps) then bounds the comparison
        let bound = (10.0 * fb).max(1e-6);
        assert!(
            ea < 1e-6 && eb < bound,
            "A {ea:e}, B {eb:e} (bound {bound:e})"
        );
        assert!(
            var.fixed_point_residual < 1e-8,
            "{}",
            var.fixed_point_residual
        );
        // A is the active gait's own ∂P/∂x under its schedule (as the controlled runs of
        // `stride ftc --active-gait` take it), not the passive map's
        let start = stride::active::optimize::Start {
            x: g.x.clone(),
            schedule: g.schedule.clone(),
        };
        let own = stride::control::active::scheduled_gait(&plant, &start).unwrap();
        let ej = relative(&own.jacobian, &var.a);
        eprintln!("against the gait's own Jacobian: {ej:e}");
        assert!(ej < 1e-8, "{ej:e}");
    }
}

#[test]
fn the_lqr_about_the_4_m_s_active_gait_brings_a_half_percent_deviation_back() {
    let g = gait4();
    let design_robot = robot();
    let map = BipedMap::new(&design_robot);
    let settings = LqrSettings::for_robot::<Robot, 3, 3, 4, 1>(5, 1);
    let lqr = design_about(&map, &g.x, g.stance_duration, Some(&g.schedule), &settings).unwrap();
    let open = lqr
        .lin
        .open_loop_multipliers
        .iter()
        .map(|(re, im)| re.hypot(*im))
        .fold(0.0, f64::max);
    eprintln!(
        "open-loop radius {open:.4}, closed-loop radius {:.4}, unit mode {:?}",
        lqr.closed_loop_spectral_radius, lqr.unit
    );
    assert!(lqr.closed_loop_spectral_radius < 1.0);
    // the plant of the runs: the contact check on, as `stride lqr` runs it
    let mut plant = Biped::new(Model::default());
    plant.limits.min_normal_fraction = lqr.settings.min_normal_fraction;
    let pmap = BipedMap::new(&plant);
    let x0 = deviate_along(&g.x, 0.005);
    let run = run_lqr(&pmap, &lqr, &x0, 10, None);
    assert!(run.failure.is_none(), "{:?}", run.failure);
    let errs: Vec<f64> = run.steps.iter().map(|s| s.touchdown_error_norm).collect();
    eprintln!("start {:e}, errors {errs:?}", run.start_error_norm);
    assert_eq!(run.steps.len(), 10);
    assert!(
        run.final_error_norm() < 1e-2 * run.start_error_norm,
        "{:e} after {:e}",
        run.final_error_norm(),
        run.start_error_norm
    );
    // and the same start without feedback stays away (the schedule alone does not bring it back)
    let open_loop = run_lqr(
        &pmap,
        &stride::control::lqr::Lqr {
            k: lqr.k.clone() * 0.0,
            ..lqr.clone()
        },
        &x0,
        10,
        None,
    );
    let last = open_loop.final_error_norm();
    eprintln!(
        "without feedback: {} steps, last error {last:e}",
        open_loop.steps.len()
    );
    assert!(open_loop.failure.is_some() || last > 1e-2 * run.start_error_norm);
}

#[test]
fn stride_lqr_refuses_an_active_gait_that_is_not_periodic() {
    use crate::common::stride;
    let g = gait4();
    let dir = std::env::temp_dir().join(format!("stride-active-lqr-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut x = g.x.clone();
    x[2] += 1e-3;
    let file = dir.join("off.json");
    let text = serde_json::json!({"gait": {"x": x, "schedule": g.schedule}}).to_string();
    std::fs::write(&file, text).unwrap();
    let path = file.to_str().unwrap();
    for cmd in ["lqr", "lqr-region", "regions"] {
        let (code, _, err) = stride(&[cmd, "--active-gait", path]);
        assert_ne!(code, 0, "{cmd}: {err}");
        assert!(
            err.contains("not periodic") && err.contains(path),
            "{cmd}: {err}"
        );
        assert!(!err.contains("panicked"), "{cmd}: {err}");
    }
    let (code, _, err) = stride(&["lqr", "--active-gait", "/nonexistent/g.json"]);
    assert_ne!(code, 0);
    assert!(err.contains("/nonexistent/g.json"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
