//! An active gait of `stride optimize` as the gait a controller regulates to: its section
//! state `x*` and input [`Schedule`] checked against the robot (sizes, a step that completes,
//! periodicity under the schedule to [`ACTIVE_GAIT_RESIDUAL`]), and its step and `∂P/∂x`
//! under the schedule as a [`Gait`] (whose multipliers are the open-loop ones about it).
//!
//! The LQR ([`crate::control::lqr::design_about`]) corrects the schedule; the finite-time law
//! and the constrained QP controller track the stance under it
//! ([`crate::control::ftc::Reference::open_loop`]).

use crate::active::optimize::Start;
use crate::active::step::{ActiveMap, Scheduled};
use crate::control::ControlError;
use crate::gaits::poincare::{Gait, PoincareMap};
use crate::model::robot::Robot;
use crate::sim::hybrid::{Hybrid, NoRecord};
use nalgebra::SVector;

/// Largest periodicity error `‖P(x*) − x*‖` under the schedule of an active gait the
/// controllers accept.
pub const ACTIVE_GAIT_RESIDUAL: f64 = 1e-6;

/// The active gait `active` of the robot `search` (contact check off, as for gait searches)
/// as a [`Gait`]: its step and `∂P/∂x` under its schedule (flight inputs as the schedule
/// has them). Refused with a sentence where its sizes are not the robot's, its step fails or
/// it is not periodic to [`ACTIVE_GAIT_RESIDUAL`].
pub fn scheduled_gait<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    search: &Hybrid<R, NS, US, NF, UF>,
    active: &Start,
) -> Result<Gait, ControlError>
where
    R: Robot<NS, US, NF, UF>,
{
    let bad = |reason: String| ControlError::ActiveGait { reason };
    let map = PoincareMap::new(search);
    let schedule = &active.schedule;
    if active.x.len() != map.dim() || !schedule.fits(US, UF) {
        return Err(bad(format!("its sizes are not those of {}", R::NAME)));
    }
    if !(active.x.iter().all(|v| v.is_finite()) && schedule.is_finite()) {
        return Err(bad("it holds a number that is not finite".into()));
    }
    let (q, qd) = map.state(&active.x);
    let flight = SVector::<f64, UF>::from_fn(|i, _| schedule.flight[i]);
    let step = search
        .step_with_flight(
            (q, qd),
            &mut Scheduled { schedule },
            flight,
            0.0,
            0.0,
            &mut NoRecord,
        )
        .map_err(|f| bad(format!("its step fails: {f}")))?;
    let summary = map.summary(&step);
    let residual = crate::sim::deviation::dist(&summary.x_next, &active.x);
    // a NaN residual is refused too
    if residual.is_nan() || residual > ACTIVE_GAIT_RESIDUAL {
        return Err(bad(format!(
            "its step is not periodic under its schedule: |P(x) - x| = {residual:.2e} > {ACTIVE_GAIT_RESIDUAL:e}"
        )));
    }
    let d = map.dim();
    let e = search
        .evaluate(&active.x, schedule, true, &[], None)
        .map_err(|f| bad(format!("its derivatives: {f}")))?;
    let jacobian = e.d_x_next.columns(0, d).into_owned();
    Ok(Gait::new(active.x.clone(), residual, summary, jacobian, 0))
}
