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
use crate::mechanics::{PhaseSystem, System, VelocityMap};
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
}

impl Ctx<'_> {
    fn emitter(&mut self) -> Emitter<'_> {
        Emitter::new(self.arena, &mut self.hoist, self.param_mask, true)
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

/// The body of a phase's `dynamics` (M, h, G, B in one pass so they share subexpressions) or,
/// with `derivatives`, of its `derivatives`: the same four plus ∂M/∂q_k, ∂(h q̇)/∂q,
/// ∂(h q̇)/∂q̇ = 2h, ∂G/∂q and ∂B/∂q_k, all sharing subexpressions.
fn emit_dynamics(
    ctx: &mut Ctx<'_>,
    ph: &PhaseSystem,
    lp: &crate::lower::Phase,
    rt: &TokenStream,
    derivatives: bool,
) -> (TokenStream, OpCount) {
    let n = ph.coords.len();
    let u = ph.inputs.len();
    let is_zero = |arena: &Arena, e: ExprId| arena.as_num(e).is_some_and(|q| q.is_zero());
    let der = &ph.derivatives;
    let mut em = ctx.emitter();
    bind_state(&mut em, &lp.coord_syms, &lp.vel_syms);
    // h from the Christoffel symbols times q̇, each symbol emitted once for both entries it
    // serves (Γᵢⱼₖ = Γⱼᵢₖ), instead of every entry's expanded sum: fewer operations for every
    // shipped model (the paper's stance 79 → 65) and far fewer for long chains (n = 12:
    // 42 821 → 11 239, `cargo bench -p stride-codegen --bench scaling`)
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
    em.prepare(&roots);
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
                    sum_tokens(&mut em, terms)
                })
                .collect()
        })
        .collect();
    let g_tok: Vec<TokenStream> = ph.gravity.iter().map(|e| em.expr(*e)).collect();
    let b_tok: Vec<Vec<TokenStream>> = ph
        .input_matrix
        .iter()
        .map(|r| r.iter().map(|e| em.expr(*e)).collect())
        .collect();
    let m = row_major(n, n, |r, c| m_tok[r][c].clone());
    let h = row_major(n, n, |r, c| h_tok[r][c].clone());
    let b = row_major(n, u, |r, c| b_tok[r][c].clone());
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
    // ∂M/∂q_i, symmetric like M (each entry emitted once, in the order of M's)
    let dm_tok: Vec<TokenStream> = der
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
        .collect();
    // ∂(h q̇)_k/∂q_m = Σ_{i ≤ j} (2 − δᵢⱼ) ∂Γᵢⱼₖ/∂q_m q̇ᵢ q̇ⱼ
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
                    sum_tokens(&mut em, terms)
                })
                .collect()
        })
        .collect();
    let dh = row_major(n, n, |r, c| dh_tok[r][c].clone());
    let dg = row_major(n, n, |r, c| em.expr(der.gravity[r][c]));
    let db = match &der.input {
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
    };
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

/// One phase's module (dynamics, energies, points, LaTeX, its `Phase`) and registry entry.
fn emit_phase(
    ctx: &mut Ctx<'_>,
    model: &Model,
    system: &System,
    pi: usize,
    rt: &TokenStream,
) -> (TokenStream, TokenStream) {
    let ph = &system.phases[pi];
    let lp = &model.phases[pi];
    let n = ph.coords.len();
    let u = ph.inputs.len();
    let modname = ident(&ph.name);
    let pname = &ph.name;
    let coords = &ph.coords;
    let inputs = &ph.inputs;

    let (dyn_body, dyn_ops) = emit_dynamics(ctx, ph, lp, rt, false);
    let (der_body, der_ops) = emit_dynamics(ctx, ph, lp, rt, true);
    ctx.costs.push(FunctionCost {
        name: format!("{pname}::dynamics"),
        ops: dyn_ops,
    });
    ctx.costs.push(FunctionCost {
        name: format!("{pname}::derivatives"),
        ops: der_ops,
    });

    let scalar_fn = |ctx: &mut Ctx<'_>, e: ExprId, with_qd: bool| -> (TokenStream, OpCount) {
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
    };
    let (ke_body, ke_ops) = scalar_fn(ctx, ph.kinetic, true);
    ctx.costs.push(FunctionCost {
        name: format!("{pname}::kinetic_energy"),
        ops: ke_ops,
    });
    let (pe_body, pe_ops) = scalar_fn(ctx, ph.potential, false);
    ctx.costs.push(FunctionCost {
        name: format!("{pname}::potential_energy"),
        ops: pe_ops,
    });

    // point kinematics, one function per point
    let mut point_fns = Vec::new();
    let mut point_arms = Vec::new();
    let mut position_arms = Vec::new();
    for (i, p) in ph.points.iter().enumerate() {
        let fname = format_ident!("point_{}", i);
        let pos_name = format_ident!("position_{}", i);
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
        let stmts = em.take_statements();
        let (px, py) = (&pos[0], &pos[1]);
        let (jx, jy) = (&jd[0], &jd[1]);
        let doc = format!("Position, velocity Jacobian and J̇·q̇ of point `{}`.", p.name);
        point_fns.push(quote! {
            #[doc = #doc]
            #[allow(unused_variables)]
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
        point_fns.push(quote! {
            #[allow(unused_variables)]
            fn #pos_name(model: &Model, q: &SVector<f64, #n>) -> Vector2<f64> {
                let c = &model.c;
                #(#stmts)*
                Vector2::new(#px, #py)
            }
        });
        point_arms.push(quote!(#i => Some(#fname(model, q, qd)),));
        position_arms.push(quote!(#i => Some(#pos_name(model, q)),));
    }
    let point_names: Vec<&str> = ph.points.iter().map(|p| p.name.as_str()).collect();
    let npoints = point_names.len();
    let point_idents: Vec<_> = point_names.iter().map(|p| ident(p)).collect();
    let point_index: Vec<usize> = (0..npoints).collect();
    let coord_idents: Vec<_> = coords.iter().map(|c| ident(c)).collect();
    let coord_index: Vec<usize> = (0..n).collect();

    let tex_m = latex::matrix(ctx.arena, &ph.mass);
    let tex_h = latex::matrix(ctx.arena, &ph.coriolis);
    let tex_g = latex::matrix(
        ctx.arena,
        &ph.gravity.iter().map(|e| vec![*e]).collect::<Vec<_>>(),
    );
    let tex_b = latex::matrix(ctx.arena, &ph.input_matrix);
    let doc = format!("Phase `{pname}`: coordinates {coords:?}, inputs {inputs:?}.");

    let module = quote! {
        #[doc = #doc]
        pub mod #modname {
            use super::*;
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

            /// M(q), h(q, q̇), G(q) and B(q) of `M q̈ + h q̇ + G = B u`.
            #[allow(unused_variables)]
            pub fn dynamics(model: &Model, q: &SVector<f64, #n>, qd: &SVector<f64, #n>) -> #rt::codegen_api::Dynamics<#n, #u> {
                let c = &model.c;
                #dyn_body
            }

            /// [`dynamics`] and the derivatives of M, h q̇, G and B by q (and of h q̇ by q̇), in
            /// one pass that shares subexpressions: what the closed-form Jacobians of
            /// `q̈ = M⁻¹ (B u − h q̇ − G)` are assembled from (`stride::linearize`).
            #[allow(unused_variables)]
            pub fn derivatives(model: &Model, q: &SVector<f64, #n>, qd: &SVector<f64, #n>) -> (#rt::codegen_api::Dynamics<#n, #u>, #rt::codegen_api::DynamicsDerivatives<#n, #u>) {
                let c = &model.c;
                #der_body
            }

            /// Kinetic energy ½ q̇ᵀ M q̇.
            #[allow(unused_variables)]
            pub fn kinetic_energy(model: &Model, q: &SVector<f64, #n>, qd: &SVector<f64, #n>) -> f64 {
                let c = &model.c;
                #ke_body
            }

            /// Potential energy: gravity from y = 0 plus the springs.
            #[allow(unused_variables)]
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

            #(#point_fns)*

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
    };
    let entry = quote! {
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
    };
    (module, entry)
}

/// One event's module (guard, map, relabeling, its `Event`) and registry entry.
fn emit_event(
    ctx: &mut Ctx<'_>,
    model: &Model,
    system: &System,
    ei: usize,
    rt: &TokenStream,
) -> (TokenStream, TokenStream) {
    let ev = &system.events[ei];
    let param_mask = ctx.param_mask;
    let (src, dst) = (&model.phases[ev.from], &model.phases[ev.to]);
    // the point each point becomes after the event's relabeling (swapped links carry
    // their points along); the centre of mass stays itself
    let lev = &model.events[ei];
    let relabel: Vec<usize> = crate::mechanics::point_relabel(model, lev)
        .into_iter()
        .chain(std::iter::once(model.points.len()))
        .collect();
    let npts = relabel.len();
    let (na, nb) = (src.coords.len(), dst.coords.len());
    let modname = ident(&ev.name);
    let ename = &ev.name;
    let (from, to) = (&src.name, &dst.name);
    let direction = match ev.direction {
        Direction::Rising => quote!(#rt::codegen_api::Crossing::Rising),
        Direction::Falling => quote!(#rt::codegen_api::Crossing::Falling),
        Direction::Either => quote!(#rt::codegen_api::Crossing::Either),
    };
    let (guard_body, guard_ops) = {
        let mut em = ctx.emitter();
        bind_state(&mut em, &src.coord_syms, &src.vel_syms);
        let t = em.expr(ev.guard);
        let s = em.take_statements();
        (quote!(#(#s)* #t), em.ops)
    };
    ctx.costs.push(FunctionCost {
        name: format!("{ename}::guard"),
        ops: guard_ops,
    });
    let (gradient_body, gradient_ops) = {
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
    };
    ctx.costs.push(FunctionCost {
        name: format!("{ename}::guard_gradient"),
        ops: gradient_ops,
    });
    let (map_items, apply_body, map_ops, laws) = {
        let mut em = ctx.emitter();
        bind_state(&mut em, &src.coord_syms, &src.vel_syms);
        let mut roots: Vec<ExprId> = ev.q_plus.iter().chain(&ev.frame_shift).copied().collect();
        match &ev.velocity {
            VelocityMap::Continuous(qd) => roots.extend(qd),
            VelocityMap::Impact {
                a_minus, a_plus, ..
            } => roots.extend(a_minus.iter().chain(a_plus).flatten()),
        }
        em.prepare(&roots);
        let qp: Vec<TokenStream> = ev.q_plus.iter().map(|e| em.expr(*e)).collect();
        let fs = [em.expr(ev.frame_shift[0]), em.expr(ev.frame_shift[1])];
        let (fx, fy) = (&fs[0], &fs[1]);
        match &ev.velocity {
            VelocityMap::Continuous(qd) => {
                let qdp: Vec<TokenStream> = qd.iter().map(|e| em.expr(*e)).collect();
                let s = em.take_statements();
                let body = quote! {
                    let c = &model.c;
                    #(#s)*
                    Ok(#rt::codegen_api::EventOutcome {
                        q: SVector::<f64, #nb>::from_column_slice(&[#(#qp),*]),
                        qd: SVector::<f64, #nb>::from_column_slice(&[#(#qdp),*]),
                        frame_shift: Vector2::new(#fx, #fy),
                        momenta: None,
                    })
                };
                (quote!(), body, em.ops, Vec::<String>::new())
            }
            VelocityMap::Impact {
                a_minus,
                a_plus,
                laws,
            } => {
                let k = a_minus.len();
                let am = row_major(k, na, |r, c| em.expr(a_minus[r][c]));
                em.push_statement(quote!(let qp: [f64; #nb] = [#(#qp),*];));
                for (i, &s) in dst.coord_syms.iter().enumerate() {
                    em.bind(s, quote!(qp[#i]));
                }
                let ap = row_major(k, nb, |r, c| em.expr(a_plus[r][c]));
                let s = em.take_statements();
                let items = quote! {
                    /// Descriptions of the conserved quantities (rows of A⁻ and A⁺).
                    pub const LAWS: [&str; #k] = [#(#laws),*];

                    /// q⁺ and the momentum matrices of `A⁺(q⁺) q̇⁺ = A⁻(q⁻) q̇⁻`.
                    #[allow(unused_variables)]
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
                let body = quote!(#rt::codegen_api::resolve_impact(&matrices(model, q), qd));
                (items, body, em.ops, laws.clone())
            }
        }
    };
    ctx.costs.push(FunctionCost {
        name: format!(
            "{ename}::{}",
            if laws.is_empty() { "apply" } else { "matrices" }
        ),
        ops: map_ops,
    });
    // coordinates that every occurrence of the event sets to the same value (b = b0 at touchdown)
    let fixed: Vec<bool> = ev
        .q_plus
        .iter()
        .map(|e| ctx.arena.deps(*e) & !param_mask == 0)
        .collect();
    let fixed_vals: Vec<TokenStream> = {
        let mut em = ctx.emitter();
        let v: Vec<TokenStream> = ev
            .q_plus
            .iter()
            .zip(&fixed)
            .map(|(e, f)| if *f { em.expr(*e) } else { quote!(f64::NAN) })
            .collect();
        let s = em.take_statements();
        vec![quote!(#(#s)* [#(#v),*])]
    };
    let fixed_body = &fixed_vals[0];
    let doc = format!("Event `{ename}`: from phase `{from}` to phase `{to}`.");
    let module = quote! {
        #[doc = #doc]
        pub mod #modname {
            use super::*;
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
            #[allow(unused_variables)]
            pub fn fixed_values(model: &Model) -> [f64; #nb] {
                let c = &model.c;
                #fixed_body
            }

            /// The guard: the event happens where it crosses zero in [`DIRECTION`].
            #[allow(unused_variables)]
            pub fn guard(model: &Model, q: &SVector<f64, #na>, qd: &SVector<f64, #na>) -> f64 {
                let c = &model.c;
                #guard_body
            }

            /// The guard's gradient, ∂g/∂q and ∂g/∂q̇ (for saltation matrices and sensitivities).
            #[allow(unused_variables)]
            pub fn guard_gradient(model: &Model, q: &SVector<f64, #na>, qd: &SVector<f64, #na>) -> #rt::codegen_api::GuardGradient<#na> {
                let c = &model.c;
                #gradient_body
            }

            #map_items

            /// The state after the event (in the new phase's coordinates and frame).
            #[allow(unused_variables)]
            pub fn apply(model: &Model, q: &SVector<f64, #na>, qd: &SVector<f64, #na>) -> Result<#rt::codegen_api::EventOutcome<#nb>, #rt::codegen_api::SingularImpact> {
                #apply_body
            }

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
    };
    // the event's equations in LaTeX: guard, q⁺ and the velocity map
    let column = |v: &[ExprId]| -> Vec<Vec<ExprId>> { v.iter().map(|e| vec![*e]).collect() };
    let tex_guard = crate::latex::render(ctx.arena, ev.guard);
    let tex_q_plus = crate::latex::matrix(ctx.arena, &column(&ev.q_plus));
    let (tex_qd_plus, tex_a_minus, tex_a_plus) = match &ev.velocity {
        VelocityMap::Continuous(qd) => (
            crate::latex::matrix(ctx.arena, &column(qd)),
            String::new(),
            String::new(),
        ),
        VelocityMap::Impact {
            a_minus, a_plus, ..
        } => (
            String::new(),
            crate::latex::matrix(ctx.arena, a_minus),
            crate::latex::matrix(ctx.arena, a_plus),
        ),
    };
    let entry = quote! {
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
    };
    (module, entry)
}

/// Builds the module for one model, with the runtime at `crate` (see [`generate_with`]).
pub fn generate(model: &Model, arena: &mut Arena, system: &System) -> Generated {
    generate_with(model, arena, system, &quote!(crate))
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
    };
    let mut phase_mods = Vec::new();
    let mut phase_entries = Vec::new();

    for pi in 0..system.phases.len() {
        let (module, entry) = emit_phase(&mut ctx, model, system, pi, rt);
        phase_mods.push(module);
        phase_entries.push(entry);
    }

    // events
    let mut event_mods = Vec::new();
    let mut event_entries = Vec::new();
    for ei in 0..system.events.len() {
        let (module, entry) = emit_event(&mut ctx, model, system, ei, rt);
        event_mods.push(module);
        event_entries.push(entry);
    }

    // point masses (parameter-only: hoisted)
    let (mass_body, _) = {
        let mut em = ctx.emitter();
        let ms: Vec<TokenStream> = model
            .points
            .iter()
            .filter_map(|p| p.mass)
            .map(|m| em.expr(m))
            .collect();
        let s = em.take_statements();
        (quote!(#(#s)* [#(#ms),*]), em.ops)
    };
    let mass_names: Vec<&str> = model
        .points
        .iter()
        .filter(|p| p.mass.is_some())
        .map(|p| p.name.as_str())
        .collect();
    let nmass = mass_names.len();
    let (inertia_body, _) = {
        let mut em = ctx.emitter();
        let is: Vec<TokenStream> = model.bodies.iter().map(|b| em.expr(b.inertia)).collect();
        let s = em.take_statements();
        (quote!(#(#s)* [#(#is),*]), em.ops)
    };
    let nbody = model.bodies.len();
    let body_entries: Vec<TokenStream> = model
        .bodies
        .iter()
        .map(|b| {
            let (name, link, point) = (b.name.as_str(), model.frame_name(b.frame), b.point);
            quote!(#rt::codegen_api::BodyEntry { name: #name, link: #link, point: #point })
        })
        .collect();
    let point_links: Vec<&str> = model
        .points
        .iter()
        .map(|p| model.frame_name(p.frame))
        .collect();

    let robot_items = match &model.robot {
        Some(roles) => crate::robot::emit(model, roles, ctx.arena, &mut ctx.hoist, param_mask, rt),
        None => quote!(),
    };

    // the hoisted coefficients, computed from Params (straight line, no hoisting)
    let hoisted = ctx.hoist.exprs.clone();
    let nc = hoisted.len();
    let coeff_body = {
        let mut hoist2 = Hoist::default();
        let mut em = Emitter::new(ctx.arena, &mut hoist2, param_mask, false);
        for p in &model.params {
            let f = ident(&p.name);
            em.bind(p.sym, quote!(p.#f));
        }
        let vals: Vec<TokenStream> = hoisted.iter().map(|e| em.expr(*e)).collect();
        let s = em.take_statements();
        quote!(#(#s)* [#(#vals),*])
    };

    // Params
    let np = model.params.len();
    let fields: Vec<_> = model.params.iter().map(|p| ident(&p.name)).collect();
    let names: Vec<&str> = model.params.iter().map(|p| p.name.as_str()).collect();
    let units: Vec<&str> = model.params.iter().map(|p| p.unit.as_str()).collect();
    let defaults: Vec<TokenStream> = model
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
        .collect();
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
    let model_name = &model.name;
    let file = &model.file;

    let tokens = quote! {
        use nalgebra::{SMatrix, SVector, Vector2};

        /// The model's name (its file stem).
        pub const NAME: &str = #model_name;
        /// The model file this module was generated from.
        pub const FILE: &str = #file;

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
            #[allow(unused_variables)]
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

        #[allow(unused_variables)]
        fn coefficients(p: &Params) -> [f64; #nc] {
            #coeff_body
        }

        #(#phase_mods)*

        #(#event_mods)*

        #robot_items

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
    };
    Generated {
        tokens,
        costs: ctx.costs,
        coefficients: nc,
    }
}
