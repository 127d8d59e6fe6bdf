//! Assembles one model's generated Rust module from its derived system.
//!
//! The module holds `Params` (defaults from the model file), `Model` (params
//! plus hoisted coefficients), one submodule per phase (dynamics, energies,
//! point kinematics, LaTeX) and one per event (guard and map), and a
//! registry entry for the runtime's by-name lookup.

use crate::emit::{ident, Emitter, Hoist, OpCount};
use crate::expr::{Arena, ExprId};
use crate::latex;
use crate::lower::{Direction, Model};
use crate::mechanics::{EventSystem, PhaseSystem, System, VelocityMap};
use proc_macro2::TokenStream;
use quote::{format_ident, quote};

/// One generated function's name and cost.
#[derive(Clone, Debug)]
pub struct FunctionCost {
    /// `phase::function`.
    pub name: String,
    /// Per-call operation counts.
    pub ops: OpCount,
}

/// A generated model module, unformatted.
pub struct Generated {
    /// The module's items.
    pub tokens: TokenStream,
    /// Cost of each generated function.
    pub costs: Vec<FunctionCost>,
    /// Number of hoisted coefficients.
    pub coefficients: usize,
}

struct Ctx<'a> {
    arena: &'a mut Arena,
    hoist: Hoist,
    param_mask: u128,
    costs: Vec<FunctionCost>,
    /// The runtime's path (`crate`, `::stride`).
    rt: TokenStream,
}

impl Ctx<'_> {
    fn emitter(&mut self) -> Emitter<'_> {
        Emitter::new(self.arena, &mut self.hoist, self.param_mask, true)
    }

    /// Records the cost of generated function `name`.
    fn cost(&mut self, name: String, ops: OpCount) {
        self.costs.push(FunctionCost { name, ops });
    }
}

fn bind_state(em: &mut Emitter<'_>, coords: &[ExprId], vels: &[ExprId]) {
    for (i, &s) in coords.iter().enumerate() {
        em.bind(s, quote!(q[#i]));
    }
    for (i, &s) in vels.iter().enumerate() {
        em.bind(s, quote!(qd[#i]));
    }
}

fn row_major(
    n_rows: usize,
    n_cols: usize,
    mut f: impl FnMut(usize, usize) -> TokenStream,
) -> TokenStream {
    let mut items: Vec<TokenStream> = Vec::new();
    for r in 0..n_rows {
        for c in 0..n_cols {
            items.push(f(r, c));
        }
    }
    quote!([#(#items),*])
}

/// `Σᵢ c_i` of emitted terms as tokens (`0.0` for none), counting the additions.
fn sum_tokens(em: &mut Emitter<'_>, terms: Vec<TokenStream>) -> TokenStream {
    if terms.is_empty() {
        return quote!(0.0);
    }
    em.ops.add += terms.len() - 1;
    quote!((#(#terms)+*))
}

/// True if `e` is the exact zero.
fn is_zero(arena: &Arena, e: ExprId) -> bool {
    arena.as_num(e).is_some_and(|q| q.is_zero())
}

/// Every expression a phase's `dynamics` (or, with `derivatives`, its `derivatives`) emits.
///
/// h comes from the Christoffel symbols times q̇, each symbol emitted once for both entries
/// it serves (Γᵢⱼₖ = Γⱼᵢₖ), instead of every entry's expanded sum: fewer operations for
/// every shipped model (the paper's stance 79 → 65) and far fewer for long chains (n = 12:
/// 42 821 → 11 239, `cargo bench -p stride-codegen --bench scaling`).
fn dynamics_roots(ph: &PhaseSystem, derivatives: bool) -> Vec<ExprId> {
    let der = &ph.derivatives;
    let h_roots: Vec<ExprId> = ph.christoffel.iter().flatten().flatten().copied().collect();
    let mut roots: Vec<ExprId> = ph
        .mass
        .iter()
        .chain(&ph.input_matrix)
        .flatten()
        .chain(&ph.gravity)
        .copied()
        .chain(h_roots)
        .collect();
    if derivatives {
        roots.extend(der.mass.iter().flatten().flatten());
        roots.extend(der.christoffel.iter().flatten().flatten().flatten());
        roots.extend(der.gravity.iter().flatten());
        roots.extend(der.input.iter().flatten().flatten().flatten());
    }
    roots
}

/// M, h, G and B of a phase as row-major arrays (G as a list).
struct DynamicsTokens {
    mass: TokenStream,
    coriolis: TokenStream,
    gravity: Vec<TokenStream>,
    input: TokenStream,
}

/// M (each entry of the symmetric matrix emitted once), h = Σᵢ Γᵢⱼₖ q̇ᵢ, G and B.
fn dynamics_tokens(
    em: &mut Emitter<'_>,
    ph: &PhaseSystem,
    lp: &crate::lower::Phase,
) -> DynamicsTokens {
    let n = ph.coords.len();
    let u = ph.inputs.len();
    let mut m_tok = vec![vec![TokenStream::new(); n]; n];
    for j in 0..n {
        for k in j..n {
            let t = em.expr(ph.mass[j][k]);
            m_tok[j][k] = t.clone();
            m_tok[k][j] = t;
        }
    }
    let h_tok: Vec<Vec<TokenStream>> = (0..n)
        .map(|k| {
            (0..n)
                .map(|j| {
                    let mut terms = Vec::new();
                    for (i, g) in ph.christoffel[k][j].iter().enumerate() {
                        if is_zero(em.arena(), *g) {
                            continue;
                        }
                        let g = em.expr(*g);
                        let v = em.expr(lp.vel_syms[i]);
                        em.ops.mul += 1;
                        terms.push(quote!(#g * #v));
                    }
                    sum_tokens(em, terms)
                })
                .collect()
        })
        .collect();
    let gravity: Vec<TokenStream> = ph.gravity.iter().map(|e| em.expr(*e)).collect();
    let b_tok: Vec<Vec<TokenStream>> = ph
        .input_matrix
        .iter()
        .map(|r| r.iter().map(|e| em.expr(*e)).collect())
        .collect();
    DynamicsTokens {
        mass: row_major(n, n, |r, c| m_tok[r][c].clone()),
        coriolis: row_major(n, n, |r, c| h_tok[r][c].clone()),
        gravity,
        input: row_major(n, u, |r, c| b_tok[r][c].clone()),
    }
}

/// ∂M/∂q_i (symmetric like M, each entry emitted once, in the order of M's), as matrices.
fn mass_derivative_tokens(em: &mut Emitter<'_>, ph: &PhaseSystem) -> Vec<TokenStream> {
    let n = ph.coords.len();
    ph.derivatives
        .mass
        .iter()
        .map(|dmi| {
            for (j, row) in dmi.iter().enumerate() {
                for e in &row[j..] {
                    em.expr(*e);
                }
            }
            let t = row_major(n, n, |r, c| em.expr(dmi[r.min(c)][r.max(c)]));
            quote!(SMatrix::<f64, #n, #n>::from_row_slice(&#t))
        })
        .collect()
}

/// ∂(h q̇)_k/∂q_m = Σ_{i ≤ j} (2 − δᵢⱼ) ∂Γᵢⱼₖ/∂q_m q̇ᵢ q̇ⱼ, row-major.
fn coriolis_derivative_tokens(
    em: &mut Emitter<'_>,
    ph: &PhaseSystem,
    lp: &crate::lower::Phase,
) -> TokenStream {
    let n = ph.coords.len();
    let der = &ph.derivatives;
    let dh_tok: Vec<Vec<TokenStream>> = (0..n)
        .map(|k| {
            (0..n)
                .map(|mq| {
                    let mut terms = Vec::new();
                    for (j, by_i) in der.christoffel[mq][k].iter().enumerate() {
                        for (i, &d) in by_i.iter().enumerate() {
                            if is_zero(em.arena(), d) {
                                continue;
                            }
                            let weight = if i == j { 1 } else { 2 };
                            let d = em
                                .arena_mut()
                                .scale(d, crate::rational::Rational::int(weight));
                            let vv = em.arena_mut().mul(lp.vel_syms[i], lp.vel_syms[j]);
                            let (d, vv) = (em.expr(d), em.expr(vv));
                            em.ops.mul += 1;
                            terms.push(quote!(#d * #vv));
                        }
                    }
                    sum_tokens(em, terms)
                })
                .collect()
        })
        .collect();
    row_major(n, n, |r, c| dh_tok[r][c].clone())
}

/// ∂B/∂q_k as `Some([matrix; n])`, or `None` if B is constant.
fn input_derivative_tokens(em: &mut Emitter<'_>, ph: &PhaseSystem) -> TokenStream {
    let (n, u) = (ph.coords.len(), ph.inputs.len());
    match &ph.derivatives.input {
        None => quote!(None),
        Some(input) => {
            let per_q: Vec<TokenStream> = (0..n)
                .map(|mq| {
                    let t = row_major(n, u, |r, c| em.expr(input[mq][r][c]));
                    quote!(SMatrix::<f64, #n, #u>::from_row_slice(&#t))
                })
                .collect();
            quote!(Some([#(#per_q),*]))
        }
    }
}

/// The body of a phase's `dynamics` (M, h, G, B in one pass so they share subexpressions) or,
/// with `derivatives`, of its `derivatives`: the same four plus ∂M/∂q_k, ∂(h q̇)/∂q,
/// ∂(h q̇)/∂q̇ = 2h, ∂G/∂q and ∂B/∂q_k, all sharing subexpressions.
fn emit_dynamics(
    ctx: &mut Ctx<'_>,
    ph: &PhaseSystem,
    lp: &crate::lower::Phase,
    derivatives: bool,
) -> (TokenStream, OpCount) {
    let rt = ctx.rt.clone();
    let n = ph.coords.len();
    let u = ph.inputs.len();
    let mut em = ctx.emitter();
    bind_state(&mut em, &lp.coord_syms, &lp.vel_syms);
    em.prepare(&dynamics_roots(ph, derivatives));
    let DynamicsTokens {
        mass: m,
        coriolis: h,
        gravity: g_tok,
        input: b,
    } = dynamics_tokens(&mut em, ph, lp);
    if !derivatives {
        let stmts = em.take_statements();
        let body = quote! {
            #(#stmts)*
            #rt::codegen_api::Dynamics {
                mass: SMatrix::<f64, #n, #n>::from_row_slice(&#m),
                coriolis: SMatrix::<f64, #n, #n>::from_row_slice(&#h),
                gravity: SVector::<f64, #n>::from_column_slice(&[#(#g_tok),*]),
                input: SMatrix::<f64, #n, #u>::from_row_slice(&#b),
            }
        };
        return (body, em.ops);
    }
    let dm_tok = mass_derivative_tokens(&mut em, ph);
    let dh = coriolis_derivative_tokens(&mut em, ph, lp);
    let dg = row_major(n, n, |r, c| em.expr(ph.derivatives.gravity[r][c]));
    let db = input_derivative_tokens(&mut em, ph);
    em.ops.mul += n * n;
    let stmts = em.take_statements();
    let body = quote! {
        #(#stmts)*
        let coriolis = SMatrix::<f64, #n, #n>::from_row_slice(&#h);
        (
            #rt::codegen_api::Dynamics {
                mass: SMatrix::<f64, #n, #n>::from_row_slice(&#m),
                coriolis,
                gravity: SVector::<f64, #n>::from_column_slice(&[#(#g_tok),*]),
                input: SMatrix::<f64, #n, #u>::from_row_slice(&#b),
            },
            #rt::codegen_api::DynamicsDerivatives {
                mass: [#(#dm_tok),*],
                coriolis_q: SMatrix::<f64, #n, #n>::from_row_slice(&#dh),
                coriolis_qd: coriolis * 2.0,
                gravity: SMatrix::<f64, #n, #n>::from_row_slice(&#dg),
                input: #db,
            },
        )
    };
    (body, em.ops)
}

/// Operations per call of the expanded backend's `dynamics` of phase `ph`, emitted into
/// `arena` and `hoist` (scratch copies: see [`crate::backend`]).
pub fn expanded_dynamics_cost(
    arena: &mut Arena,
    hoist: &mut Hoist,
    param_mask: u128,
    ph: &PhaseSystem,
    lp: &crate::lower::Phase,
) -> usize {
    let mut em = Emitter::new(arena, hoist, param_mask, true);
    bind_state(&mut em, &lp.coord_syms, &lp.vel_syms);
    em.prepare(&dynamics_roots(ph, false));
    dynamics_tokens(&mut em, ph, lp);
    em.ops.total()
}

/// The body of a function returning the scalar `e` of the state (`q` and, `with_qd`, `q̇`).
fn emit_scalar(
    ctx: &mut Ctx<'_>,
    lp: &crate::lower::Phase,
    e: ExprId,
    with_qd: bool,
) -> (TokenStream, OpCount) {
    let mut em = ctx.emitter();
    bind_state(
        &mut em,
        &lp.coord_syms,
        if with_qd { &lp.vel_syms } else { &[] },
    );
    em.prepare(&[e]);
    let t = em.expr(e);
    let stmts = em.take_statements();
    (quote!(#(#stmts)* #t), em.ops)
}

/// The bodies of a phase's functions: dynamics, derivatives and the energies.
struct PhaseBodies {
    dynamics: TokenStream,
    derivatives: TokenStream,
    kinetic: TokenStream,
    potential: TokenStream,
}

/// [`PhaseBodies`] of phase `ph`, recording their costs.
fn phase_bodies(
    ctx: &mut Ctx<'_>,
    model: &Model,
    ph: &PhaseSystem,
    lp: &crate::lower::Phase,
) -> PhaseBodies {
    let pname = &ph.name;
    let ((dynamics, dyn_ops), (derivatives, der_ops), (kinetic, ke_ops)) = match ph.backend {
        crate::lower::Backend::Recursive => (
            emit_recursive(ctx, model, ph, false),
            emit_recursive(ctx, model, ph, true),
            emit_recursive_kinetic(ctx, model, ph),
        ),
        _ => (
            emit_dynamics(ctx, ph, lp, false),
            emit_dynamics(ctx, ph, lp, true),
            emit_scalar(ctx, lp, ph.kinetic, true),
        ),
    };
    ctx.cost(format!("{pname}::dynamics"), dyn_ops);
    ctx.cost(format!("{pname}::derivatives"), der_ops);
    ctx.cost(format!("{pname}::kinetic_energy"), ke_ops);
    let (potential, pe_ops) = emit_scalar(ctx, lp, ph.potential, false);
    ctx.cost(format!("{pname}::potential_energy"), pe_ops);
    PhaseBodies {
        dynamics,
        derivatives,
        kinetic,
        potential,
    }
}

/// The body of a phase's `dynamics` or, with `derivatives`, of its `derivatives`, from the
/// recursive backend's program (see [`crate::recursive`]): the same values and layout as
/// [`emit_dynamics`], the derivatives by q as forward-mode tangents of the program.
fn emit_recursive(
    ctx: &mut Ctx<'_>,
    model: &Model,
    ph: &PhaseSystem,
    derivatives: bool,
) -> (TokenStream, OpCount) {
    let rt = ctx.rt.clone();
    let (n, u) = (ph.coords.len(), ph.inputs.len());
    let mut p = crate::program::Program::new(ctx.arena, ctx.param_mask);
    let d = crate::recursive::build(model, ph.index, &ph.input_matrix, &mut p);
    let mut outputs: Vec<crate::program::Val> = Vec::new();
    for r in 0..n {
        outputs.extend(&d.mass[r]);
    }
    for r in 0..n {
        outputs.extend(&d.coriolis[r]);
    }
    outputs.extend(&d.gravity);
    for r in 0..n {
        outputs.extend(&d.input[r]);
    }
    let base = outputs.len();
    if derivatives {
        let hq = crate::recursive::velocity_forces(model, ph.index, &mut p);
        for m in 0..n {
            for r in 0..n {
                for c in 0..n {
                    let t = p.tangent(d.mass[r.min(c)][r.max(c)], m);
                    outputs.push(t);
                }
            }
        }
        for k in 0..n {
            for m in 0..n {
                let t = p.tangent(hq[k], m);
                outputs.push(t);
            }
        }
        for k in 0..n {
            for m in 0..n {
                let t = p.tangent(d.gravity[k], m);
                outputs.push(t);
            }
        }
        if ph.derivatives.input.is_some() {
            for m in 0..n {
                for r in 0..n {
                    for c in 0..u {
                        let t = p.tangent(d.input[r][c], m);
                        outputs.push(t);
                    }
                }
            }
        }
    }
    let mut e = p.emit(&mut ctx.hoist, &outputs);
    let out = &e.outputs;
    let m_tok = &out[..n * n];
    let h_tok = &out[n * n..2 * n * n];
    let g_tok = &out[2 * n * n..2 * n * n + n];
    let b_tok = &out[2 * n * n + n..base];
    let stmts = &e.stmts;
    let dynamics = quote! {
        #rt::codegen_api::Dynamics {
            mass: SMatrix::<f64, #n, #n>::from_row_slice(&[#(#m_tok),*]),
            coriolis: SMatrix::<f64, #n, #n>::from_row_slice(&[#(#h_tok),*]),
            gravity: SVector::<f64, #n>::from_column_slice(&[#(#g_tok),*]),
            input: SMatrix::<f64, #n, #u>::from_row_slice(&[#(#b_tok),*]),
        }
    };
    if !derivatives {
        return (quote!(#(#stmts)* #dynamics), e.ops);
    }
    let mut at = base;
    let mut take = |len: usize| {
        let s = &out[at..at + len];
        at += len;
        s
    };
    let dm: Vec<TokenStream> = (0..n)
        .map(|_| {
            let t = take(n * n);
            quote!(SMatrix::<f64, #n, #n>::from_row_slice(&[#(#t),*]))
        })
        .collect();
    let dh = take(n * n);
    let dg = take(n * n);
    let db = if ph.derivatives.input.is_some() {
        let per_q: Vec<TokenStream> = (0..n)
            .map(|_| {
                let t = take(n * u);
                quote!(SMatrix::<f64, #n, #u>::from_row_slice(&[#(#t),*]))
            })
            .collect();
        quote!(Some([#(#per_q),*]))
    } else {
        quote!(None)
    };
    let body = quote! {
        #(#stmts)*
        let dynamics = #dynamics;
        let coriolis = dynamics.coriolis;
        (
            dynamics,
            #rt::codegen_api::DynamicsDerivatives {
                mass: [#(#dm),*],
                coriolis_q: SMatrix::<f64, #n, #n>::from_row_slice(&[#(#dh),*]),
                coriolis_qd: coriolis * 2.0,
                gravity: SMatrix::<f64, #n, #n>::from_row_slice(&[#(#dg),*]),
                input: #db,
            },
        )
    };
    e.ops.mul += n * n;
    (body, e.ops)
}

/// The body of a phase's `kinetic_energy` from the recursive backend: ½ q̇ᵀ M q̇.
fn emit_recursive_kinetic(
    ctx: &mut Ctx<'_>,
    model: &Model,
    ph: &PhaseSystem,
) -> (TokenStream, OpCount) {
    let mut p = crate::program::Program::new(ctx.arena, ctx.param_mask);
    let d = crate::recursive::build(model, ph.index, &ph.input_matrix, &mut p);
    let t = crate::recursive::kinetic_energy(&mut p, &d.mass);
    let e = p.emit(&mut ctx.hoist, &[t]);
    let (stmts, t) = (&e.stmts, &e.outputs[0]);
    (quote!(#(#stmts)* #t), e.ops)
}

/// A phase's point kinematics: one function per point (and one for its position alone),
/// and the match arms of `point` and `position` that call them.
struct PointFunctions {
    functions: Vec<TokenStream>,
    point_arms: Vec<TokenStream>,
    position_arms: Vec<TokenStream>,
}

/// `point_i` (position, Jacobian and J̇·q̇ of point `i`) and `position_i` for every point.
fn point_functions(
    ctx: &mut Ctx<'_>,
    model: &Model,
    ph: &PhaseSystem,
    lp: &crate::lower::Phase,
) -> PointFunctions {
    let rt = ctx.rt.clone();
    let n = ph.coords.len();
    let mut out = PointFunctions {
        functions: Vec::new(),
        point_arms: Vec::new(),
        position_arms: Vec::new(),
    };
    for (i, p) in ph.points.iter().enumerate() {
        let fname = format_ident!("point_{}", i);
        let pos_name = format_ident!("position_{}", i);
        let (stmts, pos, jac, jd) = if p.jacobian.is_empty() && n > 0 {
            // the recursive backend's phase: J and J̇·q̇ by the tree pass
            let mut prog = crate::program::Program::new(ctx.arena, ctx.param_mask);
            let v = crate::recursive::point_values(model, ph.index, &mut prog, i, true);
            let mut outputs = v.position.to_vec();
            for r in 0..2 {
                outputs.extend(v.jacobian.iter().map(|c| c[r]));
            }
            outputs.extend(v.jdot_qd);
            let e = prog.emit(&mut ctx.hoist, &outputs);
            let o = &e.outputs;
            let jac = &o[2..2 + 2 * n];
            (
                e.stmts.clone(),
                [o[0].clone(), o[1].clone()],
                quote!([#(#jac),*]),
                [o[2 + 2 * n].clone(), o[3 + 2 * n].clone()],
            )
        } else {
            let mut em = ctx.emitter();
            bind_state(&mut em, &lp.coord_syms, &lp.vel_syms);
            let roots: Vec<ExprId> = p
                .position
                .iter()
                .chain(p.jacobian.iter().flatten())
                .chain(&p.jdot_qd)
                .copied()
                .collect();
            em.prepare(&roots);
            let pos = [em.expr(p.position[0]), em.expr(p.position[1])];
            let jac = row_major(2, n, |r, c| em.expr(p.jacobian[c][r]));
            let jd = [em.expr(p.jdot_qd[0]), em.expr(p.jdot_qd[1])];
            (em.take_statements(), pos, jac, jd)
        };
        let (px, py) = (&pos[0], &pos[1]);
        let (jx, jy) = (&jd[0], &jd[1]);
        let doc = format!("Position, velocity Jacobian and J̇·q̇ of point `{}`.", p.name);
        out.functions.push(quote! {
            #[doc = #doc]
            fn #fname(model: &Model, q: &SVector<f64, #n>, qd: &SVector<f64, #n>) -> #rt::codegen_api::PointKinematics<#n> {
                let c = &model.c;
                #(#stmts)*
                #rt::codegen_api::PointKinematics {
                    position: Vector2::new(#px, #py),
                    jacobian: SMatrix::<f64, 2, #n>::from_row_slice(&#jac),
                    jdot_qd: Vector2::new(#jx, #jy),
                }
            }
        });
        // position alone (cheaper), for drawing and guards
        let mut em = ctx.emitter();
        bind_state(&mut em, &lp.coord_syms, &[]);
        em.prepare(&p.position);
        let pos = [em.expr(p.position[0]), em.expr(p.position[1])];
        let stmts = em.take_statements();
        let (px, py) = (&pos[0], &pos[1]);
        out.functions.push(quote! {
            fn #pos_name(model: &Model, q: &SVector<f64, #n>) -> Vector2<f64> {
                let c = &model.c;
                #(#stmts)*
                Vector2::new(#px, #py)
            }
        });
        out.point_arms
            .push(quote!(#i => Some(#fname(model, q, qd)),));
        out.position_arms
            .push(quote!(#i => Some(#pos_name(model, q)),));
    }
    out
}

/// A phase's constants: sizes, coordinate, input and point names and indices, LaTeX.
fn phase_constants(ctx: &Ctx<'_>, ph: &PhaseSystem) -> TokenStream {
    let rt = &ctx.rt;
    let (n, u) = (ph.coords.len(), ph.inputs.len());
    let (coords, inputs) = (&ph.coords, &ph.inputs);
    let point_names: Vec<&str> = ph.points.iter().map(|p| p.name.as_str()).collect();
    let npoints = point_names.len();
    let point_idents: Vec<_> = point_names.iter().map(|p| ident(p)).collect();
    let point_index: Vec<usize> = (0..npoints).collect();
    let coord_idents: Vec<_> = coords.iter().map(|c| ident(c)).collect();
    let coord_index: Vec<usize> = (0..n).collect();
    let (tex_m, tex_h) = if ph.expanded() {
        (
            latex::matrix(ctx.arena, &ph.mass),
            latex::matrix(ctx.arena, &ph.coriolis),
        )
    } else {
        let note = |what: &str| {
            format!("\\text{{{what} is computed by the recursive backend (per-link recursions); no closed form is derived for this phase}}")
        };
        (note("M"), note("h"))
    };
    let tex_g = latex::matrix(
        ctx.arena,
        &ph.gravity.iter().map(|e| vec![*e]).collect::<Vec<_>>(),
    );
    let tex_b = latex::matrix(ctx.arena, &ph.input_matrix);
    quote! {
        /// Number of generalized coordinates.
        pub const DOF: usize = #n;
        /// Generalized coordinates, in order.
        pub const COORDINATES: [&str; #n] = [#(#coords),*];
        /// Inputs (columns of B), in order.
        pub const INPUTS: [&str; #u] = [#(#inputs),*];
        /// Points with kinematics: masses, then massless points, then `com`.
        pub const POINTS: [&str; #npoints] = [#(#point_names),*];
        /// The index of each point in [`POINTS`], by name.
        #[allow(non_upper_case_globals)]
        pub mod point {
            #(#[doc = #point_names] pub const #point_idents: usize = #point_index;)*
        }
        /// The index of each coordinate in [`COORDINATES`], by name.
        #[allow(non_upper_case_globals)]
        pub mod coordinate {
            #(#[doc = #coords] pub const #coord_idents: usize = #coord_index;)*
        }
        /// LaTeX of M, h, G and B.
        pub const LATEX: #rt::codegen_api::Latex = #rt::codegen_api::Latex { mass: #tex_m, coriolis: #tex_h, gravity: #tex_g, input: #tex_b };
    }
}

/// A phase's public functions: dynamics, derivatives, energies, `point` and `position`.
fn phase_functions(
    rt: &TokenStream,
    (n, u): (usize, usize),
    bodies: &PhaseBodies,
    points: &PointFunctions,
) -> TokenStream {
    let PhaseBodies {
        dynamics: dyn_body,
        derivatives: der_body,
        kinetic: ke_body,
        potential: pe_body,
    } = bodies;
    let (point_arms, position_arms) = (&points.point_arms, &points.position_arms);
    quote! {
        /// M(q), h(q, q̇), G(q) and B(q) of `M q̈ + h q̇ + G = B u`.
        pub fn dynamics(model: &Model, q: &SVector<f64, #n>, qd: &SVector<f64, #n>) -> #rt::codegen_api::Dynamics<#n, #u> {
            let c = &model.c;
            #dyn_body
        }

        /// [`dynamics`] and the derivatives of M, h q̇, G and B by q (and of h q̇ by q̇), in
        /// one pass that shares subexpressions: what the closed-form Jacobians of
        /// `q̈ = M⁻¹ (B u − h q̇ − G)` are assembled from (`stride::linearize`).
        pub fn derivatives(model: &Model, q: &SVector<f64, #n>, qd: &SVector<f64, #n>) -> (#rt::codegen_api::Dynamics<#n, #u>, #rt::codegen_api::DynamicsDerivatives<#n, #u>) {
            let c = &model.c;
            #der_body
        }

        /// Kinetic energy ½ q̇ᵀ M q̇.
        pub fn kinetic_energy(model: &Model, q: &SVector<f64, #n>, qd: &SVector<f64, #n>) -> f64 {
            let c = &model.c;
            #ke_body
        }

        /// Potential energy: gravity from y = 0 plus the springs.
        pub fn potential_energy(model: &Model, q: &SVector<f64, #n>) -> f64 {
            let c = &model.c;
            #pe_body
        }

        /// Kinematics of point `index` of [`POINTS`].
        pub fn point(model: &Model, q: &SVector<f64, #n>, qd: &SVector<f64, #n>, index: usize) -> Option<#rt::codegen_api::PointKinematics<#n>> {
            match index {
                #(#point_arms)*
                _ => None,
            }
        }

        /// Position of point `index` of [`POINTS`].
        pub fn position(model: &Model, q: &SVector<f64, #n>, index: usize) -> Option<Vector2<f64>> {
            match index {
                #(#position_arms)*
                _ => None,
            }
        }
    }
}

/// The phase as the runtime's `Phase`: a unit struct whose impl forwards to the functions.
fn phase_trait_impl(rt: &TokenStream, (n, u): (usize, usize), pname: &str) -> TokenStream {
    quote! {
        /// This phase as the runtime's `Phase`.
        #[derive(Clone, Copy, Debug, Default)]
        pub struct Phase;

        impl #rt::codegen_api::Phase<#n, #u> for Phase {
            type Model = Model;
            const NAME: &'static str = #pname;
            const COORDINATES: [&'static str; #n] = COORDINATES;
            const INPUTS: [&'static str; #u] = INPUTS;
            const POINTS: &'static [&'static str] = &POINTS;
            const LATEX: #rt::codegen_api::Latex = LATEX;
            fn dynamics(model: &Model, q: &SVector<f64, #n>, qd: &SVector<f64, #n>) -> #rt::codegen_api::Dynamics<#n, #u> {
                dynamics(model, q, qd)
            }
            fn derivatives(model: &Model, q: &SVector<f64, #n>, qd: &SVector<f64, #n>) -> (#rt::codegen_api::Dynamics<#n, #u>, #rt::codegen_api::DynamicsDerivatives<#n, #u>) {
                derivatives(model, q, qd)
            }
            fn kinetic_energy(model: &Model, q: &SVector<f64, #n>, qd: &SVector<f64, #n>) -> f64 {
                kinetic_energy(model, q, qd)
            }
            fn potential_energy(model: &Model, q: &SVector<f64, #n>) -> f64 {
                potential_energy(model, q)
            }
            fn point(model: &Model, q: &SVector<f64, #n>, qd: &SVector<f64, #n>, index: usize) -> Option<#rt::codegen_api::PointKinematics<#n>> {
                point(model, q, qd, index)
            }
            fn position(model: &Model, q: &SVector<f64, #n>, index: usize) -> Option<Vector2<f64>> {
                position(model, q, index)
            }
        }
    }
}

/// A phase's entry in the runtime's registry.
fn phase_entry(rt: &TokenStream, ph: &PhaseSystem) -> TokenStream {
    let (n, u) = (ph.coords.len(), ph.inputs.len());
    let modname = ident(&ph.name);
    let pname = &ph.name;
    quote! {
        #rt::codegen_api::PhaseEntry {
            name: #pname,
            coordinates: &#modname::COORDINATES,
            inputs: &#modname::INPUTS,
            points: &#modname::POINTS,
            latex: #modname::LATEX,
            eval: #rt::codegen_api::eval_phase::<#modname::Phase, #n, #u>,
            derivatives: #rt::codegen_api::eval_derivatives::<#modname::Phase, #n, #u>,
            positions: #rt::codegen_api::phase_positions::<#modname::Phase, #n, #u>,
        }
    }
}

/// One phase's module (dynamics, energies, points, LaTeX, its `Phase`) and registry entry.
fn emit_phase(
    ctx: &mut Ctx<'_>,
    model: &Model,
    system: &System,
    pi: usize,
) -> (TokenStream, TokenStream) {
    let ph = &system.phases[pi];
    let lp = &model.phases[pi];
    let sizes = (ph.coords.len(), ph.inputs.len());
    let bodies = phase_bodies(ctx, model, ph, lp);
    let points = point_functions(ctx, model, ph, lp);
    let constants = phase_constants(ctx, ph);
    let rt = &ctx.rt;
    let functions = phase_functions(rt, sizes, &bodies, &points);
    let point_fns = &points.functions;
    let phase_impl = phase_trait_impl(rt, sizes, &ph.name);
    let modname = ident(&ph.name);
    let doc = format!(
        "Phase `{}`: coordinates {:?}, inputs {:?}.",
        ph.name, ph.coords, ph.inputs
    );
    let module = quote! {
        #[doc = #doc]
        pub mod #modname {
            use super::*;
            #constants

            #functions

            #(#point_fns)*

            #phase_impl
        }
    };
    (module, phase_entry(rt, ph))
}
/// The guard's body: `g(q, q̇)`.
fn guard_body(
    ctx: &mut Ctx<'_>,
    ev: &EventSystem,
    src: &crate::lower::Phase,
) -> (TokenStream, OpCount) {
    let mut em = ctx.emitter();
    bind_state(&mut em, &src.coord_syms, &src.vel_syms);
    let t = em.expr(ev.guard);
    let s = em.take_statements();
    (quote!(#(#s)* #t), em.ops)
}

/// The guard gradient's body: ∂g/∂q and ∂g/∂q̇.
fn guard_gradient_body(
    ctx: &mut Ctx<'_>,
    ev: &EventSystem,
    src: &crate::lower::Phase,
) -> (TokenStream, OpCount) {
    let rt = ctx.rt.clone();
    let na = src.coords.len();
    let mut em = ctx.emitter();
    bind_state(&mut em, &src.coord_syms, &src.vel_syms);
    let roots: Vec<ExprId> = ev.guard_q.iter().chain(&ev.guard_qd).copied().collect();
    em.prepare(&roots);
    let gq: Vec<TokenStream> = ev.guard_q.iter().map(|e| em.expr(*e)).collect();
    let gqd: Vec<TokenStream> = ev.guard_qd.iter().map(|e| em.expr(*e)).collect();
    let s = em.take_statements();
    let body = quote! {
        #(#s)*
        #rt::codegen_api::GuardGradient {
            q: SVector::<f64, #na>::from_column_slice(&[#(#gq),*]),
            qd: SVector::<f64, #na>::from_column_slice(&[#(#gqd),*]),
        }
    };
    (body, em.ops)
}

/// An event's state map: the items it adds (an impact's `LAWS` and `matrices`), the body of
/// `apply`, the cost of the function that computes it, and the conservation laws.
struct EventMap {
    items: TokenStream,
    apply_body: TokenStream,
    ops: OpCount,
    laws: Vec<String>,
}

/// The phases on either side of an event, as the map's emission needs them.
struct EventSides<'m> {
    src: &'m crate::lower::Phase,
    dst: &'m crate::lower::Phase,
}

/// [`EventMap`] of `ev`: q⁺ and the frame shift, then either q̇⁺ by kinematic continuity or
/// the momentum matrices of the impact.
fn event_map(
    ctx: &mut Ctx<'_>,
    model: &Model,
    (ei, ev): (usize, &EventSystem),
    sides: &EventSides<'_>,
) -> EventMap {
    let rt = ctx.rt.clone();
    let (na, nb) = (sides.src.coords.len(), sides.dst.coords.len());
    if let VelocityMap::RecursiveImpact { laws } = &ev.velocity {
        return recursive_impact_map(ctx, model, (ei, ev), sides, laws);
    }
    let mut em = ctx.emitter();
    bind_state(&mut em, &sides.src.coord_syms, &sides.src.vel_syms);
    let mut roots: Vec<ExprId> = ev.q_plus.iter().chain(&ev.frame_shift).copied().collect();
    match &ev.velocity {
        VelocityMap::Continuous(qd) => roots.extend(qd),
        VelocityMap::Impact {
            a_minus, a_plus, ..
        } => roots.extend(a_minus.iter().chain(a_plus).flatten()),
        VelocityMap::RecursiveImpact { .. } => {}
    }
    em.prepare(&roots);
    let qp: Vec<TokenStream> = ev.q_plus.iter().map(|e| em.expr(*e)).collect();
    let fs = [em.expr(ev.frame_shift[0]), em.expr(ev.frame_shift[1])];
    let (fx, fy) = (&fs[0], &fs[1]);
    match &ev.velocity {
        VelocityMap::Continuous(qd) => {
            let qdp: Vec<TokenStream> = qd.iter().map(|e| em.expr(*e)).collect();
            let s = em.take_statements();
            let apply_body = quote! {
                let c = &model.c;
                #(#s)*
                Ok(#rt::codegen_api::EventOutcome {
                    q: SVector::<f64, #nb>::from_column_slice(&[#(#qp),*]),
                    qd: SVector::<f64, #nb>::from_column_slice(&[#(#qdp),*]),
                    frame_shift: Vector2::new(#fx, #fy),
                    momenta: None,
                })
            };
            EventMap {
                items: quote!(),
                apply_body,
                ops: em.ops,
                laws: Vec::new(),
            }
        }
        VelocityMap::Impact {
            a_minus,
            a_plus,
            laws,
        } => {
            let k = a_minus.len();
            let am = row_major(k, na, |r, c| em.expr(a_minus[r][c]));
            em.push_statement(quote!(let qp: [f64; #nb] = [#(#qp),*];));
            for (i, &s) in sides.dst.coord_syms.iter().enumerate() {
                em.bind(s, quote!(qp[#i]));
            }
            let ap = row_major(k, nb, |r, c| em.expr(a_plus[r][c]));
            let s = em.take_statements();
            let items = quote! {
                /// Descriptions of the conserved quantities (rows of A⁻ and A⁺).
                pub const LAWS: [&str; #k] = [#(#laws),*];

                /// q⁺ and the momentum matrices of `A⁺(q⁺) q̇⁺ = A⁻(q⁻) q̇⁻`.
                pub fn matrices(model: &Model, q: &SVector<f64, #na>) -> #rt::codegen_api::ImpactMatrices<#na, #nb> {
                    let c = &model.c;
                    #(#s)*
                    #rt::codegen_api::ImpactMatrices {
                        q_plus: SVector::<f64, #nb>::from_column_slice(&qp),
                        a_minus: SMatrix::<f64, #nb, #na>::from_row_slice(&#am),
                        a_plus: SMatrix::<f64, #nb, #nb>::from_row_slice(&#ap),
                        frame_shift: Vector2::new(#fx, #fy),
                    }
                }
            };
            let apply_body = quote!(#rt::codegen_api::resolve_impact(&matrices(model, q), qd));
            EventMap {
                items,
                apply_body,
                ops: em.ops,
                laws: laws.clone(),
            }
        }
        VelocityMap::RecursiveImpact { .. } => unreachable!("handled above"),
    }
}

/// [`event_map`] of an impact of the recursive backend: q⁺ and the frame shift as in the
/// expanded form, then A⁻ and A⁺ from [`crate::recursive::impact_rows`].
fn recursive_impact_map(
    ctx: &mut Ctx<'_>,
    model: &Model,
    (ei, ev): (usize, &EventSystem),
    sides: &EventSides<'_>,
    laws: &[String],
) -> EventMap {
    let rt = ctx.rt.clone();
    let (na, nb) = (sides.src.coords.len(), sides.dst.coords.len());
    let (mut stmts, fs, mut ops) = {
        let mut em = ctx.emitter();
        bind_state(&mut em, &sides.src.coord_syms, &sides.src.vel_syms);
        let roots: Vec<ExprId> = ev.q_plus.iter().chain(&ev.frame_shift).copied().collect();
        em.prepare(&roots);
        let qp: Vec<TokenStream> = ev.q_plus.iter().map(|e| em.expr(*e)).collect();
        let fs = [em.expr(ev.frame_shift[0]), em.expr(ev.frame_shift[1])];
        em.push_statement(quote!(let qp: [f64; #nb] = [#(#qp),*];));
        (em.take_statements(), fs, em.ops)
    };
    let mut p = crate::program::Program::new(ctx.arena, ctx.param_mask);
    let before: Vec<_> = (0..na).map(|i| p.q(i)).collect();
    let after: Vec<_> = (0..nb).map(|i| p.qp(i)).collect();
    let (rm, rp) = crate::recursive::impact_rows(model, ei, &mut p, &before, &after);
    let k = rm.len();
    let outputs: Vec<_> = rm.iter().chain(&rp).flatten().copied().collect();
    let e = p.emit(&mut ctx.hoist, &outputs);
    stmts.extend(e.stmts);
    ops.add += e.ops.add;
    ops.mul += e.ops.mul;
    ops.div += e.ops.div;
    ops.call += e.ops.call;
    let (am, ap) = e.outputs.split_at(k * na);
    let (fx, fy) = (&fs[0], &fs[1]);
    let items = quote! {
        /// Descriptions of the conserved quantities (rows of A⁻ and A⁺).
        pub const LAWS: [&str; #k] = [#(#laws),*];

        /// q⁺ and the momentum matrices of `A⁺(q⁺) q̇⁺ = A⁻(q⁻) q̇⁻`.
        pub fn matrices(model: &Model, q: &SVector<f64, #na>) -> #rt::codegen_api::ImpactMatrices<#na, #nb> {
            let c = &model.c;
            #(#stmts)*
            #rt::codegen_api::ImpactMatrices {
                q_plus: SVector::<f64, #nb>::from_column_slice(&qp),
                a_minus: SMatrix::<f64, #nb, #na>::from_row_slice(&[#(#am),*]),
                a_plus: SMatrix::<f64, #nb, #nb>::from_row_slice(&[#(#ap),*]),
                frame_shift: Vector2::new(#fx, #fy),
            }
        }
    };
    let apply_body = quote!(#rt::codegen_api::resolve_impact(&matrices(model, q), qd));
    EventMap {
        items,
        apply_body,
        ops,
        laws: laws.to_vec(),
    }
}

/// The coordinates that every occurrence of the event sets to the same value (b = b0 at
/// touchdown), and the body of `fixed_values` (NaN for the others).
fn fixed_coordinates(ctx: &mut Ctx<'_>, ev: &EventSystem) -> (Vec<bool>, TokenStream) {
    let param_mask = ctx.param_mask;
    let fixed: Vec<bool> = ev
        .q_plus
        .iter()
        .map(|e| ctx.arena.deps(*e) & !param_mask == 0)
        .collect();
    let mut em = ctx.emitter();
    let v: Vec<TokenStream> = ev
        .q_plus
        .iter()
        .zip(&fixed)
        .map(|(e, f)| if *f { em.expr(*e) } else { quote!(f64::NAN) })
        .collect();
    let s = em.take_statements();
    (fixed, quote!(#(#s)* [#(#v),*]))
}

/// What an event's module is made of, besides its map.
struct EventParts {
    direction: TokenStream,
    relabel: Vec<usize>,
    fixed: Vec<bool>,
    fixed_body: TokenStream,
    guard_body: TokenStream,
    gradient_body: TokenStream,
}

/// An event's constants and functions (guard, gradient, map items, `apply`).
fn event_functions(
    rt: &TokenStream,
    (na, nb): (usize, usize),
    (from, to): (&str, &str),
    parts: &EventParts,
    map: &EventMap,
) -> TokenStream {
    let EventParts {
        direction,
        relabel,
        fixed,
        fixed_body,
        guard_body,
        gradient_body,
    } = parts;
    let npts = relabel.len();
    let (map_items, apply_body) = (&map.items, &map.apply_body);
    quote! {
        /// Phase before the event.
        pub const FROM: &str = #from;
        /// Phase after the event.
        pub const TO: &str = #to;
        /// Crossing direction of the guard.
        pub const DIRECTION: #rt::codegen_api::Crossing = #direction;

        /// The point (index in the phases' `POINTS`) that each point is after the event's
        /// relabeling (the identity without swaps).
        pub const RELABEL: [usize; #npts] = [#(#relabel),*];

        /// Coordinates of the new phase that this event always sets to the same value.
        pub const FIXED: [bool; #nb] = [#(#fixed),*];

        /// Those values (NaN for the coordinates that vary).
        pub fn fixed_values(model: &Model) -> [f64; #nb] {
            let c = &model.c;
            #fixed_body
        }

        /// The guard: the event happens where it crosses zero in [`DIRECTION`].
        pub fn guard(model: &Model, q: &SVector<f64, #na>, qd: &SVector<f64, #na>) -> f64 {
            let c = &model.c;
            #guard_body
        }

        /// The guard's gradient, ∂g/∂q and ∂g/∂q̇ (for saltation matrices and sensitivities).
        pub fn guard_gradient(model: &Model, q: &SVector<f64, #na>, qd: &SVector<f64, #na>) -> #rt::codegen_api::GuardGradient<#na> {
            let c = &model.c;
            #gradient_body
        }

        #map_items

        /// The state after the event (in the new phase's coordinates and frame).
        pub fn apply(model: &Model, q: &SVector<f64, #na>, qd: &SVector<f64, #na>) -> Result<#rt::codegen_api::EventOutcome<#nb>, #rt::codegen_api::SingularImpact> {
            #apply_body
        }
    }
}

/// The event as the runtime's `Event`: a unit struct whose impl forwards to the functions.
fn event_trait_impl(rt: &TokenStream, (na, nb): (usize, usize), ename: &str) -> TokenStream {
    quote! {
        /// This event as the runtime's `Event`.
        #[derive(Clone, Copy, Debug, Default)]
        pub struct Event;

        impl #rt::codegen_api::Event<#na, #nb> for Event {
            type Model = Model;
            const NAME: &'static str = #ename;
            const FROM: &'static str = FROM;
            const TO: &'static str = TO;
            const DIRECTION: #rt::codegen_api::Crossing = DIRECTION;
            const RELABEL: &'static [usize] = &RELABEL;
            const FIXED: [bool; #nb] = FIXED;
            fn fixed_values(model: &Model) -> [f64; #nb] {
                fixed_values(model)
            }
            fn guard(model: &Model, q: &SVector<f64, #na>, qd: &SVector<f64, #na>) -> f64 {
                guard(model, q, qd)
            }
            fn guard_gradient(model: &Model, q: &SVector<f64, #na>, qd: &SVector<f64, #na>) -> #rt::codegen_api::GuardGradient<#na> {
                guard_gradient(model, q, qd)
            }
            fn apply(model: &Model, q: &SVector<f64, #na>, qd: &SVector<f64, #na>) -> Result<#rt::codegen_api::EventOutcome<#nb>, #rt::codegen_api::SingularImpact> {
                apply(model, q, qd)
            }
        }
    }
}

/// An event's entry in the runtime's registry, with its equations in LaTeX: guard, q⁺ and
/// the velocity map.
fn event_entry(
    ctx: &Ctx<'_>,
    ev: &EventSystem,
    (na, nb): (usize, usize),
    (from, to): (&str, &str),
    laws: &[String],
) -> TokenStream {
    let rt = &ctx.rt;
    let modname = ident(&ev.name);
    let ename = &ev.name;
    let column = |v: &[ExprId]| -> Vec<Vec<ExprId>> { v.iter().map(|e| vec![*e]).collect() };
    let tex_guard = latex::render(ctx.arena, ev.guard);
    let tex_q_plus = latex::matrix(ctx.arena, &column(&ev.q_plus));
    let (tex_qd_plus, tex_a_minus, tex_a_plus) = match &ev.velocity {
        VelocityMap::Continuous(qd) => (
            latex::matrix(ctx.arena, &column(qd)),
            String::new(),
            String::new(),
        ),
        VelocityMap::Impact {
            a_minus, a_plus, ..
        } => (
            String::new(),
            latex::matrix(ctx.arena, a_minus),
            latex::matrix(ctx.arena, a_plus),
        ),
        VelocityMap::RecursiveImpact { .. } => {
            let note = |m: &str| {
                format!("\\text{{{m} is computed by the recursive backend (per-law composites); no closed form is derived}}")
            };
            (String::new(), note("A^-"), note("A^+"))
        }
    };
    quote! {
        #rt::codegen_api::EventEntry {
            name: #ename,
            from: #from,
            to: #to,
            laws: &[#(#laws),*],
            latex: #rt::codegen_api::EventLatex {
                guard: #tex_guard,
                q_plus: #tex_q_plus,
                qd_plus: #tex_qd_plus,
                a_minus: #tex_a_minus,
                a_plus: #tex_a_plus,
            },
            guard: #rt::codegen_api::eval_guard::<#modname::Event, #na, #nb>,
            guard_gradient: #rt::codegen_api::eval_guard_gradient::<#modname::Event, #na, #nb>,
            apply: #rt::codegen_api::apply_event::<#modname::Event, #na, #nb>,
        }
    }
}

/// One event's module (guard, map, relabeling, its `Event`) and registry entry.
fn emit_event(
    ctx: &mut Ctx<'_>,
    model: &Model,
    system: &System,
    ei: usize,
) -> (TokenStream, TokenStream) {
    let ev = &system.events[ei];
    let sides = EventSides {
        src: &model.phases[ev.from],
        dst: &model.phases[ev.to],
    };
    // the point each point becomes after the event's relabeling (swapped links carry
    // their points along); the centre of mass stays itself
    let relabel: Vec<usize> = crate::mechanics::point_relabel(model, &model.events[ei])
        .into_iter()
        .chain(std::iter::once(model.points.len()))
        .collect();
    let sizes = (sides.src.coords.len(), sides.dst.coords.len());
    let ename = &ev.name;
    let ends = (sides.src.name.as_str(), sides.dst.name.as_str());
    let rt = ctx.rt.clone();
    let direction = match ev.direction {
        Direction::Rising => quote!(#rt::codegen_api::Crossing::Rising),
        Direction::Falling => quote!(#rt::codegen_api::Crossing::Falling),
        Direction::Either => quote!(#rt::codegen_api::Crossing::Either),
    };
    let (guard_body, guard_ops) = guard_body(ctx, ev, sides.src);
    ctx.cost(format!("{ename}::guard"), guard_ops);
    let (gradient_body, gradient_ops) = guard_gradient_body(ctx, ev, sides.src);
    ctx.cost(format!("{ename}::guard_gradient"), gradient_ops);
    let map = event_map(ctx, model, (ei, ev), &sides);
    let map_fn = if map.laws.is_empty() {
        "apply"
    } else {
        "matrices"
    };
    ctx.cost(format!("{ename}::{map_fn}"), map.ops);
    let (fixed, fixed_body) = fixed_coordinates(ctx, ev);
    let parts = EventParts {
        direction,
        relabel,
        fixed,
        fixed_body,
        guard_body,
        gradient_body,
    };
    let functions = event_functions(&rt, sizes, ends, &parts, &map);
    let event_impl = event_trait_impl(&rt, sizes, ename);
    let modname = ident(ename);
    let doc = format!(
        "Event `{ename}`: from phase `{}` to phase `{}`.",
        ends.0, ends.1
    );
    let module = quote! {
        #[doc = #doc]
        pub mod #modname {
            use super::*;
            #functions

            #event_impl
        }
    };
    (module, event_entry(ctx, ev, sizes, ends, &map.laws))
}

/// Builds the module for one model, with the runtime at `crate` (see [`generate_with`]).
pub fn generate(model: &Model, arena: &mut Arena, system: &System) -> Generated {
    generate_with(model, arena, system, &quote!(crate))
}

/// `Model::point_masses`'s body: the point masses' values (parameter-only, so hoisted).
fn point_masses_body(ctx: &mut Ctx<'_>, model: &Model) -> TokenStream {
    let mut em = ctx.emitter();
    let ms: Vec<TokenStream> = model
        .points
        .iter()
        .filter_map(|p| p.mass)
        .map(|m| em.expr(m))
        .collect();
    let s = em.take_statements();
    quote!(#(#s)* [#(#ms),*])
}

/// `Model::body_inertias`'s body: the rigid bodies' moments of inertia.
fn body_inertias_body(ctx: &mut Ctx<'_>, model: &Model) -> TokenStream {
    let mut em = ctx.emitter();
    let is: Vec<TokenStream> = model.bodies.iter().map(|b| em.expr(b.inertia)).collect();
    let s = em.take_statements();
    quote!(#(#s)* [#(#is),*])
}

/// Formulas longer than this (in LaTeX) are not listed in `coefficients`'s doc.
const MAX_LISTED_FORMULA: usize = 72;

/// `coefficients`'s doc: each coefficient's formula in the parameters (LaTeX), where short.
fn coefficients_doc(arena: &Arena, hoisted: &[ExprId]) -> Vec<String> {
    let mut doc = vec![
        "The parameter-only coefficients `c` of [`Model`], from the parameters (LaTeX; longer"
            .to_string(),
        "formulas are left to the code below):".to_string(),
        String::new(),
    ];
    for (i, e) in hoisted.iter().enumerate() {
        let tex = latex::render(arena, *e);
        if tex.len() <= MAX_LISTED_FORMULA {
            doc.push(format!("- `c[{i}]` = `{tex}`"));
        }
    }
    doc
}

/// `coefficients`'s body: every coefficient hoisted so far, computed from `Params` (straight
/// line, no hoisting); and their number.
fn coefficients_body(ctx: &mut Ctx<'_>, model: &Model) -> (TokenStream, usize) {
    let hoisted = ctx.hoist.exprs.clone();
    let doc = coefficients_doc(ctx.arena, &hoisted);
    let mut hoist2 = Hoist::default();
    let mut em = Emitter::new(ctx.arena, &mut hoist2, ctx.param_mask, false);
    for p in &model.params {
        let f = ident(&p.name);
        em.bind(p.sym, quote!(p.#f));
    }
    let vals: Vec<TokenStream> = hoisted.iter().map(|e| em.expr(*e)).collect();
    let s = em.take_statements();
    let nc = hoisted.len();
    let function = quote! {
        #(#[doc = #doc])*
        fn coefficients(p: &Params) -> [f64; #nc] {
            #(#s)*
            [#(#vals),*]
        }
    };
    (function, nc)
}

/// The model file's parameter values as literals, in file order.
fn param_defaults(model: &Model) -> Vec<TokenStream> {
    model
        .params
        .iter()
        .map(|p| {
            let l = proc_macro2::Literal::f64_unsuffixed(p.value.abs());
            if p.value < 0.0 {
                quote!(-#l)
            } else {
                quote!(#l)
            }
        })
        .collect()
}

/// `Params`: one field per parameter, `Default` from the model file, access by name.
fn params_items(model: &Model, defaults: &[TokenStream]) -> TokenStream {
    let np = model.params.len();
    let fields: Vec<_> = model.params.iter().map(|p| ident(&p.name)).collect();
    let names: Vec<&str> = model.params.iter().map(|p| p.name.as_str()).collect();
    let units: Vec<&str> = model.params.iter().map(|p| p.unit.as_str()).collect();
    let field_docs: Vec<String> = model
        .params
        .iter()
        .map(|p| {
            format!(
                "Parameter `{}` ({}); model file default {}.",
                p.name, p.unit, p.value
            )
        })
        .collect();
    let idx: Vec<usize> = (0..np).collect();
    quote! {
        /// The model's parameters. `Default` holds the model file's values.
        #[derive(Clone, Debug, PartialEq)]
        pub struct Params {
            #(#[doc = #field_docs] pub #fields: f64,)*
        }

        impl Default for Params {
            fn default() -> Params {
                Params { #(#fields: #defaults,)* }
            }
        }

        impl Params {
            /// Parameter names, in model-file order.
            pub const NAMES: [&'static str; #np] = [#(#names),*];
            /// Units, in the same order.
            pub const UNITS: [&'static str; #np] = [#(#units),*];

            /// The value of a parameter by name.
            pub fn get(&self, name: &str) -> Option<f64> {
                match name {
                    #(#names => Some(self.#fields),)*
                    _ => None,
                }
            }

            /// Sets a parameter by name; false if there is no such parameter.
            pub fn set(&mut self, name: &str, value: f64) -> bool {
                match name {
                    #(#names => { self.#fields = value; true })*
                    _ => false,
                }
            }

            /// All values, in [`Params::NAMES`] order.
            pub fn to_array(&self) -> [f64; #np] {
                [#(self.#fields),*]
            }

            /// From values in [`Params::NAMES`] order.
            pub fn from_array(v: &[f64; #np]) -> Params {
                Params { #(#fields: v[#idx],)* }
            }
        }
    }
}

/// The bodies of `Model`'s parameter-only functions.
struct ModelBodies {
    masses: TokenStream,
    inertias: TokenStream,
    coefficients: TokenStream,
}

/// `Model` (parameters plus hoisted coefficients), its impls, `BODIES`, `MASSES` and
/// `coefficients`.
fn model_items(rt: &TokenStream, model: &Model, bodies: &ModelBodies, nc: usize) -> TokenStream {
    let np = model.params.len();
    let ModelBodies {
        masses: mass_body,
        inertias: inertia_body,
        coefficients: coeff_body,
    } = bodies;
    let mass_names: Vec<&str> = model
        .points
        .iter()
        .filter(|p| p.mass.is_some())
        .map(|p| p.name.as_str())
        .collect();
    let nmass = mass_names.len();
    let nbody = model.bodies.len();
    let body_entries = model.bodies.iter().map(|b| {
        let (name, link, point) = (b.name.as_str(), model.frame_name(b.frame), b.point);
        quote!(#rt::codegen_api::BodyEntry { name: #name, link: #link, point: #point })
    });
    quote! {
        /// Parameters plus the coefficients that depend on them alone, computed once.
        #[derive(Clone, Debug)]
        pub struct Model {
            params: Params,
            c: [f64; #nc],
        }

        impl Model {
            /// Precomputes the parameter-only coefficients.
            pub fn new(params: Params) -> Model {
                let c = coefficients(&params);
                Model { params, c }
            }

            /// The parameters this model was built from.
            pub fn params(&self) -> &Params {
                &self.params
            }

            /// Values of the point masses, in [`MASSES`] order.
            pub fn point_masses(&self) -> [f64; #nmass] {
                let c = &self.c;
                #mass_body
            }

            /// Moments of inertia of the rigid bodies about their centres, in [`BODIES`] order.
            pub fn body_inertias(&self) -> [f64; #nbody] {
                let c = &self.c;
                #inertia_body
            }
        }

        impl Default for Model {
            fn default() -> Model {
                Model::new(Params::default())
            }
        }

        impl #rt::codegen_api::ModelParams for Model {
            const PARAM_NAMES: &'static [&'static str] = &Params::NAMES;
            fn from_values(values: &[f64]) -> Option<Model> {
                let v: &[f64; #np] = values.try_into().ok()?;
                Some(Model::new(Params::from_array(v)))
            }
            fn values(&self) -> Vec<f64> {
                self.params.to_array().to_vec()
            }
            fn masses(&self) -> Vec<f64> {
                self.point_masses().to_vec()
            }
            fn inertias(&self) -> Vec<f64> {
                self.body_inertias().to_vec()
            }
        }

        /// The rigid bodies (each also a point mass at its centre, in [`MASSES`]).
        pub const BODIES: [#rt::codegen_api::BodyEntry; #nbody] = [#(#body_entries),*];

        /// Names of the point masses (the first points of every phase).
        pub const MASSES: [&str; #nmass] = [#(#mass_names),*];

        #coeff_body
    }
}

/// `ENTRY`: this model in the runtime's registry.
fn model_entry(
    rt: &TokenStream,
    model: &Model,
    defaults: &[TokenStream],
    entries: (&[TokenStream], &[TokenStream]),
) -> TokenStream {
    let (phase_entries, event_entries) = entries;
    let point_links: Vec<&str> = model
        .points
        .iter()
        .map(|p| model.frame_name(p.frame))
        .collect();
    quote! {
        /// This model in the runtime's registry.
        pub const ENTRY: #rt::codegen_api::ModelEntry = #rt::codegen_api::ModelEntry {
            name: NAME,
            file: FILE,
            param_names: &Params::NAMES,
            param_units: &Params::UNITS,
            param_defaults: &[#(#defaults),*],
            masses: &MASSES,
            mass_values: #rt::codegen_api::mass_values::<Model>,
            point_links: &[#(#point_links),*],
            bodies: &BODIES,
            inertia_values: #rt::codegen_api::inertia_values::<Model>,
            phases: &[#(#phase_entries),*],
            events: &[#(#event_entries),*],
        };
    }
}

/// Builds the module for one model; `rt` is the path of the runtime crate in the code that
/// includes it (`crate` inside stride itself, `::stride` in another crate).
pub fn generate_with(
    model: &Model,
    arena: &mut Arena,
    system: &System,
    rt: &TokenStream,
) -> Generated {
    let param_mask = model.param_mask(arena);
    let mut ctx = Ctx {
        arena,
        hoist: Hoist::default(),
        param_mask,
        costs: Vec::new(),
        rt: rt.clone(),
    };
    // the emission order fixes the order of the hoisted coefficients
    let (phase_mods, phase_entries): (Vec<_>, Vec<_>) = (0..system.phases.len())
        .map(|pi| emit_phase(&mut ctx, model, system, pi))
        .unzip();
    let (event_mods, event_entries): (Vec<_>, Vec<_>) = (0..system.events.len())
        .map(|ei| emit_event(&mut ctx, model, system, ei))
        .unzip();
    let masses = point_masses_body(&mut ctx, model);
    let inertias = body_inertias_body(&mut ctx, model);
    let robot_items = match &model.robot {
        Some(roles) => crate::robot::emit(model, roles, ctx.arena, &mut ctx.hoist, param_mask, rt),
        None => quote!(),
    };
    let (coefficients, nc) = coefficients_body(&mut ctx, model);
    let defaults = param_defaults(model);
    let params = params_items(model, &defaults);
    let bodies = ModelBodies {
        masses,
        inertias,
        coefficients,
    };
    let model_items = model_items(rt, model, &bodies, nc);
    let entry = model_entry(rt, model, &defaults, (&phase_entries, &event_entries));
    let model_name = &model.name;
    let file = &model.file;
    let tokens = quote! {
        use #rt::codegen_api::nalgebra::{SMatrix, SVector, Vector2};

        /// The model's name (its file stem).
        pub const NAME: &str = #model_name;
        /// The model file this module was generated from.
        pub const FILE: &str = #file;

        #params

        #model_items

        #(#phase_mods)*

        #(#event_mods)*

        #robot_items

        #entry
    };
    Generated {
        tokens,
        costs: ctx.costs,
        coefficients: nc,
    }
}
