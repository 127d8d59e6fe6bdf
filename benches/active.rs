//! One evaluation of the optimal-gait program (`stride::active::problem::GaitProblem`) at the
//! 4 m/s optimal gait of `stride optimize --speed 4 --passive-flight` (the step with its
//! variational equations, the schedule, the cost, every row and every gradient: what one SQP
//! iteration needs), for the effort and for the cost of transport; and one SQP iteration
//! (`sqp::solve` with one iteration: an evaluation, the QP subproblem, the line search's
//! trial evaluations and the BFGS update) from the optimum and from a start 1e-3 off it.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use stride::active::optimize::{continue_to, initial_hessian, passive_start, ActiveOptions};
use stride::active::problem::{input_scales, Cost, GaitProblem, Limits};
use stride::active::sqp::{solve, Problem, SqpOptions};
use stride::catalog::RobotHandle;
use stride::gaits::poincare::SearchOptions;

fn bench(c: &mut Criterion) {
    let robot = RobotHandle::load("telescopic_biped").unwrap();
    let map = robot.active();
    let o = ActiveOptions::default();
    let passive = robot.default_gait(&SearchOptions::default()).unwrap();
    let start = passive_start(map, &passive.x, &o).unwrap();
    let family = continue_to(map, passive.step.speed, start, 4.0, &o, |_| {});
    assert!(family.stopped.is_none(), "{:?}", family.stopped);
    let g = family.gaits.last().unwrap().clone();
    eprintln!(
        "4 m/s optimal gait: {} iterations, {} evaluations, {} marks, {} refinements",
        g.found.iterations, g.found.evaluations, g.found.marks, g.found.refinements
    );
    let limits = g.limits.clone();
    let w = robot.weight();
    let problem = |cost: Cost| GaitProblem {
        map,
        speed: 4.0,
        grid: g.schedule.clone(),
        passive_flight: true,
        marks: (0..o.marks)
            .map(|j| j as f64 / (o.marks - 1) as f64)
            .collect(),
        limits: limits.clone(),
        stance_scale: input_scales(&limits.stance, w),
        flight_scale: input_scales(&Limits::of(map, None).flight, w),
        cost,
        evaluations: 0,
    };
    let mut effort = problem(Cost::Effort);
    let z = effort.pack(&g.x, &g.schedule);
    let at = effort.evaluate(&z).unwrap();
    eprintln!(
        "{} unknowns, {} equality and {} inequality rows",
        z.len(),
        at.eq.len(),
        at.ineq.len()
    );
    let mut transport = problem(Cost::Transport);
    let mut group = c.benchmark_group("active program at the 4 m/s optimal gait");
    group.sample_size(30);
    group.bench_function("one evaluation (effort)", |b| {
        b.iter(|| effort.evaluate(black_box(&z)).unwrap())
    });
    group.bench_function("one evaluation (cost of transport)", |b| {
        b.iter(|| transport.evaluate(black_box(&z)).unwrap())
    });
    let one = SqpOptions {
        max_iterations: 1,
        ..SqpOptions::default()
    };
    let hessian = initial_hessian(&effort);
    group.bench_function("one SQP iteration at the optimum (evaluation + QP)", |b| {
        b.iter(|| {
            let _ = solve(
                &mut effort,
                black_box(&z),
                hessian.clone(),
                &one,
                |_, _, _| {},
            );
        })
    });
    let off: Vec<f64> = z.iter().map(|v| v + 1e-3 * v.abs().max(1e-3)).collect();
    group.bench_function(
        "one SQP iteration 1e-3 off the optimum (evaluation + QP + line search + BFGS)",
        |b| {
            b.iter(|| {
                let _ = solve(
                    &mut effort,
                    black_box(&off),
                    hessian.clone(),
                    &one,
                    |_, _, _| {},
                );
            })
        },
    );
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
