//! The library without the CLI: find a passive gait of any running robot in `model/` (the
//! default, or the one named on the command line), print its fixed point and Floquet
//! multipliers, and run ten passive steps from a 1 % deviation.
//!
//! `cargo run --release --example passive_gait [-- torso_biped]`

use stride::gaits::poincare::{PoincareMap, SearchOptions};
use stride::model::registry::ModelEntry;
use stride::model::robot::{Robot, RobotVisitor};
use stride::sim::hybrid::Hybrid;

struct Report;

impl RobotVisitor for Report {
    type Output = Result<(), String>;
    fn visit<
        R: Robot<NS, US, NF, UF>,
        const NS: usize,
        const US: usize,
        const NF: usize,
        const UF: usize,
    >(
        self,
        entry: &'static ModelEntry,
    ) -> Self::Output {
        let robot =
            Hybrid::<R, NS, US, NF, UF>::from_values(entry.param_defaults).ok_or("parameters")?;
        let search = robot.clone().without_contact_check();
        let map = PoincareMap::new(&search);
        let gait = map
            .default_gait(&SearchOptions::default())
            .map_err(|e| e.to_string())?;
        println!("{}: passive gait at {:.4} m/s", entry.name, gait.step.speed);
        for (name, v) in map.names().iter().zip(&gait.x) {
            println!("  {name:>8} = {v:+.6}");
        }
        println!("  multipliers: {:?}", gait.multipliers);
        let map = PoincareMap::new(&robot);
        let x0 = stride::sim::deviation::deviate_along(&gait.x, 0.01);
        let mut traj =
            stride::sim::trajectory::Trajectory::<R, NS, US, NF, UF>::new(&robot.model, 3);
        let run = stride::gaits::passive_run::run_passive(&map, &x0, &gait.x, 10, &mut traj);
        for s in &run.steps {
            println!("  step {:>2}: |x - x*| = {:.3e}", s.step, s.error_norm);
        }
        match run.failure {
            Some(f) => println!("  then: {f}"),
            None => println!("  ten steps completed"),
        }
        Ok(())
    }
}

fn main() {
    let name = std::env::args()
        .nth(1)
        .unwrap_or_else(|| stride::models::DEFAULT_MODEL.to_string());
    match stride::models::visit_robot(&name, Report) {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
        Err(_) => {
            eprintln!(
                "error: `{name}` is not a running robot; robots: {}",
                stride::models::ROBOTS.join(", ")
            );
            std::process::exit(2);
        }
    }
}
