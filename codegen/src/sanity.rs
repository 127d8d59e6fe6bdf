//! Numerical checks of the derived equations before any code is generated.
//!
//! Every generated quantity is evaluated at the default parameter values and at a
//! few deterministic pseudo-random states. A quantity that is NaN or infinite
//! there (`stiffness = "sqrt(-k)"`, a binding `sqrt(b - 10)`) would make the
//! generated code compute garbage silently; an impact whose velocity map is
//! singular at every sampled state (a duplicated law, a law of massless links)
//! could never be resolved. Both are refused, located at the phase, event or
//! conservation law at fault.

use crate::diagnostic::Diagnostic;
use crate::expr::{Arena, ExprId};
use crate::lower::Model;
use crate::mechanics::{EventSystem, PhaseSystem, System, VelocityMap};
use std::ops::Range;

/// Number of sampled states per phase and per event.
const SAMPLES: usize = 6;

/// Checks every phase and event of `system` numerically.
pub fn check(model: &Model, arena: &Arena, system: &System) -> Result<(), Diagnostic> {
    for ph in &system.phases {
        check_phase(model, arena, ph)?;
    }
    for (ei, ev) in system.events.iter().enumerate() {
        check_event(model, arena, ev, ei)?;
    }
    Ok(())
}

/// Symbol values: the default parameters and, for each listed phase, its
/// coordinates in [0.2, 2.2] and velocities in [-1, 1] (sample 0 at 0.7 and 0.5).
fn sample(model: &Model, arena: &Arena, phases: &[usize], k: usize) -> Vec<f64> {
    let mut vals = vec![0.0; arena.symbols().len()];
    let mut set = |e: ExprId, v: f64| {
        if let Some(i) = arena.symbol_index(e) {
            vals[i as usize] = v;
        }
    };
    for p in &model.params {
        set(p.sym, p.value);
    }
    let mut seed = 0x2545F4914F6CDD1Du64 ^ (k as u64).wrapping_mul(0x9E3779B97F4A7C15);
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for &p in phases {
        let ph = &model.phases[p];
        for (&q, &v) in ph.coord_syms.iter().zip(&ph.vel_syms) {
            let (x, y) = (next(), next());
            if k == 0 {
                set(q, 0.7);
                set(v, 0.5);
            } else {
                set(q, 0.2 + 2.0 * x);
                set(v, 2.0 * y - 1.0);
            }
        }
    }
    vals
}

/// The state of a phase as `name = value` pairs, for messages.
fn describe_state(model: &Model, arena: &Arena, phase: usize, vals: &[f64]) -> String {
    let ph = &model.phases[phase];
    let show = |e: ExprId| vals[arena.symbol_index(e).unwrap() as usize];
    ph.coords
        .iter()
        .zip(&ph.coord_syms)
        .map(|(c, &q)| format!("{c} = {:.3}", show(q)))
        .chain(
            ph.coords
                .iter()
                .zip(&ph.vel_syms)
                .map(|(c, &v)| format!("{c}_dot = {:.3}", show(v))),
        )
        .collect::<Vec<_>>()
        .join(", ")
}

/// The first of `quantities` that is not finite at some sample, with its value and the sample.
fn first_non_finite<'q>(
    model: &Model,
    arena: &Arena,
    phases: &[usize],
    quantities: &'q [(String, Vec<ExprId>)],
) -> Option<(&'q str, f64, Vec<f64>)> {
    for k in 0..SAMPLES {
        let vals = sample(model, arena, phases, k);
        for (name, exprs) in quantities {
            if let Some(v) = exprs
                .iter()
                .map(|e| arena.eval(*e, &vals))
                .find(|v| !v.is_finite())
            {
                return Some((name, v, vals));
            }
        }
    }
    None
}

fn non_finite_error(
    model: &Model,
    span: Range<usize>,
    what: String,
    value: f64,
    state: String,
) -> Diagnostic {
    model
        .source
        .error(span, format!("{what} is {value} at the default parameters and {state}"))
        .help("check square roots of negative numbers, divisions by zero and powers of zero in the expressions it is built from")
}

fn check_phase(model: &Model, arena: &Arena, ph: &PhaseSystem) -> Result<(), Diagnostic> {
    let flat = |m: &[Vec<ExprId>]| m.iter().flatten().copied().collect::<Vec<_>>();
    let mut quantities = vec![
        ("its mass matrix M".to_string(), flat(&ph.mass)),
        ("its Coriolis matrix h".to_string(), flat(&ph.coriolis)),
        ("its gravity vector G".to_string(), ph.gravity.clone()),
        ("its input matrix B".to_string(), flat(&ph.input_matrix)),
        ("its kinetic energy".to_string(), vec![ph.kinetic]),
        ("its potential energy".to_string(), vec![ph.potential]),
    ];
    for p in &ph.points {
        let mut exprs: Vec<ExprId> = p.position.to_vec();
        exprs.extend(p.jacobian.iter().flatten());
        exprs.extend(p.jdot_qd);
        quantities.push((format!("the kinematics of point `{}`", p.name), exprs));
    }
    let Some((what, value, vals)) = first_non_finite(model, arena, &[ph.index], &quantities) else {
        return Ok(());
    };
    let state = describe_state(model, arena, ph.index, &vals);
    Err(non_finite_error(
        model,
        model.phases[ph.index].span.clone(),
        format!("in phase `{}`, {what}", ph.name),
        value,
        state,
    ))
}

fn check_event(
    model: &Model,
    arena: &Arena,
    ev: &EventSystem,
    ei: usize,
) -> Result<(), Diagnostic> {
    let span = model.events[ei].span.clone();
    let mut quantities = vec![
        ("its guard".to_string(), vec![ev.guard]),
        ("the coordinates after it".to_string(), ev.q_plus.clone()),
        ("its frame shift".to_string(), ev.frame_shift.to_vec()),
    ];
    if let VelocityMap::Continuous(qd) = &ev.velocity {
        quantities.push(("the velocities after it".to_string(), qd.clone()));
    }
    if let Some((what, value, vals)) = first_non_finite(model, arena, &[ev.from], &quantities) {
        let state = describe_state(model, arena, ev.from, &vals);
        return Err(non_finite_error(
            model,
            span,
            format!("in event `{}`, {what}", ev.name),
            value,
            state,
        ));
    }
    let law_span = |i: usize| law_span(model, ei, i).unwrap_or(span.clone());
    if let VelocityMap::RecursiveImpact { laws } = &ev.velocity {
        return check_recursive_impact(model, arena, ev, ei, laws, &law_span);
    }
    let VelocityMap::Impact {
        a_minus,
        a_plus,
        laws,
    } = &ev.velocity
    else {
        return Ok(());
    };
    for (i, (rm, rp)) in a_minus.iter().zip(a_plus).enumerate() {
        let rows = [
            ("before".to_string(), rm.clone(), ev.from),
            ("after".to_string(), rp.clone(), ev.to),
        ];
        for (when, row, phase) in rows {
            let q = [(when, row)];
            if let Some((when, value, vals)) = first_non_finite(model, arena, &[phase], &q) {
                let state = describe_state(model, arena, phase, &vals);
                return Err(non_finite_error(
                    model,
                    law_span(i),
                    format!("in event `{}`, the {} {when} the impact", ev.name, laws[i]),
                    value,
                    state,
                ));
            }
        }
    }
    // A⁺ must be invertible somewhere: find the first law that is zero or a
    // combination of the ones before it at every sample.
    let mut dependent: Option<usize> = None;
    for k in 0..SAMPLES {
        let vals = sample(model, arena, &[ev.to], k);
        let a: Vec<Vec<f64>> = a_plus
            .iter()
            .map(|r| r.iter().map(|e| arena.eval(*e, &vals)).collect())
            .collect();
        match first_dependent_row(&a) {
            None => return Ok(()),
            Some(i) => dependent = Some(dependent.map_or(i, |d: usize| d.min(i))),
        }
    }
    let i = dependent.unwrap_or(0);
    Err(model
        .source
        .error(law_span(i), format!("in event `{}`, the {} adds nothing to the laws before it: the impact's velocity map is singular at every sampled state", ev.name, laws[i]))
        .help("each law must constrain the velocities after the impact: check for a repeated law and for laws `of` links that carry no point mass"))
}

/// The index of the first row that is zero or a linear combination of the rows
/// before it (Gram–Schmidt with a relative tolerance), if any.
fn first_dependent_row(a: &[Vec<f64>]) -> Option<usize> {
    let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut basis: Vec<Vec<f64>> = Vec::new();
    for (i, row) in a.iter().enumerate() {
        let mut r = row.clone();
        for b in &basis {
            let d: f64 = r.iter().zip(b).map(|(x, y)| x * y).sum();
            for (x, y) in r.iter_mut().zip(b) {
                *x -= d * y;
            }
        }
        let norm = r.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm.is_nan() || norm <= 1e-9 * scale.max(1e-300) {
            return Some(i);
        }
        basis.push(r.iter().map(|x| x / norm).collect());
    }
    None
}

/// The span of conservation law `law` of event `event`, from the file itself.
fn law_span(model: &Model, event: usize, law: usize) -> Option<Range<usize>> {
    let file: crate::schema::File = toml::from_str(&model.source.text).ok()?;
    let (_, ev) = file.events.get_index(event)?;
    Some(ev.get_ref().conserve.get(law)?.span())
}

/// [`check_event`]'s checks of the impact matrices for an impact of the recursive backend:
/// the rows evaluated by its program at the same samples.
fn check_recursive_impact(
    model: &Model,
    arena: &Arena,
    ev: &EventSystem,
    ei: usize,
    laws: &[String],
    law_span: &dyn Fn(usize) -> Range<usize>,
) -> Result<(), Diagnostic> {
    let mut scratch = arena.clone();
    let mask = model.param_mask(arena);
    let mut p = crate::program::Program::new(&mut scratch, mask);
    let (na, nb) = (
        model.phases[ev.from].coords.len(),
        model.phases[ev.to].coords.len(),
    );
    let before: Vec<_> = (0..na).map(|i| p.q(i)).collect();
    let after: Vec<_> = (0..nb).map(|i| p.qp(i)).collect();
    let (rm, rp) = crate::recursive::impact_rows(model, ei, &mut p, &before, &after);
    let coords = |vals: &[f64], phase: usize| -> Vec<f64> {
        model.phases[phase]
            .coord_syms
            .iter()
            .map(|&c| vals[arena.symbol_index(c).unwrap() as usize])
            .collect()
    };
    let mut dependent: Option<usize> = None;
    for k in 0..SAMPLES {
        let vals = sample(model, arena, &[ev.from, ev.to], k);
        let (q, qp) = (coords(&vals, ev.from), coords(&vals, ev.to));
        let ops = p.eval_with(&vals, &q, &[], &qp);
        for (i, (m, pl)) in rm.iter().zip(&rp).enumerate() {
            for (when, row, phase) in [("before", m, ev.from), ("after", pl, ev.to)] {
                if let Some(v) = row
                    .iter()
                    .map(|v| p.value(*v, &vals, &ops))
                    .find(|v| !v.is_finite())
                {
                    let state = describe_state(model, arena, phase, &vals);
                    return Err(non_finite_error(
                        model,
                        law_span(i),
                        format!("in event `{}`, the {} {when} the impact", ev.name, laws[i]),
                        v,
                        state,
                    ));
                }
            }
        }
        let a: Vec<Vec<f64>> = rp
            .iter()
            .map(|r| r.iter().map(|v| p.value(*v, &vals, &ops)).collect())
            .collect();
        match first_dependent_row(&a) {
            None => return Ok(()),
            Some(i) => dependent = Some(dependent.map_or(i, |d: usize| d.min(i))),
        }
    }
    let i = dependent.unwrap_or(0);
    Err(model
        .source
        .error(law_span(i), format!("in event `{}`, the {} adds nothing to the laws before it: the impact's velocity map is singular at every sampled state", ev.name, laws[i]))
        .help("each law must constrain the velocities after the impact: check for a repeated law and for laws `of` links that carry no point mass"))
}
