//! The figures of `stride reproduce`, one function per figure, each drawn from the typed
//! [`Results`] and [`Traces`] alone (so `stride reproduce --only FIG` can redraw any of them
//! from the saved files), through the plotting functions of [`crate::paper::figures`].

use super::cases::pct;
use super::results::{FigureEntry, Pieces, Results, Traces};
use crate::paper::figures::{self, CaseSeries, FamilyPoint, GainCurve, PhaseCurve};
use crate::paper::PaperError;
use std::path::{Path, PathBuf};

/// Draws a figure into a directory, returning the files written.
pub type DrawFn = fn(&Path, &Results, &Traces) -> Result<Vec<PathBuf>, PaperError>;

/// A figure of the reproduction: its file stem, its heading and caption in the report, and how
/// it is drawn.
pub struct FigureSpec {
    /// File stem (`stem.svg`, `stem.png`); the name `--only` takes.
    pub stem: &'static str,
    /// Heading in the report.
    pub title: &'static str,
    /// Caption in the report.
    pub caption: fn(&Results) -> String,
    /// Draws it.
    pub draw: DrawFn,
}

/// Every figure, in the report's order.
pub const FIGURES: [FigureSpec; 12] = [
    FigureSpec {
        stem: "fig02_gain_curves",
        title: "Fig. 2: foot length against each gain",
        caption: |_| {
            "Required foot length at 4 % against one gain at a time, the others at the optimum, as the change from its value at the optimum (mm). With the exact model the curve is flat to integration accuracy (s ≡ 0: the gains drop out); under the model error the gains matter, but only by fractions of a millimetre on a foot length of metres, and the search's optimum need not be a minimum of these curves: the objective keeps falling slowly beyond the grids the paper's procedure searches.".into()
        },
        draw: fig02_gain_curves,
    },
    FigureSpec {
        stem: "fig03_07_11_position_error",
        title: "Figs. 3, 7, 11: position error",
        caption: |_| {
            "Tracking error of each stance coordinate in the first stance; it follows the cubic v(t) exactly and is zero from T_cs on.".into()
        },
        draw: fig03_position_error,
    },
    FigureSpec {
        stem: "fig04_08_12_velocity_error",
        title: "Figs. 4, 8, 12: velocity error",
        caption: |_| "Velocity tracking error in the first stance; zero from T_cs on.".into(),
        draw: fig04_velocity_error,
    },
    FigureSpec {
        stem: "fig05_09_13_zmp",
        title: "Figs. 5, 9, 13: ZMP",
        caption: |_| {
            "ZMP relative to the ankle over the samples where N is at least 5 % of the weight, one panel per case, with the model's foot edges; last panel: the normal force.".into()
        },
        draw: fig05_zmp,
    },
    FigureSpec {
        stem: "fig06_10_14_inputs",
        title: "Figs. 6, 10, 14: control inputs",
        caption: |_| "The stance inputs in the first stance.".into(),
        draw: fig06_inputs,
    },
    FigureSpec {
        stem: "fig15_phase_diagram",
        title: "Fig. 15: phase diagram of leg 1",
        caption: |_| {
            "q1 against its rate over 10 steps (stance and flight; the line breaks at each touchdown, where the legs swap labels), the LQR with point feet beside the finite-time controller; grey: the passive gait. The LQR runs are drawn with the contact not enforced (the ground may pull), as the paper shows them diverging: with the contact enforced, all three fail at the first instant of the first stance, because the constant leg force the LQR asks for pulls the foot off the ground while the spring force is still zero.".into()
        },
        draw: fig15_phase,
    },
    FigureSpec {
        stem: "fig_gait_family",
        title: "The gait family",
        caption: |r| {
            format!("Stance and flight durations, the smallest spring coordinate and the largest Floquet multiplier along the family of passive gaits, with the default {:.1} m/s gait marked.", r.gait.speed)
        },
        draw: fig_gait_family,
    },
    FigureSpec {
        stem: "fig_passive_divergence",
        title: "Passive divergence",
        caption: |_| {
            "The passive robot from a 0.1 % deviation: the touchdown error grows by about the largest multiplier per step until the run fails; right: q1 against the periodic gait.".into()
        },
        draw: fig_passive_divergence,
    },
    FigureSpec {
        stem: "fig_touchdown_errors",
        title: "Touchdown errors",
        caption: |_| {
            "‖x_k − x*‖ at each touchdown (log scale; values below 1e-16 drawn at 1e-16): the finite-time controller removes the error within the first stance; the LQR (contact not enforced, as in Fig. 15) cannot, and its runs end where a curve stops.".into()
        },
        draw: fig_touchdown_errors,
    },
    FigureSpec {
        stem: "fig_threshold",
        title: "The threshold, beside the paper",
        caption: |r| {
            format!("The required foot length against the deviation (log scale): the threshold sweep for a {:.2} m foot over 2 steps, the first stances of the 10-step cases, and the paper's foot lengths at 1, 4 and 8 %; the vertical lines are stride's threshold and the paper's ({:.2} %).", r.threshold.settings.controller.foot, 100.0 * r.paper.threshold_30cm)
        },
        draw: fig_threshold,
    },
    FigureSpec {
        stem: "fig_regions",
        title: "The regions of the three stance controllers",
        caption: |r| {
            let g = &r.regions.regions.search;
            format!("The fraction of {} seeded random deviation directions per size from which each controller is back within {} % of ||x*|| of the gait after {} steps, without a failure, with the ZMP on the foot and the contact kept; colour: controller, line style: foot (solid {:.2} m, dashed {:.2} m). The finite-time law's ZMP is checked after the fact, the constrained controller keeps it by construction at every sample, the LQR's point foot carries no ankle torque. Black dashed: the paper's threshold for a 0.30 m foot ({:.2} %).", g.directions, 100.0 * g.tolerance, g.steps, g.feet.first().copied().unwrap_or(f64::NAN), g.feet.last().copied().unwrap_or(f64::NAN), 100.0 * r.paper.threshold_30cm)
        },
        draw: fig_regions,
    },
    FigureSpec {
        stem: "design_map",
        title: "Which spring gives a passive gait at the paper's speed",
        caption: |r| match &r.design_map {
            Some(d) => {
                let reached = d.points.iter().filter(|p| p.gait_at_target).count();
                format!("The speeds the passive family covers (markers: fastest, dotted: slowest) against the spring stiffness {} ({}, log scale), from `{}`; the dashed line is the paper's {} m/s, which {} of the {} values reach.", d.free, d.unit, d.command, d.target_speed, reached, d.points.len())
            }
            None => "This model has no parameter `k`: no design map.".into(),
        },
        draw: fig_design_map,
    },
];

fn fig_design_map(dir: &Path, r: &Results, _: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    let Some(d) = &r.design_map else {
        return Ok(Vec::new());
    };
    let pts: Vec<(f64, f64, f64)> = d
        .points
        .iter()
        .map(|p| {
            let [lo, hi] = p.range.unwrap_or([f64::NAN, f64::NAN]);
            (p.value, lo, hi)
        })
        .collect();
    figures::fig_design_map(
        dir,
        &format!("{} ({})", d.free, d.unit),
        true,
        d.target_speed,
        &[(String::new(), pts)],
    )
}

fn fig_regions(dir: &Path, r: &Results, _: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    use crate::experiments::regions::Controller;
    let reg = &r.regions.regions;
    let mut curves = Vec::new();
    for (c, controller) in Controller::ALL.iter().enumerate() {
        for (f, &foot) in reg.search.feet.iter().enumerate() {
            curves.push(figures::RegionCurve {
                label: format!("{}, {foot:.2} m foot", controller.label()),
                controller: c,
                foot: f,
                points: reg
                    .rows
                    .iter()
                    .filter(|row| row.controller == *controller && row.foot == foot)
                    .map(|row| (row.size, row.fraction))
                    .collect(),
            });
        }
    }
    figures::fig_regions(dir, &curves, r.paper.threshold_30cm)
}

/// The figures of the finite-time cases on the active gait, drawn where `stride reproduce`
/// ran with `--active-gait` (after [`FIGURES`], in the report's order).
pub const ACTIVE_FIGURES: [FigureSpec; 3] = [
    FigureSpec {
        stem: "active_position_error",
        title: "The active gait: position error",
        caption: |r| {
            format!("Figs. 3, 7, 11 on the active gait ({}): tracking error of each stance coordinate in the first stance, the reference being the stance under the gait's schedule.", active_speed(r))
        },
        draw: active_position_error,
    },
    FigureSpec {
        stem: "active_zmp",
        title: "The active gait: ZMP",
        caption: |r| {
            format!("Figs. 5, 9, 13 on the active gait ({}): the ZMP relative to the ankle where N is at least 5 % of the weight, the paper's foot lengths dashed; last panel: the normal force.", active_speed(r))
        },
        draw: active_zmp,
    },
    FigureSpec {
        stem: "active_inputs",
        title: "The active gait: control inputs",
        caption: |r| {
            format!("Figs. 6, 10, 14 on the active gait ({}): the stance inputs in the first stance, the schedule's feedforward included.", active_speed(r))
        },
        draw: active_inputs,
    },
];

fn active_speed(r: &Results) -> String {
    r.active
        .as_ref()
        .map_or("none".into(), |a| format!("{:.2} m/s", a.speed))
}

/// The cases on the active gait, labelled by their deviations (none without an active gait).
fn active_cases(r: &Results, t: &Traces) -> Vec<CaseSeries> {
    let Some(a) = &r.active else {
        return Vec::new();
    };
    t.active_cases
        .iter()
        .zip(&a.ftc.cases)
        .map(|(c, case)| case_series(c, pct(case.deviation)))
        .collect()
}

fn active_position_error(dir: &Path, r: &Results, t: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    let cases = active_cases(r, t);
    if cases.is_empty() {
        return Ok(Vec::new());
    }
    figures::position_error_figure(
        dir,
        "active_position_error",
        &format!(
            "Position error in the first stance on the active gait ({}), finite-time controller, 1 / 4 / 8 % deviation",
            active_speed(r)
        ),
        &cases,
        &names(&t.coordinates),
    )
}

fn active_zmp(dir: &Path, r: &Results, t: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    let (cases, Some(a)) = (active_cases(r, t), &r.active) else {
        return Ok(Vec::new());
    };
    if cases.is_empty() {
        return Ok(Vec::new());
    }
    figures::zmp_figure(
        dir,
        "active_zmp",
        &format!(
            "ZMP during the first stance on the active gait ({}), relative to the ankle, 1 / 4 / 8 % deviation",
            active_speed(r)
        ),
        &cases,
        a.ftc.settings.controller.foot,
        &r.paper.foot_length.values(),
    )
}

fn active_inputs(dir: &Path, r: &Results, t: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    let cases = active_cases(r, t);
    if cases.is_empty() {
        return Ok(Vec::new());
    }
    figures::inputs_figure(
        dir,
        "active_inputs",
        &format!(
            "Control inputs in the first stance on the active gait ({}), finite-time controller, 1 / 4 / 8 % deviation",
            active_speed(r)
        ),
        &cases,
        &names(&t.inputs),
    )
}

/// The figure's entry in `results.json`.
pub fn entry(spec: &FigureSpec, results: &Results) -> FigureEntry {
    FigureEntry {
        stem: spec.stem.into(),
        svg: format!("{}.svg", spec.stem),
        png: format!("{}.png", spec.stem),
        title: spec.title.into(),
        caption: (spec.caption)(results),
    }
}

/// The figure named `name`: its stem, or a prefix of exactly one stem (`fig15`).
pub fn find(name: &str) -> Result<&'static FigureSpec, PaperError> {
    if let Some(f) = FIGURES
        .iter()
        .chain(&ACTIVE_FIGURES)
        .find(|f| f.stem == name)
    {
        return Ok(f);
    }
    let starts: Vec<&FigureSpec> = FIGURES
        .iter()
        .chain(&ACTIVE_FIGURES)
        .filter(|f| !name.is_empty() && f.stem.starts_with(name))
        .collect();
    match starts.as_slice() {
        [one] => Ok(one),
        [] => Err(PaperError::UnknownFigure { name: name.into() }),
        _ => Err(PaperError::AmbiguousFigure { name: name.into() }),
    }
}

/// Pieces as points with a NaN between pieces (where a line breaks).
pub fn joined(p: &Pieces) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for (k, piece) in p.iter().enumerate() {
        if k > 0 {
            out.push((f64::NAN, f64::NAN));
        }
        out.extend(piece.iter().map(|q| (q[0], q[1])));
    }
    out
}

fn case_labels(r: &Results) -> Vec<String> {
    r.ftc.cases.iter().map(|c| pct(c.deviation)).collect()
}

fn gain_curves(points: &[super::results::CurveRecord], names: &[String]) -> Vec<GainCurve> {
    names
        .iter()
        .enumerate()
        .map(|(j, name)| GainCurve {
            name: name.clone(),
            points: points
                .iter()
                .filter(|c| c.gain == j)
                .map(|c| (c.value, c.foot_length.unwrap_or(f64::NAN)))
                .collect(),
        })
        .collect()
}

fn fig02_gain_curves(dir: &Path, r: &Results, _: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    let names = crate::experiments::controlled::gain_names(r.tune.best_gains.len() / 2);
    let err_label = format!(
        "model error ({})",
        r.model
            .model_error
            .iter()
            .map(|e| format!("{} = {}", e.name, e.value))
            .collect::<Vec<_>>()
            .join(", ")
    );
    figures::fig02_gain_curves(
        dir,
        &gain_curves(&r.tune.exact_curves, &names),
        &gain_curves(&r.tune.curves, &names),
        &r.tune.best_gains,
        &r.paper.optimal_gains,
        &err_label,
    )
}

fn case_series(c: &super::results::CaseTrace, label: String) -> CaseSeries {
    CaseSeries {
        label,
        t: c.t.clone(),
        q_err: c.q_err.clone(),
        qd_err: c.qd_err.clone(),
        u: c.u.clone(),
        zmp: joined(&c.zmp),
        normal: c.normal.clone(),
    }
}

fn cases(r: &Results, t: &Traces) -> Vec<CaseSeries> {
    t.cases
        .iter()
        .zip(case_labels(r))
        .map(|(c, label)| case_series(c, label))
        .collect()
}

fn names(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

fn fig03_position_error(dir: &Path, r: &Results, t: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    figures::fig03_position_error(dir, &cases(r, t), &names(&t.coordinates))
}

fn fig04_velocity_error(dir: &Path, r: &Results, t: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    figures::fig04_velocity_error(dir, &cases(r, t), &names(&t.coordinates))
}

fn fig05_zmp(dir: &Path, r: &Results, t: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    figures::fig05_zmp(
        dir,
        &cases(r, t),
        r.ftc.settings.controller.foot,
        &r.paper.foot_length.values(),
    )
}

fn fig06_inputs(dir: &Path, r: &Results, t: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    figures::fig06_inputs(dir, &cases(r, t), &names(&t.inputs))
}

/// The LQR runs' labels: how far each got (contact not enforced).
fn lqr_labels(r: &Results) -> Vec<String> {
    r.lqr
        .iter()
        .flat_map(|l| &l.cases_contact_not_enforced)
        .map(|c| {
            let (l, n) = (pct(c.deviation), c.steps.len());
            match &c.failure {
                Some(f) => format!("{l}: fails in step {} ({})", n + 1, f.kind()),
                None => format!("{l}: {n} steps"),
            }
        })
        .collect()
}

fn fig15_phase(dir: &Path, r: &Results, t: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    let curves = |labels: Vec<String>, p: &[Pieces]| -> Vec<PhaseCurve> {
        labels
            .into_iter()
            .zip(p)
            .map(|(label, p)| PhaseCurve {
                label,
                points: joined(p),
            })
            .collect()
    };
    figures::fig15_phase(
        dir,
        &curves(lqr_labels(r), &t.lqr_phase),
        &curves(case_labels(r), &t.ftc_phase),
        &joined(&t.passive_phase),
    )
}

fn fig_gait_family(dir: &Path, r: &Results, _: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    let fam: Vec<FamilyPoint> = r
        .gait_family
        .gaits
        .iter()
        .map(|g| FamilyPoint {
            speed: g.speed,
            stance: g.stance_duration,
            flight: g.flight_duration,
            max_multiplier: g.max_abs_multiplier,
            min_leg: g.min_leg_length.unwrap_or(f64::NAN),
        })
        .collect();
    figures::fig_gait_family(dir, &fam, r.gait.speed)
}

fn fig_passive_divergence(dir: &Path, r: &Results, t: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    let p = &r.passive;
    let mut errs = vec![(0.0, p.start_error_norm)];
    errs.extend(p.steps.iter().map(|s| (s.step as f64, s.error_norm)));
    let how = match &p.failure {
        Some(f) => format!("(fails in step {}: {})", p.steps.len() + 1, f.kind()),
        None => format!("({} steps)", p.steps.len()),
    };
    figures::fig_passive_divergence(
        dir,
        &errs,
        &joined(&t.passive_q1),
        &joined(&t.gait_q1),
        &pct(p.deviation),
        &how,
    )
}

fn fig_touchdown_errors(dir: &Path, r: &Results, _: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    let ftc: Vec<(String, Vec<(f64, f64)>)> = r
        .ftc
        .cases
        .iter()
        .zip(case_labels(r))
        .map(|(c, l)| {
            let mut p = vec![(0.0, c.start_error_norm)];
            p.extend(
                c.steps
                    .iter()
                    .map(|s| (s.step as f64, s.touchdown_error_norm.max(1e-16))),
            );
            (l, p)
        })
        .collect();
    let lqr: Vec<(String, Vec<(f64, f64)>)> = r
        .lqr
        .iter()
        .flat_map(|l| &l.cases_contact_not_enforced)
        .zip(lqr_labels(r))
        .map(|(c, l)| {
            let mut p = vec![(0.0, c.start_error_norm)];
            p.extend(
                c.steps
                    .iter()
                    .map(|s| (s.step as f64, s.touchdown_error_norm.max(1e-16))),
            );
            (l, p)
        })
        .collect();
    figures::fig_touchdown_errors(dir, &ftc, &lqr)
}

fn fig_threshold(dir: &Path, r: &Results, _: &Traces) -> Result<Vec<PathBuf>, PaperError> {
    let sweep: Vec<(f64, f64)> = r
        .threshold
        .sweep
        .iter()
        .map(|s| (s.deviation, s.foot_length.unwrap_or(f64::NAN)))
        .collect();
    let cases: Vec<(f64, f64)> = r
        .ftc
        .cases
        .iter()
        .filter_map(|c| {
            c.first_stance
                .as_ref()
                .map(|f| (c.deviation, f.foot_length))
        })
        .collect();
    let paper: Vec<(f64, f64)> = [0.01, 0.04, 0.08]
        .into_iter()
        .zip(r.paper.foot_length.values())
        .collect();
    figures::fig_threshold(
        dir,
        &sweep,
        &cases,
        &paper,
        r.threshold.settings.controller.foot,
        r.threshold.threshold,
        r.paper.threshold_30cm,
    )
}
