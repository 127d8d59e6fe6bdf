//! Work-precision of stride's integrators: for a passive step at the default gait, for its
//! stance phase alone (until the takeoff event) and for a controlled stance (the finite-time
//! controller from a 4 % deviation, until takeoff), the error against a tight reference
//! solution (DOP853 at rtol = atol = 1e-14, events to 1e-15 s; the controlled one: DOP853 at
//! 1e-13) and the time per run, over tolerances 1e-6 … 1e-12 for DP5(4), DOP853, Rodas4 and
//! Rodas5P (the default DOP853 is its 1e-11 row). The errors and evaluation counts are printed
//! on stderr before criterion's medians; the README's integration table is this. They are also
//! written to `target/work_precision/stride.json` (with the reference states and each row's
//! criterion id), which `bench/work_precision.py` reads to draw stride's curves beside the
//! peers'.
use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::Vector3;
use std::time::Duration;
use stride::control::ftc::FiniteTime;
use stride::experiments::controlled::{FtcOptions, Setup};
use stride::gaits::poincare::SearchOptions;
use stride::models::telescopic_biped::{Hybrid as Biped, Model, PoincareMap as BipedMap, Robot};
use stride::numerics::integrate::{Integrator, Tolerances};
use stride::sim::deviation::deviate_along;
use stride::sim::hybrid::{NoRecord, Passive};

/// The paper's robot's default gait speed (its model file's `[robot.gait] speed`).
const DEFAULT_SPEED: f64 = 3.0;
const TOLERANCES: [f64; 5] = [1e-6, 1e-8, 1e-10, 1e-11, 1e-12];
const METHODS: [(&str, Integrator); 4] = [
    ("dp5", Integrator::Dp5),
    ("dop853", Integrator::Dop853),
    ("rodas4", Integrator::Rodas4),
    ("rodas5p", Integrator::Rodas5p),
];

fn tolerances(rtol: f64, event_tol: f64) -> Tolerances {
    Tolerances {
        rtol,
        atol: rtol,
        event_tol,
        // each method at the tolerance printed
        dop853_scale: 1.0,
        ..Tolerances::default()
    }
}

fn robot(integrator: Integrator, rtol: f64, event_tol: f64) -> Biped {
    let mut r = Biped::new(Model::default()).without_contact_check();
    r.integrator = integrator;
    r.tol = tolerances(rtol, event_tol);
    r
}

/// Largest difference of two stance states `(q, q̇)`.
fn diff(a: &(Vector3<f64>, Vector3<f64>), b: &(Vector3<f64>, Vector3<f64>)) -> f64 {
    (a.0 - b.0).amax().max((a.1 - b.1).amax())
}

/// One row of the work-precision table, as `bench/work_precision.py` reads it.
fn row(name: &str, rtol: f64, error: f64, evals: usize) -> serde_json::Value {
    // `id` is criterion's folder for the row: "{method}/{rtol}" with Rust's formatting
    serde_json::json!({"method": name, "rtol": rtol, "id": format!("{name}/{rtol}"), "error": error, "evals": evals})
}

/// Adds `key: value` to `target/work_precision/stride.json` (created if missing).
fn record(key: &str, value: serde_json::Value) {
    let dir = std::path::Path::new("target/work_precision");
    let path = dir.join("stride.json");
    let mut all: serde_json::Value = std::fs::read_to_string(&path)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_else(|| serde_json::json!({}));
    all[key] = value;
    let written = std::fs::create_dir_all(dir)
        .and_then(|_| std::fs::write(&path, serde_json::to_string_pretty(&all).unwrap()));
    if let Err(e) = written {
        eprintln!("cannot write {}: {e}", path.display());
    }
}

fn passive(c: &mut Criterion) {
    let search = Biped::new(Model::default()).without_contact_check();
    let gait = BipedMap::new(&search)
        .gait_at(DEFAULT_SPEED, &SearchOptions::default())
        .expect("the default gait exists");
    let (q0, qd0) = BipedMap::new(&search).state(&gait.x);
    let tight = robot(Integrator::Dop853, 1e-14, 1e-15);
    let step_ref = tight.passive_step(q0, qd0).expect("reference step").next;
    let st = tight
        .stance(q0, qd0, &mut Passive, 0.0, 0.0, &mut NoRecord)
        .expect("reference stance");
    let stance_ref = (st.q, st.qd);
    eprintln!("work-precision at the {DEFAULT_SPEED} m/s gait: max |error| of (q, q̇) against DOP853 at 1e-14");
    eprintln!(
        "{:>8} {:>7} {:>12} {:>7} {:>12} {:>7}",
        "method", "rtol", "step error", "evals", "stance err", "evals"
    );
    let (mut steps, mut stances) = (Vec::new(), Vec::new());
    for (name, m) in METHODS {
        for rtol in TOLERANCES {
            let r = robot(m, rtol, 1e-12);
            let s = r.passive_step(q0, qd0).expect("a passive step");
            let e = r
                .stance(q0, qd0, &mut Passive, 0.0, 0.0, &mut NoRecord)
                .expect("a stance");
            let (step_err, stance_err) =
                (diff(&s.next, &step_ref), diff(&(e.q, e.qd), &stance_ref));
            eprintln!(
                "{name:>8} {rtol:>7.0e} {step_err:>12.2e} {:>7} {stance_err:>12.2e} {:>7}",
                s.stats.rhs_evals, e.stats.rhs_evals
            );
            steps.push(row(name, rtol, step_err, s.stats.rhs_evals));
            stances.push(row(name, rtol, stance_err, e.stats.rhs_evals));
        }
    }
    let state = |q: &Vector3<f64>, qd: &Vector3<f64>| -> Vec<f64> {
        q.iter().chain(qd.iter()).copied().collect()
    };
    record("stance_start", serde_json::json!(state(&q0, &qd0)));
    record(
        "stance_reference",
        serde_json::json!(state(&stance_ref.0, &stance_ref.1)),
    );
    record("step", serde_json::json!(steps));
    record("stance", serde_json::json!(stances));
    for (what, stance_only) in [("passive step", false), ("stance to takeoff", true)] {
        let mut g = c.benchmark_group(format!("work-precision {what}"));
        g.sample_size(20)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(2));
        for (name, m) in METHODS {
            for rtol in TOLERANCES {
                let r = robot(m, rtol, 1e-12);
                g.bench_with_input(BenchmarkId::new(name, rtol), &r, |b, r| {
                    if stance_only {
                        b.iter(|| {
                            r.stance(black_box(q0), qd0, &mut Passive, 0.0, 0.0, &mut NoRecord)
                                .unwrap()
                        })
                    } else {
                        b.iter(|| r.passive_step(black_box(q0), qd0).unwrap())
                    }
                });
            }
        }
        g.finish();
    }
}

/// The controlled stance: the finite-time controller of `stride ftc` (4 % deviation along
/// the gait, γ = 0.5, T_cs = 0.3 of the stance) until takeoff, on the plant.
fn controlled(c: &mut Criterion) {
    let o = FtcOptions::paper_case(0.04, 1);
    let entry = stride::catalog::find_model("telescopic_biped").unwrap();
    let s = Setup::<Robot, 3, 3, 4, 1>::from_options(entry, &o).unwrap();
    let x4 = deviate_along(&s.gait.x, 0.04);
    let (q, qd) = BipedMap::new(&s.plant()).state(&x4);
    let plant = |integrator, rtol| {
        let mut p = s.plant();
        p.integrator = integrator;
        p.tol = tolerances(rtol, 1e-12);
        p
    };
    let stance = |p: &Biped| {
        let mut ctl = FiniteTime::start(&s.reference, &s.controller_model, &s.gains, &q, &qd);
        p.stance(q, qd, &mut ctl, 0.0, 0.0, &mut NoRecord)
            .expect("a controlled stance")
    };
    let reference = stance(&plant(Integrator::Dop853, 1e-13));
    let reference = (reference.q, reference.qd);
    let check = stance(&plant(Integrator::Dp5, 1e-13));
    eprintln!(
        "controlled stance from 4 %: max |error| of (q, q̇) at takeoff against DOP853 at 1e-13 (DP5(4) at 1e-13 differs by {:.1e})",
        diff(&(check.q, check.qd), &reference)
    );
    eprintln!(
        "{:>8} {:>7} {:>12} {:>7} {:>7} {:>7}",
        "method", "rtol", "error", "evals", "steps", "jacob."
    );
    let mut rows = Vec::new();
    for (name, m) in METHODS {
        for rtol in TOLERANCES {
            let e = stance(&plant(m, rtol));
            let error = diff(&(e.q, e.qd), &reference);
            eprintln!(
                "{name:>8} {rtol:>7.0e} {error:>12.2e} {:>7} {:>7} {:>7}",
                e.stats.rhs_evals,
                e.stats.accepted + e.stats.rejected,
                e.stats.jacobians
            );
            rows.push(row(name, rtol, error, e.stats.rhs_evals));
        }
    }
    record("controlled", serde_json::json!(rows));
    let mut g = c.benchmark_group("work-precision controlled stance");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    for (name, m) in METHODS {
        for rtol in TOLERANCES {
            let p = plant(m, rtol);
            g.bench_with_input(BenchmarkId::new(name, rtol), &p, |b, p| {
                b.iter(|| stance(black_box(p)))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, passive, controlled);
criterion_main!(benches);
