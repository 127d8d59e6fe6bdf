//! Symbolic planar mechanics: kinematics, Lagrange's equations, momenta and event maps.
//!
//! Every position is kept as a sum of terms `c · e(φ + k·π/2)` with
//! `e(φ) = (cos φ, sin φ)` and each `φ` a combination of the coordinates, so
//! dot and cross products reduce exactly (`e(α)·e(β) = cos(α − β)`,
//! `e(α)×e(β) = sin(β − α)`): kinetic energy, momenta and the mass matrix come
//! out compact and free of cyclic angles by construction. Paper eqs. (1)–(12).

use crate::diagnostic::Diagnostic;
use crate::expr::{Arena, ExprId};
use crate::lower::{Anchor, Backend, Direction, JointKind, Law, MapScope, Model};
use crate::parse_expr::{parse_expression, ExprText, Scope};
use crate::rational::{Overflow, Rational};
use std::collections::HashMap;

/// A planar vector `Σ c · e(φ + k·π/2)` with `k ∈ {0, 1}`.
#[derive(Clone, Debug, Default)]
pub struct PlanarVec {
    terms: Vec<(ExprId, ExprId, u8)>,
}

impl PlanarVec {
    /// The zero vector.
    pub fn zero() -> PlanarVec {
        PlanarVec::default()
    }

    fn push(&mut self, arena: &mut Arena, c: ExprId, angle: ExprId, quarter: u8) {
        let (mut c, q) = (c, quarter % 4);
        let q = if q >= 2 {
            c = arena.neg(c);
            q - 2
        } else {
            q
        };
        if arena.as_num(c).is_some_and(|v| v.is_zero()) {
            return;
        }
        if let Some(t) = self.terms.iter_mut().find(|t| t.1 == angle && t.2 == q) {
            t.0 = arena.add(t.0, c);
        } else {
            self.terms.push((c, angle, q));
        }
        self.terms
            .retain(|t| !arena.as_num(t.0).is_some_and(|v| v.is_zero()));
    }

    /// `c · e(angle + quarter·π/2)`.
    pub fn term(arena: &mut Arena, c: ExprId, angle: ExprId, quarter: u8) -> PlanarVec {
        let mut v = PlanarVec::zero();
        v.push(arena, c, angle, quarter);
        v
    }

    /// `self + o`.
    pub fn add(&self, arena: &mut Arena, o: &PlanarVec) -> PlanarVec {
        let mut v = self.clone();
        for &(c, a, q) in &o.terms {
            v.push(arena, c, a, q);
        }
        v
    }

    /// `k · self` for an expression `k`.
    pub fn scale(&self, arena: &mut Arena, k: ExprId) -> PlanarVec {
        let mut v = PlanarVec::zero();
        for &(c, a, q) in &self.terms {
            let kc = arena.mul(k, c);
            v.push(arena, kc, a, q);
        }
        v
    }

    /// `self − o`.
    pub fn sub(&self, arena: &mut Arena, o: &PlanarVec) -> PlanarVec {
        let m1 = arena.int(-1);
        let n = o.scale(arena, m1);
        self.add(arena, &n)
    }

    /// Rotates `(x, y)` in a frame at angle `phi` into the plane.
    pub fn in_frame(arena: &mut Arena, xy: [ExprId; 2], phi: ExprId) -> PlanarVec {
        let mut v = PlanarVec::term(arena, xy[0], phi, 0);
        v.push(arena, xy[1], phi, 1);
        v
    }

    /// Cartesian components.
    pub fn xy(&self, arena: &mut Arena) -> [ExprId; 2] {
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for &(c, a, q) in &self.terms {
            let (cs, sn) = (arena.cos(a), arena.sin(a));
            // e(a) = (cos a, sin a); e(a + π/2) = (−sin a, cos a)
            let (x, y) = if q == 0 {
                (arena.mul(c, cs), arena.mul(c, sn))
            } else {
                let t = arena.mul(c, sn);
                (arena.neg(t), arena.mul(c, cs))
            };
            xs.push(x);
            ys.push(y);
        }
        [arena.sum(xs), arena.sum(ys)]
    }

    /// `∂self/∂sym`.
    pub fn diff(&self, arena: &mut Arena, sym: ExprId) -> PlanarVec {
        let mut v = PlanarVec::zero();
        for &(c, a, q) in &self.terms {
            let dc = arena.diff(c, sym);
            v.push(arena, dc, a, q);
            let da = arena.diff(a, sym);
            let cda = arena.mul(c, da);
            v.push(arena, cda, a, q + 1);
        }
        v
    }

    /// Dot product.
    pub fn dot(&self, arena: &mut Arena, o: &PlanarVec) -> ExprId {
        let mut parts = Vec::new();
        for &(c1, a1, k1) in &self.terms {
            for &(c2, a2, k2) in &o.terms {
                let d = arena.sub(a1, a2);
                let cc = arena.mul(c1, c2);
                // e(α + k1 π/2)·e(β + k2 π/2) = cos(α − β + (k1 − k2) π/2)
                let f = match (4 + k1 as i32 - k2 as i32) % 4 {
                    0 => arena.cos(d),
                    1 => {
                        let s = arena.sin(d);
                        arena.neg(s)
                    }
                    2 => {
                        let c = arena.cos(d);
                        arena.neg(c)
                    }
                    _ => arena.sin(d),
                };
                parts.push(arena.mul(cc, f));
            }
        }
        arena.sum(parts)
    }

    /// Planar cross product (z component).
    pub fn cross(&self, arena: &mut Arena, o: &PlanarVec) -> ExprId {
        let mut parts = Vec::new();
        for &(c1, a1, k1) in &self.terms {
            for &(c2, a2, k2) in &o.terms {
                let d = arena.sub(a2, a1);
                let cc = arena.mul(c1, c2);
                // e(α + k1 π/2) × e(β + k2 π/2) = sin(β − α + (k2 − k1) π/2)
                let f = match (4 + k2 as i32 - k1 as i32) % 4 {
                    0 => arena.sin(d),
                    1 => arena.cos(d),
                    2 => {
                        let s = arena.sin(d);
                        arena.neg(s)
                    }
                    _ => {
                        let c = arena.cos(d);
                        arena.neg(c)
                    }
                };
                parts.push(arena.mul(cc, f));
            }
        }
        arena.sum(parts)
    }
}

/// Kinematics of one point in one phase.
#[derive(Clone, Debug)]
pub struct PointKin {
    pub name: String,
    pub position: [ExprId; 2],
    /// `jacobian[coordinate][axis]` (empty where the recursive backend emits it).
    pub jacobian: Vec<[ExprId; 2]>,
    pub jdot_qd: [ExprId; 2],
}

/// The derived equations of one phase.
pub struct PhaseSystem {
    pub name: String,
    pub index: usize,
    pub coords: Vec<String>,
    pub inputs: Vec<String>,
    /// The backend that emits `dynamics`, `derivatives` and `kinetic_energy` (never `Auto`).
    /// With [`Backend::Recursive`] chosen by the model file or for a large phase, the expanded
    /// `mass`, `coriolis`, `christoffel`, `derivatives` (but `input`) and `kinetic` are not
    /// derived: they are empty (`kinetic` is 0), see [`PhaseSystem::expanded`].
    pub backend: Backend,
    /// Upper-triangular storage is not used: full `n × n`.
    pub mass: Vec<Vec<ExprId>>,
    pub coriolis: Vec<Vec<ExprId>>,
    /// `christoffel[k][j][i]`: the coefficient of q̇ᵢ in `coriolis[k][j]` (the Christoffel
    /// symbol Γᵢⱼₖ), kept unexpanded so that large phases can emit h factored by velocity.
    pub christoffel: Vec<Vec<Vec<ExprId>>>,
    pub gravity: Vec<ExprId>,
    pub input_matrix: Vec<Vec<ExprId>>,
    /// The derivatives of M, h q̇, G and B with respect to the coordinates (closed-form
    /// Jacobians of the acceleration; see [`PhaseDerivatives`]).
    pub derivatives: PhaseDerivatives,
    pub kinetic: ExprId,
    pub potential: ExprId,
    /// Masses first (model order), then massless points, then `com`.
    pub points: Vec<PointKin>,
    /// Mass of each point (None for massless points and `com`).
    pub point_masses: Vec<Option<ExprId>>,
    /// Planar positions (for momenta).
    pos: Vec<PlanarVec>,
    jac: Vec<Vec<PlanarVec>>,
    /// `angle_jac[frame][coordinate]`: ∂(absolute angle of the frame)/∂q (for bodies' momenta).
    angle_jac: Vec<Vec<ExprId>>,
}

/// The coordinate derivatives of one phase's `M`, `h q̇`, `G` and `B`: what the closed-form
/// Jacobians of `q̈ = M⁻¹ (B u − h q̇ − G)` are assembled from at run time.
///
/// `∂(h q̇)/∂q̇ = 2h` needs nothing new: with `h_kj = Σᵢ Γᵢⱼₖ q̇ᵢ` and `Γᵢⱼₖ = Γⱼᵢₖ`,
/// `∂(Σᵢⱼ Γᵢⱼₖ q̇ᵢ q̇ⱼ)/∂q̇ₘ = 2 Σᵢ Γᵢₘₖ q̇ᵢ = 2 h_km`.
pub struct PhaseDerivatives {
    /// `mass[i][j][k] = ∂M_jk/∂q_i` (the same expressions the Christoffel symbols are built from).
    pub mass: Vec<Vec<Vec<ExprId>>>,
    /// `christoffel[m][k][j][i] = ∂Γᵢⱼₖ/∂q_m` for `i ≤ j` (empty for `i > j`: `Γᵢⱼₖ = Γⱼᵢₖ`), so
    /// that `∂(h q̇)_k/∂q_m = Σ_{i ≤ j} (2 − δᵢⱼ) ∂Γᵢⱼₖ/∂q_m q̇ᵢ q̇ⱼ`.
    pub christoffel: Vec<Vec<Vec<Vec<ExprId>>>>,
    /// `gravity[k][m] = ∂G_k/∂q_m` (the Hessian of the potential energy).
    pub gravity: Vec<Vec<ExprId>>,
    /// `input[m][k][u] = ∂B_ku/∂q_m`; `None` when B does not depend on the coordinates.
    pub input: Option<Vec<Vec<Vec<ExprId>>>>,
}

/// Differentiates one phase's Christoffel symbols, G and B by its coordinates (`dm` is
/// `∂M/∂q`, indexed as [`PhaseDerivatives::mass`]).
fn derive_derivatives(
    model: &Model,
    arena: &mut Arena,
    coords: &[ExprId],
    dm: Vec<Vec<Vec<ExprId>>>,
    christoffel: &[Vec<Vec<ExprId>>],
    gravity: &[ExprId],
    input_matrix: &[Vec<ExprId>],
) -> PhaseDerivatives {
    let n = coords.len();
    let christoffel_q = coords
        .iter()
        .map(|&qm| {
            (0..n)
                .map(|k| {
                    (0..n)
                        .map(|j| {
                            (0..=j)
                                .map(|i| arena.diff(christoffel[k][j][i], qm))
                                .collect()
                        })
                        .collect()
                })
                .collect()
        })
        .collect();
    let gravity_q = gravity
        .iter()
        .map(|&g| {
            coords
                .iter()
                .map(|&qm| {
                    let d = arena.diff(g, qm);
                    clean(model, arena, d)
                })
                .collect()
        })
        .collect();
    let input_q = input_derivatives(model, arena, coords, input_matrix);
    PhaseDerivatives {
        mass: dm,
        christoffel: christoffel_q,
        gravity: gravity_q,
        input: input_q,
    }
}

/// `∂B/∂q_m` (`[m][k][u]`), or `None` when B does not depend on the coordinates.
fn input_derivatives(
    model: &Model,
    arena: &mut Arena,
    coords: &[ExprId],
    input_matrix: &[Vec<ExprId>],
) -> Option<Vec<Vec<Vec<ExprId>>>> {
    let state_mask = coords.iter().fold(0u128, |m, &q| m | arena.deps(q));
    let input_constant = input_matrix
        .iter()
        .flatten()
        .all(|&b| arena.deps(b) & state_mask == 0);
    (!input_constant).then(|| {
        coords
            .iter()
            .map(|&qm| {
                input_matrix
                    .iter()
                    .map(|row| {
                        row.iter()
                            .map(|&b| {
                                let d = arena.diff(b, qm);
                                clean(model, arena, d)
                            })
                            .collect()
                    })
                    .collect()
            })
            .collect()
    })
}

/// How an event's map finds the velocities after it.
pub enum VelocityMap {
    /// Kinematic continuity: `q̇⁺ = (∂q⁺/∂q⁻) q̇⁻`.
    Continuous(Vec<ExprId>),
    /// Momentum conservation `A⁺(q⁺) q̇⁺ = A⁻(q⁻) q̇⁻`.
    Impact {
        a_minus: Vec<Vec<ExprId>>,
        a_plus: Vec<Vec<ExprId>>,
        laws: Vec<String>,
    },
    /// Momentum conservation with `A⁻` and `A⁺` built by the recursive backend at emission
    /// ([`crate::recursive::impact_rows`]): the impacts of events that leave or enter a phase
    /// whose expanded form is not derived.
    RecursiveImpact {
        /// Descriptions of the conserved quantities, one per row.
        laws: Vec<String>,
    },
}

/// The derived map of one event.
pub struct EventSystem {
    pub name: String,
    pub from: usize,
    pub to: usize,
    pub guard: ExprId,
    /// `∂g/∂q` of the guard, in the old phase's coordinates.
    pub guard_q: Vec<ExprId>,
    /// `∂g/∂q̇` of the guard (zero for the guards of positions that model files write today).
    pub guard_qd: Vec<ExprId>,
    pub direction: Direction,
    /// `q⁺` in terms of `q⁻`.
    pub q_plus: Vec<ExprId>,
    /// Position, in the old phase frame, of the new phase frame's origin.
    pub frame_shift: [ExprId; 2],
    pub velocity: VelocityMap,
}

/// Everything derived from one model.
pub struct System {
    pub phases: Vec<PhaseSystem>,
    pub events: Vec<EventSystem>,
}

struct Frames {
    origin: Vec<PlanarVec>,
    angle: Vec<ExprId>,
}

/// Positions relative to the base, with joint variables replaced by a phase's bindings.
fn frames(model: &Model, arena: &mut Arena, bindings: &[ExprId]) -> Frames {
    let n = model.frame_count();
    let mut origin = vec![PlanarVec::zero(); n];
    let mut angle = vec![arena.int(0); n];
    // links may be declared before their parents: resolve in dependency order
    let mut done = vec![false; n];
    done[0] = true;
    while done.iter().any(|d| !d) {
        for (i, l) in model.links.iter().enumerate() {
            let f = i + 1;
            if done[f] || !done[l.parent] {
                continue;
            }
            let (po, pa) = (origin[l.parent].clone(), angle[l.parent]);
            let var = bindings[l.joint];
            let at = PlanarVec::in_frame(arena, l.at, pa);
            let mut o = po.add(arena, &at);
            let a = match model.joints[l.joint].kind {
                JointKind::Revolute => arena.add(pa, var),
                JointKind::Prismatic => {
                    let ax = [arena.mul(l.axis[0], var), arena.mul(l.axis[1], var)];
                    let slide = PlanarVec::in_frame(arena, ax, pa);
                    o = o.add(arena, &slide);
                    pa
                }
                JointKind::Fixed => arena.add(pa, l.angle),
            };
            origin[f] = o;
            angle[f] = a;
            done[f] = true;
        }
    }
    Frames { origin, angle }
}

fn relative_positions(model: &Model, arena: &mut Arena, fr: &Frames) -> Vec<PlanarVec> {
    model
        .points
        .iter()
        .map(|p| {
            let off = PlanarVec::in_frame(arena, p.at, fr.angle[p.frame]);
            fr.origin[p.frame].add(arena, &off)
        })
        .collect()
}

fn total_mass(model: &Model, arena: &mut Arena) -> ExprId {
    let ms: Vec<ExprId> = model.points.iter().filter_map(|p| p.mass).collect();
    arena.sum(ms)
}

/// Absolute positions (masses, points, then com) in a phase's frame.
fn phase_positions(model: &Model, arena: &mut Arena, phase: usize) -> Vec<PlanarVec> {
    let ph = &model.phases[phase];
    let fr = frames(model, arena, &ph.bindings);
    let rel = relative_positions(model, arena, &fr);
    let mtot = total_mass(model, arena);
    let mut com_rel = PlanarVec::zero();
    for (p, r) in model.points.iter().zip(&rel) {
        if let Some(m) = p.mass {
            let mr = r.scale(arena, m);
            com_rel = com_rel.add(arena, &mr);
        }
    }
    let inv = arena.pow(mtot, -Rational::ONE);
    com_rel = com_rel.scale(arena, inv);
    let zero = arena.int(0);
    let base = match &ph.anchor {
        Anchor::Pin(p) => {
            let m1 = arena.int(-1);
            rel[*p].scale(arena, m1)
        }
        Anchor::Com([x, y]) => {
            let xy = PlanarVec::in_frame(arena, [ph.coord_syms[*x], ph.coord_syms[*y]], zero);
            xy.sub(arena, &com_rel)
        }
        Anchor::Base([x, y]) => {
            PlanarVec::in_frame(arena, [ph.coord_syms[*x], ph.coord_syms[*y]], zero)
        }
    };
    let mut out: Vec<PlanarVec> = rel.iter().map(|r| r.add(arena, &base)).collect();
    out.push(com_rel.add(arena, &base));
    out
}

/// Parameter samples for [`Arena::drop_vanishing`], fixed seed: three with every
/// parameter in [0.5, 2] (the samples before issue 13, kept first so that
/// rational cancellations are decided as before), the default values, two near
/// the defaults (each scaled by a factor in [0.5, 2], keeping its sign) and two
/// with random signs and magnitudes in [0.5, 2]. A group is dropped only if it
/// vanishes at all of them: a coefficient that vanishes for positive parameters
/// only (`sqrt(pow(d, 2)) - d`) is kept for a model whose `d` is negative.
fn param_samples(model: &Model, arena: &Arena) -> Vec<Vec<f64>> {
    let mut seed = 0x9E3779B97F4A7C15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..8)
        .map(|k| {
            let mut vals = vec![0.0; arena.symbols().len()];
            for p in &model.params {
                let magnitude = 0.5 + 1.5 * next();
                vals[arena.symbol_index(p.sym).unwrap() as usize] = match k {
                    0..=2 => magnitude,
                    3 => p.value,
                    4 | 5 => p.value * magnitude,
                    _ if next() < 0.5 => -magnitude,
                    _ => magnitude,
                };
            }
            vals
        })
        .collect()
}

/// Drops terms whose parameter-only coefficients cancel (see [`Arena::drop_vanishing`]).
fn clean(model: &Model, arena: &mut Arena, e: ExprId) -> ExprId {
    let mask = model.param_mask(arena);
    let samples = param_samples(model, arena);
    arena.drop_vanishing(e, mask, &samples)
}

fn singular_phase(model: &Model, phase: usize, detail: String) -> Diagnostic {
    let ph = &model.phases[phase];
    model
        .source
        .error(ph.span.clone(), format!("the coordinates of phase `{}` are not independent: its mass matrix is singular {detail}", ph.name))
        .help("each coordinate must move some point mass; check the phase's joints bindings and anchor")
}

/// A phase's coordinates as `name = value` pairs, for messages.
fn state_text(arena: &Arena, ph: &crate::lower::Phase, vals: &[f64]) -> String {
    ph.coord_syms
        .iter()
        .zip(&ph.coords)
        .map(|(c, name)| {
            format!(
                "{name} = {:.3}",
                vals[arena.symbol_index(*c).unwrap() as usize]
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Checks positive definiteness of `M` numerically at a few states (Cholesky).
fn check_mass_matrix(
    model: &Model,
    arena: &Arena,
    phase: usize,
    mass: &[Vec<ExprId>],
) -> Result<(), Diagnostic> {
    check_mass_values(model, arena, phase, &mut |vals| {
        mass.iter()
            .map(|r| r.iter().map(|e| arena.eval(*e, vals)).collect())
            .collect()
    })
}

/// [`check_mass_matrix`] for a phase of the recursive backend: M (and h, G) from its program.
fn check_recursive(
    model: &Model,
    arena: &mut Arena,
    phase: usize,
    input_matrix: &[Vec<ExprId>],
) -> Result<(), Diagnostic> {
    let ph = &model.phases[phase];
    let mask = model.param_mask(arena);
    let mut p = crate::program::Program::new(arena, mask);
    let d = crate::recursive::build(model, phase, input_matrix, &mut p);
    let p = &p;
    let index = |e: ExprId| p.arena_ref().symbol_index(e).unwrap() as usize;
    check_mass_values(model, p.arena_ref(), phase, &mut |vals| {
        let q: Vec<f64> = ph.coord_syms.iter().map(|&c| vals[index(c)]).collect();
        // the velocities of the sanity checks' first sample: h is checked finite too
        let qd = vec![0.5; q.len()];
        let ops = p.eval(vals, &q, &qd);
        let mut m: Vec<Vec<f64>> = d
            .mass
            .iter()
            .map(|r| r.iter().map(|v| p.value(*v, vals, &ops)).collect())
            .collect();
        let others = d.coriolis.iter().flatten().chain(&d.gravity);
        if let Some(bad) = others
            .map(|v| p.value(*v, vals, &ops))
            .find(|v| !v.is_finite())
        {
            // reported as a non-finite mass matrix, with the state
            m[0][0] = bad;
        }
        m
    })
}

/// Checks that `mass(values)` is finite and positive definite (Cholesky) at the default
/// parameters and eight states of phase `phase`.
fn check_mass_values(
    model: &Model,
    arena: &Arena,
    phase: usize,
    mass: &mut dyn FnMut(&[f64]) -> Vec<Vec<f64>>,
) -> Result<(), Diagnostic> {
    let mut vals = vec![0.0; arena.symbols().len()];
    for p in &model.params {
        vals[arena.symbol_index(p.sym).unwrap() as usize] = p.value;
    }
    let ph = &model.phases[phase];
    let n = ph.coords.len();
    let mut seed = 0x2545F4914F6CDD1Du64;
    for trial in 0..8 {
        for &c in &ph.coord_syms {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            vals[arena.symbol_index(c).unwrap() as usize] = if trial == 0 {
                0.7
            } else {
                (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 + 0.2
            };
        }
        let m = mass(&vals);
        if let Some(v) = m.iter().flatten().find(|v| !v.is_finite()) {
            return Err(model
                .source
                .error(ph.span.clone(), format!("the mass matrix of phase `{}` is {v} at the default parameters and {}", ph.name, state_text(arena, ph, &vals)))
                .help("check square roots of negative numbers, divisions by zero and powers of zero in the masses, offsets and this phase's joint bindings"));
        }
        let scale = (0..n)
            .map(|i| m[i][i].abs())
            .fold(0.0, f64::max)
            .max(1e-300);
        let mut l = vec![vec![0.0; n]; n];
        for i in 0..n {
            for j in 0..=i {
                let mut s = m[i][j];
                for k in 0..j {
                    s -= l[i][k] * l[j][k];
                }
                if i == j {
                    if !(s > 1e-9 * scale) {
                        let at = state_text(arena, ph, &vals);
                        return Err(singular_phase(model, phase, format!("(at {at})")));
                    }
                    l[i][i] = s.sqrt();
                } else {
                    l[i][j] = s / l[j][j];
                }
            }
        }
    }
    Ok(())
}

/// A phase's kinematics, from which its equations are derived: every point's position and
/// velocity Jacobian, every frame's angle Jacobian, and the point masses.
struct PhaseKinematics {
    pos: Vec<PlanarVec>,
    /// `jac[point][coordinate]`.
    jac: Vec<Vec<PlanarVec>>,
    /// ∂θ_f/∂q_j: how each frame's absolute angle moves with the coordinates (bodies only).
    angle_jac: Vec<Vec<ExprId>>,
    /// The mass of each point (`None` for massless points and the centre of mass).
    masses: Vec<Option<ExprId>>,
}

fn phase_kinematics(model: &Model, arena: &mut Arena, phase: usize) -> PhaseKinematics {
    let ph = &model.phases[phase];
    let pos = phase_positions(model, arena, phase);
    let jac: Vec<Vec<PlanarVec>> = pos
        .iter()
        .map(|p| ph.coord_syms.iter().map(|&q| p.diff(arena, q)).collect())
        .collect();
    let masses: Vec<Option<ExprId>> = model.points.iter().map(|p| p.mass).chain([None]).collect();
    let angle_jac: Vec<Vec<ExprId>> = {
        let fr = frames(model, arena, &ph.bindings);
        fr.angle
            .iter()
            .map(|&a| ph.coord_syms.iter().map(|&q| arena.diff(a, q)).collect())
            .collect()
    };
    PhaseKinematics {
        pos,
        jac,
        angle_jac,
        masses,
    }
}

/// M_jk = Σ m <J_j, J_k> + Σ I ∂θ/∂q_j ∂θ/∂q_k.
fn mass_matrix(
    model: &Model,
    arena: &mut Arena,
    n: usize,
    kin: &PhaseKinematics,
) -> Vec<Vec<ExprId>> {
    let mut mass = vec![vec![arena.int(0); n]; n];
    for j in 0..n {
        for k in j..n {
            let mut parts = Vec::new();
            for (i, m) in kin.masses.iter().enumerate() {
                if let Some(m) = m {
                    let d = kin.jac[i][j].dot(arena, &kin.jac[i][k]);
                    parts.push(arena.mul(*m, d));
                }
            }
            for b in &model.bodies {
                let w = arena.mul(kin.angle_jac[b.frame][j], kin.angle_jac[b.frame][k]);
                parts.push(arena.mul(b.inertia, w));
            }
            let e = arena.sum(parts);
            let e = clean(model, arena, e);
            mass[j][k] = e;
            mass[k][j] = e;
        }
    }
    mass
}

/// The velocity terms of a phase: ∂M/∂q, the Christoffel symbols and h.
struct VelocityTerms {
    /// `dm[i][j][k]` = ∂M_jk/∂q_i.
    dm: Vec<Vec<Vec<ExprId>>>,
    /// `christoffel[k][j][i]` = Γ_ijk.
    christoffel: Vec<Vec<Vec<ExprId>>>,
    coriolis: Vec<Vec<ExprId>>,
}

/// h_kj = Σ_i Γ_ijk q̇_i, Γ_ijk = ½ (∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k).
fn velocity_terms(
    model: &Model,
    arena: &mut Arena,
    ph: &crate::lower::Phase,
    mass: &[Vec<ExprId>],
) -> VelocityTerms {
    let n = ph.coords.len();
    let dm: Vec<Vec<Vec<ExprId>>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| {
                    (0..n)
                        .map(|k| arena.diff(mass[j][k], ph.coord_syms[i]))
                        .collect()
                })
                .collect()
        })
        .collect();
    let half = Rational::new(1, 2);
    let mut coriolis = vec![vec![arena.int(0); n]; n];
    let mut christoffel = vec![vec![Vec::with_capacity(n); n]; n];
    for k in 0..n {
        for j in 0..n {
            let mut parts = Vec::new();
            for i in 0..n {
                let g1 = arena.add(dm[i][k][j], dm[j][k][i]);
                let g = arena.sub(g1, dm[k][i][j]);
                let g = arena.scale(g, half);
                christoffel[k][j].push(g);
                parts.push(arena.mul(g, ph.vel_syms[i]));
            }
            let e = arena.sum(parts);
            coriolis[k][j] = clean(model, arena, e);
        }
    }
    VelocityTerms {
        dm,
        christoffel,
        coriolis,
    }
}

/// V = Σ m g y + Σ ½ k (s − s0)².
fn potential_energy(
    model: &Model,
    arena: &mut Arena,
    ph: &crate::lower::Phase,
    kin: &PhaseKinematics,
) -> ExprId {
    let half = Rational::new(1, 2);
    let mut vparts = Vec::new();
    for (i, m) in kin.masses.iter().enumerate() {
        if let Some(m) = m {
            let y = kin.pos[i].xy(arena)[1];
            let mg = arena.mul(*m, model.gravity);
            vparts.push(arena.mul(mg, y));
        }
    }
    for s in &model.springs {
        let d = arena.sub(ph.bindings[s.joint], s.rest);
        let d2 = arena.pow(d, Rational::int(2));
        let kd = arena.mul(s.stiffness, d2);
        vparts.push(arena.scale(kd, half));
    }
    let potential = arena.sum(vparts);
    clean(model, arena, potential)
}

/// T = ½ q̇ᵀ M q̇.
fn kinetic_energy(
    model: &Model,
    arena: &mut Arena,
    ph: &crate::lower::Phase,
    mass: &[Vec<ExprId>],
) -> ExprId {
    let n = ph.coords.len();
    let half = Rational::new(1, 2);
    let mut tparts = Vec::new();
    for j in 0..n {
        for k in 0..n {
            let a = arena.mul(mass[j][k], ph.vel_syms[j]);
            let b = arena.mul(a, ph.vel_syms[k]);
            tparts.push(arena.scale(b, half));
        }
    }
    let kinetic = arena.sum(tparts);
    clean(model, arena, kinetic)
}

/// B from virtual work u·δ(acts_on).
fn input_matrix(model: &Model, arena: &mut Arena, ph: &crate::lower::Phase) -> Vec<Vec<ExprId>> {
    let joint_map: HashMap<ExprId, ExprId> = model
        .joints
        .iter()
        .zip(&ph.bindings)
        .map(|(j, b)| (j.sym, *b))
        .collect();
    let mut input_matrix = vec![vec![arena.int(0); ph.inputs.len()]; ph.coords.len()];
    for (u, &a) in ph.inputs.iter().enumerate() {
        let w = arena.substitute(model.actuators[a].acts_on, &joint_map);
        for (k, &q) in ph.coord_syms.iter().enumerate() {
            input_matrix[k][u] = arena.diff(w, q);
        }
    }
    input_matrix
}

/// Position, velocity Jacobian and J̇·q̇ of every point (masses, massless points, `com`);
/// without `expanded`, positions only (the Jacobian empty, J̇·q̇ zero).
fn point_kinematics(
    model: &Model,
    arena: &mut Arena,
    ph: &crate::lower::Phase,
    kin: &PhaseKinematics,
    expanded: bool,
) -> Vec<PointKin> {
    let n = ph.coords.len();
    let mut points = Vec::new();
    let names: Vec<String> = model
        .points
        .iter()
        .map(|p| p.name.clone())
        .chain(["com".to_string()])
        .collect();
    for (i, name) in names.iter().enumerate() {
        let position = kin.pos[i].xy(arena);
        let position = [
            clean(model, arena, position[0]),
            clean(model, arena, position[1]),
        ];
        if !expanded {
            // the Jacobian and J̇·q̇ come from the recursive backend at emission
            let zero = arena.int(0);
            points.push(PointKin {
                name: name.clone(),
                position,
                jacobian: Vec::new(),
                jdot_qd: [zero, zero],
            });
            continue;
        }
        let jacobian: Vec<[ExprId; 2]> = kin.jac[i]
            .iter()
            .map(|c| {
                let v = c.xy(arena);
                [clean(model, arena, v[0]), clean(model, arena, v[1])]
            })
            .collect();
        let mut jd = [arena.int(0), arena.int(0)];
        for axis in 0..2 {
            let v: Vec<ExprId> = (0..n)
                .map(|j| arena.mul(jacobian[j][axis], ph.vel_syms[j]))
                .collect();
            let v = arena.sum(v);
            let terms: Vec<ExprId> = (0..n)
                .map(|j| {
                    let d = arena.diff(v, ph.coord_syms[j]);
                    arena.mul(d, ph.vel_syms[j])
                })
                .collect();
            let e = arena.sum(terms);
            jd[axis] = clean(model, arena, e);
        }
        points.push(PointKin {
            name: name.clone(),
            position,
            jacobian,
            jdot_qd: jd,
        });
    }
    points
}

fn derive_phase(model: &Model, arena: &mut Arena, phase: usize) -> Result<PhaseSystem, Diagnostic> {
    let ph = &model.phases[phase];
    let n = ph.coords.len();
    let kin = phase_kinematics(model, arena, phase);
    let expanded = match model.backend {
        Backend::Expanded => true,
        Backend::Recursive => false,
        Backend::Auto => n <= crate::backend::AUTO_EXPANDED_MAX_DOF,
    };
    let gravity_of = |arena: &mut Arena, potential: ExprId| -> Vec<ExprId> {
        ph.coord_syms
            .iter()
            .map(|&q| {
                let d = arena.diff(potential, q);
                clean(model, arena, d)
            })
            .collect()
    };
    // the expanded form in the order its expressions were always created (their ids order
    // the terms of sums, so the emitted code depends on it)
    let (
        backend,
        mass,
        coriolis,
        christoffel,
        potential,
        gravity,
        kinetic,
        input_matrix,
        derivatives,
    ) = if expanded {
        let mass = mass_matrix(model, arena, n, &kin);
        check_mass_matrix(model, arena, phase, &mass)?;
        let VelocityTerms {
            dm,
            christoffel,
            coriolis,
        } = velocity_terms(model, arena, ph, &mass);
        let potential = potential_energy(model, arena, ph, &kin);
        let gravity = gravity_of(arena, potential);
        let kinetic = kinetic_energy(model, arena, ph, &mass);
        let input_matrix = input_matrix(model, arena, ph);
        let derivatives = derive_derivatives(
            model,
            arena,
            &ph.coord_syms,
            dm,
            &christoffel,
            &gravity,
            &input_matrix,
        );
        (
            Backend::Expanded,
            mass,
            coriolis,
            christoffel,
            potential,
            gravity,
            kinetic,
            input_matrix,
            derivatives,
        )
    } else {
        let input_matrix = input_matrix(model, arena, ph);
        check_recursive(model, arena, phase, &input_matrix)?;
        let potential = potential_energy(model, arena, ph, &kin);
        let gravity = gravity_of(arena, potential);
        let input = input_derivatives(model, arena, &ph.coord_syms, &input_matrix);
        let derivatives = PhaseDerivatives {
            mass: Vec::new(),
            christoffel: Vec::new(),
            gravity: Vec::new(),
            input,
        };
        let zero = arena.int(0);
        (
            Backend::Recursive,
            Vec::new(),
            Vec::new(),
            Vec::new(),
            potential,
            gravity,
            zero,
            input_matrix,
            derivatives,
        )
    };
    let points = point_kinematics(model, arena, ph, &kin, backend == Backend::Expanded);
    let PhaseKinematics {
        pos,
        jac,
        angle_jac,
        masses,
    } = kin;
    Ok(PhaseSystem {
        name: ph.name.clone(),
        index: phase,
        coords: ph.coords.clone(),
        inputs: ph
            .inputs
            .iter()
            .map(|&a| model.actuators[a].name.clone())
            .collect(),
        backend,
        mass,
        coriolis,
        christoffel,
        gravity,
        input_matrix,
        derivatives,
        kinetic,
        potential,
        points,
        point_masses: masses,
        pos,
        jac,
        angle_jac,
    })
}

impl PhaseSystem {
    /// True if the expanded M, h, their derivatives and T were derived (see [`PhaseSystem::backend`]).
    pub fn expanded(&self) -> bool {
        !self.mass.is_empty()
    }
}

/// Solves the affine system `A x = rhs` (rational `A`) by Gauss–Jordan elimination.
/// Returns `Ok(None)` if `A` has fewer independent rows than unknowns, [`Overflow`] if
/// the elimination's exact fractions do not fit 128 bits.
fn solve_affine(
    arena: &mut Arena,
    mut a: Vec<Vec<Rational>>,
    mut rhs: Vec<ExprId>,
    unknowns: &[usize],
) -> Result<Option<Vec<(usize, ExprId)>>, Overflow> {
    let rows = a.len();
    let mut out = Vec::new();
    let mut used = vec![false; rows];
    for &col in unknowns {
        let Some(pivot) = (0..rows).find(|&r| !used[r] && !a[r][col].is_zero()) else {
            return Ok(None);
        };
        used[pivot] = true;
        let pv = a[pivot][col];
        for c in 0..a[pivot].len() {
            a[pivot][c] = a[pivot][c].checked_div(pv)?;
        }
        rhs[pivot] = arena.scale(rhs[pivot], Rational::ONE.checked_div(pv)?);
        for r in 0..rows {
            if r != pivot && !a[r][col].is_zero() {
                let f = a[r][col];
                for c in 0..a[r].len() {
                    a[r][c] = a[r][c].checked_sub(f.checked_mul(a[pivot][c])?)?;
                }
                let t = arena.scale(rhs[pivot], f);
                rhs[r] = arena.sub(rhs[r], t);
            }
        }
        out.push((col, pivot));
    }
    Ok(Some(
        out.into_iter().map(|(col, row)| (col, rhs[row])).collect(),
    ))
}

struct GuardScope<'a> {
    names: MapScope,
    points: &'a [PointKin],
}

impl Scope for GuardScope<'_> {
    fn name(&mut self, arena: &mut Arena, name: &str) -> Option<ExprId> {
        self.names.name(arena, name)
    }
    fn field(&mut self, _arena: &mut Arena, point: &str, axis: &str) -> Option<ExprId> {
        let p = self.points.iter().find(|p| p.name == point)?;
        Some(p.position[if axis == "x" { 0 } else { 1 }])
    }
    fn known(&self) -> Vec<String> {
        self.names.known()
    }
}

/// An event and the phases on either side, as lowered and as derived.
struct EventSides<'a> {
    ev: &'a crate::lower::Event,
    src: &'a crate::lower::Phase,
    dst: &'a crate::lower::Phase,
    sys_src: &'a PhaseSystem,
    sys_dst: &'a PhaseSystem,
}

/// The guard, parsed in the old phase's parameters, coordinates and points; it must depend
/// on the coordinates.
fn event_guard(
    model: &Model,
    arena: &mut Arena,
    sides: &EventSides<'_>,
) -> Result<ExprId, Diagnostic> {
    let EventSides { ev, src, .. } = *sides;
    let mut names = MapScope {
        names: model
            .params
            .iter()
            .map(|p| (p.name.clone(), p.sym))
            .collect(),
    };
    for (c, s) in src.coords.iter().zip(&src.coord_syms) {
        names.names.push((c.clone(), *s));
    }
    let mut scope = GuardScope {
        names,
        points: &sides.sys_src.points,
    };
    let text = ExprText {
        text: &ev.guard_text,
        offset: ev.guard_offset,
    };
    let guard = parse_expression(&model.source, &text, arena, &mut scope)?;
    if arena.deps(guard) & src.coord_syms.iter().fold(0, |m, s| m | arena.deps(*s)) == 0 {
        return Err(model.source.error(ev.guard_offset..ev.guard_offset + ev.guard_text.len(), "the guard does not depend on the phase's coordinates").help("a guard is a function of the state that crosses zero at the event, e.g. \"b - b0\""));
    }
    Ok(guard)
}

/// q⁺ of the new phase's non-anchor coordinates, from the relabeling: joint j of the new
/// phase equals joint swap(j) of the old one (an affine system in the new coordinates).
/// The anchor coordinates are left 0.
fn relabeled_coordinates(
    model: &Model,
    arena: &mut Arena,
    sides: &EventSides<'_>,
) -> Result<Vec<ExprId>, Diagnostic> {
    let EventSides { ev, src, dst, .. } = *sides;
    let joint_swap: Vec<usize> = model
        .links
        .iter()
        .map(|l| {
            let f = model.links.iter().position(|x| x.joint == l.joint).unwrap() + 1;
            model.links[ev.frame_map[f] - 1].joint
        })
        .collect();
    let n_dst = dst.coords.len();
    let anchor_coords: Vec<usize> = match &dst.anchor {
        Anchor::Pin(_) => vec![],
        Anchor::Com(c) | Anchor::Base(c) => c.to_vec(),
    };
    let unknowns: Vec<usize> = (0..n_dst).filter(|c| !anchor_coords.contains(c)).collect();
    let mut a = Vec::new();
    let mut rhs = Vec::new();
    for (j, &b_new) in dst.bindings.iter().enumerate() {
        let mut row = Vec::new();
        let mut lin = Vec::new();
        for &c in dst.coord_syms.iter() {
            let d = arena.diff(b_new, c);
            let Some(k) = arena.as_num(d) else {
                return Err(model
                    .source
                    .error(dst.span.clone(), format!("event `{}`: the joint bindings of phase `{}` must be affine in its coordinates to relabel", ev.name, dst.name))
                    .help("write bindings such as \"q1 + q2\" or \"-q1\""));
            };
            row.push(k);
            let t = arena.scale(c, k);
            lin.push(t);
        }
        let lin = arena.sum(lin);
        let offset = arena.sub(b_new, lin);
        let src_val = src.bindings[joint_swap[j]];
        rhs.push(arena.sub(src_val, offset));
        a.push(row);
    }
    let solved = solve_affine(arena, a, rhs, &unknowns)
        .map_err(|_| crate::constants::overflow_or(&model.source, ev.span.clone()))?
        .ok_or_else(|| {
        model
            .source
            .error(ev.span.clone(), format!("event `{}`: the joints do not determine the coordinates of phase `{}`", ev.name, dst.name))
            .help("every coordinate of the new phase must follow from its joint bindings or its anchor")
    })?;
    let mut q_plus = vec![arena.int(0); n_dst];
    for (col, e) in solved {
        q_plus[col] = e;
    }
    Ok(q_plus)
}

/// Sets the anchor coordinates of q⁺: the new phase's com or base, seen from the old phase.
fn anchor_coordinates(
    model: &Model,
    arena: &mut Arena,
    sides: &EventSides<'_>,
    q_plus: &mut [ExprId],
) {
    let (src, sys_src) = (sides.src, sides.sys_src);
    let com_index = model.points.len();
    match &sides.dst.anchor {
        Anchor::Pin(_) => {}
        Anchor::Com([x, y]) => {
            let p = sys_src.points[com_index].position;
            q_plus[*x] = p[0];
            q_plus[*y] = p[1];
        }
        Anchor::Base([x, y]) => {
            // the base frame origin is where every link hangs from: position of the base in the old phase
            let fr = frames(model, arena, &src.bindings);
            let rel = relative_positions(model, arena, &fr);
            let some = 0;
            let base = sys_src.pos[some].sub(arena, &rel[some]).xy(arena);
            q_plus[*x] = base[0];
            q_plus[*y] = base[1];
        }
    }
}

/// q̇⁺ = (∂q⁺/∂q⁻) q̇⁻ (kinematic continuity), or the momentum matrices of the impact.
fn velocity_map(
    model: &Model,
    arena: &mut Arena,
    sides: &EventSides<'_>,
    q_plus: &[ExprId],
    point_swap: &[usize],
) -> VelocityMap {
    let EventSides {
        ev,
        src,
        sys_src,
        sys_dst,
        ..
    } = *sides;
    if ev.laws.is_empty() {
        let mut qd = Vec::new();
        for &qp in q_plus {
            let terms: Vec<ExprId> = src
                .coord_syms
                .iter()
                .zip(&src.vel_syms)
                .map(|(&q, &v)| {
                    let d = arena.diff(qp, q);
                    arena.mul(d, v)
                })
                .collect();
            let e = arena.sum(terms);
            qd.push(clean(model, arena, e));
        }
        return VelocityMap::Continuous(qd);
    }
    if !sys_src.expanded() || !sys_dst.expanded() {
        let laws = ev
            .laws
            .iter()
            .map(|law| law_description(model, law))
            .collect();
        return VelocityMap::RecursiveImpact { laws };
    }
    let mut a_minus = Vec::new();
    let mut a_plus = Vec::new();
    let mut laws = Vec::new();
    for law in &ev.laws {
        // the direction of a linear momentum is normalized by its length before the
        // impact on both sides: positions are continuous, so it is the same length
        let (row_m, desc, inv_len) = momentum_row(model, arena, sys_src, law, &|i| i, &|f| f, None);
        let row_p = momentum_row(
            model,
            arena,
            sys_dst,
            law,
            &|i| point_swap[i],
            &|f| ev.frame_map[f],
            inv_len,
        )
        .0;
        a_minus.push(row_m.into_iter().map(|e| clean(model, arena, e)).collect());
        a_plus.push(row_p.into_iter().map(|e| clean(model, arena, e)).collect());
        laws.push(desc);
    }
    VelocityMap::Impact {
        a_minus,
        a_plus,
        laws,
    }
}

/// ∂g/∂v for each of `vars` (coordinates or velocities), cleaned.
fn guard_derivatives(
    model: &Model,
    arena: &mut Arena,
    guard: ExprId,
    vars: &[ExprId],
) -> Vec<ExprId> {
    vars.iter()
        .map(|&v| {
            let d = arena.diff(guard, v);
            clean(model, arena, d)
        })
        .collect()
}

fn derive_event(
    model: &Model,
    arena: &mut Arena,
    phases: &[PhaseSystem],
    e: usize,
) -> Result<EventSystem, Diagnostic> {
    let ev = &model.events[e];
    let sides = EventSides {
        ev,
        src: &model.phases[ev.from],
        dst: &model.phases[ev.to],
        sys_src: &phases[ev.from],
        sys_dst: &phases[ev.to],
    };
    let guard = event_guard(model, arena, &sides)?;
    let point_swap = point_relabel(model, ev);
    let mut q_plus = relabeled_coordinates(model, arena, &sides)?;
    anchor_coordinates(model, arena, &sides, &mut q_plus);
    for e in q_plus.iter_mut() {
        *e = clean(model, arena, *e);
    }
    let frame_shift = match &sides.dst.anchor {
        Anchor::Pin(p) => {
            let inv = point_swap.iter().position(|&s| s == *p).unwrap_or(*p);
            sides.sys_src.points[inv].position
        }
        _ => [arena.int(0), arena.int(0)],
    };
    let velocity = velocity_map(model, arena, &sides, &q_plus, &point_swap);
    let guard_q = guard_derivatives(model, arena, guard, &sides.src.coord_syms);
    let guard_qd = guard_derivatives(model, arena, guard, &sides.src.vel_syms);
    Ok(EventSystem {
        name: ev.name.clone(),
        from: ev.from,
        to: ev.to,
        guard,
        guard_q,
        guard_qd,
        direction: ev.direction,
        q_plus,
        frame_shift,
        velocity,
    })
}

/// The row `a(q)` such that the law's quantity is `a(q)·q̇` in phase `sys`,
/// with points and frames renamed by `pmap` / `fmap`.
fn momentum_row(
    model: &Model,
    arena: &mut Arena,
    sys: &PhaseSystem,
    law: &Law,
    pmap: &dyn Fn(usize) -> usize,
    fmap: &dyn Fn(usize) -> usize,
    inv_len_given: Option<ExprId>,
) -> (Vec<ExprId>, String, Option<ExprId>) {
    let n = sys.coords.len();
    let frames_of = |frames: &Option<Vec<usize>>| -> Vec<usize> {
        model
            .points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.mass.is_some())
            .filter(|(_, p)| {
                frames
                    .as_ref()
                    .is_none_or(|fs| fs.iter().any(|f| fmap(*f) == p.frame))
            })
            .map(|(i, _)| i)
            .collect()
    };
    let mut row = Vec::new();
    let desc;
    let mut inv_len_used = None;
    match law {
        Law::AngularMomentum { frames, about } => {
            let ms = frames_of(frames);
            let about = pmap(*about);
            desc = format!(
                "angular momentum of {} about {}",
                describe(model, frames),
                model.points[about].name
            );
            for j in 0..n {
                let mut parts = Vec::new();
                for &i in &ms {
                    let r = sys.pos[i].sub(arena, &sys.pos[about]);
                    let c = r.cross(arena, &sys.jac[i][j]);
                    parts.push(arena.mul(model.points[i].mass.unwrap(), c));
                    // a body also spins about its centre: I ω
                    if let Some(b) = model.bodies.iter().find(|b| b.point == i) {
                        parts.push(arena.mul(b.inertia, sys.angle_jac[b.frame][j]));
                    }
                }
                row.push(arena.sum(parts));
            }
        }
        Law::LinearMomentum { frames, along } => {
            let ms = frames_of(frames);
            let (p0, p1) = (pmap(along[0]), pmap(along[1]));
            desc = format!(
                "linear momentum of {} along {} -> {}",
                describe(model, frames),
                model.points[along[0]].name,
                model.points[along[1]].name
            );
            let d = sys.pos[p1].sub(arena, &sys.pos[p0]);
            let inv_len = match inv_len_given {
                Some(l) => l,
                None => {
                    let len2 = d.dot(arena, &d);
                    let len2 = clean(model, arena, len2);
                    arena.pow(len2, Rational::new(-1, 2))
                }
            };
            inv_len_used = Some(inv_len);
            for j in 0..n {
                let mut parts = Vec::new();
                for &i in &ms {
                    let c = d.dot(arena, &sys.jac[i][j]);
                    parts.push(arena.mul(model.points[i].mass.unwrap(), c));
                }
                let s = arena.sum(parts);
                row.push(arena.mul(s, inv_len));
            }
        }
    }
    (row, desc, inv_len_used)
}

/// What a conservation law conserves, in words (the same text as [`momentum_row`]'s).
fn law_description(model: &Model, law: &Law) -> String {
    match law {
        Law::AngularMomentum { frames, about } => format!(
            "angular momentum of {} about {}",
            describe(model, frames),
            model.points[*about].name
        ),
        Law::LinearMomentum { frames, along } => format!(
            "linear momentum of {} along {} -> {}",
            describe(model, frames),
            model.points[along[0]].name,
            model.points[along[1]].name
        ),
    }
}

fn describe(model: &Model, frames: &Option<Vec<usize>>) -> String {
    match frames {
        None => "the whole robot".to_string(),
        Some(fs) => fs
            .iter()
            .map(|f| model.frame_name(*f).to_string())
            .collect::<Vec<_>>()
            .join("+"),
    }
}

/// Derives every phase and event of a model.
pub fn derive(model: &Model, arena: &mut Arena) -> Result<System, Diagnostic> {
    let mut phases = Vec::new();
    for p in 0..model.phases.len() {
        phases.push(derive_phase(model, arena, p)?);
    }
    let mut events = Vec::new();
    for e in 0..model.events.len() {
        events.push(derive_event(model, arena, &phases, e)?);
    }
    Ok(System { phases, events })
}

/// The point each point becomes under an event's relabeling: a point on a swapped link goes
/// to the point of the same rank (and kind, mass or not) on the link it is swapped with.
pub fn point_relabel(model: &Model, ev: &crate::lower::Event) -> Vec<usize> {
    (0..model.points.len())
        .map(|i| {
            let p = &model.points[i];
            let rank = model.points[..i]
                .iter()
                .filter(|o| o.frame == p.frame && o.mass.is_some() == p.mass.is_some())
                .count();
            let target = ev.frame_map[p.frame];
            model
                .points
                .iter()
                .enumerate()
                .filter(|(_, o)| o.frame == target && o.mass.is_some() == p.mass.is_some())
                .nth(rank)
                .map(|(j, _)| j)
                .unwrap_or(i)
        })
        .collect()
}
