//! Validates a parsed model file and lowers it to a typed model whose expressions live in an [`Arena`].
//!
//! Every check here reports the file, line and column of what is wrong:
//! names that are not plain identifiers, duplicates, unknown references,
//! non-positive masses and lengths, kinematic loops, missing joint bindings,
//! and expressions that use names they may not.

use crate::diagnostic::{Diagnostic, Source};
use crate::expr::{Arena, ExprId, SymbolKind, MAX_SYMBOLS};
use crate::parse_expr::{closest, parse_expression, ExprText, Scope};
use crate::rational::Rational;
use crate::schema::{self, SExpr, SStr};
use std::collections::{HashMap, HashSet};
use std::ops::Range;

/// A validated parameter.
#[derive(Clone, Debug)]
pub struct Param {
    pub name: String,
    pub value: f64,
    pub unit: String,
    pub description: String,
    pub sym: ExprId,
}

/// Kind of a joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Prismatic,
    Fixed,
}

/// A link and the joint that attaches it to its parent frame.
#[derive(Clone, Debug)]
pub struct Link {
    pub name: String,
    /// Frame index of the parent (0 is the base).
    pub parent: usize,
    pub joint: usize,
    /// Offset of the joint in the parent's frame.
    pub at: [ExprId; 2],
    /// Sliding direction in the parent's frame (prismatic joints).
    pub axis: [ExprId; 2],
    /// Constant angle of a fixed joint.
    pub angle: ExprId,
}

/// A joint variable.
#[derive(Clone, Debug)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    pub sym: ExprId,
}

/// A point (massive or not) on a frame.
#[derive(Clone, Debug)]
pub struct PointDef {
    pub name: String,
    /// Frame index (0 is the base).
    pub frame: usize,
    pub at: [ExprId; 2],
    /// Mass in kg for a point mass, `None` for a massless point.
    pub mass: Option<ExprId>,
}

/// A rigid body: a point mass at its centre (in [`Model::points`]) plus a moment of inertia.
#[derive(Clone, Debug)]
pub struct BodyDef {
    pub name: String,
    /// Index of its centre of mass in [`Model::points`] (a point with the body's mass).
    pub point: usize,
    /// Frame index of its link.
    pub frame: usize,
    /// Moment of inertia about the centre of mass.
    pub inertia: ExprId,
}

/// A linear spring on a joint variable.
#[derive(Clone, Debug)]
pub struct Spring {
    pub name: String,
    pub joint: usize,
    pub stiffness: ExprId,
    pub rest: ExprId,
}

/// An actuator doing virtual work `u · δ(acts_on)`.
#[derive(Clone, Debug)]
pub struct Actuator {
    pub name: String,
    pub kind: String,
    pub acts_on: ExprId,
    /// The largest |u| (positive; `f64::INFINITY` when the model file gives none).
    pub limit: f64,
    pub description: String,
}

/// How a phase fixes the base position.
#[derive(Clone, Debug)]
pub enum Anchor {
    /// This point is pinned at the phase frame's origin.
    Pin(usize),
    /// The centre of mass is at these two coordinates.
    Com([usize; 2]),
    /// The base is at these two coordinates.
    Base([usize; 2]),
}

/// How a phase's dynamics (M, h, G, B and their derivatives, T) are derived and emitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// The one with fewer operations in `dynamics` (see [`crate::backend`]).
    Auto,
    /// The expanded closed form: Lagrange's equations, each entry a flat sum.
    Expanded,
    /// Per-link recursions in planar algebra (see [`crate::recursive`]).
    Recursive,
}

/// A phase: its coordinates, anchor, inputs and joint bindings.
#[derive(Clone, Debug)]
pub struct Phase {
    pub name: String,
    pub coords: Vec<String>,
    pub coord_syms: Vec<ExprId>,
    pub vel_syms: Vec<ExprId>,
    pub anchor: Anchor,
    pub inputs: Vec<usize>,
    /// Binding of each joint variable (by joint index), in this phase's coordinates.
    pub bindings: Vec<ExprId>,
    pub span: Range<usize>,
}

/// Which way a guard crosses zero.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    Rising,
    Falling,
    Either,
}

/// A conservation law of an impact.
#[derive(Clone, Debug)]
pub enum Law {
    /// Angular momentum of the point masses on these frames (all if `None`) about a point.
    AngularMomentum {
        frames: Option<Vec<usize>>,
        about: usize,
    },
    /// Linear momentum of the point masses on these frames along the direction from one point to another.
    LinearMomentum {
        frames: Option<Vec<usize>>,
        along: [usize; 2],
    },
}

/// An event: a guard in the `from` phase and a map into the `to` phase.
#[derive(Clone, Debug)]
pub struct Event {
    pub name: String,
    pub from: usize,
    pub to: usize,
    pub guard_text: String,
    pub guard_offset: usize,
    pub direction: Direction,
    /// Frame relabeling (a permutation of frame indices).
    pub frame_map: Vec<usize>,
    pub laws: Vec<Law>,
    pub span: Range<usize>,
}

/// A validated model.
pub struct Model {
    pub name: String,
    pub file: String,
    pub description: String,
    pub params: Vec<Param>,
    pub gravity: ExprId,
    /// The `[model] backend` choice.
    pub backend: Backend,
    pub base_name: String,
    pub links: Vec<Link>,
    pub joints: Vec<Joint>,
    pub points: Vec<PointDef>,
    /// Rigid bodies (their centres are point masses, after the `[[masses]]`).
    pub bodies: Vec<BodyDef>,
    pub springs: Vec<Spring>,
    pub actuators: Vec<Actuator>,
    pub phases: Vec<Phase>,
    pub events: Vec<Event>,
    /// The `[robot]` table, if the model is a running robot.
    pub robot: Option<crate::robot::RobotRoles>,
    pub source: Source,
    /// The URDF file the links, joints and bodies come from (`[urdf]`), as its path is shown.
    pub urdf: Option<String>,
}

impl Model {
    /// Number of frames (the base and one per link).
    pub fn frame_count(&self) -> usize {
        self.links.len() + 1
    }

    /// A frame's name.
    pub fn frame_name(&self, f: usize) -> &str {
        if f == 0 {
            &self.base_name
        } else {
            &self.links[f - 1].name
        }
    }

    /// The bit mask of all parameter symbols.
    pub fn param_mask(&self, arena: &Arena) -> u128 {
        self.params.iter().fold(0, |m, p| m | arena.deps(p.sym))
    }
}

const RUST_KEYWORDS: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "crate", "dyn", "else", "enum", "extern",
    "false", "fn", "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub",
    "ref", "return", "self", "Self", "static", "struct", "super", "trait", "true", "type",
    "unsafe", "use", "where", "while", "abstract", "become", "box", "do", "final", "macro",
    "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "gen", "union",
];

/// Names the generated code uses itself or the expression language reserves.
const RESERVED: &[&str] = &[
    "sin",
    "cos",
    "sqrt",
    "pow",
    "pi",
    "all",
    "x",
    "y",
    "com",
    // items of the generated module
    "Model",
    "Params",
    "SMatrix",
    "SVector",
    "Vector2",
    "nalgebra",
    "coefficients",
    "NAME",
    "FILE",
    "MASSES",
    "BODIES",
    "ENTRY",
    "OPERATION_COUNTS",
    "crate",
];

/// Checks that `name` is a plain identifier safe to use in generated code.
pub fn check_identifier(source: &Source, name: &SStr, what: &str) -> Result<(), Diagnostic> {
    let n = name.get_ref();
    let mut chars = n.chars();
    let ok_start = chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_');
    let ok_rest = n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    let span = name.span();
    if !ok_start || !ok_rest || n == "_" || n.starts_with("__") {
        return Err(source
            .error(span, format!("{what} name `{}` is not a plain identifier", n.escape_debug()))
            .help("names start with a letter or `_` and continue with letters, digits or `_`, e.g. `m_h` or `q1`"));
    }
    if n.len() > 64 {
        return Err(source.error(
            span,
            format!("{what} name `{n}` is longer than 64 characters"),
        ));
    }
    if RUST_KEYWORDS.contains(&n.as_str()) || RESERVED.contains(&n.as_str()) {
        return Err(source
            .error(span, format!("{what} name `{n}` is reserved"))
            .help(format!(
                "choose another name; reserved: Rust keywords and {}",
                RESERVED.join(", ")
            )));
    }
    Ok(())
}

/// Refuses the declaration `name` if its `needed` new symbols would exceed
/// [`MAX_SYMBOLS`] (dependency sets are 128-bit masks).
fn symbol_room(
    source: &Source,
    arena: &Arena,
    name: &SStr,
    needed: usize,
) -> Result<(), Diagnostic> {
    let have = arena.symbols().len();
    if have + needed <= MAX_SYMBOLS {
        return Ok(());
    }
    Err(source
        .error(name.span(), format!("`{}` would be symbol {} of this model; a model has at most {MAX_SYMBOLS}", name.get_ref(), have + needed))
        .help("symbols are the parameters, the joint variables and a position and a velocity per coordinate of each phase; split the model or drop unused parameters"))
}

/// The text and file offset of an expression value.
pub fn expr_text<'a>(source: &'a Source, v: &SExpr) -> Result<ExprText<'a>, Diagnostic> {
    let span = v.span();
    let raw = &source.text[span.clone()];
    match v.get_ref() {
        toml::Value::String(s) => {
            for quote in ["\"\"\"", "'''", "\"", "'"] {
                if raw.starts_with(quote) && raw.len() >= 2 * quote.len() {
                    let inner = &raw[quote.len()..raw.len() - quote.len()];
                    if inner == s.as_str() {
                        return Ok(ExprText {
                            text: inner,
                            offset: span.start + quote.len(),
                        });
                    }
                }
            }
            Err(source.error(
                span,
                "expressions must be plain strings without escape sequences",
            ))
        }
        toml::Value::Integer(_) | toml::Value::Float(_) => Ok(ExprText {
            text: raw,
            offset: span.start,
        }),
        _ => Err(source
            .error(
                span,
                "expected an expression: a number or a string such as \"a/2\"",
            )
            .help("write numbers as 0.5 and formulas in quotes, e.g. \"a/2\"")),
    }
}

/// A scope over fixed maps of names.
pub struct MapScope {
    pub names: Vec<(String, ExprId)>,
}

impl Scope for MapScope {
    fn name(&mut self, _arena: &mut Arena, name: &str) -> Option<ExprId> {
        self.names.iter().find(|(n, _)| n == name).map(|(_, e)| *e)
    }
    fn known(&self) -> Vec<String> {
        self.names.iter().map(|(n, _)| n.clone()).collect()
    }
}

struct Lowerer<'s> {
    source: &'s Source,
    arena: &'s mut Arena,
    names: HashMap<String, (Range<usize>, &'static str)>,
    /// The URDF file (`[urdf]`) and the names declared in it (their spans are in that file).
    urdf: Option<(&'s Source, HashSet<String>)>,
    /// Default parameter values, by symbol index (the parameters are the first symbols).
    defaults: Vec<f64>,
}

impl Lowerer<'_> {
    /// Where the earlier declaration of `name` (at `prev` of the model or URDF file) is.
    fn declared_where(&self, name: &str, prev: &Range<usize>) -> String {
        match &self.urdf {
            Some((urdf, from)) if from.contains(name) => {
                let (line, col) = urdf.line_col(prev.start);
                format!("in the URDF file {}, line {line}, column {col}", urdf.path)
            }
            Some(_) => {
                let (line, col) = self.source.line_col(prev.start);
                format!(
                    "in the model file {}, line {line}, column {col}",
                    self.source.path
                )
            }
            None => {
                let (line, col) = self.source.line_col(prev.start);
                format!("at line {line}, column {col}")
            }
        }
    }

    fn declare(&mut self, name: &SStr, what: &'static str) -> Result<(), Diagnostic> {
        check_identifier(self.source, name, what)?;
        if let Some((prev, prev_what)) = self.names.get(name.get_ref()) {
            let place = self.declared_where(name.get_ref(), prev);
            return Err(self
                .source
                .error(name.span(), format!("duplicate name `{}`", name.get_ref()))
                .help(format!("a {prev_what} of that name is declared {place}; names must be unique in a model file")));
        }
        self.names
            .insert(name.get_ref().clone(), (name.span(), what));
        Ok(())
    }

    /// [`Lowerer::declare`] for a name from the URDF file (located there).
    fn declare_urdf(
        &mut self,
        name: &str,
        span: Range<usize>,
        what: &'static str,
    ) -> Result<(), Diagnostic> {
        let Some((urdf, _)) = &self.urdf else {
            return Ok(());
        };
        let urdf: &Source = urdf;
        check_identifier(
            urdf,
            &toml::Spanned::new(span.clone(), name.to_string()),
            what,
        )?;
        if let Some((prev, prev_what)) = self.names.get(name) {
            let place = self.declared_where(name, prev);
            return Err(urdf
                .error(span, format!("{what} `{name}`: duplicate name"))
                .help(format!("a {prev_what} of that name is declared {place}; names must be unique in a model and its URDF file")));
        }
        self.names.insert(name.to_string(), (span, what));
        if let Some((_, from)) = &mut self.urdf {
            from.insert(name.to_string());
        }
        Ok(())
    }

    fn expr(&mut self, v: &SExpr, scope: &mut dyn Scope) -> Result<ExprId, Diagnostic> {
        let text = expr_text(self.source, v)?;
        let e = parse_expression(self.source, &text, self.arena, scope)?;
        self.finite_at_defaults(v, e)?;
        Ok(e)
    }

    /// Refuses a parameter-only expression that is NaN or infinite at the default
    /// parameter values (`sqrt(a - 1)` with `a = 0.5`): generated code would
    /// silently compute with it.
    fn finite_at_defaults(&self, v: &SExpr, e: ExprId) -> Result<(), Diagnostic> {
        let n = self.defaults.len();
        if n < 128 && self.arena.deps(e) >> n != 0 {
            return Ok(());
        }
        let value = self.arena.eval(e, &self.defaults);
        if value.is_finite() {
            return Ok(());
        }
        Err(self
            .source
            .error(v.span(), format!("this expression is {value} at the default parameter values"))
            .help("check square roots of negative numbers, divisions by zero and powers of zero at the values in [parameters]"))
    }

    fn vec2(
        &mut self,
        v: &Option<toml::Spanned<Vec<SExpr>>>,
        scope: &mut dyn Scope,
        default: [i128; 2],
    ) -> Result<[ExprId; 2], Diagnostic> {
        match v {
            None => Ok([self.arena.int(default[0]), self.arena.int(default[1])]),
            Some(list) => {
                if list.get_ref().len() != 2 {
                    return Err(self
                        .source
                        .error(list.span(), "expected two components [x, y]")
                        .help("for example at = [\"-a/2\", 0]"));
                }
                let x = self.expr(&list.get_ref()[0], scope)?;
                let y = self.expr(&list.get_ref()[1], scope)?;
                Ok([x, y])
            }
        }
    }
}

fn find<'a, T>(
    source: &Source,
    items: &'a [(String, T)],
    name: &SStr,
    what: &str,
) -> Result<&'a T, Diagnostic> {
    if let Some((_, t)) = items.iter().find(|(n, _)| n == name.get_ref()) {
        return Ok(t);
    }
    let known: Vec<String> = items.iter().map(|(n, _)| n.clone()).collect();
    let mut help = format!("known {what}s: {}", known.join(", "));
    if let Some(best) = closest(name.get_ref(), &known) {
        help = format!("did you mean `{best}`? {help}");
    }
    Err(source
        .error(name.span(), format!("unknown {what} `{}`", name.get_ref()))
        .help(help))
}

/// What [`lower_links`] finds.
struct LinksLowered {
    frame_names: Vec<(String, usize)>,
    links: Vec<Link>,
    joints: Vec<Joint>,
    joint_scope: MapScope,
    /// Per joint, `(offset, sign)`: the joint variable is `offset + sign · v`, with `v` the
    /// variable the model file's bindings, springs and actuators use (a URDF joint's own
    /// value); `(0, 1)` for every joint of a model file's `[[links]]`.
    remap: Vec<(Rational, i128)>,
}

/// The frames, joints and joint names of a URDF's planar subset (see [`crate::urdf`]).
fn lower_urdf_links(
    lw: &mut Lowerer<'_>,
    robot: &crate::urdf::PlanarRobot,
    param_scope: &MapScope,
) -> Result<LinksLowered, Diagnostic> {
    let us = &robot.source;
    lw.declare_urdf(&robot.root.name, robot.root.span.clone(), "base")?;
    let mut frame_names: Vec<(String, usize)> = vec![(robot.root.name.clone(), 0)];
    for (i, l) in robot.links.iter().enumerate() {
        lw.declare_urdf(&l.name.name, l.name.span.clone(), "link")?;
        frame_names.push((l.name.name.clone(), i + 1));
    }
    let mut joint_scope = MapScope {
        names: param_scope.names.clone(),
    };
    let (mut links, mut joints, mut remap) = (Vec::new(), Vec::new(), Vec::new());
    for l in &robot.links {
        let j = &l.joint;
        let parent = frame_names
            .iter()
            .find(|(n, _)| *n == l.parent)
            .map(|(_, f)| *f)
            .ok_or_else(|| {
                us.error(
                    l.name.span.clone(),
                    format!("link `{}`: unknown parent `{}`", l.name.name, l.parent),
                )
            })?;
        lw.declare_urdf(&j.name.name, j.name.span.clone(), "joint")?;
        if lw.arena.symbols().len() >= MAX_SYMBOLS {
            return Err(us.error(
                j.name.span.clone(),
                format!("joint `{}` would be symbol {} of this model; a model has at most {MAX_SYMBOLS}", j.name.name, lw.arena.symbols().len() + 1),
            ));
        }
        let at = [lw.arena.num(j.at[0]), lw.arena.num(j.at[1])];
        let axis = match j.kind {
            JointKind::Prismatic => unit_axis(lw.arena, j.axis).ok_or_else(|| {
                us.error(
                    j.name.span.clone(),
                    format!(
                        "joint `{}`: its axis is too large or too precise to normalize exactly",
                        j.name.name
                    ),
                )
            })?,
            _ => [lw.arena.int(1), lw.arena.int(0)],
        };
        let angle = match j.kind {
            JointKind::Fixed => lw.arena.num(j.offset),
            _ => lw.arena.int(0),
        };
        let sym = lw.arena.symbol(
            &format!("joint.{}", j.name.name),
            &j.name.name,
            SymbolKind::Free,
        );
        joint_scope.names.push((j.name.name.clone(), sym));
        remap.push(match j.kind {
            JointKind::Revolute => (j.offset, j.sign),
            _ => (Rational::int(0), 1),
        });
        links.push(Link {
            name: l.name.name.clone(),
            parent,
            joint: joints.len(),
            at,
            axis,
            angle,
        });
        joints.push(Joint {
            name: j.name.name.clone(),
            kind: j.kind,
            sym,
        });
    }
    Ok(LinksLowered {
        frame_names,
        links,
        joints,
        joint_scope,
        remap,
    })
}

/// `axis / |axis|`, exactly (a square root of a constant where the length is not 1).
fn unit_axis(arena: &mut Arena, axis: [Rational; 2]) -> Option<[ExprId; 2]> {
    let n2 = axis[0]
        .checked_mul(axis[0])
        .ok()?
        .checked_add(axis[1].checked_mul(axis[1]).ok()?)
        .ok()?;
    if n2.is_one() {
        return Some([arena.num(axis[0]), arena.num(axis[1])]);
    }
    let n2 = arena.num(n2);
    let inv = arena.pow(n2, Rational::new(-1, 2));
    let (x, y) = (arena.num(axis[0]), arena.num(axis[1]));
    Some([arena.mul(x, inv), arena.mul(y, inv)])
}

/// The base and `[[links]]`: frames, their joints and the scope of joint names (for
/// actuators), refusing kinematic loops.
fn lower_links(
    lw: &mut Lowerer<'_>,
    file: &schema::File,
    params: &[Param],
    param_scope: &mut MapScope,
) -> Result<LinksLowered, Diagnostic> {
    let source = lw.source;
    let Some(base) = &file.base else {
        return Err(source.error(0..1, "the model has no [base] table").help(
            "add [base] with name = \"pelvis\", or take the links from a URDF file with [urdf]",
        ));
    };
    lw.declare(&base.name, "base")?;
    let mut frame_names: Vec<(String, usize)> = vec![(base.name.get_ref().clone(), 0)];
    for (i, l) in file.links.iter().enumerate() {
        lw.declare(&l.get_ref().name, "link")?;
        frame_names.push((l.get_ref().name.get_ref().clone(), i + 1));
    }
    let mut links = Vec::new();
    let mut joints = Vec::new();
    let mut joint_scope = MapScope {
        names: param_scope.names.clone(),
    };
    for l in &file.links {
        let l = l.get_ref();
        let parent = *find(source, &frame_names, &l.parent, "link")?;
        let j = l.joint.get_ref();
        lw.declare(&j.name, "joint")?;
        let kind = joint_kind(source, j)?;
        let at = lw.vec2(&j.at, &mut *param_scope, [0, 0])?;
        let axis = joint_axis(lw, l, kind, params, param_scope)?;
        let angle = match (&j.angle, kind) {
            (Some(a), JointKind::Fixed) => lw.expr(a, &mut *param_scope)?,
            (Some(a), _) => {
                return Err(source.error(a.span(), "only fixed joints have a constant angle"))
            }
            (None, _) => lw.arena.int(0),
        };
        symbol_room(source, lw.arena, &j.name, 1)?;
        let sym = lw.arena.symbol(
            &format!("joint.{}", j.name.get_ref()),
            j.name.get_ref(),
            SymbolKind::Free,
        );
        joint_scope.names.push((j.name.get_ref().clone(), sym));
        links.push(Link {
            name: l.name.get_ref().clone(),
            parent,
            joint: joints.len(),
            at,
            axis,
            angle,
        });
        joints.push(Joint {
            name: j.name.get_ref().clone(),
            kind,
            sym,
        });
    }
    check_no_loops(source, file, &links)?;
    let remap = vec![(Rational::int(0), 1); joints.len()];
    Ok(LinksLowered {
        frame_names,
        links,
        joints,
        joint_scope,
        remap,
    })
}

/// A joint's kind.
fn joint_kind(source: &Source, j: &schema::Joint) -> Result<JointKind, Diagnostic> {
    match j.kind.get_ref().as_str() {
        "revolute" => Ok(JointKind::Revolute),
        "prismatic" => Ok(JointKind::Prismatic),
        "fixed" => Ok(JointKind::Fixed),
        other => Err(source
            .error(j.kind.span(), format!("unknown joint kind `{other}`"))
            .help("joint kinds are revolute, prismatic and fixed")),
    }
}

/// A joint's axis: a unit vector for a prismatic joint (which needs one), `[1, 0]` for the
/// others (which may not have one).
fn joint_axis(
    lw: &mut Lowerer<'_>,
    l: &schema::Link,
    kind: JointKind,
    params: &[Param],
    param_scope: &mut MapScope,
) -> Result<[ExprId; 2], Diagnostic> {
    let source = lw.source;
    let j = l.joint.get_ref();
    if kind != JointKind::Prismatic {
        if let Some(axis) = &j.axis {
            return Err(source.error(axis.span(), "only prismatic joints have an axis"));
        }
        return Ok([lw.arena.int(1), lw.arena.int(0)]);
    }
    let Some(axis) = &j.axis else {
        return Err(source
            .error(l.joint.span(), "a prismatic joint needs an axis")
            .help("for example axis = [-1, 0]"));
    };
    let ax = lw.vec2(&j.axis, param_scope, [1, 0])?;
    let vals = param_values(params, lw.arena);
    let (x, y) = (lw.arena.eval(ax[0], &vals), lw.arena.eval(ax[1], &vals));
    if ((x * x + y * y).sqrt() - 1.0).abs() > 1e-12 {
        return Err(source
            .error(axis.span(), "a prismatic axis must be a unit vector")
            .help("for example axis = [-1, 0]"));
    }
    Ok(ax)
}

/// Kinematic loops: every frame's parent chain must reach the base.
fn check_no_loops(source: &Source, file: &schema::File, links: &[Link]) -> Result<(), Diagnostic> {
    for (i, l) in file.links.iter().enumerate() {
        let mut seen = HashSet::new();
        let mut f = i + 1;
        while f != 0 {
            if !seen.insert(f) {
                return Err(source
                    .error(
                        l.get_ref().parent.span(),
                        format!(
                            "kinematic loop: link `{}` is its own ancestor",
                            l.get_ref().name.get_ref()
                        ),
                    )
                    .help(
                        "links form a tree hanging from the base; closed chains are not supported",
                    ));
            }
            f = links[f - 1].parent;
        }
    }
    Ok(())
}

/// The parameters' default values, indexed by symbol.
fn param_values(params: &[Param], arena: &Arena) -> Vec<f64> {
    let mut vals = vec![0.0; arena.symbols().len()];
    for p in params {
        vals[arena.symbol_index(p.sym).unwrap() as usize] = p.value;
    }
    vals
}

/// What the points are lowered in: the file, the parameters (with their default values, by
/// symbol) and the frames by name.
struct PointInputs<'a> {
    file: &'a schema::File,
    params: &'a [Param],
    frame_names: &'a [(String, usize)],
    vals: Vec<f64>,
}

/// `[[masses]]`, `[[bodies]]` and `[[points]]`: the points (masses first, then bodies' centres,
/// then massless points) and the bodies' inertias.
fn lower_points(
    lw: &mut Lowerer<'_>,
    file: &schema::File,
    params: &[Param],
    param_scope: &mut MapScope,
    frame_names: &[(String, usize)],
    urdf: Option<&crate::urdf::PlanarRobot>,
) -> Result<(Vec<PointDef>, Vec<BodyDef>), Diagnostic> {
    let source = lw.source;
    let inputs = PointInputs {
        file,
        params,
        frame_names,
        vals: param_values(params, lw.arena),
    };
    let mut points = lower_masses(lw, &inputs, param_scope)?;
    let mut bodies = lower_bodies(lw, &inputs, param_scope, &mut points)?;
    if let Some(robot) = urdf {
        for i in &robot.inertials {
            let name = format!("{}_com", i.link.name);
            lw.declare_urdf(&name, i.link.span.clone(), "body (a link's centre of mass)")?;
            let frame = frame_names
                .iter()
                .find(|(n, _)| *n == i.link.name)
                .map_or(0, |(_, f)| *f);
            let at = [lw.arena.num(i.at[0]), lw.arena.num(i.at[1])];
            let mass = lw.arena.num(i.mass);
            let inertia = lw.arena.num(i.inertia);
            bodies.push(BodyDef {
                name: name.clone(),
                point: points.len(),
                frame,
                inertia,
            });
            points.push(PointDef {
                name,
                frame,
                at,
                mass: Some(mass),
            });
        }
    }
    if points.is_empty() {
        if let Some(robot) = urdf {
            return Err(robot
                .source
                .error(0..1, "the URDF file has no link with a mass (<inertial>)")
                .help("give at least one link an <inertial> with a positive mass"));
        }
        return Err(source
            .error(0..1, "the model has no point masses")
            .help("add at least one [[masses]] or [[bodies]] entry"));
    }
    for p in &file.points {
        let p = p.get_ref();
        lw.declare(&p.name, "point")?;
        let frame = *find(source, frame_names, &p.link, "link")?;
        let at = lw.vec2(&p.at, &mut *param_scope, [0, 0])?;
        points.push(PointDef {
            name: p.name.get_ref().clone(),
            frame,
            at,
            mass: None,
        });
    }
    Ok((points, bodies))
}

/// `[[masses]]`: point masses, each positive.
fn lower_masses(
    lw: &mut Lowerer<'_>,
    inputs: &PointInputs<'_>,
    param_scope: &mut MapScope,
) -> Result<Vec<PointDef>, Diagnostic> {
    let source = lw.source;
    let mut points = Vec::new();
    for m in &inputs.file.masses {
        let m = m.get_ref();
        lw.declare(&m.name, "mass")?;
        let frame = *find(source, inputs.frame_names, &m.link, "link")?;
        let at = lw.vec2(&m.at, &mut *param_scope, [0, 0])?;
        let mass = lw.expr(&m.mass, &mut *param_scope)?;
        let mv = lw.arena.eval(mass, &inputs.vals);
        if !(mv > 0.0 && mv.is_finite()) {
            return Err(source
                .error(
                    m.mass.span(),
                    format!(
                        "mass `{}` must be positive, evaluates to {mv}",
                        m.name.get_ref()
                    ),
                )
                .help("a point mass is greater than zero; massless points go in [[points]]"));
        }
        points.push(PointDef {
            name: m.name.get_ref().clone(),
            frame,
            at,
            mass: Some(mass),
        });
    }
    Ok(points)
}

/// The physical dimensions of the parameters (by symbol index), from their units.
struct ParamDims(HashMap<u32, crate::units::Dim>);

impl ParamDims {
    fn new(params: &[Param], arena: &Arena) -> ParamDims {
        ParamDims(
            params
                .iter()
                .filter_map(|p| {
                    let d = crate::units::parse_unit(&p.unit)?;
                    Some((arena.symbol_index(p.sym)?, d))
                })
                .collect(),
        )
    }

    /// Refuses `e` (written as `v`, which is `what`) unless it is in dimension `want`.
    fn check(
        &self,
        source: &Source,
        arena: &Arena,
        (v, e): (&SExpr, ExprId),
        want: crate::units::Dim,
        what: &str,
    ) -> Result<(), Diagnostic> {
        let found = crate::units::dimension(arena, e, &|s| self.0.get(&s).copied());
        let problem = match found {
            Ok(Some(d)) if d != want => Some(format!("it is in {}", d.text())),
            Ok(_) => None,
            Err(why) => Some(why),
        };
        match problem {
            None => Ok(()),
            Some(why) => Err(source
                .error(
                    v.span(),
                    format!("{what} must be in {}, but {why}", want.text()),
                )
                .help("units come from the parameters' `unit` fields")),
        }
    }
}

/// `[[bodies]]`: rigid bodies, each also a point mass at its centre (pushed onto `points`),
/// with a positive mass and a moment of inertia of at least zero, in the right units.
fn lower_bodies(
    lw: &mut Lowerer<'_>,
    inputs: &PointInputs<'_>,
    param_scope: &mut MapScope,
    points: &mut Vec<PointDef>,
) -> Result<Vec<BodyDef>, Diagnostic> {
    let source = lw.source;
    let dims = ParamDims::new(inputs.params, lw.arena);
    let mut bodies = Vec::new();
    for b in &inputs.file.bodies {
        let b = b.get_ref();
        lw.declare(&b.name, "body")?;
        let frame = *find(source, inputs.frame_names, &b.link, "link")?;
        let at = lw.vec2(&b.at, &mut *param_scope, [0, 0])?;
        if let Some(list) = &b.at {
            for (v, e) in list.get_ref().iter().zip(at) {
                dims.check(
                    source,
                    lw.arena,
                    (v, e),
                    crate::units::Dim::LENGTH,
                    "the centre of mass",
                )?;
            }
        }
        let mass = lw.expr(&b.mass, &mut *param_scope)?;
        let inertia = lw.expr(&b.inertia, &mut *param_scope)?;
        let mv = lw.arena.eval(mass, &inputs.vals);
        if !(mv > 0.0 && mv.is_finite()) {
            return Err(source
                .error(
                    b.mass.span(),
                    format!(
                        "the mass of body `{}` must be positive, evaluates to {mv}",
                        b.name.get_ref()
                    ),
                )
                .help("a body's mass is greater than zero"));
        }
        let iv = lw.arena.eval(inertia, &inputs.vals);
        if !(iv >= 0.0 && iv.is_finite()) {
            return Err(source
                .error(b.inertia.span(), format!("the moment of inertia of body `{}` must be zero or positive, evaluates to {iv}", b.name.get_ref()))
                .help("the moment of inertia about the centre of mass is at least zero (zero: a point mass)"));
        }
        dims.check(
            source,
            lw.arena,
            (&b.mass, mass),
            crate::units::Dim::MASS,
            "a body's mass",
        )?;
        dims.check(
            source,
            lw.arena,
            (&b.inertia, inertia),
            crate::units::Dim::INERTIA,
            "a moment of inertia",
        )?;
        bodies.push(BodyDef {
            name: b.name.get_ref().clone(),
            point: points.len(),
            frame,
            inertia,
        });
        points.push(PointDef {
            name: b.name.get_ref().clone(),
            frame,
            at,
            mass: Some(mass),
        });
    }
    Ok(bodies)
}

/// The names a phase is lowered against: the joints and the points and actuators by name.
struct PhaseNames<'a> {
    param_scope: &'a MapScope,
    joints: &'a [Joint],
    joint_names: &'a [(String, usize)],
    point_names: &'a [(String, usize)],
    actuator_names: &'a [(String, usize)],
}

/// The `[phases]` tables: coordinates, anchor (pin, centre of mass or base), inputs and
/// the joints' bindings.
fn lower_phases(
    lw: &mut Lowerer<'_>,
    file: &schema::File,
    names: &PhaseNames<'_>,
) -> Result<Vec<Phase>, Diagnostic> {
    let source = lw.source;
    let mut phases = Vec::new();
    for (pi, (pname, phase)) in file.phases.iter().enumerate() {
        lw.declare(pname, "phase")?;
        crate::names::check_module_name(source, pname, "phase")?;
        let ph = phase.get_ref();
        let (coords, mut scope) = phase_coordinates(lw, (pi, pname), ph, names.param_scope)?;
        let anchor = phase_anchor(source, pname, ph, &coords.names, names.point_names)?;
        let mut inputs = Vec::new();
        for i in &ph.inputs {
            let a = *find(source, names.actuator_names, i, "actuator")?;
            if inputs.contains(&a) {
                return Err(
                    source.error(i.span(), format!("input `{}` is listed twice", i.get_ref()))
                );
            }
            inputs.push(a);
        }
        let bindings = phase_bindings(lw, pname, ph, names, &mut scope)?;
        phases.push(Phase {
            name: pname.get_ref().clone(),
            coords: coords.names,
            coord_syms: coords.syms,
            vel_syms: coords.vels,
            anchor,
            inputs,
            bindings,
            span: pname.span(),
        });
    }
    if file.phases.is_empty() {
        return Err(source
            .error(0..1, "the model has no phases")
            .help("add a [phases.NAME] table"));
    }
    Ok(phases)
}

/// A phase's coordinates: names, coordinate symbols and velocity symbols.
struct Coordinates {
    names: Vec<String>,
    syms: Vec<ExprId>,
    vels: Vec<ExprId>,
}

/// Phase `pi`'s coordinates (distinct, not named like anything else) and the scope of its
/// expressions (the parameters and the coordinates).
fn phase_coordinates(
    lw: &mut Lowerer<'_>,
    (pi, pname): (usize, &SStr),
    ph: &schema::Phase,
    param_scope: &MapScope,
) -> Result<(Coordinates, MapScope), Diagnostic> {
    let source = lw.source;
    let mut coords = Coordinates {
        names: Vec::new(),
        syms: Vec::new(),
        vels: Vec::new(),
    };
    let mut scope = MapScope {
        names: param_scope.names.clone(),
    };
    for c in ph.coordinates.get_ref() {
        check_identifier(source, c, "coordinate")?;
        if coords.names.contains(c.get_ref()) {
            return Err(source.error(
                c.span(),
                format!("coordinate `{}` is listed twice", c.get_ref()),
            ));
        }
        if let Some((_, what)) = lw.names.get(c.get_ref()) {
            return Err(source
                .error(
                    c.span(),
                    format!("coordinate `{}` has the name of a {what}", c.get_ref()),
                )
                .help("coordinates may repeat across phases but not reuse other names"));
        }
        let index = coords.names.len();
        symbol_room(source, lw.arena, c, 2)?;
        let sym = lw.arena.symbol(
            &format!("{}.q.{}", pname.get_ref(), c.get_ref()),
            c.get_ref(),
            SymbolKind::Coord { phase: pi, index },
        );
        let vel = lw.arena.symbol(
            &format!("{}.qd.{}", pname.get_ref(), c.get_ref()),
            &format!("{}_dot", c.get_ref()),
            SymbolKind::Velocity { phase: pi, index },
        );
        scope.names.push((c.get_ref().clone(), sym));
        coords.names.push(c.get_ref().clone());
        coords.syms.push(sym);
        coords.vels.push(vel);
    }
    if coords.names.is_empty() {
        return Err(source.error(
            ph.coordinates.span(),
            "a phase needs at least one coordinate",
        ));
    }
    Ok((coords, scope))
}

/// Exactly one of the phase's `pin`, `com` and `base_position`.
fn phase_anchor(
    source: &Source,
    pname: &SStr,
    ph: &schema::Phase,
    coords: &[String],
    point_names: &[(String, usize)],
) -> Result<Anchor, Diagnostic> {
    let coord_list: Vec<(String, usize)> = coords
        .iter()
        .enumerate()
        .map(|(i, c)| (c.clone(), i))
        .collect();
    let pair = |v: &toml::Spanned<Vec<SStr>>| -> Result<[usize; 2], Diagnostic> {
        if v.get_ref().len() != 2 {
            return Err(source.error(v.span(), "expected two coordinate names [x, y]"));
        }
        Ok([
            *find(source, &coord_list, &v.get_ref()[0], "coordinate")?,
            *find(source, &coord_list, &v.get_ref()[1], "coordinate")?,
        ])
    };
    match (&ph.pin, &ph.com, &ph.base_position) {
        (Some(pin), None, None) => Ok(Anchor::Pin(*find(source, point_names, pin, "point")?)),
        (None, Some(com), None) => Ok(Anchor::Com(pair(com)?)),
        (None, None, Some(base)) => Ok(Anchor::Base(pair(base)?)),
        _ => Err(source
            .error(pname.span(), format!("phase `{}` must set exactly one of pin, com and base_position", pname.get_ref()))
            .help("pin = \"ankle1\" pins a point at the origin; com = [\"x_cm\", \"y_cm\"] or base_position = [\"x\", \"y\"] makes the robot free")),
    }
}

/// Every joint variable's binding in the phase's coordinates (0 for a fixed joint without).
fn phase_bindings(
    lw: &mut Lowerer<'_>,
    pname: &SStr,
    ph: &schema::Phase,
    names: &PhaseNames<'_>,
    scope: &mut MapScope,
) -> Result<Vec<ExprId>, Diagnostic> {
    let source = lw.source;
    let joints = names.joints;
    let mut bindings: Vec<Option<ExprId>> = vec![None; joints.len()];
    for (jname, e) in ph.joints.get_ref() {
        let j = *find(source, names.joint_names, jname, "joint")?;
        let b = lw.expr(e, scope)?;
        bindings[j] = Some(b);
    }
    // a fixed joint's variable is never used: it needs no binding
    for (j, b) in joints.iter().zip(bindings.iter_mut()) {
        if b.is_none() && j.kind == JointKind::Fixed {
            *b = Some(lw.arena.int(0));
        }
    }
    let missing: Vec<&str> = joints
        .iter()
        .zip(&bindings)
        .filter(|(_, b)| b.is_none())
        .map(|(j, _)| j.name.as_str())
        .collect();
    if !missing.is_empty() {
        return Err(source
            .error(ph.joints.span(), format!("phase `{}` does not say where these joints are: {}", pname.get_ref(), missing.join(", ")))
            .help("give every joint variable an expression in the phase's coordinates, e.g. leg_angle1 = \"q1\""));
    }
    Ok(bindings.into_iter().flatten().collect())
}

/// The `[events]` tables: guards, directions, the links swapped and the conservation laws.
fn lower_events(
    lw: &mut Lowerer<'_>,
    file: &schema::File,
    phases: &[Phase],
    frame_names: &[(String, usize)],
    points: &[PointDef],
    point_names: &[(String, usize)],
) -> Result<Vec<Event>, Diagnostic> {
    let source = lw.source;
    let phase_names: Vec<(String, usize)> = phases
        .iter()
        .enumerate()
        .map(|(i, p)| (p.name.clone(), i))
        .collect();
    let mut events = Vec::new();
    for (ename, ev) in &file.events {
        lw.declare(ename, "event")?;
        crate::names::check_module_name(source, ename, "event")?;
        let e = ev.get_ref();
        let from = *find(source, &phase_names, &e.from, "phase")?;
        let to = *find(source, &phase_names, &e.to, "phase")?;
        let direction = match e.direction.get_ref().as_str() {
            "rising" => Direction::Rising,
            "falling" => Direction::Falling,
            "either" => Direction::Either,
            other => {
                return Err(source
                    .error(e.direction.span(), format!("unknown direction `{other}`"))
                    .help("directions are rising, falling and either"))
            }
        };
        let guard = expr_text(source, &e.guard)?;
        let frame_map = event_swaps(source, e, frame_names, points)?;
        let laws = e
            .conserve
            .iter()
            .map(|law| conserved_law(source, law, frame_names, point_names))
            .collect::<Result<Vec<Law>, Diagnostic>>()?;
        if !laws.is_empty() && laws.len() != phases[to].coords.len() {
            return Err(source
                .error(ename.span(), format!("event `{}` conserves {} quantities but phase `{}` has {} velocities to find", ename.get_ref(), laws.len(), phases[to].name, phases[to].coords.len()))
                .help("an impact needs one conservation law per coordinate of the phase after it"));
        }
        events.push(Event {
            name: ename.get_ref().clone(),
            from,
            to,
            guard_text: guard.text.to_string(),
            guard_offset: guard.offset,
            direction,
            frame_map,
            laws,
            span: ename.span(),
        });
    }

    Ok(events)
}

/// The event's frame map from its `swap` pairs: two different links (not the base), each
/// in one pair, carrying the same points and masses.
fn event_swaps(
    source: &Source,
    e: &schema::Event,
    frame_names: &[(String, usize)],
    points: &[PointDef],
) -> Result<Vec<usize>, Diagnostic> {
    let mut frame_map: Vec<usize> = (0..frame_names.len()).collect();
    for pair in &e.swap {
        let list = pair.get_ref();
        if list.len() != 2 {
            return Err(source
                .error(pair.span(), "a swap names two links")
                .help("for example [\"thigh1\", \"thigh2\"]"));
        }
        let a = *find(source, frame_names, &list[0], "link")?;
        let b = *find(source, frame_names, &list[1], "link")?;
        if let Some(base) = [a, b].iter().position(|&f| f == 0) {
            return Err(source
                .error(list[base].span(), format!("`{}` is the base, which cannot swap", list[base].get_ref()))
                .help("a swap exchanges the roles of two links, e.g. [\"thigh1\", \"thigh2\"]; the base stays the base"));
        }
        if a == b || frame_map[a] != a || frame_map[b] != b {
            return Err(source.error(
                pair.span(),
                "each link may appear in one swap only, with a different link",
            ));
        }
        let pts = |f: usize| points.iter().filter(|p| p.frame == f).count();
        let ms = |f: usize| {
            points
                .iter()
                .filter(|p| p.frame == f && p.mass.is_some())
                .count()
        };
        if pts(a) != pts(b) || ms(a) != ms(b) {
            return Err(source
                .error(pair.span(), format!("links `{}` and `{}` carry different points or masses and cannot swap roles", list[0].get_ref(), list[1].get_ref()))
                .help("swapped links must carry the same number of masses and points, declared in the same order"));
        }
        frame_map[a] = b;
        frame_map[b] = a;
    }
    Ok(frame_map)
}

/// A conservation law's `of`: every link (`"all"`, `None`) or the listed ones.
fn law_frames(
    source: &Source,
    l: &schema::Law,
    frame_names: &[(String, usize)],
) -> Result<Option<Vec<usize>>, Diagnostic> {
    let items = match l.of.get_ref() {
        toml::Value::String(s) if s == "all" => return Ok(None),
        toml::Value::Array(items) => items,
        _ => return Err(source.error(l.of.span(), "`of` is \"all\" or a list of link names")),
    };
    let mut fs = Vec::new();
    for it in items {
        let Some(n) = it.as_str() else {
            return Err(source.error(l.of.span(), "`of` lists link names"));
        };
        let Some((_, f)) = frame_names.iter().find(|(fname, _)| fname == n) else {
            return Err(source
                .error(l.of.span(), format!("unknown link `{n}`"))
                .help(format!(
                    "known links: {}",
                    frame_names
                        .iter()
                        .map(|f| f.0.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
        };
        fs.push(*f);
    }
    if fs.is_empty() {
        return Err(source
            .error(
                l.of.span(),
                "`of` lists no links: the law would conserve nothing",
            )
            .help("write of = \"all\" or name links that carry point masses"));
    }
    Ok(Some(fs))
}

/// One `[[events.NAME.conserve]]` entry: an angular momentum about a point or a linear
/// momentum along two points, of some links.
fn conserved_law(
    source: &Source,
    law: &toml::Spanned<schema::Law>,
    frame_names: &[(String, usize)],
    point_names: &[(String, usize)],
) -> Result<Law, Diagnostic> {
    let l = law.get_ref();
    let frames = law_frames(source, l, frame_names)?;
    match l.quantity.get_ref().as_str() {
        "angular_momentum" => {
            let Some(about) = &l.about else {
                return Err(
                    source.error(law.span(), "an angular momentum needs `about = \"point\"`")
                );
            };
            Ok(Law::AngularMomentum {
                frames,
                about: *find(source, point_names, about, "point")?,
            })
        }
        "linear_momentum" => {
            let Some(along) = &l.along else {
                return Err(source.error(
                    law.span(),
                    "a linear momentum needs `along = [\"from_point\", \"to_point\"]`",
                ));
            };
            if along.get_ref().len() != 2 {
                return Err(source.error(along.span(), "`along` names two points"));
            }
            let p0 = *find(source, point_names, &along.get_ref()[0], "point")?;
            let p1 = *find(source, point_names, &along.get_ref()[1], "point")?;
            if p0 == p1 {
                return Err(source
                    .error(
                        along.get_ref()[1].span(),
                        format!(
                            "`along` names `{}` twice: a direction needs two different points",
                            along.get_ref()[1].get_ref()
                        ),
                    )
                    .help("for example along = [\"ankle2\", \"hip\"]"));
            }
            Ok(Law::LinearMomentum {
                frames,
                along: [p0, p1],
            })
        }
        other => Err(source
            .error(
                l.quantity.span(),
                format!("unknown conserved quantity `{other}`"),
            )
            .help("quantities are angular_momentum and linear_momentum")),
    }
}

/// `[parameters]`: named, finite values with plain units (masses and lengths positive),
/// and the scope of their names.
fn lower_params(
    lw: &mut Lowerer<'_>,
    file: &schema::File,
) -> Result<(Vec<Param>, MapScope), Diagnostic> {
    let source = lw.source;
    let mut params = Vec::new();
    let mut param_scope = MapScope { names: vec![] };
    for (key, decl) in &file.parameters {
        lw.declare(key, "parameter")?;
        let (v, unit) = param_value(source, key, decl)?;
        symbol_room(source, lw.arena, key, 1)?;
        let sym = lw.arena.symbol(
            &format!("param.{}", key.get_ref()),
            key.get_ref(),
            SymbolKind::Param(params.len()),
        );
        param_scope.names.push((key.get_ref().clone(), sym));
        params.push(Param {
            name: key.get_ref().clone(),
            value: v,
            unit,
            description: decl.get_ref().description.clone().unwrap_or_default(),
            sym,
        });
    }
    Ok((params, param_scope))
}

/// A parameter's value and unit, checked.
fn param_value(
    source: &Source,
    key: &SStr,
    decl: &toml::Spanned<schema::Parameter>,
) -> Result<(f64, String), Diagnostic> {
    let Some(value) = &decl.get_ref().value else {
        return Err(source
            .error(
                decl.span(),
                format!("parameter `{}` has no value", key.get_ref()),
            )
            .help(format!(
                "write {} = {{ value = 1.0, unit = \"kg\" }}",
                key.get_ref()
            )));
    };
    let v = match value.get_ref() {
        toml::Value::Float(f) => *f,
        toml::Value::Integer(i) => *i as f64,
        _ => {
            return Err(source
                .error(value.span(), "a parameter value must be a number")
                .help("for example value = 0.5"))
        }
    };
    let unit = decl.get_ref().unit.clone().unwrap_or_default();
    if unit.len() > 32
        || !unit
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "/^*._- ()".contains(c))
    {
        return Err(source
            .error(
                decl.span(),
                format!("unit of parameter `{}` is not a plain unit", key.get_ref()),
            )
            .help(
                "units use letters, digits and / ^ * . _ - ( ), e.g. \"kg\", \"N/m\" or \"m/s^2\"",
            ));
    }
    if !v.is_finite() {
        return Err(source.error(value.span(), "a parameter value must be finite"));
    }
    if (unit == "kg" || unit == "m") && v <= 0.0 {
        let what = if unit == "kg" { "mass" } else { "length" };
        return Err(source
            .error(
                value.span(),
                format!("{what} `{}` must be positive, found {v}", key.get_ref()),
            )
            .help(format!("a {what} in {unit} is greater than zero")));
    }
    Ok((v, unit))
}

/// `[[springs]]`, each on a revolute or prismatic joint.
fn lower_springs(
    lw: &mut Lowerer<'_>,
    file: &schema::File,
    (joints, joint_names): (&[Joint], &[(String, usize)]),
    param_scope: &mut MapScope,
) -> Result<Vec<Spring>, Diagnostic> {
    let source = lw.source;
    let mut springs = Vec::new();
    for s in &file.springs {
        let s = s.get_ref();
        lw.declare(&s.name, "spring")?;
        let joint = *find(source, joint_names, &s.joint, "joint")?;
        if joints[joint].kind == JointKind::Fixed {
            return Err(source.error(
                s.joint.span(),
                "a spring needs a revolute or prismatic joint",
            ));
        }
        let stiffness = lw.expr(&s.stiffness, &mut *param_scope)?;
        let rest = lw.expr(&s.rest_length, &mut *param_scope)?;
        springs.push(Spring {
            name: s.name.get_ref().clone(),
            joint,
            stiffness,
            rest,
        });
    }
    Ok(springs)
}

/// `[[actuators]]`: torques and forces acting on an expression of the joint variables.
fn lower_actuators(
    lw: &mut Lowerer<'_>,
    file: &schema::File,
    joint_scope: &mut MapScope,
) -> Result<Vec<Actuator>, Diagnostic> {
    let source = lw.source;
    let mut actuators = Vec::new();
    for a in &file.actuators {
        let a = a.get_ref();
        lw.declare(&a.name, "actuator")?;
        if !matches!(a.kind.get_ref().as_str(), "torque" | "force") {
            return Err(source
                .error(
                    a.kind.span(),
                    format!("unknown actuator kind `{}`", a.kind.get_ref()),
                )
                .help("actuator kinds are torque and force"));
        }
        let acts_on = lw.expr(&a.acts_on, &mut *joint_scope)?;
        let limit = match &a.limit {
            Some(l) if !(l.get_ref().is_finite() && *l.get_ref() > 0.0) => {
                return Err(source
                    .error(
                        l.span(),
                        format!("an actuator's limit must be positive and finite, found {}", l.get_ref()),
                    )
                    .help("the largest |u| it can give, in N m for a torque and N for a force; leave it out for no limit"))
            }
            Some(l) => *l.get_ref(),
            None => f64::INFINITY,
        };
        actuators.push(Actuator {
            name: a.name.get_ref().clone(),
            kind: a.kind.get_ref().clone(),
            acts_on,
            limit,
            description: a.description.clone().unwrap_or_default(),
        });
    }
    Ok(actuators)
}

/// Parses and validates a model file's text.
pub fn lower(source: &Source, name: &str, arena: &mut Arena) -> Result<Model, Diagnostic> {
    let file: schema::File = toml::from_str(&source.text).map_err(|e| {
        let span = e.span().unwrap_or(0..1);
        source
            .error(span, format!("invalid model file: {}", e.message()))
            .help("see model/README.md for the schema")
    })?;
    let urdf = match &file.urdf {
        Some(section) => Some(load_urdf(source, &file, section)?),
        None => None,
    };
    let mut lw = Lowerer {
        source,
        arena,
        names: HashMap::new(),
        urdf: urdf.as_ref().map(|r| (&r.source, HashSet::new())),
        defaults: Vec::new(),
    };

    let (params, mut param_scope) = lower_params(&mut lw, &file)?;
    lw.defaults = params.iter().map(|p| p.value).collect();
    let gravity = lw.expr(&file.model.gravity, &mut param_scope)?;
    let backend = match &file.model.backend {
        None => Backend::Auto,
        Some(b) => match b.get_ref().as_str() {
            "auto" => Backend::Auto,
            "expanded" => Backend::Expanded,
            "recursive" => Backend::Recursive,
            other => {
                return Err(source
                    .error(b.span(), format!("unknown backend `{other}`"))
                    .help("write \"auto\" (the default), \"expanded\" or \"recursive\""))
            }
        },
    };

    // frames
    let LinksLowered {
        frame_names,
        links,
        joints,
        mut joint_scope,
        remap,
    } = match &urdf {
        Some(robot) => lower_urdf_links(&mut lw, robot, &param_scope)?,
        None => lower_links(&mut lw, &file, &params, &mut param_scope)?,
    };

    // points, masses and bodies
    let (points, bodies) = lower_points(
        &mut lw,
        &file,
        &params,
        &mut param_scope,
        &frame_names,
        urdf.as_ref(),
    )?;
    let point_names: Vec<(String, usize)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| (p.name.clone(), i))
        .collect();
    let joint_names: Vec<(String, usize)> = joints
        .iter()
        .enumerate()
        .map(|(i, j)| (j.name.clone(), i))
        .collect();

    let mut springs = lower_springs(&mut lw, &file, (&joints, &joint_names), &mut param_scope)?;
    let mut actuators = lower_actuators(&mut lw, &file, &mut joint_scope)?;
    let actuator_names: Vec<(String, usize)> = actuators
        .iter()
        .enumerate()
        .map(|(i, a)| (a.name.clone(), i))
        .collect();

    // phases
    let phase_names = PhaseNames {
        param_scope: &param_scope,
        joints: &joints,
        joint_names: &joint_names,
        point_names: &point_names,
        actuator_names: &actuator_names,
    };
    let mut phases = lower_phases(&mut lw, &file, &phase_names)?;
    apply_remap(
        lw.arena,
        (&joints, &remap),
        &mut phases,
        &mut springs,
        &mut actuators,
    );

    // events
    let events = lower_events(&mut lw, &file, &phases, &frame_names, &points, &point_names)?;

    let robot = match &file.robot {
        Some(section) => {
            let actuator_names: Vec<&str> = actuators.iter().map(|a| a.name.as_str()).collect();
            let scope = crate::robot::RobotScope {
                source,
                params: &params,
                param_scope: &param_scope,
                phases: &phases,
                events: &events,
                points: &points,
                actuator_names: &actuator_names,
            };
            Some(crate::robot::lower_robot(&scope, section, lw.arena)?)
        }
        None => None,
    };
    Ok(Model {
        name: name.to_string(),
        file: source.path.clone(),
        description: file.model.description.clone().unwrap_or_default(),
        params,
        gravity,
        backend,
        base_name: frame_names[0].0.clone(),
        links,
        joints,
        points,
        bodies,
        springs,
        actuators,
        phases,
        events,
        robot,
        source: source.clone(),
        urdf: urdf.map(|r| r.source.path),
    })
}

/// Reads the `[urdf]` table's file, refusing the tables whose content it replaces.
fn load_urdf(
    source: &Source,
    file: &schema::File,
    section: &toml::Spanned<schema::UrdfSection>,
) -> Result<crate::urdf::PlanarRobot, Diagnostic> {
    let s = section.get_ref();
    let replaced: [(&str, Option<Range<usize>>); 4] = [
        ("[base]", file.base.as_ref().map(|b| b.name.span())),
        ("[[links]]", file.links.first().map(|l| l.span())),
        ("[[masses]]", file.masses.first().map(|m| m.span())),
        ("[[bodies]]", file.bodies.first().map(|b| b.span())),
    ];
    for (table, span) in replaced {
        if let Some(span) = span {
            return Err(source
                .error(span, format!("{table} comes from the URDF file named in [urdf]: a model takes its links, joints, masses and inertias from one place"))
                .help("leave this table out, or the [urdf] table"));
        }
    }
    let plane = crate::urdf::Plane::parse(s.plane.get_ref()).ok_or_else(|| {
        source
            .error(s.plane.span(), format!("unknown plane `{}`", s.plane.get_ref().escape_debug()))
            .help("a plane names two URDF axes, stride's x (horizontal) then its y (up, against gravity): \"xz\", \"zx\", \"xy\", \"yx\", \"yz\" or \"zy\"")
    })?;
    crate::urdf::load(source, (s.file.get_ref(), s.file.span()), plane)
}

/// Carries the model file's joint variables to the model's (see [`LinksLowered::remap`]):
/// each binding `b` becomes `offset + sign · b`, a spring's rest value likewise, and an
/// actuator's `acts_on` reads `v = sign · (variable − offset)`.
fn apply_remap(
    arena: &mut Arena,
    (joints, remap): (&[Joint], &[(Rational, i128)]),
    phases: &mut [Phase],
    springs: &mut [Spring],
    actuators: &mut [Actuator],
) {
    let to_model = |arena: &mut Arena, j: usize, e: ExprId| {
        let (offset, sign) = remap[j];
        let scaled = arena.scale(e, Rational::int(sign));
        let offset = arena.num(offset);
        arena.add(offset, scaled)
    };
    let moved: Vec<usize> = (0..joints.len())
        .filter(|&j| !(remap[j].0.is_zero() && remap[j].1 == 1))
        .collect();
    if moved.is_empty() {
        return;
    }
    for ph in phases.iter_mut() {
        for &j in &moved {
            ph.bindings[j] = to_model(arena, j, ph.bindings[j]);
        }
    }
    for s in springs.iter_mut() {
        if moved.contains(&s.joint) {
            s.rest = to_model(arena, s.joint, s.rest);
        }
    }
    let mut map = HashMap::new();
    for &j in &moved {
        let (offset, sign) = remap[j];
        let sym = joints[j].sym;
        let offset = arena.num(offset);
        let d = arena.sub(sym, offset);
        map.insert(sym, arena.scale(d, Rational::int(sign)));
    }
    for a in actuators.iter_mut() {
        a.acts_on = arena.substitute(a.acts_on, &map);
    }
}
