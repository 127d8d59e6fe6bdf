//! `report.md` of `stride reproduce`, rendered from the typed [`Results`] alone (the value
//! `results.json` serializes, so the text and the JSON cannot disagree), one function per
//! section; and the paper's reported figures ([`paper`]).

use crate::paper::results::{FtcCase, Paper, PerCase, PerCaseBound, RegionSection, Results};
use std::fmt::Write as _;

/// The paper's numbers the report compares with (`results.json` field `paper`): its section 4
/// (Figs. 5, 6, 9, 10, 13, 14, eq. 26, Table 3). The paper gives no stance duration.
pub fn paper() -> Paper {
    Paper {
        gait_speed: 10.0,
        foot_length: PerCase {
            p1: 0.151,
            p4: 0.162,
            p8: 0.589,
        },
        max_torque: PerCaseBound {
            values: PerCase {
                p1: 35.0,
                p4: 80.0,
                p8: 30.0,
            },
            note_8: "less than 30 N m".into(),
        },
        max_force: PerCaseBound {
            values: PerCase {
                p1: 20.0,
                p4: 20.0,
                p8: 150.0,
            },
            note_8: "less than 150 N".into(),
        },
        optimal_foot_length: 0.162,
        optimal_gains: vec![190.0, 150.0, 90.0, 40.0, 150.0, 210.0],
        threshold_30cm: 0.0539,
        lqr_region: 0.005,
        lqr_region_note: "stabilizes below 0.5 %, fails at 1, 4 and 8 %".into(),
        source: "the paper's section 4 (Figs. 5, 6, 9, 10, 13, 14, eq. 26, Table 3)".into(),
    }
}

fn f(x: f64, digits: usize) -> String {
    format!("{x:.digits$}")
}

fn pct(x: f64, digits: usize) -> String {
    format!("{:.digits$} %", x * 100.0)
}

fn sci(x: f64) -> String {
    format!("{x:.1e}")
}

fn list(v: &[f64], fmt: impl Fn(f64) -> String) -> String {
    v.iter().map(|x| fmt(*x)).collect::<Vec<_>>().join(", ")
}

fn gains(v: &[f64]) -> String {
    list(v, |x| f(x, 0))
}

fn median(v: &[f64]) -> Option<f64> {
    let mut xs: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    xs.sort_by(f64::total_cmp);
    xs.get(xs.len() / 2).copied()
}

/// The report's Markdown.
pub fn render(r: &Results) -> String {
    let mut s = String::new();
    intro(&mut s, r);
    model(&mut s, r);
    gait(&mut s, r);
    settings(&mut s, r);
    comparison(&mut s, r);
    active(&mut s, r);
    sensitivity(&mut s, r);
    regions(&mut s, r);
    design_map(&mut s, r);
    passive(&mut s, r);
    figures(&mut s, r);
    s
}

fn intro(s: &mut String, r: &Results) {
    let _ = writeln!(
        s,
        "# stride reproduce: the finite-time running controller, paper vs stride\n"
    );
    let _ = writeln!(
        s,
        "Everything below was computed by `stride reproduce{}` (stride {}) and every number is read from `results.json` in this directory. {}\n",
        if r.quick { " --quick" } else { "" },
        r.stride_version,
        if r.quick {
            "**This is the quick run**: the gain search is reduced to one-gain curves around the paper's gains (no 3⁶ grids), and the gait family, the threshold sweep and the region bisection are coarser; the 1 / 4 / 8 % cases are the same as in the full run."
        } else {
            "This is the full run."
        }
    );
}

fn model(s: &mut String, r: &Results) {
    let m = &r.model;
    let _ = writeln!(
        s,
        "## The model\n\n`{}` (`{}`), with its model file's parameters (the paper's Table 1 for the paper's robot).\n",
        m.name, m.file
    );
    let _ = writeln!(s, "| parameter | value |\n|---|---|");
    for (n, v) in &m.params {
        let _ = writeln!(s, "| `{n}` | {} |", f(*v, 3));
    }
    let _ = writeln!(
        s,
        "\nTotal mass {} kg, weight {} N.\n",
        f(m.total_mass, 1),
        f(m.weight, 1)
    );
}

fn gait(s: &mut String, r: &Results) {
    let g = &r.gait;
    let range = r.gait_family.range;
    let _ = writeln!(s, "## The gait, and why\n");
    let spring = r.model.params.get("k").map_or(String::new(), |k| {
        format!(
            " (k = {} N/m for {} kg)",
            f(*k, 0),
            f(r.model.total_mass, 0)
        )
    });
    let v = f(r.paper.gait_speed, 0);
    let _ = writeln!(
        s,
        "**The paper's {v} m/s gait does not exist for this robot.** The family of passive gaits that stride finds runs from **{} m/s** (where the flight time shrinks to zero) to **{} m/s** (where the stance shank length b shrinks to zero): the soft spring{spring} cannot support faster passive running with this leg, and seeds searched directly at {v} m/s did not converge either. Another branch may exist; stride reports only what it finds.\n",
        f(range[0], 2),
        f(range[1], 2)
    );
    let mults: Vec<String> = g
        .multipliers
        .iter()
        .map(|m| {
            if m.im.abs() > 1e-9 {
                format!("{:.2}{:+.2}i", m.re, m.im)
            } else {
                format!("{:.2}", m.re)
            }
        })
        .collect();
    // coordinates first, then rates, each by name
    let mut fixed: Vec<(&String, &f64)> = g.fixed_point.iter().collect();
    fixed.sort_by_key(|(n, _)| (n.ends_with("_dot"), n.as_str()));
    let smallest_b = g
        .min_leg_length
        .map_or(String::new(), |b| format!(" (smallest b = {} m)", f(b, 2)));
    let _ = writeln!(
        s,
        "The default gait is **{} m/s**, a round speed inside the family with a real flight phase ({} s of flight in a {} s step) and the leg well away from collapse{smallest_b}; slower gaits barely leave the ground, faster ones are more unstable. Stance {} s, flight {} s, step length {} m, fixed point x* = [{}] = [{}] (residual {:.1e}). Multipliers: {} — unstable (largest |λ| = {}), with the family direction at 1. Passive gaits need the ground to pull slightly near touchdown and takeoff (smallest normal force {} N, under 1 % of the weight).\n",
        f(g.speed, 2),
        f(g.flight_duration, 3),
        f(g.stance_duration + g.flight_duration, 3),
        f(g.stance_duration, 4),
        f(g.flight_duration, 4),
        f(g.step_length, 4),
        fixed.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(", "),
        fixed.iter().map(|(_, v)| f(**v, 4)).collect::<Vec<_>>().join(", "),
        g.residual,
        mults.join(", "),
        f(g.max_abs_multiplier, 2),
        f(g.min_normal_force, 2)
    );
}

fn settings(s: &mut String, r: &Results) {
    let fs = &r.ftc.settings;
    let c = &fs.controller;
    let _ = writeln!(s, "## Settings\n");
    let _ = writeln!(
        s,
        "- Deviations: x0 = x* + δ with ‖δ‖ = p‖x*‖ (Euclidean norm on the section state), δ along x* (`direction: scale`); the paper does not say which direction it used."
    );
    let _ = writeln!(s, "- Finite-time controller (eqs. 13–23): K1 = diag({}), K2 = diag({}) (eq. 26), A = diag({}), γ = {}, T_cs = {} × stance = {} s, cubic `{}`, sig^γ linear inside |s| < {}; the paper gives neither A nor γ.", gains(&c.k1), gains(&c.k2), gains(&c.a_diag), f(c.gamma, 2), f(c.t_cs_fraction, 2), f(c.t_cs, 4), c.cubic, c.sig_epsilon);
    let _ = writeln!(s, "- ZMP x_zmp = τ1 / N relative to the ankle, where N ≥ {} of the weight (extremes over continuous time: {} uniform samples per stance, refined between them); the contact counts as feasible while N ≥ −{} of the weight. Foot: the model's {} m, centred on the ankle.", pct(c.zmp_min_normal, 0), 1000, pct(c.contact_tolerance, 0), f(c.foot, 2));
    let _ = writeln!(
        s,
        "- Integration: `{}` (auto: DOP853 for passive phases, Rodas5P for stances under feedback), rtol = {:.0e}, atol = {:.0e}, event tolerance {:.0e}.",
        c.integrator, c.rtol, c.atol, c.event_tol
    );
    let _ = writeln!(
        s,
        "- Cases: {}, {} steps each, exact model.",
        fs.deviation
            .iter()
            .map(|p| pct(*p, 0))
            .collect::<Vec<_>>()
            .join(", "),
        fs.steps
    );
    let plant = r
        .tune
        .settings
        .plant_params
        .iter()
        .map(|p| {
            let believed = r
                .model
                .params
                .get(&p.name)
                .map_or("its default".into(), |v| f(*v, 2));
            format!(
                "`{} = {}` in the simulated robot (the controller believes {believed})",
                p.name,
                f(p.value, 2)
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    let _ = writeln!(s, "- Gain search (Fig. 2): {}; objective the largest foot length over 2 steps at 4 %; under the model error {plant}, because with an exact model the gains drop out (s ≡ 0).", r.tune.mode);
    let ts = &r.threshold.settings;
    let _ = writeln!(
        s,
        "- Threshold: foot {} m, sweep 0 to 10 % in steps of {}, spline estimate, then bisection to {} on the simulation; {} steps per run.",
        f(ts.controller.foot, 2),
        pct(ts.sweep_step, 1),
        pct(ts.resolution, 3),
        ts.steps
    );
    let (Some(lqr), Some(lqr_region)) = (&r.lqr, &r.lqr_region) else {
        let why = r.lqr_skipped.as_deref().unwrap_or("no design");
        let _ = writeln!(
            s,
            "- Event-based LQR (reference [4]): not run on this robot: {why}.\n"
        );
        return;
    };
    let ls = &lqr.settings;
    let region = &lqr_region.settings.region;
    let how = match ls.linearization.as_deref() {
        Some("variational") => "from the step's variational equations",
        _ => "by central differences",
    };
    let _ = writeln!(s, "- Event-based LQR (reference [4], point feet, τ1 = 0): u = [{}] held constant per phase, A and B of the Poincaré map {how}, Q = diag({}), R = diag({}), unit multiplier handling `{}`; closed-loop spectral radius {}. Region: bisection on the deviation, {} steps per trial, a run comes back if its last touchdown error is at most {} of its first.\n", lqr.u_names.join(", "), gains(&ls.q), list(&ls.r, |x| format!("{x:.0e}")), lqr.design.unit_multiplier.handling, f(lqr.design.closed_loop_spectral_radius, 3), region.steps, region.return_ratio);
}

fn first_stance_rows(s: &mut String, r: &Results, p: &Paper) {
    let why_zmp = "the ankle torque that cancels the error within T_cs is large while N is small early in the stance; what moves it is measured in \"What sets the foot length\" below";
    let label = |c: &FtcCase| pct(c.deviation, 0);
    for (i, (c, paper_foot)) in r.ftc.cases.iter().zip(p.foot_length.values()).enumerate() {
        let stride = match &c.first_stance {
            None => "no stance completed".to_string(),
            Some(fs) => {
                let extra = if fs.contact_feasible {
                    String::new()
                } else {
                    format!(
                        " (contact infeasible: N down to {} N)",
                        f(fs.min_normal_force, 0)
                    )
                };
                format!(
                    "[{}, {}] m, L_foot = {} m{extra}",
                    f(fs.zmp_min, 3),
                    f(fs.zmp_max, 3),
                    f(fs.foot_length, 3)
                )
            }
        };
        let _ = writeln!(
            s,
            "| ZMP range, {} (first stance) | L_foot = {} m | {stride} | {} |",
            label(c),
            f(paper_foot, 3),
            if i == 0 { why_zmp } else { "as above" }
        );
    }
    let torque = p.max_torque.values.values();
    let force = p.max_force.values.values();
    for (i, c) in r.ftc.cases.iter().enumerate() {
        let lt = if i == 2 { "< " } else { "" };
        let peaks = c.first_stance.as_ref().map_or("—".into(), |fs| {
            fs.peak_inputs
                .iter()
                .map(|(k, v)| format!("{} {}", k.trim_start_matches("max_abs_"), f(*v, 0)))
                .collect::<Vec<_>>()
                .join(", ")
        });
        let _ = writeln!(
            s,
            "| peak inputs, {}: torque / leg force | {lt}{} N m / {lt}{} N | {peaks} (N m for torques, N for forces) | {} |",
            label(c),
            f(torque.get(i).copied().unwrap_or(f64::NAN), 0),
            f(force.get(i).copied().unwrap_or(f64::NAN), 0),
            if i == 0 { "as for the ZMP: the ankle torque carries the correction" } else { "as above" }
        );
    }
}

fn lqr_rows(s: &mut String, r: &Results, p: &Paper) {
    let (Some(lqr), Some(reg)) = (&r.lqr, &r.lqr_region) else {
        let why = r.lqr_skipped.as_deref().unwrap_or("no design");
        let _ = writeln!(
            s,
            "| LQR region (point feet) | < {} | not run on this robot: {why} | |",
            pct(p.lqr_region, 1)
        );
        return;
    };
    let lqr_fail = lqr
        .cases
        .iter()
        .map(|c| match &c.failure {
            Some(fl) => format!("fails ({})", fl.kind()),
            None => format!("returns to {}", sci(c.final_error_norm)),
        })
        .collect::<Vec<_>>();
    let _ = writeln!(s, "| LQR region (point feet) | < {} (fails at 1, 4, 8 %) | {} (fails at {}); 1 / 4 / 8 %: {} | close to the paper. Here the region is bounded by the contact: the LQR holds the leg force F1 = −K δx constant over the stance, and at touchdown, where the spring force is still zero, a negative F1 makes the ground pull at once (t = 0) |", pct(p.lqr_region, 1), pct(reg.region, 2), reg.fails_at.map_or("—".into(), |x| pct(x, 2)), lqr_fail.join(", "));
    let free = lqr
        .cases_contact_not_enforced
        .iter()
        .map(|c| match &c.failure {
            Some(fl) => format!("fails in step {} ({})", c.steps_completed + 1, fl.kind()),
            None => format!(
                "error {} after {} steps",
                sci(c.final_error_norm),
                c.steps_completed
            ),
        })
        .collect::<Vec<_>>();
    let _ = writeln!(
        s,
        "| LQR, 1 / 4 / 8 %, contact not enforced | diverges (Fig. 15) | {} | the ground may pull here; Fig. 15 and the touchdown-error figure show these runs |",
        free.join("; ")
    );
    let ftc = match (reg.ftc_region, &reg.ftc_error) {
        (Some(x), _) => format!(
            "{} ({})",
            pct(x, 2),
            reg.ftc_fails_at.map_or(
                format!("≥ {}", pct(reg.settings.region.max_deviation, 0)),
                |x| format!("fails at {}", pct(x, 2))
            )
        ),
        (None, Some(e)) => format!("not computed: {e}"),
        (None, None) => "not computed".into(),
    };
    let _ = writeln!(
        s,
        "| FTC region, ankle torque unlimited | larger than the LQR's | {ftc} | the ankle torque can cancel any error when the foot and contact are not checked |"
    );
    let fair = match reg.ftc_region_feasible {
        Some(x) => format!(
            "{} ({})",
            pct(x, 3),
            reg.ftc_feasible_fails_at
                .map_or("no failure found".into(), |x| format!(
                    "fails at {}",
                    pct(x, 3)
                ))
        ),
        None => "not computed (the model has no foot length)".into(),
    };
    let _ = writeln!(
        s,
        "| FTC region, ZMP on the {} m foot and N > 0 | not given | {fair} | the fair comparison with the point-footed LQR: the ZMP leaves the foot for tiny deviations on this gait |\n",
        f(r.ftc.settings.controller.foot, 2),
    );
}

fn comparison(s: &mut String, r: &Results) {
    let p = &r.paper;
    let g = &r.gait;
    let _ = writeln!(s, "## Paper vs stride\n");
    let _ = writeln!(
        s,
        "| quantity | paper | stride | why they differ |\n|---|---|---|---|"
    );
    let _ = writeln!(
        s,
        "| gait speed | {} m/s | {} m/s | no passive gait above {} m/s for this robot (see above) |",
        f(p.gait_speed, 0),
        f(g.speed, 2),
        f(r.gait_family.range[1], 2)
    );
    let _ = writeln!(
        s,
        "| stance duration | not given | {} s (flight {} s) | different gait |",
        f(g.stance_duration, 4),
        f(g.flight_duration, 4)
    );
    first_stance_rows(s, r, p);
    let ok = r.ftc.cases.iter().all(|c| c.all_converged);
    let finals = r
        .ftc
        .cases
        .iter()
        .map(|c| c.final_touchdown_error_norm.map_or("—".into(), sci))
        .collect::<Vec<_>>()
        .join(" / ");
    let _ = writeln!(
        s,
        "| recovery within {} steps, 1 / 4 / 8 % | yes | {}; touchdown error after {} steps {finals} | with an exact model the error is exactly the cubic v(t), zero from T_cs on |",
        r.ftc.settings.steps,
        if ok { "yes, every stance converges by T_cs" } else { "not in every stance" },
        r.ftc.settings.steps,
    );
    let t = &r.tune;
    let _ = writeln!(
        s,
        "| optimal gains k11..k23 | {} | {} | under the model error; the objective changes by {} mm over the {} |",
        gains(&p.optimal_gains),
        gains(&t.best_gains),
        f(t.coarse_spread * 1000.0, 2),
        if r.quick { "curves" } else { "coarse grid" }
    );
    let _ = writeln!(
        s,
        "| L_foot at the optimum (4 %) | {} m | {} m (paper's gains: {} m) | the gains change L_foot by millimetres only; with the exact model not at all ({} mm) |",
        f(p.optimal_foot_length, 3),
        f(t.best_foot_length, 3),
        t.paper_foot_length.map_or("not searched".into(), |x| f(x, 3)),
        f(t.exact_spread * 1000.0, 3)
    );
    let th = &r.threshold;
    let _ = writeln!(
        s,
        "| deviation threshold, 30 cm foot | {} | {} (with a feasible contact: {}; spline estimate {}) | the required foot length at 1 % is already metres on this gait |",
        pct(p.threshold_30cm, 2),
        pct(th.threshold, 3),
        pct(th.threshold_contact_feasible, 3),
        pct(th.spline_estimate, 3)
    );
    lqr_rows(s, r, p);
    let _ = writeln!(s, "The paper does not state in which direction its deviations point, nor A and γ; different choices move these figures, and the direction matters most (`stride ftc --direction random` reports the worst and median over random directions).\n");
}

/// The finite-time experiments on the active gait, beside the paper and the passive gait.
fn active(s: &mut String, r: &Results) {
    let Some(a) = &r.active else {
        return;
    };
    let p = &r.paper;
    let _ = writeln!(
        s,
        "## The paper's experiments on an active gait\n\nThe same cases and threshold on the optimal active gait given with `--active-gait` (a gait of `stride optimize`, passive flight; the law's reference is the stance under its schedule, whose input is the law's feedforward). Its schedule's peaks: {}.\n",
        a.peak_schedule
            .iter()
            .map(|(k, v)| format!("{k} {}", f(*v, 2)))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        s,
        "| quantity | paper | passive gait | active gait |\n|---|---|---|---|"
    );
    let _ = writeln!(
        s,
        "| gait speed | {} m/s | {} m/s | {} m/s |",
        f(p.gait_speed, 0),
        f(r.gait.speed, 2),
        f(a.speed, 2)
    );
    let _ = writeln!(
        s,
        "| stance / flight duration | not given | {} / {} s | {} / {} s |",
        f(r.gait.stance_duration, 4),
        f(r.gait.flight_duration, 4),
        f(a.stance_duration, 4),
        f(a.flight_duration, 4)
    );
    let foot = |c: &FtcCase| {
        c.first_stance
            .as_ref()
            .map_or("no stance completed".to_string(), |fs| {
                format!(
                    "{} m{}",
                    f(fs.foot_length, 3),
                    if fs.contact_feasible {
                        String::new()
                    } else {
                        format!(" (N down to {} N)", f(fs.min_normal_force, 0))
                    }
                )
            })
    };
    let peaks = |c: &FtcCase| {
        c.first_stance.as_ref().map_or("—".into(), |fs| {
            fs.peak_inputs
                .iter()
                .map(|(k, v)| format!("{} {}", k.trim_start_matches("max_abs_"), f(*v, 0)))
                .collect::<Vec<_>>()
                .join(", ")
        })
    };
    let converged = |c: &FtcCase| {
        c.steps.first().map_or("no".to_string(), |st| {
            if st.converged {
                "yes".into()
            } else {
                "no".into()
            }
        })
    };
    for ((c, ac), paper_foot) in r
        .ftc
        .cases
        .iter()
        .zip(&a.ftc.cases)
        .zip(p.foot_length.values())
    {
        let label = pct(c.deviation, 0);
        let _ = writeln!(
            s,
            "| L_foot, {label} (first stance) | {} m | {} | {} |",
            f(paper_foot, 3),
            foot(c),
            foot(ac)
        );
        let _ = writeln!(
            s,
            "| peak inputs, {label} | | {} | {} |",
            peaks(c),
            peaks(ac)
        );
        let _ = writeln!(
            s,
            "| first stance converged by T_cs, {label} | yes | {} | {} |",
            converged(c),
            converged(ac)
        );
    }
    let _ = writeln!(
        s,
        "| deviation threshold, 30 cm foot | {} | {} | {} |",
        pct(p.threshold_30cm, 2),
        pct(r.threshold.threshold, 3),
        pct(a.threshold.threshold, 3)
    );
    let region = |reg: Option<&RegionSection>, skipped: Option<&str>| match reg {
        Some(reg) => format!(
            "{} (fails at {}; spectral radius {})",
            pct(reg.region, 2),
            reg.fails_at.map_or("—".into(), |x| pct(x, 2)),
            f(reg.closed_loop_spectral_radius, 3)
        ),
        None => format!("not run: {}", skipped.unwrap_or("no design")),
    };
    let _ = writeln!(
        s,
        "| LQR region (point feet) | < {} | {} | {} |\n",
        pct(p.lqr_region, 1),
        region(r.lqr_region.as_ref(), r.lqr_skipped.as_deref()),
        region(a.lqr_region.as_ref(), a.lqr_skipped.as_deref())
    );
    let reg = &a.regions.regions;
    let _ = writeln!(
        s,
        "The regions of the three stance controllers about the active gait, as in \"The regions of the three stance controllers\" below (`{}`, {:.0} s; the finite-time law and the constrained controller track the stance under the schedule, the LQR corrects the schedule):\n",
        a.regions.command, a.regions.seconds
    );
    regions_table(s, reg);
    regions_failure_reasons(s, reg);
    let _ = writeln!(s);
}

/// The sensitivity table's rows: per factor and setting T_cs and each case's L_foot, |τ| and N.
fn sensitivity_rows(s: &mut String, sec: &crate::paper::sensitivity::SensitivitySection) {
    use crate::paper::sensitivity::FirstStance;
    let cell = |c: &crate::paper::sensitivity::SensitivityCase, k: usize| match &c.outcome {
        FirstStance::Reached {
            foot_length,
            peak_ankle_torque,
            min_normal_force,
        } => [
            f(*foot_length, 3),
            f(*peak_ankle_torque, 1),
            f(*min_normal_force, 1),
        ][k]
            .clone(),
        FirstStance::Ended { .. } => "ended".to_string(),
    };
    for row in &sec.rows {
        if let Some(note) = &row.note {
            let _ = writeln!(
                s,
                "| {} | {} | — | not run: {note} | | |",
                row.factor, row.setting
            );
            continue;
        }
        let col = |k: usize| {
            row.cases
                .iter()
                .map(|c| cell(c, k))
                .collect::<Vec<_>>()
                .join(" / ")
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            row.factor,
            row.setting,
            row.t_cs.map_or("—".into(), |t| f(t, 4)),
            col(0),
            col(1),
            col(2)
        );
    }
}

/// The sensitivity cases whose first stance ended early, and why.
fn sensitivity_ended(s: &mut String, sec: &crate::paper::sensitivity::SensitivitySection) {
    use crate::paper::sensitivity::FirstStance;
    let ended: Vec<String> = sec
        .rows
        .iter()
        .flat_map(|row| {
            row.cases.iter().filter_map(move |c| match &c.outcome {
                FirstStance::Ended { ended } => Some(format!(
                    "{} = {}, {}: {ended}",
                    row.factor,
                    row.setting,
                    crate::paper::cases::pct(c.deviation)
                )),
                _ => None,
            })
        })
        .collect();
    if !ended.is_empty() {
        let _ = writeln!(s, "\n\"ended\": {}.", ended.join("; "));
    }
}

/// For each deviation, the setting that changes the baseline's L_foot the most.
fn sensitivity_largest_effects(
    s: &mut String,
    sec: &crate::paper::sensitivity::SensitivitySection,
) {
    use crate::paper::sensitivity::FirstStance;
    // the largest effect on each case's L_foot, from the table
    let foot = |row: &crate::paper::sensitivity::SensitivityRow, i: usize| match row
        .cases
        .get(i)
        .map(|c| &c.outcome)
    {
        Some(FirstStance::Reached { foot_length, .. }) => Some(*foot_length),
        _ => None,
    };
    if let Some(base) = sec.rows.first() {
        let mut lines = Vec::new();
        for (i, d) in sec.deviations.iter().enumerate() {
            let Some(b) = foot(base, i) else { continue };
            let best = sec.rows[1..]
                .iter()
                .filter_map(|row| foot(row, i).map(|x| (row, x)))
                .max_by(|a, c| (a.1 - b).abs().total_cmp(&(c.1 - b).abs()));
            if let Some((row, x)) = best {
                lines.push(format!(
                    "at {} the largest change of L_foot comes from {} = {} ({} m against {} m)",
                    crate::paper::cases::pct(*d),
                    row.factor,
                    row.setting,
                    f(x, 3),
                    f(b, 3)
                ));
            }
        }
        if !lines.is_empty() {
            let _ = writeln!(s, "\nFrom the table: {}.", lines.join("; "));
        }
    }
}

/// The section on what sets the foot length: the sensitivity table and what it shows.
fn sensitivity(s: &mut String, r: &Results) {
    let sec = &r.sensitivity;
    let _ = writeln!(s, "## What sets the foot length\n");
    let _ = writeln!(
        s,
        "Each row reruns the first stance of the {} cases with one setting changed from the baseline (the cases as above). L_foot is the ZMP's range over the stance, |τ| the largest ankle torque, N the smallest normal force.\n",
        sec.deviations.iter().map(|d| crate::paper::cases::pct(*d)).collect::<Vec<_>>().join(" / ")
    );
    let _ = writeln!(
        s,
        "| factor | setting | T_cs, s | L_foot, m | peak \\|τ\\|, N m | min N, N |\n|---|---|---|---|---|---|"
    );
    sensitivity_rows(s, sec);
    sensitivity_ended(s, sec);
    sensitivity_largest_effects(s, sec);
    let _ = writeln!(s);
}

/// The regions table: per controller and foot the fraction recovered at each size.
fn regions_table(s: &mut String, reg: &crate::experiments::regions::Regions) {
    use crate::experiments::regions::Controller;
    let g = &reg.search;
    let _ = write!(s, "| controller | foot |");
    for p in &g.sizes {
        let _ = write!(s, " {} |", pct(*p, 0));
    }
    let _ = write!(s, "\n|---|---|");
    for _ in &g.sizes {
        let _ = write!(s, "---|");
    }
    let _ = writeln!(s);
    for ctl in Controller::ALL {
        for &foot in &g.feet {
            let _ = write!(s, "| {} | {} m |", ctl.label(), f(foot, 2));
            for row in reg
                .rows
                .iter()
                .filter(|row| row.controller == ctl && row.foot == foot)
            {
                let _ = write!(s, " {} |", pct(row.fraction, 0));
            }
            let _ = writeln!(s);
        }
    }
    let _ = writeln!(s);
}

/// Where the constrained controller's constraints bound, per foot and over its unrecovered runs.
fn regions_binding(s: &mut String, reg: &crate::experiments::regions::Regions) {
    let g = &reg.search;
    for (k, &foot) in g.feet.iter().enumerate() {
        let b = &reg.binding[k];
        let Some(v) = &reg.between_samples[k] else {
            let _ = writeln!(
                s,
                "- Constrained controller, {} m foot: no stance of its runs was sampled.",
                f(foot, 2)
            );
            continue;
        };
        let share = |n: usize| pct(n as f64 / b.samples as f64, 1);
        let _ = writeln!(
            s,
            "- Constrained controller, {} m foot: over {} samples the ZMP was at the foot's edge at {}, N at its margin at {}, on the friction cone at {}, an input at its limit at {}. Between the samples (the input held while the state moves) the worst excursions on the simulated robot were {} N m of ankle moment beyond the foot's edge, N {} N below the margin and {} N beyond the friction cone.",
            f(foot, 2),
            b.samples,
            share(b.zmp),
            share(b.normal),
            share(b.friction),
            share(b.limit),
            f(v.zmp_moment, 3),
            f(v.normal, 2),
            f(v.friction, 2)
        );
    }
    for row in reg.rows.iter().filter(|row| row.recovered < row.runs) {
        if let Some(b) = row.binding_unrecovered.filter(|b| b.samples > 0) {
            let share = |n: usize| pct(n as f64 / b.samples as f64, 1);
            let _ = writeln!(
                s,
                "- Constrained controller, {} m foot, {}: {} of {} runs not recovered; over their {} samples the ZMP bound at {}, N's margin at {}, friction at {}, a limit at {}.",
                f(row.foot, 2),
                pct(row.size, 0),
                row.runs - row.recovered,
                row.runs,
                b.samples,
                share(b.zmp),
                share(b.normal),
                share(b.friction),
                share(b.limit)
            );
        }
    }
}

/// Why each controller's runs were not recovered, over all sizes and feet.
fn regions_failure_reasons(s: &mut String, reg: &crate::experiments::regions::Regions) {
    use crate::experiments::regions::Controller;
    let why = |ctl: Controller| {
        let mut all: std::collections::BTreeMap<String, usize> = Default::default();
        for row in reg.rows.iter().filter(|row| row.controller == ctl) {
            for (k, n) in &row.reasons {
                *all.entry(k.clone()).or_default() += n;
            }
        }
        all.iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    for ctl in Controller::ALL {
        let _ = writeln!(
            s,
            "- Why {} runs were not recovered (all sizes and feet): {}.",
            ctl.label(),
            match why(ctl) {
                w if w.is_empty() => "none failed".to_string(),
                w => w,
            }
        );
    }
}

/// The section on the regions of the three stance controllers.
fn regions(s: &mut String, r: &Results) {
    let reg = &r.regions.regions;
    let g = &reg.search;
    let c = &reg.constrained_settings;
    let _ = writeln!(s, "## The regions of the three stance controllers\n");
    let _ = writeln!(
        s,
        "The fraction of {} seeded random deviation directions (seed {}) per size from which each controller is back on the gait (within {} of ||x*|| after {} steps, no failure) with the ZMP on the foot and the contact kept (`{}`, {:.0} s). The paper's finite-time law has its ZMP checked after the fact wherever N ≥ 5 % of the weight (over continuous time), as the threshold does; the constrained controller (`stride::control::constrained`: every {} ms a QP tracks the law's acceleration in the mass-matrix norm) keeps at every sample the ZMP in the foot, N ≥ {} of the weight, |F_t| ≤ {} · N and |u| ≤ {} N m / {} N; the LQR's point foot carries no ankle torque (ZMP at the ankle), and its contact check is on. The paper claims a threshold of {} for a 0.30 m foot.\n",
        g.directions,
        g.seed,
        pct(g.tolerance, 1),
        g.steps,
        r.regions.command,
        r.regions.seconds,
        c.sample_period * 1e3,
        pct(c.constraints.min_normal_fraction, 0),
        c.constraints.friction,
        c.constraints.max_torque,
        c.constraints.max_force,
        pct(r.paper.threshold_30cm, 2)
    );
    regions_table(s, reg);
    regions_binding(s, reg);
    regions_failure_reasons(s, reg);
    let _ = writeln!(s);
}

fn design_map(s: &mut String, r: &Results) {
    let Some(d) = &r.design_map else {
        return;
    };
    let _ = writeln!(
        s,
        "## Which spring gives a passive gait at the paper's speed
"
    );
    let _ = writeln!(
        s,
        "The passive family found at each spring stiffness, continued both ways, and the other families of the one search of `stride gaits` (branch points, symmetric seeds; `{}`, {:.1} s; `stride design` also searches other branches right at the target speed, and takes a range and a second free parameter). The paper's gait runs at {} m/s.\n",
        d.command, d.seconds, d.target_speed
    );
    let _ = writeln!(
        s,
        "| {} ({}) | slowest, m/s | fastest, m/s | ends (slow / fast) | other families, m/s | gait at {} m/s |",
        d.free, d.unit, d.target_speed
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    let speed = |v: f64| f(if v.abs() < 1e-9 { 0.0 } else { v }, 3);
    for p in &d.points {
        let (lo, hi) = p
            .range
            .map_or(("none".to_string(), "none".to_string()), |[a, b]| {
                (speed(a), speed(b))
            });
        let ends = p
            .ends
            .as_ref()
            .map_or("no gait found".to_string(), |[a, b]| format!("{a} / {b}"));
        let branches = if p.branches.is_empty() {
            "none".to_string()
        } else {
            p.branches
                .iter()
                .map(|[a, b]| format!("{} to {}", speed(*a), speed(*b)))
                .collect::<Vec<_>>()
                .join("; ")
        };
        let _ = writeln!(
            s,
            "| {} | {lo} | {hi} | {ends} | {branches} | {} |",
            f(p.value, 1),
            if p.gait_at_target { "yes" } else { "no" }
        );
    }
    if let (Some(v), Some(at)) = (d.fastest_speed, d.fastest_at) {
        let _ = writeln!(
            s,
            "\nThe fastest reached is {} m/s, at {} = {} {}.\n",
            f(v, 3),
            d.free,
            f(at, 1),
            d.unit
        );
    }
}

fn passive(s: &mut String, r: &Results) {
    let p = &r.passive;
    let _ = writeln!(
        s,
        "## The passive run\n\nFrom a {} deviation the passive robot completes {} steps{}; the touchdown error grows by a factor of about {} per step (the largest multiplier is {}).\n",
        pct(p.deviation, 1),
        p.steps_completed,
        p.failure
            .as_ref()
            .map_or(String::new(), |fl| format!(" and then fails (`{}`)", fl.kind())),
        median(&p.growth_per_step).map_or("—".into(), |x| f(x, 2)),
        f(r.gait.max_abs_multiplier, 2)
    );
}

fn figures(s: &mut String, r: &Results) {
    let _ = writeln!(s, "## Figures\n");
    for fig in &r.figures {
        let _ = writeln!(
            s,
            "### {}\n\n![{}]({})\n\n{} (vector: [{}]({}))\n",
            fig.title, fig.title, fig.png, fig.caption, fig.svg, fig.svg
        );
    }
    let _ = writeln!(s, "## Animations\n");
    for a in &r.animations {
        let _ = writeln!(
            s,
            "- [{}]({}) (self-contained HTML: play/pause, time slider, playback speed)",
            a.title, a.file
        );
    }
    let _ = writeln!(s, "\n## Timing\n\n| part | seconds |\n|---|---|");
    for t in &r.timing.parts {
        let _ = writeln!(s, "| {} | {} |", t.part, f(t.seconds, 2));
    }
}
