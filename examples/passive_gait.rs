//! The library without the CLI: find a passive gait of any running robot in `model/` (the
//! default, or the one named on the command line), print its fixed point and Floquet
//! multipliers, and run ten passive steps of the Poincaré map from a 1 % deviation.
//!
//! `cargo run --release --example passive_gait [-- torso_biped]`

use stride::catalog::RobotHandle;
use stride::gaits::poincare::SearchOptions;
use stride::sim::deviation::{deviate_along, dist};

fn main() {
    let name = std::env::args()
        .nth(1)
        .unwrap_or_else(|| stride::models::DEFAULT_MODEL.to_string());
    if let Err(e) = report(&name) {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
}

fn report(name: &str) -> Result<(), Box<dyn std::error::Error>> {
    let robot = RobotHandle::load(name)?;
    let gait = robot.default_gait(&SearchOptions::default())?;
    println!("{name}: passive gait at {:.4} m/s", gait.step.speed);
    for (name, v) in robot.names().iter().zip(&gait.x) {
        println!("  {name:>8} = {v:+.6}");
    }
    println!("  multipliers: {:?}", gait.multipliers);
    let mut x = deviate_along(&gait.x, 0.01);
    for k in 1..=10 {
        match robot.apply(&x) {
            Ok(step) => {
                x = step.x_next;
                println!("  step {k:>2}: |x - x*| = {:.3e}", dist(&x, &gait.x));
            }
            Err(failure) => {
                println!("  then: {failure}");
                return Ok(());
            }
        }
    }
    println!("  ten steps completed");
    Ok(())
}
