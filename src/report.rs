//! `report.md` of `stride reproduce`, filled from `results.json` alone (so the text and the
//! JSON cannot disagree), and the paper's reported figures ([`paper_json`]).

use serde_json::{json, Value};
use std::fmt::Write as _;

/// The paper's numbers the report compares with (`results.json` field `paper`).
pub fn paper_json() -> Value {
    json!({
        "gait_speed": 10.0,
        "stance_duration": null,
        "foot_length": {"1": 0.151, "4": 0.162, "8": 0.589},
        "max_torque": {"1": 35.0, "4": 80.0, "8": 30.0, "8_note": "less than 30 N m"},
        "max_force": {"1": 20.0, "4": 20.0, "8": 150.0, "8_note": "less than 150 N"},
        "optimal_foot_length": 0.162,
        "optimal_gains": [190.0, 150.0, 90.0, 40.0, 150.0, 210.0],
        "threshold_30cm": 0.0539,
        "lqr_region": 0.005,
        "lqr_region_note": "stabilizes below 0.5 %, fails at 1, 4 and 8 %",
        "source": "the paper's section 4 (Figs. 5, 6, 9, 10, 13, 14, eq. 26, Table 3)",
    })
}

fn at<'a>(v: &'a Value, ptr: &str) -> &'a Value {
    v.pointer(ptr).unwrap_or(&Value::Null)
}

fn num(v: &Value, ptr: &str) -> f64 {
    at(v, ptr).as_f64().unwrap_or(f64::NAN)
}

fn f(x: f64, digits: usize) -> String {
    if x.is_nan() {
        "—".into()
    } else {
        format!("{x:.digits$}")
    }
}

fn pct(x: f64, digits: usize) -> String {
    if x.is_nan() {
        "—".into()
    } else {
        format!("{:.digits$} %", x * 100.0)
    }
}

fn gains(v: &Value) -> String {
    v.as_array().map_or("—".into(), |a| {
        a.iter()
            .map(|x| f(x.as_f64().unwrap_or(f64::NAN), 0))
            .collect::<Vec<_>>()
            .join(", ")
    })
}

/// The report's Markdown.
pub fn render(r: &Value) -> String {
    let mut s = String::new();
    let quick = at(r, "/quick").as_bool().unwrap_or(false);
    let _ = writeln!(
        s,
        "# stride reproduce: the finite-time running controller, paper vs stride\n"
    );
    let _ = writeln!(
        s,
        "Everything below was computed by `stride reproduce{}` (stride {}) and every number is read from `results.json` in this directory. {}\n",
        if quick { " --quick" } else { "" },
        at(r, "/stride_version").as_str().unwrap_or("?"),
        if quick {
            "**This is the quick run**: the gain search is reduced to one-gain curves around the paper's gains (no 3⁶ grids), and the gait family, the threshold sweep and the region bisection are coarser; the 1 / 4 / 8 % cases are the same as in the full run."
        } else {
            "This is the full run."
        }
    );

    // model
    let _ = writeln!(
        s,
        "## The model\n\n`{}` (`{}`), with its model file's parameters (the paper's Table 1 for the paper's robot).\n",
        at(r, "/model/name").as_str().unwrap_or("?"),
        at(r, "/model/file").as_str().unwrap_or("?")
    );
    let _ = writeln!(s, "| parameter | value |\n|---|---|");
    if let Some(params) = at(r, "/model/params").as_object() {
        for (n, v) in params {
            let _ = writeln!(s, "| `{n}` | {} |", f(v.as_f64().unwrap_or(f64::NAN), 3));
        }
    }
    let _ = writeln!(
        s,
        "\nTotal mass {} kg, weight {} N.\n",
        f(num(r, "/model/total_mass"), 1),
        f(num(r, "/model/weight"), 1)
    );

    // gait
    let g = at(r, "/gait");
    let _ = writeln!(s, "## The gait, and why\n");
    let _ = writeln!(
        s,
        "**The paper's 10 m/s gait does not exist for this robot.** The family of passive gaits that stride finds runs from **{} m/s** (where the flight time shrinks to zero) to **{} m/s** (where the stance shank length b shrinks to zero): the soft spring (k = 1000 N/m for 20 kg) cannot support faster passive running with this leg, and seeds searched directly at 10 m/s did not converge either. Another branch may exist; stride reports only what it finds.\n",
        f(num(r, "/gait_family/range/0"), 2),
        f(num(r, "/gait_family/range/1"), 2)
    );
    let mults: Vec<String> = at(g, "/multipliers")
        .as_array()
        .into_iter()
        .flatten()
        .map(|m| {
            let (re, im) = (
                m["re"].as_f64().unwrap_or(f64::NAN),
                m["im"].as_f64().unwrap_or(0.0),
            );
            if im.abs() > 1e-9 {
                format!("{re:.2}{im:+.2}i")
            } else {
                format!("{re:.2}")
            }
        })
        .collect();
    let _ = writeln!(
        s,
        "The default gait is **{} m/s**, a round speed inside the family with a real flight phase ({} s of flight in a {} s step) and the leg well away from collapse (smallest b = {} m); slower gaits barely leave the ground, faster ones are more unstable. Stance {} s, flight {} s, step length {} m, fixed point x* = [q1, q2, q̇1, q̇2, ḃ] = [{}, {}, {}, {}, {}] (residual {:.1e}). Multipliers: {} — unstable (largest |λ| = {}), with the family direction at 1. Passive gaits need the ground to pull slightly near touchdown and takeoff (smallest normal force {} N, under 1 % of the weight).\n",
        f(num(g, "/speed"), 2),
        f(num(g, "/flight_duration"), 3),
        f(num(g, "/stance_duration") + num(g, "/flight_duration"), 3),
        f(num(g, "/min_leg_length"), 2),
        f(num(g, "/stance_duration"), 4),
        f(num(g, "/flight_duration"), 4),
        f(num(g, "/step_length"), 4),
        f(num(g, "/fixed_point/q1"), 4), f(num(g, "/fixed_point/q2"), 4), f(num(g, "/fixed_point/q1_dot"), 4), f(num(g, "/fixed_point/q2_dot"), 4), f(num(g, "/fixed_point/b_dot"), 4),
        num(g, "/residual"),
        mults.join(", "),
        f(num(g, "/max_abs_multiplier"), 2),
        f(num(g, "/min_normal_force"), 2)
    );

    // settings
    let fs = at(r, "/ftc/settings");
    let ts = at(r, "/tune/settings");
    let _ = writeln!(s, "## Settings\n");
    let _ = writeln!(
        s,
        "- Deviations: x0 = x* + δ with ‖δ‖ = p‖x*‖ (Euclidean norm on the section state), δ along x* (`direction: scale`); the paper does not say which direction it used."
    );
    let _ = writeln!(s, "- Finite-time controller (eqs. 13–23): K1 = diag({}), K2 = diag({}) (eq. 26), A = diag({}), γ = {}, T_cs = {} × stance = {} s, cubic `{}`, sig^γ linear inside |s| < {}; the paper gives neither A nor γ.", gains(&fs["k1"]), gains(&fs["k2"]), gains(&fs["a_diag"]), f(num(fs, "/gamma"), 2), f(num(fs, "/t_cs_fraction"), 2), f(num(fs, "/t_cs"), 4), at(fs, "/cubic").as_str().unwrap_or("?"), num(fs, "/sig_epsilon"));
    let _ = writeln!(s, "- ZMP x_zmp = τ1 / N relative to the ankle, over the samples with N ≥ {} of the weight ({} uniform samples per stance plus the integrator's steps); the contact counts as feasible while N ≥ −{} of the weight. Foot: the model's {} m, centred on the ankle.", pct(num(fs, "/zmp_min_normal"), 0), 1000, pct(num(fs, "/contact_tolerance"), 0), f(num(fs, "/foot"), 2));
    let _ = writeln!(
        s,
        "- Integration: `{}` (auto: DOP853 for passive phases, Dormand–Prince 5(4) for controlled stances), rtol = {:.0e}, atol = {:.0e}, event tolerance {:.0e}.",
        at(fs, "/integrator").as_str().unwrap_or("?"),
        num(fs, "/rtol"),
        num(fs, "/atol"),
        num(fs, "/event_tol")
    );
    let _ = writeln!(
        s,
        "- Cases: 1 %, 4 % and 8 %, {} steps each, exact model.",
        at(fs, "/steps")
    );
    let pp = at(ts, "/plant_params/0");
    let _ = writeln!(s, "- Gain search (Fig. 2): {}; objective the largest foot length over 2 steps at 4 %; under the model error `{} = {}` in the simulated robot (the controller believes {}), because with an exact model the gains drop out (s ≡ 0).", at(r, "/tune/mode").as_str().unwrap_or("?"), pp["name"].as_str().unwrap_or("?"), f(pp["value"].as_f64().unwrap_or(f64::NAN), 2), f(num(r, &format!("/model/params/{}", pp["name"].as_str().unwrap_or("?"))), 2));
    let _ = writeln!(
        s,
        "- Threshold: foot 0.30 m, sweep 0 to 10 % in steps of {}, spline estimate, then bisection to {} on the simulation; 2 steps per run.",
        pct(num(r, "/threshold/settings/sweep_step"), 1),
        pct(num(r, "/threshold/settings/resolution"), 3)
    );
    let ls = at(r, "/lqr/settings");
    let _ = writeln!(s, "- Event-based LQR (reference [4], point feet, τ1 = 0): u = {} held constant per phase, A and B of the Poincaré map by central differences, Q = diag({}), R = diag({}), unit multiplier handling `{}`; closed-loop spectral radius {}. Region: bisection on the deviation, {} steps per trial, a run comes back if its last touchdown error is at most {} of its first.\n", at(r, "/lqr/u_names"), gains(&ls["q"]), at(ls, "/r").as_array().map_or("—".into(), |a| a.iter().map(|x| format!("{:.0e}", x.as_f64().unwrap_or(f64::NAN))).collect::<Vec<_>>().join(", ")), at(r, "/lqr/design/unit_multiplier/handling").as_str().unwrap_or("?"), f(num(r, "/lqr/design/closed_loop_spectral_radius"), 3), at(r, "/lqr_region/settings/region/steps"), num(r, "/lqr_region/settings/region/return_ratio"));

    // table
    let p = at(r, "/paper");
    let case = |i: usize, key: &str| num(r, &format!("/ftc/cases/{i}/first_stance/{key}"));
    let _ = writeln!(s, "## Paper vs stride\n");
    let _ = writeln!(
        s,
        "| quantity | paper | stride | why they differ |\n|---|---|---|---|"
    );
    let _ = writeln!(
        s,
        "| gait speed | {} m/s | {} m/s | no passive gait above {} m/s for this robot (see above) |",
        f(num(p, "/gait_speed"), 0),
        f(num(g, "/speed"), 2),
        f(num(r, "/gait_family/range/1"), 2)
    );
    let _ = writeln!(
        s,
        "| stance duration | not given | {} s (flight {} s) | different gait |",
        f(num(g, "/stance_duration"), 4),
        f(num(g, "/flight_duration"), 4)
    );
    let why_zmp = "different gait; the ankle torque that cancels the error within T_cs is large while N is small early in the stance";
    for (i, k) in ["1", "4", "8"].iter().enumerate() {
        let feas = at(r, &format!("/ftc/cases/{i}/first_stance/contact_feasible"))
            .as_bool()
            .unwrap_or(false);
        let extra = if feas {
            String::new()
        } else {
            format!(
                " (contact infeasible: N down to {} N)",
                f(case(i, "min_normal_force"), 0)
            )
        };
        let _ = writeln!(
            s,
            "| ZMP range, {k} % (first stance) | L_foot = {} m | [{}, {}] m, L_foot = {} m{extra} | {} |",
            f(num(p, &format!("/foot_length/{k}")), 3),
            f(case(i, "zmp_min"), 3),
            f(case(i, "zmp_max"), 3),
            f(case(i, "foot_length"), 3),
            if i == 0 { why_zmp } else { "as above" }
        );
    }
    for (i, k) in ["1", "4", "8"].iter().enumerate() {
        let lt = if *k == "8" { "< " } else { "" };
        let _ = writeln!(
            s,
            "| peak inputs, {k} %: torque / leg force | {lt}{} N m / {lt}{} N | ankle τ1 {} N m, hip τ2 {} N m / F1 {} N | {} |",
            f(num(p, &format!("/max_torque/{k}")), 0),
            f(num(p, &format!("/max_force/{k}")), 0),
            f(case(i, "max_abs_tau1"), 0),
            f(case(i, "max_abs_tau2"), 0),
            f(case(i, "max_abs_f1"), 0),
            if i == 0 { "as for the ZMP: the ankle torque carries the correction" } else { "as above" }
        );
    }
    let ok = (0..3).all(|i| {
        at(r, &format!("/ftc/cases/{i}/all_converged"))
            .as_bool()
            .unwrap_or(false)
    });
    let _ = writeln!(
        s,
        "| recovery within 10 steps, 1 / 4 / 8 % | yes | {}; touchdown error after 10 steps {} / {} / {} | with an exact model the error is exactly the cubic v(t), zero from T_cs on |",
        if ok { "yes, every stance converges by T_cs" } else { "not in every stance" },
        sci(num(r, "/ftc/cases/0/final_touchdown_error_norm")),
        sci(num(r, "/ftc/cases/1/final_touchdown_error_norm")),
        sci(num(r, "/ftc/cases/2/final_touchdown_error_norm"))
    );
    let _ = writeln!(
        s,
        "| optimal gains k11..k23 | {} | {} | under the model error; the objective changes by {} mm over the {} |",
        gains(&p["optimal_gains"]),
        gains(&r["tune"]["best_gains"]),
        f(num(r, "/tune/coarse_spread") * 1000.0, 2),
        if quick { "curves" } else { "coarse grid" }
    );
    let _ = writeln!(
        s,
        "| L_foot at the optimum (4 %) | {} m | {} m (paper's gains: {} m) | the gains change L_foot by millimetres only; with the exact model not at all ({} mm) |",
        f(num(p, "/optimal_foot_length"), 3),
        f(num(r, "/tune/best_foot_length"), 3),
        f(num(r, "/tune/paper_foot_length"), 3),
        f(num(r, "/tune/exact_spread") * 1000.0, 3)
    );
    let _ = writeln!(
        s,
        "| deviation threshold, 30 cm foot | {} | {} (with a feasible contact: {}; spline estimate {}) | the required foot length at 1 % is already metres on this gait |",
        pct(num(p, "/threshold_30cm"), 2),
        pct(num(r, "/threshold/threshold"), 3),
        pct(num(r, "/threshold/threshold_contact_feasible"), 3),
        pct(num(r, "/threshold/spline_estimate"), 3)
    );
    let lqr_fail = (0..3)
        .map(
            |i| match at(r, &format!("/lqr/cases/{i}/failure/kind")).as_str() {
                Some(k) => format!("fails ({k})"),
                None => format!(
                    "returns to {}",
                    sci(num(r, &format!("/lqr/cases/{i}/final_error_norm")))
                ),
            },
        )
        .collect::<Vec<_>>();
    let _ = writeln!(s, "| LQR region (point feet) | < {} (fails at 1, 4, 8 %) | {} (fails at {}); 1 / 4 / 8 %: {} | close to the paper. Here the region is bounded by the contact: the LQR holds the leg force F1 = −K δx constant over the stance, and at touchdown, where the spring force is still zero, a negative F1 makes the ground pull at once (t = 0) |", pct(num(p, "/lqr_region"), 1), pct(num(r, "/lqr_region/region"), 2), at(r, "/lqr_region/fails_at").as_f64().map_or("—".into(), |x| pct(x, 2)), lqr_fail.join(", "));
    let free = (0..3)
        .map(|i| {
            let base = format!("/lqr/cases_contact_not_enforced/{i}");
            match at(r, &format!("{base}/failure/kind")).as_str() {
                Some(k) => format!(
                    "fails in step {} ({k})",
                    at(r, &format!("{base}/steps_completed"))
                        .as_u64()
                        .unwrap_or(0)
                        + 1
                ),
                None => format!(
                    "error {} after {} steps",
                    sci(num(r, &format!("{base}/final_error_norm"))),
                    at(r, &format!("{base}/steps_completed"))
                ),
            }
        })
        .collect::<Vec<_>>();
    let _ = writeln!(
        s,
        "| LQR, 1 / 4 / 8 %, contact not enforced | diverges (Fig. 15) | {} | the ground may pull here; Fig. 15 and the touchdown-error figure show these runs |",
        free.join("; ")
    );
    let ftc_fails = at(r, "/lqr_region/ftc_fails_at").as_f64().map_or(
        format!(
            "≥ {}",
            pct(num(r, "/lqr_region/settings/region/max_deviation"), 0)
        ),
        |x| format!("fails at {}", pct(x, 2)),
    );
    let _ = writeln!(
        s,
        "| FTC region, ankle torque unlimited | larger than the LQR's | {} ({}) | the ankle torque can cancel any error when the foot and contact are not checked |",
        pct(num(r, "/lqr_region/ftc_region"), 2),
        ftc_fails
    );
    let _ = writeln!(
        s,
        "| FTC region, ZMP on the {} m foot and N > 0 | not given | {} | the fair comparison with the point-footed LQR: the ZMP leaves the foot for tiny deviations on this gait |\n",
        f(num(r, "/ftc/settings/foot"), 2),
        format!(
            "{} ({})",
            pct(num(r, "/lqr_region/ftc_region_feasible"), 3),
            at(r, "/lqr_region/ftc_feasible_fails_at").as_f64().map_or("no failure found".into(), |x| format!("fails at {}", pct(x, 3)))
        )
    );
    let _ = writeln!(s, "The paper does not state in which direction its deviations point, nor A and γ; different choices move these figures, and the direction matters most (`stride ftc --direction random` reports the worst and median over random directions).\n");

    // passive
    let _ = writeln!(
        s,
        "## The passive run\n\nFrom a {} deviation the passive robot completes {} steps{}; the touchdown error grows by a factor of about {} per step (the largest multiplier is {}).\n",
        pct(num(r, "/passive/deviation"), 1),
        at(r, "/passive/steps_completed"),
        at(r, "/passive/failure/kind").as_str().map_or(String::new(), |k| format!(" and then fails (`{k}`)")),
        f(median(at(r, "/passive/growth_per_step")), 2),
        f(num(g, "/max_abs_multiplier"), 2)
    );

    // figures
    let _ = writeln!(s, "## Figures\n");
    for fig in at(r, "/figures").as_array().into_iter().flatten() {
        let _ = writeln!(
            s,
            "### {}\n\n![{}]({})\n\n{} (vector: [{}]({}))\n",
            fig["title"].as_str().unwrap_or(""),
            fig["title"].as_str().unwrap_or(""),
            fig["png"].as_str().unwrap_or(""),
            fig["caption"].as_str().unwrap_or(""),
            fig["svg"].as_str().unwrap_or(""),
            fig["svg"].as_str().unwrap_or("")
        );
    }
    let _ = writeln!(s, "## Animations\n");
    for a in at(r, "/animations").as_array().into_iter().flatten() {
        let _ = writeln!(
            s,
            "- [{}]({}) (self-contained HTML: play/pause, time slider, playback speed)",
            a["title"].as_str().unwrap_or(""),
            a["file"].as_str().unwrap_or("")
        );
    }
    let _ = writeln!(s, "\n## Timing\n\n| part | seconds |\n|---|---|");
    for t in at(r, "/timing/parts").as_array().into_iter().flatten() {
        let _ = writeln!(
            s,
            "| {} | {} |",
            t["part"].as_str().unwrap_or(""),
            f(t["seconds"].as_f64().unwrap_or(f64::NAN), 2)
        );
    }
    s
}

fn sci(x: f64) -> String {
    if x.is_nan() {
        "—".into()
    } else {
        format!("{x:.1e}")
    }
}

fn median(v: &Value) -> f64 {
    let mut xs: Vec<f64> = v
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|x| x.as_f64())
        .filter(|x| x.is_finite())
        .collect();
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}
