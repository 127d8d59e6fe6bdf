//! The recursive backend: a phase's M (composite rigid bodies), Christoffel h, G and B as a
//! straight-line [`Program`], per link in planar algebra, in O(n²) operations.
//!
//! The robot is first taken as a free tree in its *tree coordinates* x = (base x, base y,
//! one variable per revolute or prismatic joint). One pass from the base out gives every
//! frame's angle, origin and their rates; one pass back gives, for every frame f, the
//! composite quantities of the bodies at and beyond it, about its origin o_f: the mass m_f,
//! the first moment c_f = Σ m ρ, the inertia I_f = Σ (m |ρ|² + I), the momentum
//! p_f = Σ m ρ̇ and K_f = Σ m ρ·ρ̇ (ρ = r − o_f, in base axes). With J_b the Jacobian of
//! body b's centre in tree coordinates (a revolute column perp(r_b − o_j), a prismatic one
//! the world axis u_j, the base columns e_x, e_y), each entry of
//!
//! - M_t = Σ m J_bᵀ J_b + I a_bᵀ a_b (the rotational rows a_b are constant: 0 or 1), and
//! - C_t = Σ m J_bᵀ J̇_b, the Christoffel matrix in tree coordinates (J̇_b(x) y is symmetric
//!   in x and y, and a_b is constant),
//!
//! is a sum over the bodies beyond the deeper of its two joints, so it is a few products of
//! that frame's composites: M_jk = I_k + (o_k − o_j)·c_k, (C_t)_jk = K_k + (o_k − o_j)·p_k,
//! (C_t)_kj = K_k + c_k·(ȯ_k − ȯ_j) for revolute joints j above k (prismatic joints and the
//! base replace perp(r − o) by a fixed axis). G_t is g times first moments plus the springs.
//!
//! The phase's coordinates q enter through x = φ(q): the joint variables are the phase's
//! bindings, and the base position follows from its anchor (a pinned point at the origin, the
//! centre of mass or the base at two coordinates). With Φ = ∂φ/∂q,
//! M = Φᵀ M_t Φ, h = Φᵀ (C_t Φ + M_t Φ̇), G = Φᵀ G_t: h stays the Christoffel matrix of M
//! (Ṁ − 2h skew), which the runtime needs as a matrix (`ftc` multiplies it by a reference
//! velocity, `linearize` uses ∂(h q̇)/∂q̇ = 2h). The derivatives by q are the program's
//! forward-mode tangents ([`Program::tangent`]).

use crate::expr::{Arena, ExprId};
use crate::lower::{Anchor, JointKind, Law, Model};
use crate::program::{Program, Val};
use crate::rational::Rational;
use std::collections::HashMap;

/// A phase's M, h, G and B as values of a program.
pub struct RecursiveDynamics {
    /// `mass[j][k]`, symmetric (each entry one value).
    pub mass: Vec<Vec<Val>>,
    /// `coriolis[k][j]`: the Christoffel matrix h, `h q̇` the velocity forces.
    pub coriolis: Vec<Vec<Val>>,
    /// G.
    pub gravity: Vec<Val>,
    /// `input[k][u]`: B.
    pub input: Vec<Vec<Val>>,
}

/// A planar vector of program values.
pub type V2 = [Val; 2];

/// Per-frame kinematics in base axes, relative to the base origin (whose position and
/// velocity do not enter M_t, C_t or G_t).
#[derive(Clone, Copy)]
struct FrameKin {
    theta: Val,
    cs: V2,
    omega: Val,
    origin: V2,
    origin_rate: V2,
    /// o_f − o_parent and its rate.
    delta: V2,
    delta_rate: V2,
    /// The world axis of a prismatic joint, and its rate.
    axis: V2,
    axis_rate: V2,
}

/// Composite quantities of the bodies at and beyond one frame, about its origin.
#[derive(Clone, Copy)]
struct Composite {
    mass: ExprId,
    moment: V2,
    inertia: Val,
    momentum: V2,
    k: Val,
}

fn perp(p: &mut Program<'_>, v: V2) -> V2 {
    [p.neg(v[1]), v[0]]
}

fn vadd(p: &mut Program<'_>, a: V2, b: V2) -> V2 {
    [p.add(a[0], b[0]), p.add(a[1], b[1])]
}

fn vsub(p: &mut Program<'_>, a: V2, b: V2) -> V2 {
    [p.sub(a[0], b[0]), p.sub(a[1], b[1])]
}

fn vscale(p: &mut Program<'_>, k: Val, a: V2) -> V2 {
    [p.mul(k, a[0]), p.mul(k, a[1])]
}

/// R(θ) v, with `cs` = (cos θ, sin θ).
fn rotate(p: &mut Program<'_>, cs: V2, v: V2) -> V2 {
    let (a, b) = (p.mul(cs[0], v[0]), p.mul(cs[1], v[1]));
    let (c, d) = (p.mul(cs[1], v[0]), p.mul(cs[0], v[1]));
    [p.sub(a, b), p.add(c, d)]
}

fn params(v: [ExprId; 2]) -> V2 {
    [Val::P(v[0]), Val::P(v[1])]
}

/// Frames in an order where each parent comes before its children.
fn frame_order(model: &Model) -> Vec<usize> {
    let n = model.frame_count();
    let mut order = vec![0];
    let mut i = 0;
    while i < order.len() {
        let f = order[i];
        for (l, link) in model.links.iter().enumerate() {
            if link.parent == f {
                order.push(l + 1);
            }
        }
        i += 1;
    }
    debug_assert_eq!(order.len(), n);
    order
}

fn parent(model: &Model, f: usize) -> Option<usize> {
    (f > 0).then(|| model.links[f - 1].parent)
}

/// True if frame `a` is `b` or one of its ancestors.
fn is_ancestor(model: &Model, a: usize, b: usize) -> bool {
    let mut f = Some(b);
    while let Some(g) = f {
        if g == a {
            return true;
        }
        f = parent(model, g);
    }
    false
}

/// A phase's robot as a tree in a program: frame kinematics, composites, and
/// Φ = ∂x/∂q, Φ̇ of its tree coordinates x.
struct Tree {
    /// The links whose joints are tree coordinates 2, 3, … (revolute and prismatic).
    dof_links: Vec<usize>,
    /// Each such link's joint variable and its rate.
    joint_value: HashMap<usize, (Val, Val)>,
    order: Vec<usize>,
    kin: Vec<FrameKin>,
    comp: Vec<Composite>,
    /// `phi[x][i]` = ∂x/∂q_i, `phi_rate` its time derivative.
    phi: Vec<Vec<Val>>,
    phi_rate: Vec<Vec<Val>>,
}

impl Tree {
    fn revolute(&self, model: &Model, l: usize) -> bool {
        model.joints[model.links[l].joint].kind == JointKind::Revolute
    }
}

/// The value of each of a phase's state symbols: coordinate `i` is `coords[i]`, velocity `i`
/// is `vels[i]`.
fn state_values<'s>(
    ph: &'s crate::lower::Phase,
    coords: &'s [Val],
    vels: &'s [Val],
) -> impl Fn(&mut Program<'_>, ExprId) -> Option<Val> + 's {
    move |_, e| {
        if let Some(i) = ph.coord_syms.iter().position(|&s| s == e) {
            return Some(coords[i]);
        }
        ph.vel_syms.iter().position(|&s| s == e).map(|i| vels[i])
    }
}

/// The tree of phase `phase` with coordinates `coords` and velocities `vels` (zeros where
/// only positions and Φ are needed).
fn tree(model: &Model, phase: usize, p: &mut Program<'_>, coords: &[Val], vels: &[Val]) -> Tree {
    let ph = &model.phases[phase];
    let n = ph.coords.len();
    let coord = state_values(ph, coords, vels);
    // the joint variables, their rows of Φ, and their rows of Φ̇
    let joint_rows = |p: &mut Program<'_>, j: usize| -> (Val, Val, Vec<Val>, Vec<Val>) {
        let b = ph.bindings[j];
        let s = p.import(b, &coord);
        let mut row = Vec::with_capacity(n);
        let mut row_rate = Vec::with_capacity(n);
        let mut rate = p.int(0);
        for i in 0..n {
            let d = p.arena().diff(b, ph.coord_syms[i]);
            let dv = p.import(d, &coord);
            let t = p.mul(dv, vels[i]);
            rate = p.add(rate, t);
            row.push(dv);
            let mut r = p.int(0);
            for (l, &vl) in vels.iter().enumerate() {
                let dd = p.arena().diff(d, ph.coord_syms[l]);
                let ddv = p.import(dd, &coord);
                let t = p.mul(ddv, vl);
                r = p.add(r, t);
            }
            row_rate.push(r);
        }
        (s, rate, row, row_rate)
    };
    // tree coordinates: base x, base y, then the revolute and prismatic joints (by link)
    let dof_links: Vec<usize> = (0..model.links.len())
        .filter(|&l| model.joints[model.links[l].joint].kind != JointKind::Fixed)
        .collect();
    let nx = 2 + dof_links.len();
    let zero = p.int(0);
    let mut phi = vec![vec![zero; n]; nx];
    let mut phi_rate = vec![vec![zero; n]; nx];
    let mut joint_value = HashMap::new();
    for (d, &l) in dof_links.iter().enumerate() {
        let (s, rate, row, row_rate) = joint_rows(p, model.links[l].joint);
        joint_value.insert(l, (s, rate));
        phi[2 + d] = row;
        phi_rate[2 + d] = row_rate;
    }

    // outward pass: angles, origins and their rates
    let order = frame_order(model);
    let nf = model.frame_count();
    let base = FrameKin {
        theta: zero,
        cs: [p.int(1), zero],
        omega: zero,
        origin: [zero, zero],
        origin_rate: [zero, zero],
        delta: [zero, zero],
        delta_rate: [zero, zero],
        axis: [zero, zero],
        axis_rate: [zero, zero],
    };
    let mut kin = vec![base; nf];
    for &f in &order[1..] {
        let link = &model.links[f - 1];
        let par = kin[link.parent];
        let at_w = rotate(p, par.cs, params(link.at));
        let mut k = par;
        k.axis = [zero, zero];
        k.axis_rate = [zero, zero];
        match model.joints[link.joint].kind {
            JointKind::Revolute => {
                let (s, rate) = joint_value[&(f - 1)];
                k.theta = p.add(par.theta, s);
                k.cs = [p.cos(k.theta), p.sin(k.theta)];
                k.omega = p.add(par.omega, rate);
                k.delta = at_w;
            }
            JointKind::Prismatic => {
                let (s, rate) = joint_value[&(f - 1)];
                let ax = rotate(p, par.cs, params(link.axis));
                let slide = vscale(p, s, ax);
                k.delta = vadd(p, at_w, slide);
                k.axis = ax;
                let pa = perp(p, ax);
                k.axis_rate = vscale(p, par.omega, pa);
                let along = vscale(p, rate, ax);
                let pd = perp(p, k.delta);
                let turn = vscale(p, par.omega, pd);
                k.delta_rate = vadd(p, turn, along);
            }
            JointKind::Fixed => {
                let a = Val::P(link.angle);
                k.theta = p.add(par.theta, a);
                let ca = p.cos(a);
                let sa = p.sin(a);
                k.cs = rotate(p, par.cs, [ca, sa]);
                k.delta = at_w;
            }
        }
        if model.joints[link.joint].kind != JointKind::Prismatic {
            let pd = perp(p, k.delta);
            k.delta_rate = vscale(p, par.omega, pd);
        }
        k.origin = vadd(p, par.origin, k.delta);
        k.origin_rate = vadd(p, par.origin_rate, k.delta_rate);
        kin[f] = k;
    }

    // inward pass: the composites about each frame's origin
    let mut own_moment = vec![[p.arena().int(0), p.arena().int(0)]; nf];
    let mut own_mass = vec![p.arena().int(0); nf];
    let mut own_inertia = vec![p.arena().int(0); nf];
    for (i, pt) in model.points.iter().enumerate() {
        let Some(m) = pt.mass else { continue };
        let a = p.arena();
        let f = pt.frame;
        own_mass[f] = a.add(own_mass[f], m);
        for ax in 0..2 {
            let t = a.mul(m, pt.at[ax]);
            own_moment[f][ax] = a.add(own_moment[f][ax], t);
        }
        let r2 = {
            let x2 = a.mul(pt.at[0], pt.at[0]);
            let y2 = a.mul(pt.at[1], pt.at[1]);
            a.add(x2, y2)
        };
        let mr2 = a.mul(m, r2);
        own_inertia[f] = a.add(own_inertia[f], mr2);
        if let Some(b) = model.bodies.iter().find(|b| b.point == i) {
            own_inertia[f] = a.add(own_inertia[f], b.inertia);
        }
    }
    let mut comp: Vec<Option<Composite>> = vec![None; nf];
    for &f in order.iter().rev() {
        let k = kin[f];
        let moment = rotate(p, k.cs, params(own_moment[f]));
        let pm = perp(p, moment);
        let mut c = Composite {
            mass: own_mass[f],
            moment,
            inertia: Val::P(own_inertia[f]),
            momentum: vscale(p, k.omega, pm),
            k: zero,
        };
        for (l, link) in model.links.iter().enumerate() {
            if link.parent != f {
                continue;
            }
            let g = l + 1;
            let cg = comp[g].expect("children before parents");
            let kg = kin[g];
            let mg = Val::P(cg.mass);
            c.mass = p.arena().add(c.mass, cg.mass);
            let md = vscale(p, mg, kg.delta);
            let shifted = vadd(p, cg.moment, md);
            c.moment = vadd(p, c.moment, shifted);
            // I_f += I_g + 2 δ·c_g + m_g |δ|²
            let dc = p.dot(kg.delta, cg.moment);
            let two = p.int(2);
            let dc2 = p.mul(two, dc);
            let d2 = p.dot(kg.delta, kg.delta);
            let md2 = p.mul(mg, d2);
            let inc = p.add(cg.inertia, dc2);
            let inc = p.add(inc, md2);
            c.inertia = p.add(c.inertia, inc);
            // p_f += p_g + m_g δ̇
            let mdr = vscale(p, mg, kg.delta_rate);
            let pg = vadd(p, cg.momentum, mdr);
            c.momentum = vadd(p, c.momentum, pg);
            // K_f += K_g + δ·p_g + c_g·δ̇ + m_g δ·δ̇
            let a1 = p.dot(kg.delta, cg.momentum);
            let a2 = p.dot(cg.moment, kg.delta_rate);
            let a3 = p.dot(kg.delta, kg.delta_rate);
            let a3 = p.mul(mg, a3);
            let s = p.add(cg.k, a1);
            let s = p.add(s, a2);
            let s = p.add(s, a3);
            c.k = p.add(c.k, s);
        }
        comp[f] = Some(c);
    }
    let comp: Vec<Composite> = comp.into_iter().map(|c| c.expect("every frame")).collect();
    // the base rows of Φ and Φ̇ from the anchor
    let point_jacobian = |p: &mut Program<'_>, frame: usize, rel: V2, rel_rate: V2| {
        // columns of ∂r/∂x_k and of their rates, for a point at o_frame + rel
        let r = vadd(p, kin[frame].origin, rel);
        let v = vadd(p, kin[frame].origin_rate, rel_rate);
        let mut cols = Vec::new();
        for (d, &l) in dof_links.iter().enumerate() {
            if !is_ancestor(model, l + 1, frame) {
                continue;
            }
            let k = kin[l + 1];
            let (col, col_rate) = if model.joints[model.links[l].joint].kind == JointKind::Revolute
            {
                let a = vsub(p, r, k.origin);
                let b = vsub(p, v, k.origin_rate);
                (perp(p, a), perp(p, b))
            } else {
                (k.axis, k.axis_rate)
            };
            cols.push((d, col, col_rate));
        }
        cols
    };
    let minus = p.int(-1);
    match &ph.anchor {
        Anchor::Base([bx, by]) => {
            let one = p.int(1);
            phi[0][*bx] = one;
            phi[1][*by] = one;
        }
        Anchor::Pin(pt) => {
            let pt = &model.points[*pt];
            let k = kin[pt.frame];
            let rel = rotate(p, k.cs, params(pt.at));
            let pr = perp(p, rel);
            let rel_rate = vscale(p, k.omega, pr);
            let cols = point_jacobian(p, pt.frame, rel, rel_rate);
            anchor_rows(p, &mut phi, &mut phi_rate, cols, minus);
        }
        Anchor::Com([cx, cy]) => {
            let one = p.int(1);
            let inv = {
                let a = p.arena();
                let i = a.pow(comp[0].mass, -Rational::ONE);
                a.neg(i)
            };
            phi[0][*cx] = one;
            phi[1][*cy] = one;
            let cols = dof_links
                .iter()
                .enumerate()
                .map(|(d, &l)| {
                    let (c, k) = (comp[l + 1], kin[l + 1]);
                    if model.joints[model.links[l].joint].kind == JointKind::Revolute {
                        (d, perp(p, c.moment), perp(p, c.momentum))
                    } else {
                        let mk = Val::P(c.mass);
                        (d, vscale(p, mk, k.axis), vscale(p, mk, k.axis_rate))
                    }
                })
                .collect();
            anchor_rows(p, &mut phi, &mut phi_rate, cols, Val::P(inv));
        }
    }

    Tree {
        dof_links,
        joint_value,
        order,
        kin,
        comp,
        phi,
        phi_rate,
    }
}

/// Builds phase `phase`'s M, h, G and B into `p`.
pub fn build(
    model: &Model,
    phase: usize,
    input_matrix: &[Vec<ExprId>],
    p: &mut Program<'_>,
) -> RecursiveDynamics {
    let ph = &model.phases[phase];
    let n = ph.coords.len();
    let coords: Vec<Val> = (0..n).map(|i| p.q(i)).collect();
    let vels: Vec<Val> = (0..n).map(|i| p.qd(i)).collect();
    let t = tree(model, phase, p, &coords, &vels);
    let Tree {
        dof_links,
        joint_value,
        kin,
        comp,
        phi,
        phi_rate,
        ..
    } = &t;
    let nx = 2 + dof_links.len();
    let zero = p.int(0);
    let total_mass = Val::P(comp[0].mass);
    let revolute = |l: usize| t.revolute(model, l);
    // M_t, C_t and G_t
    let mut mt = vec![vec![zero; nx]; nx];
    let mut ct = vec![vec![zero; nx]; nx];
    let mut gt = vec![zero; nx];
    mt[0][0] = total_mass;
    mt[1][1] = total_mass;
    let g = Val::P(model.gravity);
    gt[1] = p.mul(g, total_mass);
    // per revolute joint k: I_k + o_k·c_k, K_k + o_k·p_k and K_k + c_k·ȯ_k
    let mut pre: HashMap<usize, [Val; 3]> = HashMap::new();
    for &l in dof_links {
        let f = l + 1;
        if revolute(l) {
            let (c, k) = (comp[f], kin[f]);
            let oc = p.dot(k.origin, c.moment);
            let op = p.dot(k.origin, c.momentum);
            let co = p.dot(c.moment, k.origin_rate);
            pre.insert(l, [p.add(c.inertia, oc), p.add(c.k, op), p.add(c.k, co)]);
        }
    }
    for (dk, &lk) in dof_links.iter().enumerate() {
        let fk = lk + 1;
        let (c, k) = (comp[fk], kin[fk]);
        let xk = 2 + dk;
        let mk = Val::P(c.mass);
        // the base rows and G_t
        let (mcol, ccol, gk) = if revolute(lk) {
            let pc = perp(p, c.moment);
            let pp = perp(p, c.momentum);
            (pc, pp, p.mul(g, c.moment[0]))
        } else {
            let mu = vscale(p, mk, k.axis);
            let mur = vscale(p, mk, k.axis_rate);
            let gm = p.mul(g, mu[1]);
            (mu, mur, gm)
        };
        for a in 0..2 {
            mt[a][xk] = mcol[a];
            mt[xk][a] = mcol[a];
            ct[a][xk] = ccol[a];
        }
        gt[xk] = gk;
        // pairs with the joints j above k (and k itself)
        for (dj, &lj) in dof_links.iter().enumerate() {
            let fj = lj + 1;
            if !is_ancestor(model, fj, fk) {
                continue;
            }
            let xj = 2 + dj;
            let kj = kin[fj];
            let (m, c_jk, c_kj) = match (revolute(lj), revolute(lk)) {
                (true, true) => {
                    let [ik, kk, ek] = pre[&lk];
                    let oc = p.dot(kj.origin, c.moment);
                    let op = p.dot(kj.origin, c.momentum);
                    let co = p.dot(c.moment, kj.origin_rate);
                    (p.sub(ik, oc), p.sub(kk, op), p.sub(ek, co))
                }
                (true, false) => {
                    let d = vsub(p, k.origin, kj.origin);
                    let dr = vsub(p, k.origin_rate, kj.origin_rate);
                    let md = vscale(p, mk, d);
                    let w = vadd(p, c.moment, md);
                    let w = perp(p, w);
                    let mdr = vscale(p, mk, dr);
                    let z = vadd(p, c.momentum, mdr);
                    let z = perp(p, z);
                    (p.dot(w, k.axis), p.dot(w, k.axis_rate), p.dot(k.axis, z))
                }
                (false, true) => {
                    let pc = perp(p, c.moment);
                    let pp = perp(p, c.momentum);
                    (
                        p.dot(kj.axis, pc),
                        p.dot(kj.axis, pp),
                        p.dot(pc, kj.axis_rate),
                    )
                }
                (false, false) => {
                    let uu = p.dot(kj.axis, k.axis);
                    let ur = p.dot(kj.axis, k.axis_rate);
                    let ru = p.dot(k.axis, kj.axis_rate);
                    (p.mul(mk, uu), p.mul(mk, ur), p.mul(mk, ru))
                }
            };
            mt[xj][xk] = m;
            mt[xk][xj] = m;
            ct[xj][xk] = c_jk;
            ct[xk][xj] = c_kj;
        }
    }
    for s in &model.springs {
        if let Some(d) = dof_links
            .iter()
            .position(|&l| model.links[l].joint == s.joint)
        {
            let (v, _) = joint_value[&dof_links[d]];
            let r = p.sub(v, Val::P(s.rest));
            let f = p.mul(Val::P(s.stiffness), r);
            gt[2 + d] = p.add(gt[2 + d], f);
        }
    }

    // projection onto the phase's coordinates
    let times = |p: &mut Program<'_>, a: &[Vec<Val>], b: &[Vec<Val>]| -> Vec<Vec<Val>> {
        (0..nx)
            .map(|x| {
                (0..n)
                    .map(|i| {
                        let mut acc = p.int(0);
                        for y in 0..nx {
                            let t = p.mul(a[x][y], b[y][i]);
                            acc = p.add(acc, t);
                        }
                        acc
                    })
                    .collect()
            })
            .collect()
    };
    let project = |p: &mut Program<'_>, w: &[Vec<Val>], i: usize, l: usize| {
        let mut acc = p.int(0);
        for x in 0..nx {
            let t = p.mul(phi[x][i], w[x][l]);
            acc = p.add(acc, t);
        }
        acc
    };
    let w = times(p, &mt, &phi);
    let mut mass = vec![vec![zero; n]; n];
    for i in 0..n {
        for l in i..n {
            let v = project(p, &w, i, l);
            mass[i][l] = v;
            mass[l][i] = v;
        }
    }
    let y1 = times(p, &ct, &phi);
    let y2 = times(p, &mt, &phi_rate);
    let y: Vec<Vec<Val>> = (0..nx)
        .map(|x| (0..n).map(|i| p.add(y1[x][i], y2[x][i])).collect())
        .collect();
    let coriolis = (0..n)
        .map(|i| (0..n).map(|l| project(p, &y, i, l)).collect())
        .collect();
    let gravity = (0..n)
        .map(|i| {
            let mut acc = p.int(0);
            for x in 0..nx {
                let t = p.mul(phi[x][i], gt[x]);
                acc = p.add(acc, t);
            }
            acc
        })
        .collect();
    let coord = state_values(ph, &coords, &vels);
    let input = input_matrix
        .iter()
        .map(|row| row.iter().map(|&b| p.import(b, &coord)).collect())
        .collect();
    RecursiveDynamics {
        mass,
        coriolis,
        gravity,
        input,
    }
}

/// The position of point `pt` (in base axes, relative to the base origin).
fn point_position(model: &Model, t: &Tree, p: &mut Program<'_>, pt: usize) -> V2 {
    let pd = &model.points[pt];
    let k = t.kin[pd.frame];
    let rel = rotate(p, k.cs, params(pd.at));
    vadd(p, k.origin, rel)
}

/// Mass, first moment and inertia about each frame's origin of the point masses and bodies
/// at and beyond it that sit on frames `in_set` accepts.
fn subset_composites(
    model: &Model,
    t: &Tree,
    p: &mut Program<'_>,
    in_set: &dyn Fn(usize) -> bool,
) -> Vec<(ExprId, V2, Val)> {
    let nf = model.frame_count();
    let z = p.arena().int(0);
    let mut own = vec![(z, [z, z], z); nf];
    for (i, pt) in model.points.iter().enumerate() {
        let Some(m) = pt.mass else { continue };
        if !in_set(pt.frame) {
            continue;
        }
        let a = p.arena();
        let o = &mut own[pt.frame];
        o.0 = a.add(o.0, m);
        for ax in 0..2 {
            let t = a.mul(m, pt.at[ax]);
            o.1[ax] = a.add(o.1[ax], t);
        }
        let x2 = a.mul(pt.at[0], pt.at[0]);
        let y2 = a.mul(pt.at[1], pt.at[1]);
        let r2 = a.add(x2, y2);
        let mr2 = a.mul(m, r2);
        o.2 = a.add(o.2, mr2);
        if let Some(b) = model.bodies.iter().find(|b| b.point == i) {
            o.2 = a.add(o.2, b.inertia);
        }
    }
    let mut out: Vec<Option<(ExprId, V2, Val)>> = vec![None; nf];
    for &f in t.order.iter().rev() {
        let k = t.kin[f];
        let (mut mass, mut moment, mut inertia) = (
            own[f].0,
            rotate(p, k.cs, params(own[f].1)),
            Val::P(own[f].2),
        );
        for (l, link) in model.links.iter().enumerate() {
            if link.parent != f {
                continue;
            }
            let (mg, cg, ig) = out[l + 1].expect("children before parents");
            if p.arena_ref().as_num(mg).is_some_and(|m| m.is_zero()) {
                continue;
            }
            let d = t.kin[l + 1].delta;
            mass = p.arena().add(mass, mg);
            let md = vscale(p, Val::P(mg), d);
            let shifted = vadd(p, cg, md);
            moment = vadd(p, moment, shifted);
            let dc = p.dot(d, cg);
            let two = p.int(2);
            let dc2 = p.mul(two, dc);
            let d2 = p.dot(d, d);
            let md2 = p.mul(Val::P(mg), d2);
            let inc = p.add(ig, dc2);
            let inc = p.add(inc, md2);
            inertia = p.add(inertia, inc);
        }
        out[f] = Some((mass, moment, inertia));
    }
    out.into_iter().map(|c| c.expect("every frame")).collect()
}

fn cross(p: &mut Program<'_>, a: V2, b: V2) -> Val {
    let x = p.mul(a[0], b[1]);
    let y = p.mul(a[1], b[0]);
    p.sub(x, y)
}

/// The row a(q) of one conservation law in a phase (its quantity is a(q)·q̇), with points
/// and frames renamed by `pmap` / `fmap`; a linear momentum's direction is divided by its
/// length `inv_len` if given (the length before the impact), else by its own, which is
/// returned.
fn law_row(
    model: &Model,
    t: &Tree,
    p: &mut Program<'_>,
    law: &Law,
    pmap: &dyn Fn(usize) -> usize,
    fmap: &dyn Fn(usize) -> usize,
    inv_len: Option<Val>,
) -> (Vec<Val>, Option<Val>) {
    let frames = match law {
        Law::AngularMomentum { frames, .. } | Law::LinearMomentum { frames, .. } => frames,
    };
    let in_set = |f: usize| {
        frames
            .as_ref()
            .is_none_or(|fs| fs.iter().any(|g| fmap(*g) == f))
    };
    let sub = subset_composites(model, t, p, &in_set);
    let nx = 2 + t.dof_links.len();
    let zero = p.int(0);
    let mut row_t = vec![zero; nx];
    let mut used = None;
    let (m0, c0, _) = sub[0];
    match law {
        Law::AngularMomentum { about, .. } => {
            let r = point_position(model, t, p, pmap(*about));
            // base: (c_0 − m r_P) × e_a
            let mr = vscale(p, Val::P(m0), r);
            let w = vsub(p, c0, mr);
            row_t[0] = p.neg(w[1]);
            row_t[1] = w[0];
            for (d, &l) in t.dof_links.iter().enumerate() {
                let (m, c, i) = sub[l + 1];
                let k = t.kin[l + 1];
                let rel = vsub(p, k.origin, r);
                row_t[2 + d] = if t.revolute(model, l) {
                    let rc = p.dot(rel, c);
                    p.add(i, rc)
                } else {
                    let mrel = vscale(p, Val::P(m), rel);
                    let w = vadd(p, c, mrel);
                    cross(p, w, k.axis)
                };
            }
        }
        Law::LinearMomentum { along, .. } => {
            let r0 = point_position(model, t, p, pmap(along[0]));
            let r1 = point_position(model, t, p, pmap(along[1]));
            let dir = vsub(p, r1, r0);
            let inv = inv_len.unwrap_or_else(|| {
                let d2 = p.dot(dir, dir);
                p.pow(d2, Rational::new(-1, 2))
            });
            used = Some(inv);
            let u = vscale(p, inv, dir);
            row_t[0] = p.mul(Val::P(m0), u[0]);
            row_t[1] = p.mul(Val::P(m0), u[1]);
            for (d, &l) in t.dof_links.iter().enumerate() {
                let (m, c, _) = sub[l + 1];
                let k = t.kin[l + 1];
                row_t[2 + d] = if t.revolute(model, l) {
                    let pc = perp(p, c);
                    p.dot(u, pc)
                } else {
                    let ua = p.dot(u, k.axis);
                    p.mul(Val::P(m), ua)
                };
            }
        }
    }
    let n = t.phi[0].len();
    let row = (0..n)
        .map(|i| {
            let mut acc = p.int(0);
            for (x, &a) in row_t.iter().enumerate() {
                let v = p.mul(a, t.phi[x][i]);
                acc = p.add(acc, v);
            }
            acc
        })
        .collect();
    (row, used)
}

/// The impact matrices of event `ei`: the rows of A⁻ in the coordinates `before` of the
/// phase it leaves and of A⁺ in the coordinates `after` of the phase it enters, one per law
/// (as [`crate::mechanics`]'s expanded rows: links and points renamed by the swap after it).
pub fn impact_rows(
    model: &Model,
    ei: usize,
    p: &mut Program<'_>,
    before: &[Val],
    after: &[Val],
) -> (Vec<Vec<Val>>, Vec<Vec<Val>>) {
    let ev = &model.events[ei];
    let zero = p.int(0);
    let t_minus = tree(model, ev.from, p, before, &vec![zero; before.len()]);
    let t_plus = tree(model, ev.to, p, after, &vec![zero; after.len()]);
    let swap = crate::mechanics::point_relabel(model, ev);
    let (mut a_minus, mut a_plus) = (Vec::new(), Vec::new());
    for law in &ev.laws {
        let (rm, inv) = law_row(model, &t_minus, p, law, &|i| i, &|f| f, None);
        let (rp, _) = law_row(
            model,
            &t_plus,
            p,
            law,
            &|i| swap[i],
            &|f| ev.frame_map[f],
            inv,
        );
        a_minus.push(rm);
        a_plus.push(rp);
    }
    (a_minus, a_plus)
}

/// Kinematics of point `index` of a phase's `POINTS` (the model's points, then `com`) in
/// the phase frame: position, Jacobian `jacobian[i]` = ∂r/∂q_i and J̇ q̇. Without
/// `with_velocity` only the position is meaningful (the velocities are zero).
pub struct PointValues {
    /// r.
    pub position: V2,
    /// ∂r/∂q_i for each coordinate i.
    pub jacobian: Vec<V2>,
    /// J̇ q̇.
    pub jdot_qd: V2,
}

/// [`PointValues`] of point `index` of phase `phase`, by the tree pass: r = p_base + r_rel,
/// J = J_t Φ and J̇ q̇ = J̇_t Φ q̇ + J_t Φ̇ q̇, with J_t the point's Jacobian in tree coordinates.
pub fn point_values(
    model: &Model,
    phase: usize,
    p: &mut Program<'_>,
    index: usize,
    with_velocity: bool,
) -> PointValues {
    let ph = &model.phases[phase];
    let n = ph.coords.len();
    let coords: Vec<Val> = (0..n).map(|i| p.q(i)).collect();
    let zero = p.int(0);
    let vels: Vec<Val> = (0..n)
        .map(|i| if with_velocity { p.qd(i) } else { zero })
        .collect();
    let t = tree(model, phase, p, &coords, &vels);
    let m0 = t.comp[0].mass;
    let inv_m = Val::P(p.arena().pow(m0, -Rational::ONE));
    // J_t and J̇_t as columns (tree coordinate, column, its rate)
    let mut cols: Vec<(usize, V2, V2)> = Vec::new();
    let one = p.int(1);
    cols.push((0, [one, zero], [zero, zero]));
    cols.push((1, [zero, one], [zero, zero]));
    let rel = if index < model.points.len() {
        let pt = &model.points[index];
        let k = t.kin[pt.frame];
        let off = rotate(p, k.cs, params(pt.at));
        let r = vadd(p, k.origin, off);
        let po = perp(p, off);
        let turn = vscale(p, k.omega, po);
        let v = vadd(p, k.origin_rate, turn);
        for (d, &l) in t.dof_links.iter().enumerate() {
            if !is_ancestor(model, l + 1, pt.frame) {
                continue;
            }
            let kj = t.kin[l + 1];
            if t.revolute(model, l) {
                let a = vsub(p, r, kj.origin);
                let b = vsub(p, v, kj.origin_rate);
                let (pa, pb) = (perp(p, a), perp(p, b));
                cols.push((2 + d, pa, pb));
            } else {
                cols.push((2 + d, kj.axis, kj.axis_rate));
            }
        }
        r
    } else {
        for (d, &l) in t.dof_links.iter().enumerate() {
            let (c, kj) = (t.comp[l + 1], t.kin[l + 1]);
            let (col, rate) = if t.revolute(model, l) {
                (perp(p, c.moment), perp(p, c.momentum))
            } else {
                let mk = Val::P(c.mass);
                (vscale(p, mk, kj.axis), vscale(p, mk, kj.axis_rate))
            };
            let (col, rate) = (vscale(p, inv_m, col), vscale(p, inv_m, rate));
            cols.push((2 + d, col, rate));
        }
        vscale(p, inv_m, t.comp[0].moment)
    };
    let base = match &ph.anchor {
        Anchor::Base([bx, by]) => [coords[*bx], coords[*by]],
        Anchor::Pin(pt) => {
            let r = point_position(model, &t, p, *pt);
            [p.neg(r[0]), p.neg(r[1])]
        }
        Anchor::Com([cx, cy]) => {
            let c = vscale(p, inv_m, t.comp[0].moment);
            vsub(p, [coords[*cx], coords[*cy]], c)
        }
    };
    let position = vadd(p, base, rel);
    let jacobian: Vec<V2> = (0..n)
        .map(|i| {
            let mut acc = [zero, zero];
            for &(x, col, _) in &cols {
                let s = vscale(p, t.phi[x][i], col);
                acc = vadd(p, acc, s);
            }
            acc
        })
        .collect();
    // ẋ = Φ q̇ and Φ̇ q̇ for the tree coordinates the point moves with
    let mut jdot_qd = [zero, zero];
    for &(x, col, rate) in &cols {
        let (mut xd, mut phid) = (zero, zero);
        for i in 0..n {
            let a = p.mul(t.phi[x][i], vels[i]);
            xd = p.add(xd, a);
            let b = p.mul(t.phi_rate[x][i], vels[i]);
            phid = p.add(phid, b);
        }
        let a = vscale(p, xd, rate);
        let b = vscale(p, phid, col);
        let ab = vadd(p, a, b);
        jdot_qd = vadd(p, jdot_qd, ab);
    }
    PointValues {
        position,
        jacobian,
        jdot_qd,
    }
}

/// Adds `sign · Σ_k col_k Φ_k` to the base rows of Φ (and the rates to Φ̇), for the columns
/// `(k, ∂r/∂x_k, its rate)` of a point whose position fixes the base.
fn anchor_rows(
    p: &mut Program<'_>,
    phi: &mut [Vec<Val>],
    phi_rate: &mut [Vec<Val>],
    cols: Vec<(usize, V2, V2)>,
    sign: Val,
) {
    let n = phi[0].len();
    for (d, col, col_rate) in cols {
        for a in 0..2 {
            for i in 0..n {
                let (s, sr) = (phi[2 + d][i], phi_rate[2 + d][i]);
                let t = p.mul(col[a], s);
                let t = p.mul(sign, t);
                phi[a][i] = p.add(phi[a][i], t);
                let t1 = p.mul(col_rate[a], s);
                let t2 = p.mul(col[a], sr);
                let t = p.add(t1, t2);
                let t = p.mul(sign, t);
                phi_rate[a][i] = p.add(phi_rate[a][i], t);
            }
        }
    }
}

/// `h q̇` of phase `phase` in O(n), by Newton–Euler: τ_t = M_t ẍ + C_t ẋ with ẍ = Φ̇ q̇ (the
/// accelerations of the bodies when q̈ = 0, without gravity), then h q̇ = Φᵀ τ_t. The same
/// value as [`coriolis_times_qd`] of [`build`]'s h, cheaper to differentiate (∂(h q̇)/∂q of
/// `derivatives`).
pub fn velocity_forces(model: &Model, phase: usize, p: &mut Program<'_>) -> Vec<Val> {
    let ph = &model.phases[phase];
    let n = ph.coords.len();
    let coords: Vec<Val> = (0..n).map(|i| p.q(i)).collect();
    let vels: Vec<Val> = (0..n).map(|i| p.qd(i)).collect();
    let t = tree(model, phase, p, &coords, &vels);
    let zero = p.int(0);
    let nx = 2 + t.dof_links.len();
    // ẍ = Φ̇ q̇
    let z: Vec<Val> = (0..nx)
        .map(|x| {
            let mut acc = zero;
            for i in 0..n {
                let v = p.mul(t.phi_rate[x][i], vels[i]);
                acc = p.add(acc, v);
            }
            acc
        })
        .collect();
    let dof_of: HashMap<usize, usize> = t
        .dof_links
        .iter()
        .enumerate()
        .map(|(d, &l)| (l, d))
        .collect();
    let nf = model.frame_count();
    // outward: angular and origin accelerations
    let mut alpha = vec![zero; nf];
    let mut acc = vec![[z[0], z[1]]; nf];
    for &f in &t.order[1..] {
        let link = &model.links[f - 1];
        let (pa, k, kp) = (link.parent, t.kin[f], t.kin[link.parent]);
        let pd = perp(p, k.delta);
        let a1 = vscale(p, alpha[pa], pd);
        let pdr = perp(p, k.delta_rate);
        let a2 = vscale(p, kp.omega, pdr);
        let mut a = vadd(p, acc[pa], a1);
        a = vadd(p, a, a2);
        alpha[f] = alpha[pa];
        match model.joints[link.joint].kind {
            JointKind::Revolute => {
                alpha[f] = p.add(alpha[pa], z[2 + dof_of[&(f - 1)]]);
            }
            JointKind::Prismatic => {
                let (_, rate) = t.joint_value[&(f - 1)];
                let c = vscale(p, rate, k.axis_rate);
                let d = vscale(p, z[2 + dof_of[&(f - 1)]], k.axis);
                a = vadd(p, a, c);
                a = vadd(p, a, d);
            }
            JointKind::Fixed => {}
        }
        acc[f] = a;
    }
    // own bodies: mass, first moment (base axes) and inertia about the frame's origin
    let mut own_mass = vec![p.arena().int(0); nf];
    let mut own_moment = vec![[p.arena().int(0), p.arena().int(0)]; nf];
    let mut own_inertia = vec![p.arena().int(0); nf];
    for (i, pt) in model.points.iter().enumerate() {
        let Some(m) = pt.mass else { continue };
        let a = p.arena();
        let f = pt.frame;
        own_mass[f] = a.add(own_mass[f], m);
        for ax in 0..2 {
            let t = a.mul(m, pt.at[ax]);
            own_moment[f][ax] = a.add(own_moment[f][ax], t);
        }
        let x2 = a.mul(pt.at[0], pt.at[0]);
        let y2 = a.mul(pt.at[1], pt.at[1]);
        let r2 = a.add(x2, y2);
        let mr2 = a.mul(m, r2);
        own_inertia[f] = a.add(own_inertia[f], mr2);
        if let Some(b) = model.bodies.iter().find(|b| b.point == i) {
            own_inertia[f] = a.add(own_inertia[f], b.inertia);
        }
    }
    // inward: force F_f = Σ m a_b and moment N_f = Σ m (r_b − o_f) × a_b + I α about o_f
    let mut force = vec![[zero, zero]; nf];
    let mut moment = vec![zero; nf];
    for &f in t.order.iter().rev() {
        let k = t.kin[f];
        let c = rotate(p, k.cs, params(own_moment[f]));
        let m = Val::P(own_mass[f]);
        // F = m a_f + α perp(c) − ω² c; N = c × a_f + α I
        let ma = vscale(p, m, acc[f]);
        let pc = perp(p, c);
        let ap = vscale(p, alpha[f], pc);
        let w2 = p.mul(k.omega, k.omega);
        let wc = vscale(p, w2, c);
        let mut fo = vadd(p, ma, ap);
        fo = vsub(p, fo, wc);
        let ca = cross(p, c, acc[f]);
        let ia = p.mul(alpha[f], Val::P(own_inertia[f]));
        let mut no = p.add(ca, ia);
        for (l, link) in model.links.iter().enumerate() {
            if link.parent != f {
                continue;
            }
            let g = l + 1;
            fo = vadd(p, fo, force[g]);
            let df = cross(p, t.kin[g].delta, force[g]);
            let s = p.add(moment[g], df);
            no = p.add(no, s);
        }
        force[f] = fo;
        moment[f] = no;
    }
    let mut tau = vec![zero; nx];
    tau[0] = force[0][0];
    tau[1] = force[0][1];
    for (d, &l) in t.dof_links.iter().enumerate() {
        let f = l + 1;
        tau[2 + d] = if t.revolute(model, l) {
            moment[f]
        } else {
            p.dot(t.kin[f].axis, force[f])
        };
    }
    (0..n)
        .map(|i| {
            let mut acc = zero;
            for (x, &tx) in tau.iter().enumerate() {
                let v = p.mul(t.phi[x][i], tx);
                acc = p.add(acc, v);
            }
            acc
        })
        .collect()
}

/// `h q̇` of [`RecursiveDynamics::coriolis`].
pub fn coriolis_times_qd(p: &mut Program<'_>, h: &[Vec<Val>]) -> Vec<Val> {
    h.iter()
        .map(|row| {
            let mut acc = p.int(0);
            for (j, &x) in row.iter().enumerate() {
                let v = p.qd(j);
                let t = p.mul(x, v);
                acc = p.add(acc, t);
            }
            acc
        })
        .collect()
}

/// T = ½ q̇ᵀ M q̇.
pub fn kinetic_energy(p: &mut Program<'_>, mass: &[Vec<Val>]) -> Val {
    let n = mass.len();
    let half = p.num(Rational::new(1, 2));
    let mut acc = p.int(0);
    for i in 0..n {
        let vi = p.qd(i);
        let d = p.mul(half, mass[i][i]);
        let mut row = p.mul(d, vi);
        for l in i + 1..n {
            let vl = p.qd(l);
            let t = p.mul(mass[i][l], vl);
            row = p.add(row, t);
        }
        let t = p.mul(row, vi);
        acc = p.add(acc, t);
    }
    acc
}

/// Values of M, h, G at the default parameters and one state, for the build's checks and
/// the tests: `(mass, coriolis, gravity)` row-major.
pub fn evaluate(
    model: &Model,
    arena: &mut Arena,
    phase: usize,
    input_matrix: &[Vec<ExprId>],
    vals: &[f64],
    q: &[f64],
    qd: &[f64],
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<f64>) {
    let mask = model.param_mask(arena);
    let mut p = Program::new(arena, mask);
    let d = build(model, phase, input_matrix, &mut p);
    let ops = p.eval(vals, q, qd);
    let m = d
        .mass
        .iter()
        .map(|r| r.iter().map(|v| p.value(*v, vals, &ops)).collect())
        .collect();
    let h = d
        .coriolis
        .iter()
        .map(|r| r.iter().map(|v| p.value(*v, vals, &ops)).collect())
        .collect();
    let g = d.gravity.iter().map(|v| p.value(*v, vals, &ops)).collect();
    (m, h, g)
}
