//! `stride lqr-region`: the largest deviation the LQR brings back within 20 steps, beside the
//! finite-time controller's, by bisection; as a table or JSON.

use stride::control::lqr::RegionOptions;
use stride::experiments::controlled::Methods;

use crate::lqr::lqr_setup;
use crate::options::{JsonArg, LqrArgs};

/// `stride lqr-region`.
#[derive(clap::Args)]
pub struct LqrRegionArgs {
    #[command(flatten)]
    lqr: LqrArgs,
    /// Largest deviation tried.
    #[arg(long, default_value = "20%", value_parser = stride::sim::deviation::parse_deviation)]
    max: f64,
    #[command(flatten)]
    output: JsonArg,
}

/// Runs `stride lqr-region`.
pub fn run(args: &LqrRegionArgs, methods: Methods) -> Result<(), String> {
    let direction = args.lqr.run.direction()?;
    let (_, setup) = lqr_setup(&args.lqr, methods, &direction)?;
    let opts = RegionOptions {
        max_deviation: args.max,
        ..Default::default()
    };
    eprintln!("bisecting the regions of the LQR and of the finite-time controller ...");
    let v = setup.region_json(&direction, &opts);
    if args.output.json {
        out!("{}", serde_json::to_string_pretty(&v).unwrap());
        return Ok(());
    }
    let pct = |k: &str| {
        v[k].as_f64()
            .map_or("-".to_string(), |x| format!("{:.3} %", x * 100.0))
    };
    out!(
        "closed-loop spectral radius {:.4}",
        v["closed_loop_spectral_radius"]
            .as_f64()
            .unwrap_or(f64::NAN)
    );
    out!(
        "LQR region (back within 20 steps):                      {}",
        pct("region")
    );
    out!(
        "finite-time controller region:                          {}",
        pct("ftc_region")
    );
    out!(
        "finite-time controller, ZMP on the foot, contact kept:  {}",
        pct("ftc_region_feasible")
    );
    if let Some(e) = v["ftc_error"].as_str() {
        out!("the finite-time controller does not apply: {e}");
    }
    Ok(())
}
