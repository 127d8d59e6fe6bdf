//! Locates the expression behind an overflow of the exact constants.
//!
//! Each number in an expression is bounded ([`crate::parse_expr`]), but the
//! mechanics multiplies and adds several of them exactly, in 128-bit fractions,
//! and a few precise ones together can still overflow. When that happens,
//! [`overflow`] names the expression whose fractions are the largest, the one to
//! simplify or turn into a parameter, instead of reporting the top of the file.

use crate::diagnostic::{Diagnostic, Source};
use crate::expr::{Arena, ExprId, Node, SymbolKind};
use crate::lower::expr_text;
use crate::parse_expr::{parse_expression, Scope};
use crate::rational::Rational;
use crate::schema::{self, SExpr};

/// The diagnostic for an exact-arithmetic overflow while deriving `source`'s
/// equations, at the expression with the largest fractions (`None` if the file
/// has no expression with a fraction, which cannot overflow).
pub fn overflow(source: &Source) -> Option<Diagnostic> {
    let file: schema::File = toml::from_str(&source.text).ok()?;
    let mut best: Option<(u32, std::ops::Range<usize>)> = None;
    for v in expressions(&file) {
        let Ok(text) = expr_text(source, v) else {
            continue;
        };
        let mut arena = Arena::new();
        let Ok(e) = parse_expression(source, &text, &mut arena, &mut AnyName) else {
            continue;
        };
        let bits = fraction_bits(&arena, e);
        if bits > 1 && best.as_ref().is_none_or(|(b, _)| bits > *b) {
            best = Some((bits, text.offset..text.offset + text.text.len().max(1)));
        }
    }
    let (_, span) = best?;
    Some(source.error(span, OVERFLOW_MESSAGE).help(OVERFLOW_HELP))
}

/// [`overflow`], or the same diagnostic at `fallback` if no expression of the file has a
/// fraction.
pub fn overflow_or(source: &Source, fallback: std::ops::Range<usize>) -> Diagnostic {
    overflow(source).unwrap_or_else(|| source.error(fallback, OVERFLOW_MESSAGE).help(OVERFLOW_HELP))
}

const OVERFLOW_MESSAGE: &str = "the numbers in this expression are too large or too precise: deriving the equations overflowed their 128-bit exact fractions";
const OVERFLOW_HELP: &str = "write fewer significant digits, or make the number a parameter (parameter values may be any finite number)";

/// Every expression of a model file, in file order.
fn expressions(file: &schema::File) -> Vec<&SExpr> {
    let mut out = vec![&file.model.gravity];
    for l in &file.links {
        let j = l.get_ref().joint.get_ref();
        out.extend(list(&j.at));
        out.extend(list(&j.axis));
        out.extend(j.angle.iter());
    }
    for m in &file.masses {
        out.extend(list(&m.get_ref().at));
        out.push(&m.get_ref().mass);
    }
    for p in &file.points {
        out.extend(list(&p.get_ref().at));
    }
    for s in &file.springs {
        out.push(&s.get_ref().stiffness);
        out.push(&s.get_ref().rest_length);
    }
    for a in &file.actuators {
        out.push(&a.get_ref().acts_on);
    }
    for p in file.phases.values() {
        out.extend(p.get_ref().joints.get_ref().values());
    }
    for e in file.events.values() {
        out.push(&e.get_ref().guard);
    }
    out
}

/// The items of an optional list of expressions.
fn list(v: &Option<toml::Spanned<Vec<SExpr>>>) -> impl Iterator<Item = &SExpr> {
    v.iter().flat_map(|l| l.get_ref().iter())
}

/// Bits of the largest numerator plus denominator among `e`'s constants.
fn fraction_bits(arena: &Arena, e: ExprId) -> u32 {
    let bits = |q: &Rational| {
        (128 - q.numer().unsigned_abs().leading_zeros()) + (128 - q.denom().leading_zeros())
    };
    let mut seen = std::collections::HashSet::new();
    let mut stack = vec![e];
    let mut most = 0;
    while let Some(e) = stack.pop() {
        if !seen.insert(e) {
            continue;
        }
        match arena.node(e) {
            Node::Num(q) => most = most.max(bits(q)),
            Node::Add { constant, terms } => {
                most = terms
                    .iter()
                    .map(|(_, k)| bits(k))
                    .fold(most.max(bits(constant)), u32::max);
                stack.extend(terms.iter().map(|t| t.0));
            }
            Node::Mul(fs) => stack.extend(fs.iter().map(|f| f.0)),
            Node::Sin(u) | Node::Cos(u) => stack.push(*u),
            Node::Sym(_) => {}
        }
    }
    most
}

/// A scope in which every name and point coordinate is a free symbol.
struct AnyName;

impl Scope for AnyName {
    fn name(&mut self, arena: &mut Arena, name: &str) -> Option<ExprId> {
        Some(arena.symbol(name, name, SymbolKind::Free))
    }
    fn field(&mut self, arena: &mut Arena, point: &str, axis: &str) -> Option<ExprId> {
        let key = format!("{point}.{axis}");
        Some(arena.symbol(&key, &key, SymbolKind::Free))
    }
    fn known(&self) -> Vec<String> {
        Vec::new()
    }
}
