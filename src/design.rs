//! Design queries (`stride design`): which values of one model parameter give the robot a
//! passive periodic gait at a target speed. For each value on a grid the passive family is
//! found and continued both ways ([`crate::gait`]); a value whose family covers the target
//! gets the gait at that speed, checked periodic. One branch per value: the family through
//! the first gait the seeds find.

use crate::gait::{PoincareMap, SearchOptions};
use crate::hybrid::Hybrid;
use crate::registry::ModelEntry;
use crate::robot::Robot;
use serde::Serialize;

/// Most grid points one query may take.
pub const MAX_POINTS: usize = 64;

/// What to search.
#[derive(Clone, Debug, PartialEq)]
pub struct DesignOptions {
    /// The speed a passive gait must have, m/s.
    pub target_speed: f64,
    /// The free parameter.
    pub free: String,
    /// Its range (both ends included).
    pub range: (f64, f64),
    /// Grid points over the range (log-spaced when both ends are positive and differ by
    /// more than 4×, else evenly).
    pub points: usize,
    /// Other parameter overrides.
    pub params: Vec<(String, f64)>,
    /// Largest speed step of the family continuation, m/s.
    pub step: f64,
}

/// The family found at one parameter value.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FamilyReach {
    /// Slowest and fastest speed, m/s.
    pub range: [f64; 2],
    /// Why it ends at its slow end.
    pub low_end: &'static str,
    /// Why it ends at its fast end.
    pub high_end: &'static str,
}

/// The gait at the target speed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TargetGait {
    /// The fixed point.
    pub x: Vec<f64>,
    /// ‖P(x*) − x*‖, recomputed from one step.
    pub residual: f64,
    /// Its speed, m/s.
    pub speed: f64,
    /// Largest |multiplier|.
    pub max_abs_multiplier: f64,
}

/// One grid point.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DesignPoint {
    /// The free parameter's value.
    pub value: f64,
    /// The family, if a gait was found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub family: Option<FamilyReach>,
    /// The gait at the target speed, if the family covers it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gait: Option<TargetGait>,
    /// Why there is no family or no gait at the target, in a sentence.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// The answer.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DesignReport {
    /// The target speed, m/s.
    pub target_speed: f64,
    /// The free parameter and its range.
    pub free: String,
    /// Its range.
    pub range: [f64; 2],
    /// Every grid point, in order.
    pub points: Vec<DesignPoint>,
    /// The values with a gait at the target speed.
    pub found: Vec<f64>,
    /// The fastest speed any family reached, m/s, and at which value (none if no family).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fastest: Option<[f64; 2]>,
}

/// The grid of [`DesignOptions::points`] values over the range.
pub fn grid(range: (f64, f64), points: usize) -> Vec<f64> {
    let (a, b) = range;
    if points == 1 {
        return vec![a];
    }
    let log = a > 0.0 && b > 0.0 && (b / a > 4.0 || a / b > 4.0);
    (0..points)
        .map(|i| {
            let t = i as f64 / (points - 1) as f64;
            if log {
                (a.ln() + t * (b.ln() - a.ln())).exp()
            } else {
                a + t * (b - a)
            }
        })
        .collect()
}

/// Runs the query; `progress` is called once per grid point done.
pub fn design<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    o: &DesignOptions,
    progress: &(dyn Fn(&DesignPoint) + Sync),
) -> Result<DesignReport, String>
where
    R: Robot<NS, US, NF, UF>,
{
    use rayon::prelude::*;
    if !entry.param_names.contains(&o.free.as_str()) {
        return Err(format!(
            "`{}` is not a parameter of {}; it has: {}",
            o.free,
            entry.name,
            entry.param_names.join(", ")
        ));
    }
    if !(o.target_speed.is_finite() && o.target_speed >= 0.0) {
        return Err(format!(
            "the target speed must be finite and not negative, got {}",
            o.target_speed
        ));
    }
    if !(o.range.0.is_finite() && o.range.1.is_finite()) || o.points == 0 || o.points > MAX_POINTS {
        return Err(format!(
            "the range must be finite and the points between 1 and {MAX_POINTS} (got {:?}, {})",
            o.range, o.points
        ));
    }
    if !(o.step.is_finite() && o.step >= 1e-3 && o.step <= 5.0) {
        return Err(format!(
            "the continuation step must be between 0.001 and 5 m/s, got {}",
            o.step
        ));
    }
    let values = grid(o.range, o.points);
    // every value must be valid for the model before any work
    let all: Vec<Vec<f64>> = values
        .iter()
        .map(|&v| {
            let mut ov = o.params.clone();
            ov.push((o.free.clone(), v));
            entry.params_with(&ov).map_err(|e| e.to_string())
        })
        .collect::<Result<_, _>>()?;
    let opts = SearchOptions::default();
    let points: Vec<DesignPoint> = values
        .par_iter()
        .zip(all)
        .map(|(&value, params)| {
            let point = at_value::<R, NS, US, NF, UF>(value, &params, o, &opts);
            progress(&point);
            point
        })
        .collect();
    let found = points
        .iter()
        .filter(|p| p.gait.is_some())
        .map(|p| p.value)
        .collect();
    let fastest = points
        .iter()
        .filter_map(|p| p.family.as_ref().map(|f| [f.range[1], p.value]))
        .max_by(|a, b| a[0].total_cmp(&b[0]));
    Ok(DesignReport {
        target_speed: o.target_speed,
        free: o.free.clone(),
        range: [o.range.0, o.range.1],
        points,
        found,
        fastest,
    })
}

fn at_value<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    value: f64,
    params: &[f64],
    o: &DesignOptions,
    opts: &SearchOptions,
) -> DesignPoint
where
    R: Robot<NS, US, NF, UF>,
{
    let none = |note: String| DesignPoint {
        value,
        family: None,
        gait: None,
        note: Some(note),
    };
    let Some(robot) = Hybrid::<R, NS, US, NF, UF>::from_values(params) else {
        return none("the parameters do not make a model".into());
    };
    let robot = robot.without_contact_check();
    let map = PoincareMap::new(&robot);
    let seed = match map.any_gait(opts) {
        Ok(g) => g,
        Err(searched) => {
            return none(format!(
                "no passive gait found (seeds at {} speeds)",
                searched.len()
            ))
        }
    };
    let fam = map.family_through(&seed, o.step, opts, |_| {});
    let (lo, hi) = fam.range();
    let family = Some(FamilyReach {
        range: [lo, hi],
        low_end: fam.low_end.describe(),
        high_end: fam.high_end.describe(),
    });
    if o.target_speed < lo - 1e-9 || o.target_speed > hi + 1e-9 {
        return DesignPoint {
            value,
            family,
            gait: None,
            note: Some(format!("the family covers {lo:.3} to {hi:.3} m/s")),
        };
    }
    match map.gait_at(o.target_speed, opts) {
        Ok(g) => {
            let residual = map
                .apply(&g.x)
                .map(|s| crate::simulate::dist(&s.x_next, &g.x))
                .unwrap_or(f64::INFINITY);
            DesignPoint {
                value,
                family,
                gait: residual.is_finite().then(|| TargetGait {
                    x: g.x.clone(),
                    residual,
                    speed: g.step.speed,
                    max_abs_multiplier: g.max_abs_multiplier,
                }),
                note: (!residual.is_finite()).then(|| "the gait's step failed when checked".into()),
            }
        }
        Err(e) => DesignPoint {
            value,
            family,
            gait: None,
            note: Some(e.to_string()),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::grid;

    #[test]
    fn grids_are_log_spaced_over_wide_positive_ranges() {
        let g = grid((500.0, 50_000.0), 3);
        assert!(
            (g[1] - 5000.0).abs() < 1e-6 && (g[2] - 50_000.0).abs() < 1e-6,
            "{g:?}"
        );
        assert_eq!(grid((1.0, 2.0), 3), vec![1.0, 1.5, 2.0]);
        assert_eq!(grid((3.0, 9.0), 1), vec![3.0]);
    }
}
