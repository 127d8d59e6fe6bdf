//! The one passive-gait search behind `stride gait`, `stride gaits` and `stride design`: every
//! seed source (the model's default speed and the speed scan of `SectionMap::any_gait`,
//! the symmetric seeds of [`crate::gaits::symmetric`], gaits the caller brings, such as one
//! followed through a parameter change by [`continue_in_parameter`]), each distinct family
//! followed along its curve both ways with the families branching off it
//! ([`crate::gaits::continuation`]), and the gait at a speed looked up on them.

use crate::gaits::continuation::{ArcEnd, ArclengthOptions};
use crate::gaits::poincare::{Gait, NoGait, PoincareMap, SearchOptions};
use crate::gaits::section::SectionMap;
use crate::gaits::symmetric::SymmetricOptions;
use crate::model::robot::Robot;
use crate::sim::hybrid::Hybrid;
use serde::Serialize;

/// Where a family's first gait came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SeedSource {
    /// The model's default speed, then the speed scan (`SectionMap::any_gait`).
    SpeedScan,
    /// A gait symmetric about mid-stance (`SectionMap::symmetric_gaits`).
    Symmetric,
    /// A gait of the model file's robot followed through the parameter change
    /// ([`continue_in_parameter`]).
    ParameterContinuation,
    /// A family met at a branch point of another one.
    BranchPoint,
}

impl SeedSource {
    /// A few words for people.
    pub fn describe(&self) -> &'static str {
        match self {
            SeedSource::SpeedScan => "the speed scan's seeds",
            SeedSource::Symmetric => "the mid-stance symmetric seeds",
            SeedSource::ParameterContinuation => {
                "the model file's gait followed through the parameter change"
            }
            SeedSource::BranchPoint => "a branch point of another family",
        }
    }
}

/// One family of passive gaits, followed along its curve.
#[derive(Clone, Debug)]
pub struct MappedFamily {
    /// What found its first gait.
    pub source: SeedSource,
    /// The gaits in the order of the curve.
    pub gaits: Vec<Gait>,
    /// Why the curve ends at its first and at its last gait.
    pub ends: [ArcEnd; 2],
    /// Speeds where the speed turns back along the curve, m/s.
    pub folds: Vec<f64>,
    /// Speed (m/s) and energy (J) of the gaits next to its branch points.
    pub branch_points: Vec<[f64; 2]>,
}

impl MappedFamily {
    /// The slowest and fastest speed on it, m/s.
    pub fn range(&self) -> (f64, f64) {
        self.gaits
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), g| {
                (a.min(g.step.speed), b.max(g.step.speed))
            })
    }

    /// Whether `x` lies on the curve: within 2 % (relative to 1 + |x|) of a segment between
    /// neighbouring gaits.
    pub fn contains(&self, x: &[f64]) -> bool {
        let scale = 1.0 + x.iter().map(|v| v * v).sum::<f64>().sqrt();
        let near = |a: &[f64], b: &[f64]| {
            let ab: Vec<f64> = b.iter().zip(a).map(|(p, q)| p - q).collect();
            let ax: Vec<f64> = x.iter().zip(a).map(|(p, q)| p - q).collect();
            let len2: f64 = ab.iter().map(|v| v * v).sum();
            let t = if len2 > 0.0 {
                (ab.iter().zip(&ax).map(|(p, q)| p * q).sum::<f64>() / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            ax.iter()
                .zip(&ab)
                .map(|(p, q)| (p - t * q).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        match self.gaits.as_slice() {
            [] => false,
            [one] => near(&one.x, &one.x) < 0.02 * scale,
            many => many
                .windows(2)
                .any(|w| near(&w[0].x, &w[1].x) < 0.02 * scale),
        }
    }
}

/// Every family the search found.
#[derive(Clone, Debug)]
pub struct Atlas {
    /// The families, those of the speed scan's first gait first, then by seed source.
    pub families: Vec<MappedFamily>,
    /// Whether the robot's stance mirrors, so that symmetric seeds were searched.
    pub symmetric_searched: bool,
}

impl Atlas {
    /// The slowest and fastest speed over all families, m/s (`None` if there is none).
    pub fn range(&self) -> Option<(f64, f64)> {
        self.families
            .iter()
            .map(MappedFamily::range)
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
    }
}

/// What the search runs.
#[derive(Clone, Debug, PartialEq)]
pub struct AtlasOptions {
    /// The symmetric seeds' settings.
    pub symmetric: SymmetricOptions,
    /// The curve following's settings.
    pub arclength: ArclengthOptions,
    /// Whether to run the speed scan for a first gait (off where the caller brings it).
    pub speed_scan: bool,
}

impl Default for AtlasOptions {
    /// The symmetric and the arclength defaults, with the speed scan.
    fn default() -> Self {
        AtlasOptions {
            symmetric: SymmetricOptions::default(),
            arclength: ArclengthOptions::default(),
            speed_scan: true,
        }
    }
}

impl dyn SectionMap + '_ {
    /// Every family of passive gaits the seeds reach: the speed scan's first gait, the
    /// symmetric gaits and `extra` (the caller's seeds), each followed along its curve both
    /// ways with the families branching off it, unless an earlier family already holds it.
    /// `progress` sees each gait found. Empty if the robot declares no passive gait.
    pub fn atlas(
        &self,
        o: &AtlasOptions,
        opts: &SearchOptions,
        extra: Vec<(Gait, SeedSource)>,
        mut progress: impl FnMut(&Gait),
    ) -> Atlas {
        let mut atlas = Atlas {
            families: Vec::new(),
            symmetric_searched: false,
        };
        if !self.roles().passive_gait {
            return atlas;
        }
        let mut seeds: Vec<(Gait, SeedSource)> = Vec::new();
        if o.speed_scan {
            if let Ok(g) = self.any_gait(opts) {
                seeds.push((g, SeedSource::SpeedScan));
            }
        }
        seeds.extend(extra);
        atlas.symmetric_searched = self.has_mirror();
        seeds.extend(
            self.symmetric_gaits(&o.symmetric, opts)
                .into_iter()
                .map(|g| (g, SeedSource::Symmetric)),
        );
        for (seed, source) in seeds {
            if atlas.families.iter().any(|f| f.contains(&seed.x)) {
                continue;
            }
            let a = self.family_arclength(&seed, &o.arclength, opts, &mut progress);
            atlas.families.push(MappedFamily {
                source,
                gaits: a.family.gaits,
                ends: a.ends,
                folds: a.folds,
                branch_points: a.branch_points,
            });
            for b in a.branches {
                let Some(first) = b.arc.gaits.last() else {
                    continue;
                };
                if atlas.families.iter().any(|f| f.contains(&first.x)) {
                    continue;
                }
                atlas.families.push(MappedFamily {
                    source: SeedSource::BranchPoint,
                    gaits: b.arc.gaits.clone(),
                    // its first end is the branch point it starts at
                    ends: [ArcEnd::BranchPoint, b.arc.end],
                    folds: b.arc.folds.clone(),
                    branch_points: Vec::new(),
                });
            }
        }
        atlas
    }

    /// The gait at `speed` on the families of `atlas`, in their order: on each, from every
    /// pair of neighbouring gaits whose speeds bracket `speed`, the search from the guess
    /// interpolated between them. The gait and the index of its family.
    pub fn gait_on_atlas(
        &self,
        atlas: &Atlas,
        speed: f64,
        opts: &SearchOptions,
    ) -> Option<(Gait, usize)> {
        for (k, f) in atlas.families.iter().enumerate() {
            for w in f.gaits.windows(2) {
                let (a, b) = (w[0].step.speed, w[1].step.speed);
                if (a - speed) * (b - speed) > 0.0 {
                    continue;
                }
                let t = if (b - a).abs() > 0.0 {
                    (speed - a) / (b - a)
                } else {
                    0.0
                };
                let guess: Vec<f64> = w[0]
                    .x
                    .iter()
                    .zip(&w[1].x)
                    .map(|(p, q)| p + t * (q - p))
                    .collect();
                if let Ok(g) = self.find_gait(speed, &guess, opts) {
                    return Some((g, k));
                }
            }
        }
        None
    }
}

/// The gait `gait` of the robot with parameter values `from`, followed at its speed through
/// the straight path to the values `to` (steps of at most a tenth of the way, halved on
/// failure down to 1/640): the gait of the robot with `to`, or `None` where the path loses
/// it. `configure` sets up each robot on the way as the caller's (limits, contact check).
pub fn continue_in_parameter<
    R,
    const NS: usize,
    const US: usize,
    const NF: usize,
    const UF: usize,
>(
    gait: &Gait,
    from: &[f64],
    to: &[f64],
    configure: impl Fn(Hybrid<R, NS, US, NF, UF>) -> Hybrid<R, NS, US, NF, UF>,
    opts: &SearchOptions,
) -> Option<Gait>
where
    R: Robot<NS, US, NF, UF>,
{
    let speed = gait.step.speed;
    let mut at = 0.0_f64;
    let mut h = 0.1_f64;
    let mut current = gait.clone();
    while at < 1.0 {
        let next = (at + h).min(1.0);
        let values: Vec<f64> = from
            .iter()
            .zip(to)
            .map(|(a, b)| a + next * (b - a))
            .collect();
        let robot = configure(Hybrid::<R, NS, US, NF, UF>::from_values(&values)?);
        let map = PoincareMap::new(&robot);
        match map.find_gait(speed, &current.x, opts) {
            Ok(g) => {
                current = g;
                at = next;
                h = (h * 1.5).min(0.1);
            }
            Err(_) => {
                h /= 2.0;
                if h < 1.0 / 640.0 {
                    return None;
                }
            }
        }
    }
    Some(current)
}

/// Where `SectionMap::gait_at_located` found its gait.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "found_by", rename_all = "snake_case")]
pub enum GaitOrigin {
    /// The seeds at the requested speed ([`PoincareMap::seeds`]).
    SeedsAtSpeed,
    /// The speed continuation of the family through the speed scan's first gait.
    FirstFamily,
    /// A gait of other parameter values followed through the change to these
    /// ([`crate::gaits::atlas::continue_in_parameter`]; `stride gait --follow FILE`).
    Followed,
    /// A family of the whole search (`SectionMap::atlas`).
    Family {
        /// What found the family.
        source: SeedSource,
        /// The speeds it covers, m/s.
        range: [f64; 2],
    },
}

impl GaitOrigin {
    /// A sentence for people.
    pub fn describe(&self) -> String {
        match self {
            GaitOrigin::SeedsAtSpeed => "found from the seeds at this speed".to_string(),
            GaitOrigin::FirstFamily => {
                "on the family through the speed scan's first gait".to_string()
            }
            GaitOrigin::Followed => "followed from the gait file's parameters to these".to_string(),
            GaitOrigin::Family { source, range } => format!(
                "on the family found by {} (it covers {:.3} to {:.3} m/s)",
                source.describe(),
                range[0],
                range[1]
            ),
        }
    }
}

impl dyn SectionMap + '_ {
    /// The passive gait at `speed`: from seeds at that speed, else by continuation of the
    /// family from the first gait found (see `SectionMap::any_gait`), else on any family
    /// the whole search finds (`SectionMap::atlas`).
    pub fn gait_at(&self, speed: f64, opts: &SearchOptions) -> Result<Gait, NoGait> {
        self.gait_at_located(speed, opts).map(|(g, _)| g)
    }

    /// `SectionMap::gait_at` with where the gait was found.
    pub fn gait_at_located(
        &self,
        speed: f64,
        opts: &SearchOptions,
    ) -> Result<(Gait, GaitOrigin), NoGait> {
        if !self.roles().passive_gait {
            return Err(NoGait::declared(speed));
        }
        let mut searched = vec![speed];
        if let Some(g) = self.gait_from_seeds(speed, opts) {
            return Ok((g, GaitOrigin::SeedsAtSpeed));
        }
        let first = self.any_gait(opts);
        let mut nearest = None;
        let mut range = None;
        if let Ok(seed) = &first {
            let fam = self.continue_family(seed, speed, 0.5, opts, |_| {});
            let last = fam.last().cloned().unwrap_or(seed.clone());
            if (last.step.speed - speed).abs() < 1e-9 {
                return Ok((last, GaitOrigin::FirstFamily));
            }
            let other = self.continue_family(
                seed,
                if speed > seed.step.speed { 0.0 } else { 1e3 },
                0.5,
                opts,
                |_| {},
            );
            let far = other.last().map_or(seed.step.speed, |g| g.step.speed);
            range = Some((last.step.speed.min(far), last.step.speed.max(far)));
            nearest = Some(last);
        }
        // the speed scan ran above: its gait seeds the whole search instead of a second scan
        let atlas = self.atlas(
            &AtlasOptions {
                speed_scan: false,
                ..Default::default()
            },
            opts,
            first
                .iter()
                .map(|g| (g.clone(), SeedSource::SpeedScan))
                .collect(),
            |_| {},
        );
        if let Some((g, k)) = self.gait_on_atlas(&atlas, speed, opts) {
            let f = &atlas.families[k];
            let (lo, hi) = f.range();
            return Ok((
                g,
                GaitOrigin::Family {
                    source: f.source,
                    range: [lo, hi],
                },
            ));
        }
        if let Some((lo, hi)) = atlas.range() {
            range = Some(range.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))));
            if nearest.is_none() {
                nearest = atlas
                    .families
                    .iter()
                    .flat_map(|f| &f.gaits)
                    .min_by(|a, b| {
                        (a.step.speed - speed)
                            .abs()
                            .total_cmp(&(b.step.speed - speed).abs())
                    })
                    .cloned();
            }
        }
        if first.is_err() && atlas.families.is_empty() {
            if let Err(tried) = first {
                searched.extend(tried);
            }
        }
        Err(NoGait {
            requested: speed,
            range,
            nearest,
            searched,
            declared_none: false,
        })
    }

    /// The gait `stride gait` runs without `--speed`: at the model's default speed if it
    /// declares one and a gait exists there, else the middle of the family found.
    pub fn default_gait(&self, opts: &SearchOptions) -> Result<Gait, NoGait> {
        if !self.roles().passive_gait {
            return Err(NoGait::declared(self.roles().default_speed.unwrap_or(0.0)));
        }
        if let Some(v) = self.roles().default_speed {
            if let Ok(g) = self.gait_at(v, opts) {
                return Ok(g);
            }
        }
        let seed = self.any_gait(opts).map_err(|searched| NoGait {
            requested: self.roles().default_speed.unwrap_or(f64::NAN),
            range: None,
            nearest: None,
            searched,
            declared_none: false,
        })?;
        let fam = self.family_through(&seed, 0.5, opts, |_| {});
        Ok(fam.middle().clone())
    }
}
