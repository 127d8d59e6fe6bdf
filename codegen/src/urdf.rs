//! Robots from URDF: a model file's `[urdf]` table takes the links, joints, masses and
//! inertias from a URDF file and projects them onto a plane (`model/README.md`, "`[urdf]`").
//!
//! This module reads the URDF (bounded in size and element counts), checks that every link,
//! joint and inertial lies in the plane, and returns its planar subset as exact numbers;
//! [`crate::lower`] turns that into the model's frames, joints and bodies. Every refusal is
//! a [`Diagnostic`] at the URDF file's line and column that names the element and the reason.

use crate::diagnostic::{Diagnostic, Source};
use crate::lower::JointKind;
use crate::rational::Rational;
use std::ops::Range;
use std::path::Path;

/// The largest URDF file read, in bytes.
pub const MAX_URDF_BYTES: u64 = 1 << 20;
/// The most `<link>` elements a URDF may have, and the most `<joint>` elements.
pub const MAX_URDF_ELEMENTS: usize = 128;
/// The most XML nodes (elements, attributes' owners, text) the parser builds.
const MAX_XML_NODES: u32 = 100_000;
/// The bound on a URDF number's numerator and denominator, as for the model file's numbers.
const MAX_CONSTANT: i128 = 1_000_000_000;

/// A plane named by two URDF axes: the first is stride's x (horizontal), the second stride's
/// y (up, against gravity). Its normal `n = e_first × e_second` is the axis about which
/// stride's angles turn counter-clockwise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Plane {
    /// URDF axis indices (0 = x, 1 = y, 2 = z) of stride's x and y.
    pub axes: [usize; 2],
    /// The URDF axis along the normal.
    pub normal_axis: usize,
    /// +1 if the normal is `+e_normal_axis`, −1 if it is `−e_normal_axis`.
    pub normal_sign: i128,
}

impl Plane {
    /// The plane named `name` (`"xz"`, `"zx"`, `"xy"`, `"yx"`, `"yz"` or `"zy"`).
    pub fn parse(name: &str) -> Option<Plane> {
        let axis = |c: u8| match c {
            b'x' => Some(0),
            b'y' => Some(1),
            b'z' => Some(2),
            _ => None,
        };
        let b = name.as_bytes();
        if b.len() != 2 {
            return None;
        }
        let (a0, a1) = (axis(b[0])?, axis(b[1])?);
        if a0 == a1 {
            return None;
        }
        let normal_axis = 3 - a0 - a1;
        // e_a0 × e_a1 = +e_c for the cyclic orders (x, y, z), (y, z, x), (z, x, y)
        let normal_sign = if (a0 + 1) % 3 == a1 { 1 } else { -1 };
        Some(Plane {
            axes: [a0, a1],
            normal_axis,
            normal_sign,
        })
    }

    fn axis_name(i: usize) -> char {
        ['x', 'y', 'z'][i]
    }

    /// The normal as text, e.g. `-y`.
    pub fn normal_text(&self) -> String {
        let sign = if self.normal_sign > 0 { "+" } else { "-" };
        format!("{sign}{}", Plane::axis_name(self.normal_axis))
    }
}

/// A name from the URDF with the byte range of its attribute value.
#[derive(Clone, Debug)]
pub struct Named {
    /// The name, a plain identifier.
    pub name: String,
    /// Its attribute value's byte range in the URDF file.
    pub span: Range<usize>,
}

/// A joint of the planar subset. Its stride joint variable is `offset + sign · q`, with `q`
/// the URDF joint's value: stride's revolute joints turn counter-clockwise about the normal
/// and start at the parent's angle, a URDF joint may turn the other way (axis `−n`) and
/// start from a rotated origin.
#[derive(Clone, Debug)]
pub struct PlanarJoint {
    /// The joint's name (its stride joint variable's name).
    pub name: Named,
    /// Revolute (URDF `revolute` and `continuous`), prismatic or fixed.
    pub kind: JointKind,
    /// The joint's origin in the parent link's frame, in the plane.
    pub at: [Rational; 2],
    /// Prismatic: the sliding direction in the plane (not normalized).
    pub axis: [Rational; 2],
    /// Fixed: the child frame's angle; revolute: the angle at `q = 0`.
    pub offset: Rational,
    /// Revolute: +1 for an axis along the normal, −1 against it; otherwise +1.
    pub sign: i128,
}

/// A link other than the root, with the joint that attaches it to its parent.
#[derive(Clone, Debug)]
pub struct PlanarLink {
    /// The link's name.
    pub name: Named,
    /// Its parent link's name.
    pub parent: String,
    /// The joint that has it as child.
    pub joint: PlanarJoint,
}

/// A link's `<inertial>`, projected: mass, centre of mass in the plane and the moment of
/// inertia about the normal.
#[derive(Clone, Debug)]
pub struct PlanarInertial {
    /// The link it belongs to.
    pub link: Named,
    /// Mass, kg.
    pub mass: Rational,
    /// Centre of mass in the link's frame, in the plane.
    pub at: [Rational; 2],
    /// Moment of inertia about the normal through the centre of mass, kg m².
    pub inertia: Rational,
}

/// The planar subset of a URDF file.
#[derive(Debug)]
pub struct PlanarRobot {
    /// The URDF file, as its path is shown in messages.
    pub source: Source,
    /// The root link (the one no joint has as its child): stride's base frame.
    pub root: Named,
    /// The other links, in file order.
    pub links: Vec<PlanarLink>,
    /// The links with a mass, in file order.
    pub inertials: Vec<PlanarInertial>,
}

/// Reads `file` (the `[urdf] file` value, at `file_span` of the model file `model`),
/// resolved relative to the model file's folder, and projects it onto `plane`.
pub fn load(
    model: &Source,
    (file, file_span): (&str, Range<usize>),
    plane: Plane,
) -> Result<PlanarRobot, Diagnostic> {
    let path = Path::new(&model.path)
        .parent()
        .unwrap_or(Path::new(""))
        .join(file);
    let shown = path.display().to_string();
    let cannot = |why: String| {
        model
            .error(
                file_span.clone(),
                format!("cannot read the URDF file `{shown}`: {why}"),
            )
            .help("`file` is a path relative to the model file's folder")
    };
    let len = std::fs::metadata(&path)
        .map_err(|e| cannot(e.to_string()))?
        .len();
    if len > MAX_URDF_BYTES {
        return Err(cannot(format!(
            "it has {len} bytes, more than the {MAX_URDF_BYTES} a URDF file may have"
        )));
    }
    let text = std::fs::read_to_string(&path).map_err(|e| cannot(e.to_string()))?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text).to_string();
    project(Source::new(shown, text), plane)
}

/// Projects the URDF text of `source` onto `plane`.
pub fn project(source: Source, plane: Plane) -> Result<PlanarRobot, Diagnostic> {
    let opt = roxmltree::ParsingOptions {
        allow_dtd: false,
        nodes_limit: MAX_XML_NODES,
    };
    let doc = roxmltree::Document::parse_with_options(&source.text, opt).map_err(|e| {
        let pos = e.pos();
        let offset = offset_of(&source.text, pos.row as usize, pos.col as usize);
        source
            .error(offset..offset + 1, format!("the URDF file is not well-formed XML: {e}"))
            .help("stride reads plain URDF (expand xacro files first: `xacro robot.urdf.xacro > robot.urdf`)")
    })?;
    let reader = Reader {
        source: &source,
        plane,
    };
    let (root, links, inertials) = reader.robot(&doc)?;
    Ok(PlanarRobot {
        source,
        root,
        links,
        inertials,
    })
}

/// Byte offset of a 1-based row and column (in characters).
fn offset_of(text: &str, row: usize, col: usize) -> usize {
    let mut offset = 0;
    for (i, line) in text.split_inclusive('\n').enumerate() {
        if i + 1 == row {
            let within: usize = line
                .chars()
                .take(col.saturating_sub(1))
                .map(char::len_utf8)
                .sum();
            return offset + within;
        }
        offset += line.len();
    }
    text.len()
}

struct Reader<'a> {
    source: &'a Source,
    plane: Plane,
}

type Node<'a, 'i> = roxmltree::Node<'a, 'i>;

impl Reader<'_> {
    fn error(&self, span: Range<usize>, message: String) -> Diagnostic {
        self.source.error(span, message)
    }

    /// The element's tag name, for messages.
    fn tag(node: Node<'_, '_>) -> String {
        let name = node.tag_name();
        match name.namespace() {
            Some(ns) => format!("{{{ns}}}{}", name.name()),
            None => name.name().to_string(),
        }
    }

    /// The value and value span of a required attribute.
    fn attr<'n>(
        &self,
        node: Node<'n, '_>,
        name: &str,
        what: &str,
    ) -> Result<(&'n str, Range<usize>), Diagnostic> {
        match node
            .attributes()
            .find(|a| a.name() == name && a.namespace().is_none())
        {
            Some(a) => Ok((a.value(), a.range_value())),
            None => Err(self.error(
                node.range(),
                format!("{what}: <{}> has no `{name}` attribute", Reader::tag(node)),
            )),
        }
    }

    fn opt_attr<'n>(&self, node: Node<'n, '_>, name: &str) -> Option<(&'n str, Range<usize>)> {
        node.attributes()
            .find(|a| a.name() == name && a.namespace().is_none())
            .map(|a| (a.value(), a.range_value()))
    }

    /// The element's child elements named `name`: none or one.
    fn child<'n, 'i>(
        &self,
        node: Node<'n, 'i>,
        name: &str,
        what: &str,
    ) -> Result<Option<Node<'n, 'i>>, Diagnostic> {
        let mut found = node
            .children()
            .filter(|c| c.is_element() && c.tag_name().name() == name);
        let first = found.next();
        if let Some(second) = found.next() {
            return Err(self.error(
                second.range(),
                format!("{what}: a second <{name}> (there may be one)"),
            ));
        }
        Ok(first)
    }

    /// An exact number, bounded as the model file's numbers are.
    fn number(&self, text: &str, span: Range<usize>, what: &str) -> Result<Rational, Diagnostic> {
        let t = text.trim();
        let (neg, digits) = match t.strip_prefix('-') {
            Some(rest) => (true, rest),
            None => (false, t.strip_prefix('+').unwrap_or(t)),
        };
        let q = if digits.contains('_') {
            None
        } else {
            Rational::parse_decimal(digits)
        };
        match q {
            Some(q) if q.numer().abs() <= MAX_CONSTANT && q.denom() <= MAX_CONSTANT => {
                Ok(if neg { -q } else { q })
            }
            Some(_) => Err(self
                .error(span, format!("{what}: the number `{t}` is too large or too precise to compute with exactly (numerator and denominator at most 10^9)"))
                .help("round it to at most 9 significant digits, e.g. 0.123456789 or 1.5707963")),
            None if t.parse::<f64>().is_ok_and(f64::is_finite) => Err(self
                .error(span, format!("{what}: the number `{t}` is too large or too precise to compute with exactly (numerator and denominator at most 10^9)"))
                .help("round it to at most 9 significant digits, e.g. 0.123456789 or 1.5707963")),
            None => Err(self
                .error(span, format!("{what}: `{}` is not a number", t.escape_debug()))
                .help("write decimal numbers such as 0.5, -1 or 1e-3")),
        }
    }

    /// Three numbers separated by spaces (`xyz`, `rpy`, `axis`).
    fn triple(
        &self,
        (text, span): (&str, Range<usize>),
        what: &str,
    ) -> Result<[Rational; 3], Diagnostic> {
        let parts: Vec<&str> = text.split_whitespace().collect();
        if parts.len() != 3 {
            return Err(self
                .error(
                    span,
                    format!(
                        "{what}: expected three numbers, found `{}`",
                        text.escape_debug()
                    ),
                )
                .help("for example xyz=\"0 0 -0.5\""));
        }
        let mut out = [Rational::int(0); 3];
        for (o, p) in out.iter_mut().zip(parts) {
            *o = self.number(p, span.clone(), what)?;
        }
        Ok(out)
    }

    /// A name attribute, which must be a plain identifier (it may become a Rust name).
    fn name(&self, node: Node<'_, '_>, what: &str) -> Result<Named, Diagnostic> {
        let (name, span) = self.attr(node, "name", what)?;
        let spanned = toml::Spanned::new(span.clone(), name.to_string());
        crate::lower::check_identifier(self.source, &spanned, what)?;
        Ok(Named {
            name: name.to_string(),
            span,
        })
    }

    /// An `<origin>` element's in-plane offset and its rotation about the normal; `who`
    /// names the element it belongs to.
    fn origin(
        &self,
        origin: Option<Node<'_, '_>>,
        who: &str,
    ) -> Result<([Rational; 2], Rational), Diagnostic> {
        let zero = Rational::int(0);
        let Some(origin) = origin else {
            return Ok(([zero; 2], zero));
        };
        let [a, b] = self.plane.axes;
        let c = self.plane.normal_axis;
        let mut at = [zero; 2];
        if let Some(xyz) = self.opt_attr(origin, "xyz") {
            let span = xyz.1.clone();
            let v = self.triple(xyz, who)?;
            if !v[c].is_zero() {
                return Err(self
                    .error(
                        span,
                        format!(
                            "{who}: its origin lies off the plane ({} = {}, along the normal)",
                            Plane::axis_name(c),
                            v[c]
                        ),
                    )
                    .help(format!(
                        "a planar model keeps every offset in the plane; set the {} component to 0",
                        Plane::axis_name(c)
                    )));
            }
            at = [v[a], v[b]];
        }
        let mut angle = zero;
        if let Some(rpy) = self.opt_attr(origin, "rpy") {
            let span = rpy.1.clone();
            let v = self.triple(rpy, who)?;
            if !v[a].is_zero() || !v[b].is_zero() {
                return Err(self
                    .error(span, format!("{who}: its origin turns out of the plane (rpy must turn about {} only)", Plane::axis_name(c)))
                    .help("a planar model's frames all keep the plane's normal; only the rpy component about the normal may be non-zero"));
            }
            angle = if self.plane.normal_sign > 0 {
                v[c]
            } else {
                -v[c]
            };
        }
        Ok((at, angle))
    }

    fn robot(
        &self,
        doc: &roxmltree::Document<'_>,
    ) -> Result<(Named, Vec<PlanarLink>, Vec<PlanarInertial>), Diagnostic> {
        let robot = doc.root_element();
        if robot.tag_name().name() != "robot" || robot.tag_name().namespace().is_some() {
            return Err(self.error(
                robot.range(),
                format!(
                    "the URDF's root element is <{}>, not <robot>",
                    Reader::tag(robot)
                ),
            ));
        }
        let mut link_nodes = Vec::new();
        let mut joint_nodes = Vec::new();
        for node in robot.children().filter(|n| n.is_element()) {
            let list = match (node.tag_name().namespace(), node.tag_name().name()) {
                (None, "link") => &mut link_nodes,
                (None, "joint") => &mut joint_nodes,
                // appearance, actuation and simulator settings: not part of the dynamics
                (None, "material" | "transmission" | "gazebo") => continue,
                _ => {
                    return Err(self
                        .error(node.range(), format!("unknown URDF element <{}> in <robot>", Reader::tag(node)))
                        .help("stride reads plain URDF: <link>, <joint>, and <material>, <transmission> and <gazebo>, which it skips; expand xacro files first"))
                }
            };
            if list.len() == MAX_URDF_ELEMENTS {
                return Err(self.error(
                    node.range(),
                    format!(
                        "more than {MAX_URDF_ELEMENTS} <{}> elements",
                        node.tag_name().name()
                    ),
                ));
            }
            list.push(node);
        }
        let links: Vec<Named> = link_nodes
            .iter()
            .map(|n| self.name(*n, "link"))
            .collect::<Result<_, _>>()?;
        for (i, l) in links.iter().enumerate() {
            if let Some(prev) = links[..i].iter().find(|p| p.name == l.name) {
                let (line, _) = self.source.line_col(prev.span.start);
                return Err(self.error(
                    l.span.clone(),
                    format!("link `{}` is declared twice (first at line {line})", l.name),
                ));
            }
        }
        // each link's joint (the one that has it as child), and its parent's name
        let mut joints: Vec<Option<(PlanarJoint, String)>> = vec![None; links.len()];
        let mut joint_names: Vec<Named> = Vec::new();
        for node in &joint_nodes {
            let name = self.name(*node, "joint")?;
            if let Some(prev) = joint_names.iter().find(|p| p.name == name.name) {
                let (line, _) = self.source.line_col(prev.span.start);
                return Err(self.error(
                    name.span.clone(),
                    format!(
                        "joint `{}` is declared twice (first at line {line})",
                        name.name
                    ),
                ));
            }
            joint_names.push(name.clone());
            let who = format!("joint `{}`", name.name);
            let link_ref = |tag: &str| -> Result<(usize, String), Diagnostic> {
                let Some(el) = self.child(*node, tag, &who)? else {
                    return Err(
                        self.error(node.range(), format!("{who} has no <{tag} link=\"…\"/>"))
                    );
                };
                let (l, span) = self.attr(el, "link", &who)?;
                match links.iter().position(|x| x.name == l) {
                    Some(i) => Ok((i, l.to_string())),
                    None => Err(self
                        .error(
                            span,
                            format!(
                                "{who}: its {tag} `{}` is not a link of this URDF",
                                l.escape_debug()
                            ),
                        )
                        .help(format!(
                            "links: {}",
                            links
                                .iter()
                                .map(|x| x.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ))),
                }
            };
            let (_, parent) = link_ref("parent")?;
            let (child, child_name) = link_ref("child")?;
            if joints[child].is_some() {
                return Err(self.error(
                    name.span.clone(),
                    format!(
                        "{who}: link `{child_name}` already has a parent joint (a URDF is a tree)"
                    ),
                ));
            }
            let joint = self.joint(*node, name, &who)?;
            joints[child] = Some((joint, parent));
        }
        let roots: Vec<usize> = (0..links.len()).filter(|&i| joints[i].is_none()).collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] => {
                return Err(self
                    .error(robot.range(), "the URDF has no root link: every link is some joint's child (a loop, or no links)".into())
                    .help("a URDF is a tree hanging from one root link, which becomes stride's base"))
            }
            [_, second, ..] => {
                return Err(self
                    .error(links[*second].span.clone(), format!("the URDF has more than one root link: `{}` and `{}` are no joint's child", links[roots[0]].name, links[*second].name))
                    .help("attach every link but one through a joint"))
            }
        };
        // a loop away from the root: some link's ancestors never reach it
        for (i, l) in links.iter().enumerate() {
            let mut seen = vec![false; links.len()];
            let mut at = i;
            while at != root {
                if seen[at] {
                    return Err(self.error(
                        l.span.clone(),
                        format!("link `{}` is its own ancestor (a kinematic loop)", l.name),
                    ));
                }
                seen[at] = true;
                let parent = &joints[at].as_ref().map(|j| j.1.clone()).unwrap_or_default();
                at = links.iter().position(|x| &x.name == parent).unwrap_or(root);
            }
        }
        let mut inertials = Vec::new();
        for (node, name) in link_nodes.iter().zip(&links) {
            if let Some(i) = self.inertial(*node, name)? {
                inertials.push(i);
            }
        }
        let planar = links
            .iter()
            .zip(joints)
            .filter_map(|(l, j)| {
                j.map(|(joint, parent)| PlanarLink {
                    name: l.clone(),
                    parent,
                    joint,
                })
            })
            .collect();
        Ok((links[root].clone(), planar, inertials))
    }

    /// A `<joint>`: its type, origin and axis, refused unless it moves in the plane.
    fn joint(&self, node: Node<'_, '_>, name: Named, who: &str) -> Result<PlanarJoint, Diagnostic> {
        let (ty, ty_span) = self.attr(node, "type", who)?;
        let kind = match ty {
            "revolute" | "continuous" => JointKind::Revolute,
            "prismatic" => JointKind::Prismatic,
            "fixed" => JointKind::Fixed,
            other => {
                return Err(self
                    .error(ty_span, format!("{who} is a `{}` joint, which does not move in a plane", other.escape_debug()))
                    .help("a planar model takes revolute and continuous joints about the plane's normal, prismatic joints in the plane, and fixed joints"))
            }
        };
        if let Some(mimic) = self.child(node, "mimic", who)? {
            return Err(self
                .error(mimic.range(), format!("{who} mimics another joint, which a planar model does not carry over"))
                .help("leave <mimic> out and bind the joint in each phase (`joints = { … }`) to the expression it follows"));
        }
        if let Some(dynamics) = self.child(node, "dynamics", who)? {
            for key in ["damping", "friction"] {
                if let Some(v) = self.opt_attr(dynamics, key) {
                    let span = v.1.clone();
                    if !self.number(v.0, v.1, who)?.is_zero() {
                        return Err(self
                            .error(span, format!("{who} has {key}, which stride's model does not have"))
                            .help(format!("the dynamics would differ from the URDF's; set {key}=\"0\" or leave it out")));
                    }
                }
            }
        }
        let (at, offset) = self.origin(self.child(node, "origin", who)?, who)?;
        let zero = Rational::int(0);
        let mut joint = PlanarJoint {
            name,
            kind,
            at,
            axis: [Rational::int(1), zero],
            offset,
            sign: 1,
        };
        if kind == JointKind::Fixed {
            return Ok(joint);
        }
        // the URDF default axis is (1, 0, 0)
        let (axis, axis_span) = match self.child(node, "axis", who)? {
            Some(el) => {
                let xyz = self.attr(el, "xyz", who)?;
                let span = xyz.1.clone();
                (self.triple(xyz, who)?, span)
            }
            None => ([Rational::int(1), zero, zero], node.range()),
        };
        let [a, b] = self.plane.axes;
        let c = self.plane.normal_axis;
        let n = self.plane.normal_text();
        match kind {
            JointKind::Revolute => {
                if !axis[a].is_zero() || !axis[b].is_zero() || axis[c].is_zero() {
                    return Err(self
                        .error(axis_span, format!("{who} turns about ({}, {}, {}), not about the plane's normal {n}: it moves out of the plane", axis[0], axis[1], axis[2]))
                        .help(format!("a planar model's revolute joints turn about the normal: axis xyz along {}", Plane::axis_name(c))));
                }
                joint.sign = if axis[c].is_negative() == (self.plane.normal_sign < 0) {
                    1
                } else {
                    -1
                };
            }
            _ => {
                if !axis[c].is_zero() {
                    return Err(self
                        .error(axis_span, format!("{who} slides along ({}, {}, {}), which leaves the plane ({} = {})", axis[0], axis[1], axis[2], Plane::axis_name(c), axis[c]))
                        .help(format!("a planar model's prismatic joints slide in the plane: set the {} component to 0", Plane::axis_name(c))));
                }
                if axis[a].is_zero() && axis[b].is_zero() {
                    return Err(self.error(axis_span, format!("{who} has a zero axis")));
                }
                if !offset.is_zero() {
                    return Err(self
                        .error(node.range(), format!("{who} is prismatic with a rotated origin (rpy), which stride's prismatic joints do not have: they slide without turning the child frame"))
                        .help("put the rotation on a fixed joint and a link before the prismatic joint, and give the prismatic joint the turned axis"));
                }
                joint.axis = [axis[a], axis[b]];
            }
        }
        Ok(joint)
    }

    /// A link's `<inertial>`, refused unless the body moves in the plane: its centre in the
    /// plane and no product of inertia coupling the normal with the plane.
    fn inertial(
        &self,
        node: Node<'_, '_>,
        link: &Named,
    ) -> Result<Option<PlanarInertial>, Diagnostic> {
        let who = format!("link `{}`", link.name);
        let Some(inertial) = self.child(node, "inertial", &who)? else {
            return Ok(None);
        };
        let (at, _) = self.origin(
            self.child(inertial, "origin", &who)?,
            &format!("the inertial of {who}"),
        )?;
        let Some(mass) = self.child(inertial, "mass", &who)? else {
            return Err(self.error(
                inertial.range(),
                format!("{who}: <inertial> has no <mass value=\"…\"/>"),
            ));
        };
        let (mv, mspan) = self.attr(mass, "value", &who)?;
        let m = self.number(mv, mspan.clone(), &who)?;
        let Some(inertia) = self.child(inertial, "inertia", &who)? else {
            return Err(self.error(
                inertial.range(),
                format!("{who}: <inertial> has no <inertia ixx=\"…\" …/>"),
            ));
        };
        let names = [
            ["ixx", "ixy", "ixz"],
            ["ixy", "iyy", "iyz"],
            ["ixz", "iyz", "izz"],
        ];
        let mut tensor = [[Rational::int(0); 3]; 3];
        for (r, row) in names.iter().enumerate() {
            for (k, key) in row.iter().enumerate() {
                let (v, span) = self.attr(inertia, key, &who)?;
                tensor[r][k] = self.number(v, span, &who)?;
            }
        }
        let c = self.plane.normal_axis;
        for k in self.plane.axes {
            if !tensor[c][k].is_zero() {
                let key = names[c][k];
                let span = self.attr(inertia, key, &who)?.1;
                return Err(self
                    .error(span, format!("{who}: the product of inertia {key} = {} couples the normal with the plane, which a planar model loses", tensor[c][k]))
                    .help(format!("the body would not turn about {} alone; a planar model needs {key} = 0", Plane::axis_name(c))));
            }
        }
        let inertia_nn = tensor[c][c];
        if m.is_zero() && tensor.iter().flatten().all(|v| v.is_zero()) {
            // a massless link written with an empty inertial
            return Ok(None);
        }
        if m.is_negative() || m.is_zero() {
            return Err(self
                .error(
                    mspan,
                    format!("{who}: its mass must be positive, found {m}"),
                )
                .help("leave <inertial> out for a massless link"));
        }
        if inertia_nn.is_negative() {
            let span = self.attr(inertia, names[c][c], &who)?.1;
            return Err(self.error(
                span,
                format!("{who}: its moment of inertia about the normal must be zero or more, found {inertia_nn}"),
            ));
        }
        Ok(Some(PlanarInertial {
            link: link.clone(),
            mass: m,
            at,
            inertia: inertia_nn,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planes_have_right_handed_normals() {
        let xz = Plane::parse("xz").unwrap();
        assert_eq!((xz.axes, xz.normal_axis, xz.normal_sign), ([0, 2], 1, -1));
        let xy = Plane::parse("xy").unwrap();
        assert_eq!((xy.normal_axis, xy.normal_sign), (2, 1));
        let zy = Plane::parse("zy").unwrap();
        assert_eq!((zy.normal_axis, zy.normal_sign), (0, -1));
        for bad in ["", "x", "xx", "xw", "XZ", "xyz"] {
            assert!(Plane::parse(bad).is_none(), "{bad}");
        }
    }

    #[test]
    fn offsets_follow_rows_and_columns() {
        assert_eq!(offset_of("ab\ncd", 2, 2), 4);
        assert_eq!(offset_of("ab\ncd", 1, 1), 0);
        assert_eq!(offset_of("ab", 9, 1), 2);
    }
}
