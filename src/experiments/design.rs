//! Design queries (`stride design`): which values of one or two model parameters give the robot
//! a passive periodic gait at a target speed. For each point of a grid the passive family is
//! found and continued both ways ([`crate::gaits::poincare`]); a value whose family covers the target
//! gets the gait at that speed, checked periodic. Besides the family through the first gait
//! the seeds find, each value whose family misses the target runs the one search of
//! [`crate::gaits::atlas`] (its family followed along its curve to the families that branch off it
//! at branch points, where hops in place meet running gaits, and the families of the
//! mid-stance symmetric seeds), and, where none of those reaches the target, is searched for
//! other branches right at the target speed (`SectionMap::branches_at`: seeds
//! with short and with long flights, sink rates up to 8 m/s).

use crate::experiments::shard::Shard;
use crate::gaits::poincare::{PoincareMap, SearchOptions};
use crate::model::registry::ModelEntry;
use crate::model::robot::Robot;
use crate::sim::hybrid::Hybrid;
use serde::Serialize;

/// Most grid points one query may take.
pub const MAX_POINTS: usize = 64;

/// What to search.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct DesignOptions {
    /// The speed a passive gait must have, m/s.
    pub target_speed: f64,
    /// The free parameters (one or two) and their ranges (both ends included).
    pub free: Vec<(String, (f64, f64))>,
    /// Grid points per free parameter (log-spaced when both ends are positive and differ by
    /// more than 4×, else evenly); the grid of two parameters is their product.
    pub points: usize,
    /// Other parameter overrides.
    pub params: Vec<(String, f64)>,
    /// Largest speed step of the family continuation, m/s.
    pub step: f64,
    /// Seeds per seed set (short and long flights) of the other-branch search at the target
    /// speed, at values whose family misses it (0: no such search).
    pub branch_tries: usize,
    /// Whether values whose family misses the target also run the one search of
    /// [`crate::gaits::atlas`] (that family along its curve, the families branching off it, the
    /// symmetric seeds' families).
    pub follow_branches: bool,
    /// The integrator and Jacobian method of the searches (not part of a shard's record).
    #[serde(skip)]
    pub methods: crate::experiments::controlled::Methods,
}

/// Default [`DesignOptions::branch_tries`]: the best 8 seeds of each set.
pub const BRANCH_TRIES: usize = 8;

/// The family found at one parameter value.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct FamilyReach {
    /// Slowest and fastest speed, m/s.
    pub range: [f64; 2],
    /// Why it ends at its slow end.
    pub low_end: String,
    /// Why it ends at its fast end.
    pub high_end: String,
}

/// The gait at the target speed.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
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
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct DesignPoint {
    /// The free parameters' values, in [`DesignOptions::free`] order.
    pub values: Vec<f64>,
    /// The family, if a gait was found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub family: Option<FamilyReach>,
    /// The gait at the target speed, if the family covers it or another branch reaches it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gait: Option<TargetGait>,
    /// Which branch the gait is on: `family` (the family through the first gait found),
    /// `branch_point` (on a family that branches off that one, followed along its curve),
    /// `symmetric` (on a family the mid-stance symmetric seeds found, [`crate::gaits::atlas`]), or
    /// `target_search` (found by the search at the target speed, where that family does not reach: another branch, or a part of the family its continuation did not reach).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub branch: Option<String>,
    /// How many seeds the other-branch search at the target speed tried (0 if it did not run).
    pub branch_seeds_tried: usize,
    /// The speed ranges (m/s) of the families the one search finds ([`crate::gaits::atlas`]: the
    /// family itself followed along its curve, those branching off it at its branch points and
    /// those of the symmetric seeds; empty where the family covers the target, or there is
    /// none). Backward running has negative speeds.
    pub branches: Vec<[f64; 2]>,
    /// Why there is no family or no gait at the target, in a sentence.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// The answer.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct DesignReport {
    /// The target speed, m/s.
    pub target_speed: f64,
    /// The free parameters.
    pub free: Vec<String>,
    /// Their ranges.
    pub ranges: Vec<[f64; 2]>,
    /// Every grid point, in order (the last parameter varying fastest).
    pub points: Vec<DesignPoint>,
    /// The points with a gait at the target speed.
    pub found: Vec<Vec<f64>>,
    /// The largest speed, forwards or backwards, that any family of any point reached, m/s
    /// (none if no family).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fastest_speed: Option<f64>,
    /// Where it was reached.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fastest_at: Option<Vec<f64>>,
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
) -> Result<DesignReport, crate::experiments::ExperimentError>
where
    R: Robot<NS, US, NF, UF>,
{
    let (_, points) = design_points::<R, NS, US, NF, UF>(entry, o, Shard::WHOLE, progress)?;
    Ok(finish(o, points.into_iter().map(|(_, p, _)| p).collect()))
}

/// The stage of a design sweep (one: every grid point), for `--shard` and `stride merge`.
pub const DESIGN_STAGES: [&str; 1] = ["points"];

/// The grid points `shard` owns (the options checked first): the grid's size and each owned
/// point's index, result and wall time (s).
#[allow(clippy::type_complexity)]
pub fn design_points<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    o: &DesignOptions,
    shard: Shard,
    progress: &(dyn Fn(&DesignPoint) + Sync),
) -> Result<(usize, Vec<(usize, DesignPoint, f64)>), crate::experiments::ExperimentError>
where
    R: Robot<NS, US, NF, UF>,
{
    use crate::experiments::ExperimentError as E;
    use rayon::prelude::*;
    if o.free.is_empty() || o.free.len() > 2 {
        return Err(E::FreeCount { got: o.free.len() });
    }
    for (name, (lo, hi)) in &o.free {
        if !entry.param_names.contains(&name.as_str()) {
            return Err(E::NotAParameter {
                name: name.clone(),
                model: entry.name,
                params: entry.param_names.to_vec(),
            });
        }
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(E::RangeNotFinite {
                name: name.clone(),
                lo: *lo,
                hi: *hi,
            });
        }
    }
    if !(o.target_speed.is_finite() && o.target_speed >= 0.0) {
        return Err(E::TargetSpeed {
            value: o.target_speed,
        });
    }
    let total = o.points.saturating_pow(o.free.len() as u32);
    if o.points == 0 || total > MAX_POINTS {
        return Err(E::GridPoints {
            total,
            max: MAX_POINTS,
        });
    }
    if !(o.step.is_finite() && o.step >= 1e-3 && o.step <= 5.0) {
        return Err(E::ContinuationStep { value: o.step });
    }
    let axes: Vec<Vec<f64>> = o.free.iter().map(|(_, r)| grid(*r, o.points)).collect();
    let values: Vec<Vec<f64>> = match axes.as_slice() {
        [a] => a.iter().map(|&x| vec![x]).collect(),
        [a, b] => a
            .iter()
            .flat_map(|&x| b.iter().map(move |&y| vec![x, y]))
            .collect(),
        _ => return Err(E::FreeCount { got: o.free.len() }),
    };
    // every point must be valid for the model before any work
    let all: Vec<Vec<f64>> = values
        .iter()
        .map(|v| {
            let mut ov = o.params.clone();
            ov.extend(o.free.iter().map(|(n, _)| n.clone()).zip(v.iter().copied()));
            entry.params_with(&ov).map_err(E::from)
        })
        .collect::<Result<_, _>>()?;
    let opts = SearchOptions {
        jacobian: o.methods.jacobian,
        ..SearchOptions::default()
    };
    let points: Vec<(usize, DesignPoint, f64)> = values
        .into_par_iter()
        .zip(all)
        .enumerate()
        .filter(|(i, _)| shard.owns(*i))
        .map(|(i, (value, params))| {
            let t0 = std::time::Instant::now();
            let point = at_value::<R, NS, US, NF, UF>(value, &params, o, &opts);
            progress(&point);
            (i, point, t0.elapsed().as_secs_f64())
        })
        .collect();
    Ok((total, points))
}

/// The answer from every grid point's result, in grid order (what [`design`] returns, and
/// `stride merge` from the shards' points).
pub fn finish(o: &DesignOptions, points: Vec<DesignPoint>) -> DesignReport {
    let found = points
        .iter()
        .filter(|p| p.gait.is_some())
        .map(|p| p.values.clone())
        .collect();
    let fastest = points
        .iter()
        .filter_map(|p| {
            // the largest speed either way
            let branches = p.branches.iter().flat_map(|r| [r[0].abs(), r[1].abs()]);
            let top = p
                .family
                .as_ref()
                .map(|f| f.range[1].abs().max(f.range[0].abs()))
                .into_iter()
                .chain(branches)
                .fold(f64::NEG_INFINITY, f64::max);
            top.is_finite().then(|| (top, p.values.clone()))
        })
        .max_by(|a, b| a.0.total_cmp(&b.0));
    DesignReport {
        target_speed: o.target_speed,
        free: o.free.iter().map(|(n, _)| n.clone()).collect(),
        ranges: o.free.iter().map(|(_, r)| [r.0, r.1]).collect(),
        points,
        found,
        fastest_speed: fastest.as_ref().map(|f| f.0),
        fastest_at: fastest.map(|f| f.1),
    }
}

/// The answer at one grid point: the family found there and its reach, and the gait at the
/// target speed on it or, off it, on the other families of the whole search or on branches
/// searched right at the target speed.
fn at_value<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    value: Vec<f64>,
    params: &[f64],
    o: &DesignOptions,
    opts: &SearchOptions,
) -> DesignPoint
where
    R: Robot<NS, US, NF, UF>,
{
    let none = |note: String| DesignPoint {
        values: value.clone(),
        family: None,
        gait: None,
        branch: None,
        branch_seeds_tried: 0,
        branches: Vec::new(),
        note: Some(note),
    };
    let Some(robot) = Hybrid::<R, NS, US, NF, UF>::from_values(params) else {
        return none("the parameters do not make a model".into());
    };
    let mut robot = robot.without_contact_check();
    robot.integrator = o.methods.integrator;
    let map = PoincareMap::new(&robot);
    let seed = match map.any_gait(opts) {
        Ok(g) => Some(g),
        Err(searched) if o.branch_tries == 0 => {
            return none(format!(
                "no passive gait found (seeds at {} speeds)",
                searched.len()
            ))
        }
        Err(_) => None,
    };
    let family = seed
        .as_ref()
        .map(|s| family_reach(&map.family_through(s, o.step, opts, |_| {})));
    let covers = family.as_ref().is_some_and(|f| {
        o.target_speed >= f.range[0] - 1e-9 && o.target_speed <= f.range[1] + 1e-9
    });
    if covers {
        return on_family(&map, value, family, o, opts);
    }
    off_family(&map, value, family, seed.as_ref(), o, opts)
}

/// A speed within 1e-9 of 0 is a hop in place: 0, not -0.
fn tidy(v: f64) -> f64 {
    if v.abs() < 1e-9 {
        0.0
    } else {
        v
    }
}

/// The range of a family and what ended it at each end.
fn family_reach(f: &crate::gaits::poincare::Family) -> FamilyReach {
    let (lo, hi) = f.range();
    FamilyReach {
        range: [tidy(lo), tidy(hi)],
        low_end: f.low_end.describe().to_string(),
        high_end: f.high_end.describe().to_string(),
    }
}

/// The gait `g` with its residual checked by one more step (`None` where that step fails).
fn checked_gait<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    g: &crate::gaits::poincare::Gait,
) -> Option<TargetGait>
where
    R: Robot<NS, US, NF, UF>,
{
    let residual = map
        .apply(&g.x)
        .map(|s| crate::sim::deviation::dist(&s.x_next, &g.x))
        .unwrap_or(f64::INFINITY);
    residual.is_finite().then(|| TargetGait {
        x: g.x.clone(),
        residual,
        speed: g.step.speed,
        max_abs_multiplier: g.max_abs_multiplier,
    })
}

/// The answer where the family covers the target speed: its gait there.
fn on_family<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    value: Vec<f64>,
    family: Option<FamilyReach>,
    o: &DesignOptions,
    opts: &SearchOptions,
) -> DesignPoint
where
    R: Robot<NS, US, NF, UF>,
{
    match map.gait_at(o.target_speed, opts) {
        Ok(g) => {
            let gait = checked_gait(map, &g);
            DesignPoint {
                values: value,
                family,
                branch: gait.is_some().then(|| "family".to_string()),
                note: gait
                    .is_none()
                    .then(|| "the gait's step failed when checked".into()),
                gait,
                branch_seeds_tried: 0,
                branches: Vec::new(),
            }
        }
        Err(e) => DesignPoint {
            values: value,
            family,
            gait: None,
            branch: None,
            branch_seeds_tried: 0,
            branches: Vec::new(),
            note: Some(e.to_string()),
        },
    }
}

/// What the one search of the atlas finds off the family: the speed range of each family
/// it maps, and a gait at the target speed with the source of its family.
struct AtlasReach {
    ranges: Vec<[f64; 2]>,
    gait: Option<TargetGait>,
    found_by: Option<crate::gaits::atlas::SeedSource>,
}

/// Every other family the one search finds (off the family's branch points, from the
/// symmetric seeds), and the first family along its curve, which may reach past where the
/// speed steps stop.
fn atlas_reach<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    seed: Option<&crate::gaits::poincare::Gait>,
    target_speed: f64,
    opts: &SearchOptions,
) -> AtlasReach
where
    R: Robot<NS, US, NF, UF>,
{
    let atlas = map.atlas(
        &crate::gaits::atlas::AtlasOptions {
            speed_scan: false,
            ..Default::default()
        },
        opts,
        seed.iter()
            .map(|g| ((*g).clone(), crate::gaits::atlas::SeedSource::SpeedScan))
            .collect(),
        |_| {},
    );
    let ranges = atlas
        .families
        .iter()
        .map(|f| {
            let (lo, hi) = f.range();
            [tidy(lo), tidy(hi)]
        })
        .collect();
    let (gait, found_by) = match map.gait_on_atlas(&atlas, target_speed, opts) {
        Some((g, k)) => (checked_gait(map, &g), Some(atlas.families[k].source)),
        None => (None, None),
    };
    AtlasReach {
        ranges,
        gait,
        found_by,
    }
}

/// The answer where the family misses the target speed: the families that branch off it
/// (followed along their curves), then other branches searched right at the target speed.
fn off_family<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    value: Vec<f64>,
    family: Option<FamilyReach>,
    seed: Option<&crate::gaits::poincare::Gait>,
    o: &DesignOptions,
    opts: &SearchOptions,
) -> DesignPoint
where
    R: Robot<NS, US, NF, UF>,
{
    let tries = o.branch_tries;
    let reach = if o.follow_branches {
        atlas_reach(map, seed, o.target_speed, opts)
    } else {
        AtlasReach {
            ranges: Vec::new(),
            gait: None,
            found_by: None,
        }
    };
    let from_branch = reach.gait.is_some();
    let other = reach.gait.or_else(|| {
        map.branches_at(o.target_speed, tries, opts)
            .iter()
            .find_map(|g| checked_gait(map, g))
    });
    let tried = 2 * tries;
    let branch = match (&other, from_branch) {
        (Some(_), true) => Some(match reach.found_by {
            Some(crate::gaits::atlas::SeedSource::Symmetric) => "symmetric".to_string(),
            Some(crate::gaits::atlas::SeedSource::SpeedScan) => "family".to_string(),
            _ => "branch_point".to_string(),
        }),
        (Some(_), false) => Some("target_search".to_string()),
        _ => None,
    };
    let note = other.is_none().then(|| {
        let missed = missed_note(family.as_ref(), &reach.ranges);
        if tries == 0 {
            missed
        } else {
            format!(
                "{missed}; no other branch at {} m/s from {tried} seeds with short and long flights",
                o.target_speed
            )
        }
    });
    DesignPoint {
        values: value,
        family,
        branches: reach.ranges,
        branch,
        note,
        gait: other,
        branch_seeds_tried: tried,
    }
}

/// Why a point has no gait at the target: how far its family and the whole search's
/// families reach.
fn missed_note(family: Option<&FamilyReach>, branch_reach: &[[f64; 2]]) -> String {
    let missed = match family {
        Some(f) => format!(
            "the family covers {:.3} to {:.3} m/s",
            f.range[0], f.range[1]
        ),
        None => "no passive gait found at the scanned speeds".to_string(),
    };
    if branch_reach.is_empty() {
        return missed;
    }
    let lo = branch_reach
        .iter()
        .map(|r| r[0])
        .fold(f64::INFINITY, f64::min);
    let hi = branch_reach
        .iter()
        .map(|r| r[1])
        .fold(f64::NEG_INFINITY, f64::max);
    format!(
        "{missed}; the {} families of the whole search (along the curve, branch points, symmetric seeds) cover {lo:.3} to {hi:.3} m/s",
        branch_reach.len()
    )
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
