//! Which backend emits each phase's dynamics: the model file's `[model] backend`, or with
//! `"auto"` the one whose `dynamics` (M, h, G, B) takes fewer operations per call.
//!
//! The expanded closed form is derived only for phases of at most
//! [`AUTO_EXPANDED_MAX_DOF`] coordinates under `"auto"` (its cost grows as about n^3.7 in
//! operations and faster in codegen time, the recursive one's as n²): for those, both are
//! emitted into scratch copies of the arena, counted, and the cheaper is kept; larger phases
//! go to the recursive backend without deriving the expanded form.

use crate::emit::Hoist;
use crate::expr::Arena;
use crate::lower::{Backend, Model};
use crate::mechanics::System;

/// The most coordinates a phase may have for `"auto"` to derive its expanded form and
/// compare; larger phases use the recursive backend.
pub const AUTO_EXPANDED_MAX_DOF: usize = 8;

/// Operations per call of phase `pi`'s `dynamics` by each backend, `(expanded, recursive)`,
/// counted on copies of `arena` (the model's expressions and hoisted coefficients do not
/// change). The expanded count is `None` if its form was not derived.
pub fn dynamics_costs(
    model: &Model,
    arena: &Arena,
    system: &System,
    pi: usize,
) -> (Option<usize>, usize) {
    let ph = &system.phases[pi];
    let param_mask = model.param_mask(arena);
    let expanded = ph.expanded().then(|| {
        let mut scratch = arena.clone();
        let mut hoist = Hoist::default();
        crate::generate::expanded_dynamics_cost(
            &mut scratch,
            &mut hoist,
            param_mask,
            ph,
            &model.phases[pi],
        )
    });
    let mut scratch = arena.clone();
    let mut p = crate::program::Program::new(&mut scratch, param_mask);
    let d = crate::recursive::build(model, pi, &ph.input_matrix, &mut p);
    let outputs: Vec<_> = d
        .mass
        .iter()
        .chain(&d.coriolis)
        .flatten()
        .chain(&d.gravity)
        .chain(d.input.iter().flatten())
        .copied()
        .collect();
    let recursive = p.emit(&mut Hoist::default(), &outputs).ops.total();
    (expanded, recursive)
}

/// Sets the backend of every phase that `"auto"` left open: the recursive one where it
/// takes fewer operations than the expanded one.
pub fn choose(model: &Model, arena: &Arena, system: &mut System) {
    if model.backend != Backend::Auto {
        return;
    }
    for pi in 0..system.phases.len() {
        if system.phases[pi].backend != Backend::Expanded {
            continue;
        }
        if let (Some(e), r) = dynamics_costs(model, arena, system, pi) {
            if r < e {
                system.phases[pi].backend = Backend::Recursive;
            }
        }
    }
}
