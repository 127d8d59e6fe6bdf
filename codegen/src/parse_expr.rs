//! Parses the expressions written inside model files (with syn) into the symbolic engine.
//!
//! Accepted: numbers, names, `+ - * /`, unary minus, parentheses, the functions
//! `sin`, `cos`, `sqrt` and `pow(x, n)` with a constant `n`, and, where the
//! caller allows it, `point.x` / `point.y`. Anything else is refused with the
//! position of the offending piece.

use crate::diagnostic::{Diagnostic, Source};
use crate::expr::{Arena, ExprId};
use crate::rational::Rational;
use std::ops::Range;
use syn::spanned::Spanned;

/// Looks up the names an expression may use.
pub trait Scope {
    /// The expression for a plain name, or `None` if it is unknown here.
    fn name(&mut self, arena: &mut Arena, name: &str) -> Option<ExprId>;
    /// The expression for `point.axis`, or `None` if fields are not allowed here.
    fn field(&mut self, _arena: &mut Arena, _point: &str, _axis: &str) -> Option<ExprId> {
        None
    }
    /// The names this scope knows, for the "did you mean" help.
    fn known(&self) -> Vec<String>;
}

/// An expression's text and where its first character sits in the file.
pub struct ExprText<'a> {
    /// The text between the quotes.
    pub text: &'a str,
    /// Byte offset of `text` in the file.
    pub offset: usize,
}

/// Parses `src` into `arena` with names resolved by `scope`.
pub fn parse_expression(
    source: &Source,
    src: &ExprText<'_>,
    arena: &mut Arena,
    scope: &mut dyn Scope,
) -> Result<ExprId, Diagnostic> {
    let whole = src.offset..src.offset + src.text.len().max(1);
    if src.text.trim().is_empty() {
        return Err(source
            .error(whole, "empty expression")
            .help("write a number, a name or a formula such as `a/2`"));
    }
    check_characters(source, src)?;
    // Bounded size and nesting: the parser and the lowering recurse, and a stack
    // overflow would abort the build instead of reporting an error.
    if src.text.chars().count() > MAX_LEN {
        return Err(source
            .error(
                whole,
                format!("expression is longer than {MAX_LEN} characters"),
            )
            .help("model expressions are short formulas in the parameters and coordinates"));
    }
    let (mut depth, mut ops) = (0usize, 0usize);
    for (i, c) in src.text.char_indices() {
        match c {
            '(' | '[' | '{' => depth += 1,
            ')' | ']' | '}' => depth = depth.saturating_sub(1),
            _ => {}
        }
        ops = if c == '-' || c == '!' {
            ops + 1
        } else if c.is_whitespace() {
            ops
        } else {
            0
        };
        if depth > MAX_DEPTH || ops > MAX_DEPTH {
            let at = src.offset + i;
            return Err(source.error(
                at..at + c.len_utf8(),
                format!("expression nests deeper than {MAX_DEPTH} levels"),
            ));
        }
    }
    let parsed: syn::Expr = syn::parse_str(src.text).map_err(|e| {
        let span = span_range(src, e.span()).unwrap_or(whole.clone());
        source
            .error(
                span,
                format!("cannot parse expression `{}`: {e}", src.text.trim()),
            )
            .help(SYNTAX_HELP)
    })?;
    let mut lower = Lower {
        source,
        src,
        arena,
        scope,
        in_exponent: false,
    };
    let overflowed_before = lower.arena.overflow().is_some();
    let e = lower.expr(&parsed)?;
    // The exact constants are checked (see `Rational`): an overflow while lowering this
    // expression is reported here, at the expression (and so taken off the arena's record).
    if !overflowed_before && lower.arena.take_overflow().is_some() {
        return Err(source
            .error(
                whole,
                "the numbers in this expression are too large or too precise to compute exactly",
            )
            .help("use numbers of ordinary size; large constants belong in [parameters]"));
    }
    Ok(e)
}

/// Refuses what syn would skip or misread before it parses: comments (`-a//2`
/// would be `-a`), attributes (`#[cfg(any())] g` would be `g`), and characters
/// outside ASCII that are not letters, with the character's name where a
/// look-alike of an operator is the likely mistake.
fn check_characters(source: &Source, src: &ExprText<'_>) -> Result<(), Diagnostic> {
    let bytes = src.text.as_bytes();
    for (i, c) in src.text.char_indices() {
        let at = src.offset + i;
        let here = at..at + c.len_utf8();
        let next = bytes.get(i + 1).copied();
        if c == '/' && (next == Some(b'/') || next == Some(b'*')) {
            return Err(source
                .error(at..at + 2, "comments are not allowed in expressions")
                .help("write comments on their own line in the TOML file, after `#`"));
        }
        if c == '#' {
            return Err(source
                .error(
                    here,
                    "`#` is not allowed in expressions (attributes are not arithmetic)",
                )
                .help(SYNTAX_HELP));
        }
        if c.is_ascii() || c.is_alphabetic() {
            // letters go on to the name lookup, which reports unknown ones
            continue;
        }
        let code = format!("U+{:04X}", c as u32);
        let message = match look_alike(c) {
            Some((name, ascii)) => format!("{code} {name} is not allowed; write {ascii}"),
            None => format!(
                "{code} `{}` is not allowed in an expression",
                c.escape_debug()
            ),
        };
        return Err(source
            .error(here, message)
            .help("expressions are written in ASCII: numbers, names, + - * /, parentheses and sin, cos, sqrt, pow(x, n)"));
    }
    Ok(())
}

/// Unicode characters that stand for an ASCII operator or space, by name.
fn look_alike(c: char) -> Option<(&'static str, &'static str)> {
    Some(match c {
        '\u{2212}' => ("MINUS SIGN", "-"),
        '\u{2010}' | '\u{2011}' => ("HYPHEN", "-"),
        '\u{2012}' => ("FIGURE DASH", "-"),
        '\u{2013}' => ("EN DASH", "-"),
        '\u{2014}' => ("EM DASH", "-"),
        '\u{00D7}' => ("MULTIPLICATION SIGN", "*"),
        '\u{22C5}' => ("DOT OPERATOR", "*"),
        '\u{00B7}' => ("MIDDLE DOT", "*"),
        '\u{2217}' => ("ASTERISK OPERATOR", "*"),
        '\u{00F7}' => ("DIVISION SIGN", "/"),
        '\u{2215}' => ("DIVISION SLASH", "/"),
        '\u{2044}' => ("FRACTION SLASH", "/"),
        '\u{FF0B}' => ("FULLWIDTH PLUS SIGN", "+"),
        '\u{FF08}' => ("FULLWIDTH LEFT PARENTHESIS", "("),
        '\u{FF09}' => ("FULLWIDTH RIGHT PARENTHESIS", ")"),
        '\u{00A0}' => ("NO-BREAK SPACE", "a plain space"),
        '\u{2009}' => ("THIN SPACE", "a plain space"),
        '\u{200B}' => ("ZERO WIDTH SPACE", "nothing"),
        '\u{FEFF}' => ("ZERO WIDTH NO-BREAK SPACE", "nothing"),
        '\u{00B2}' => ("SUPERSCRIPT TWO", "pow(x, 2)"),
        '\u{00B3}' => ("SUPERSCRIPT THREE", "pow(x, 3)"),
        '\u{221A}' => ("SQUARE ROOT", "sqrt(x)"),
        _ => return None,
    })
}

/// Longest expression accepted, in characters.
const MAX_LEN: usize = 200;
/// Deepest nesting of brackets (or run of unary operators) accepted.
const MAX_DEPTH: usize = 16;
/// Largest numerator and denominator of a `pow` exponent, and of any factor's
/// exponent once nested powers and products have combined them.
const MAX_EXPONENT: i128 = 64;
/// Largest number of terms a product or power of sums may expand to.
const MAX_TERMS: usize = 256;
/// Largest numerator and denominator of a number written in an expression: the
/// mechanics multiplies a few of them exactly in 128 bits.
const MAX_CONSTANT: i128 = 1_000_000_000;

/// Number of terms of `e` as a sum (its constant counts as one).
fn term_count(arena: &Arena, e: ExprId) -> usize {
    let (c, terms) = arena.terms_of(e);
    terms.len() + usize::from(!c.is_zero())
}

const SYNTAX_HELP: &str =
    "expressions use numbers, names, + - * /, parentheses and sin, cos, sqrt, pow(x, n)";

fn span_range(src: &ExprText<'_>, span: proc_macro2::Span) -> Option<Range<usize>> {
    let start = span.start();
    let end = span.end();
    let to_byte = |line: usize, col: usize| -> Option<usize> {
        let mut off = 0;
        for (i, l) in src.text.split('\n').enumerate() {
            if i + 1 == line {
                let b = l.char_indices().nth(col).map(|(b, _)| b).unwrap_or(l.len());
                return Some(off + b);
            }
            off += l.len() + 1;
        }
        None
    };
    let s = to_byte(start.line, start.column)?;
    let e = to_byte(end.line, end.column).unwrap_or(s + 1).max(s + 1);
    Some(src.offset + s..src.offset + e)
}

struct Lower<'s, 'a, 'c> {
    source: &'s Source,
    src: &'s ExprText<'s>,
    arena: &'a mut Arena,
    scope: &'c mut dyn Scope,
    /// True while lowering the exponent of `pow`, whose own, stricter limit
    /// ([`MAX_EXPONENT`]) then names the problem instead of [`MAX_CONSTANT`].
    in_exponent: bool,
}

impl Lower<'_, '_, '_> {
    fn err(&self, node: &dyn Spanned, message: String) -> Diagnostic {
        let whole = self.src.offset..self.src.offset + self.src.text.len().max(1);
        let span = span_range(self.src, node.span()).unwrap_or(whole);
        self.source.error(span, message)
    }

    fn expr(&mut self, e: &syn::Expr) -> Result<ExprId, Diagnostic> {
        use syn::{Expr, UnOp};
        // `#` is refused before parsing; this keeps an attribute from ever being
        // dropped silently should that check change.
        if let Some(attr) = attributes(e).first() {
            return Err(self
                .err(attr, "attributes are not allowed in expressions".into())
                .help(SYNTAX_HELP));
        }
        match e {
            Expr::Paren(p) => self.expr(&p.expr),
            Expr::Group(g) => self.expr(&g.expr),
            Expr::Lit(l) => self.literal(&l.lit),
            Expr::Unary(u) => match u.op {
                UnOp::Neg(_) => {
                    let x = self.expr(&u.expr)?;
                    Ok(self.arena.neg(x))
                }
                _ => Err(self
                    .err(u, "only unary minus is allowed".into())
                    .help(SYNTAX_HELP)),
            },
            Expr::Binary(b) => self.binary(b),
            Expr::Path(p) => {
                let Some(ident) = p.path.get_ident() else {
                    return Err(self
                        .err(p, "expected a plain name".into())
                        .help(SYNTAX_HELP));
                };
                let name = ident.to_string();
                match self.scope.name(self.arena, &name) {
                    Some(x) => Ok(x),
                    None => Err(self.unknown(p, &name)),
                }
            }
            Expr::Field(f) => self.field(f),
            Expr::Call(c) => self.call(c),
            other => Err(self
                .err(other, "unsupported expression syntax".into())
                .help(SYNTAX_HELP)),
        }
    }

    /// `a + b`, `a - b`, `a * b` and `a / b` (bounded; no division by an exact zero).
    fn binary(&mut self, b: &syn::ExprBinary) -> Result<ExprId, Diagnostic> {
        use syn::BinOp;
        if let BinOp::BitXor(_) = b.op {
            return Err(self
                .err(&b.op, "`^` is not a power here".into())
                .help("write pow(x, 2) for x squared"));
        }
        let l = self.expr(&b.left)?;
        let r = self.expr(&b.right)?;
        Ok(match b.op {
            BinOp::Add(_) => self.arena.add(l, r),
            BinOp::Sub(_) => self.arena.sub(l, r),
            BinOp::Mul(_) => {
                self.expansion(b, term_count(self.arena, l), term_count(self.arena, r))?;
                let p = self.arena.mul(l, r);
                self.bounded(b, p)?
            }
            BinOp::Div(_) => {
                if self.arena.as_num(r).is_some_and(|q| q.is_zero()) {
                    return Err(self.err(&b.right, "division by zero".into()));
                }
                let p = self.arena.div(l, r);
                self.bounded(b, p)?
            }
            _ => {
                return Err(self
                    .err(&b.op, "unsupported operator".into())
                    .help(SYNTAX_HELP));
            }
        })
    }

    /// `point.x` or `point.y`, where the scope has point coordinates (guards).
    fn field(&mut self, f: &syn::ExprField) -> Result<ExprId, Diagnostic> {
        let base = match &*f.base {
            syn::Expr::Path(p) => p.path.get_ident().map(|i| i.to_string()),
            _ => None,
        };
        let axis = match &f.member {
            syn::Member::Named(i) => Some(i.to_string()),
            _ => None,
        };
        match (base, axis) {
            (Some(point), Some(axis)) if axis == "x" || axis == "y" => {
                match self.scope.field(self.arena, &point, &axis) {
                    Some(x) => Ok(x),
                    None => Err(self
                        .err(
                            f,
                            format!("`{point}.{axis}` is not a point coordinate available here"),
                        )
                        .help("`point.x` and `point.y` name a point's position, in guards only")),
                }
            }
            _ => Err(self.err(f, "expected `point.x` or `point.y`".into())),
        }
    }

    /// `sin(x)`, `cos(x)`, `sqrt(x)` and `pow(x, n)`.
    fn call(&mut self, c: &syn::ExprCall) -> Result<ExprId, Diagnostic> {
        let name = match &*c.func {
            syn::Expr::Path(p) => p.path.get_ident().map(|i| i.to_string()),
            _ => None,
        };
        let Some(name) = name else {
            return Err(self
                .err(&c.func, "expected a function name".into())
                .help(SYNTAX_HELP));
        };
        let args: Vec<&syn::Expr> = c.args.iter().collect();
        let arity = if name == "pow" { 2 } else { 1 };
        if !matches!(name.as_str(), "sin" | "cos" | "sqrt" | "pow") {
            return Err(self
                .err(&c.func, format!("unknown function `{name}`"))
                .help("the functions are sin, cos, sqrt and pow(x, n)"));
        }
        if args.len() != arity {
            return Err(self.err(
                c,
                format!("`{name}` takes {arity} argument(s), found {}", args.len()),
            ));
        }
        let x = self.expr(args[0])?;
        Ok(match name.as_str() {
            "sin" => self.arena.sin(x),
            "cos" => self.arena.cos(x),
            "sqrt" => self.arena.sqrt(x),
            _ => self.pow(c, x, args[1])?,
        })
    }

    /// `pow(x, n)` for a small constant fraction `n`, bounded before it is computed.
    fn pow(
        &mut self,
        c: &syn::ExprCall,
        x: ExprId,
        exponent: &syn::Expr,
    ) -> Result<ExprId, Diagnostic> {
        let outer = std::mem::replace(&mut self.in_exponent, true);
        let n = self.expr(exponent);
        self.in_exponent = outer;
        let n = n?;
        let Some(q) = self.arena.as_num(n) else {
            return Err(self
                .err(
                    exponent,
                    "the exponent of pow must be a constant number".into(),
                )
                .help("for example pow(a, 2) or pow(b, 1/3)"));
        };
        if q.numer().abs() > MAX_EXPONENT || q.denom() > MAX_EXPONENT {
            return Err(self
                .err(exponent, format!("the exponent of pow must be a small fraction (numerator and denominator at most {MAX_EXPONENT})"))
                .help("for example pow(a, 2) or pow(b, 1/3)"));
        }
        if self.arena.as_num(x).is_some_and(|v| v.is_zero()) && q.is_negative() {
            return Err(self.err(c, "zero raised to a negative power".into()));
        }
        // Nested powers multiply their exponents, and powers of sums
        // expand: bound both before the work is done.
        self.bounded_power(c, x, q)?;
        let terms = term_count(self.arena, x);
        if terms > 1 && q.is_integer() && (2..=4).contains(&q.numer()) {
            let factors = vec![terms; q.numer() as usize];
            self.expansion(c, factors[0], factors[1..].iter().product())?;
        }
        Ok(self.arena.pow(x, q))
    }

    fn literal(&mut self, lit: &syn::Lit) -> Result<ExprId, Diagnostic> {
        let text = match lit {
            syn::Lit::Int(i) if i.suffix().is_empty() => i.base10_digits().to_string(),
            syn::Lit::Float(f) if f.suffix().is_empty() => f.base10_digits().to_string(),
            other => {
                return Err(self
                    .err(other, "expected a plain number".into())
                    .help("for example 2, 0.5 or 1e-3"));
            }
        };
        match Rational::parse_decimal(&text) {
            Some(q)
                if self.in_exponent
                    || (q.numer().abs() <= MAX_CONSTANT && q.denom() <= MAX_CONSTANT) =>
            {
                Ok(self.arena.num(q))
            }
            _ => Err(self
                .err(lit, format!("number `{text}` is too large or too precise to compute with exactly (numerator and denominator at most 10^9, e.g. 1e9, 1e-9 or 0.123456789)"))
                .help("constants are exact fractions; make a large or very precise number a parameter, whose value may be any finite number")),
        }
    }

    /// `e` if no factor of it has an exponent beyond [`MAX_EXPONENT`].
    fn bounded(&self, node: &dyn Spanned, e: ExprId) -> Result<ExprId, Diagnostic> {
        self.bounded_power(node, e, Rational::ONE)?;
        Ok(e)
    }

    /// Refuses `e^q` if it would raise a factor beyond [`MAX_EXPONENT`].
    fn bounded_power(&self, node: &dyn Spanned, e: ExprId, q: Rational) -> Result<(), Diagnostic> {
        let (_, terms) = self.arena.terms_of(e);
        let too_large = terms
            .iter()
            .flat_map(|(t, _)| self.arena.factors_of(*t))
            .map(|(_, x)| x.checked_mul(q))
            .find(|x| {
                x.map_or(true, |x| {
                    x.numer().abs() > MAX_EXPONENT || x.denom() > MAX_EXPONENT
                })
            });
        match too_large {
            None => Ok(()),
            Some(x) => Err(self
                .err(node, format!("this raises a factor to the power {}: exponents, after nested powers and products multiply or add them, have a numerator and denominator of at most {MAX_EXPONENT}", x.map_or_else(|_| "beyond 128 bits".to_string(), |x| x.to_string())))
                .help("model expressions are short formulas; write the power you mean once, e.g. pow(a, 4)")),
        }
    }

    /// Refuses a product of sums of `left` and `right` terms that expands beyond [`MAX_TERMS`].
    fn expansion(&self, node: &dyn Spanned, left: usize, right: usize) -> Result<(), Diagnostic> {
        let n = left.saturating_mul(right);
        if n <= MAX_TERMS {
            return Ok(());
        }
        Err(self
            .err(node, format!("this product of sums expands to up to {n} terms; the limit is {MAX_TERMS}"))
            .help("model expressions are short formulas; factor the expression or introduce a parameter"))
    }

    fn unknown(&self, node: &dyn Spanned, name: &str) -> Diagnostic {
        let known = self.scope.known();
        let mut help = if known.is_empty() {
            "no names are allowed here".to_string()
        } else {
            format!("known names here: {}", known.join(", "))
        };
        if let Some(best) = closest(name, &known) {
            help = format!("did you mean `{best}`? {help}");
        }
        self.err(node, format!("unknown symbol `{name}`"))
            .help(help)
    }
}

/// The attributes of the expression kinds [`Lower::expr`] accepts.
fn attributes(e: &syn::Expr) -> &[syn::Attribute] {
    use syn::Expr;
    match e {
        Expr::Paren(x) => &x.attrs,
        Expr::Group(x) => &x.attrs,
        Expr::Lit(x) => &x.attrs,
        Expr::Unary(x) => &x.attrs,
        Expr::Binary(x) => &x.attrs,
        Expr::Path(x) => &x.attrs,
        Expr::Field(x) => &x.attrs,
        Expr::Call(x) => &x.attrs,
        _ => &[],
    }
}

/// The known name closest to `name` by edit distance, if any is close.
pub fn closest(name: &str, known: &[String]) -> Option<String> {
    let d = |a: &str, b: &str| -> usize {
        let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
        let mut prev: Vec<usize> = (0..=b.len()).collect();
        for i in 1..=a.len() {
            let mut cur = vec![i; b.len() + 1];
            for j in 1..=b.len() {
                let cost = usize::from(a[i - 1] != b[j - 1]);
                cur[j] = (prev[j] + 1).min(cur[j - 1] + 1).min(prev[j - 1] + cost);
            }
            prev = cur;
        }
        prev[b.len()]
    };
    known
        .iter()
        .map(|k| (d(name, k), k))
        .filter(|(dist, k)| *dist <= 2.max(k.len() / 3))
        .min()
        .map(|(_, k)| k.clone())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::expr::SymbolKind;

    struct Names(Vec<String>);
    impl Scope for Names {
        fn name(&mut self, arena: &mut Arena, name: &str) -> Option<ExprId> {
            self.0
                .iter()
                .any(|n| n == name)
                .then(|| arena.symbol(name, name, SymbolKind::Free))
        }
        fn known(&self) -> Vec<String> {
            self.0.clone()
        }
    }

    fn parse(text: &str) -> Result<(Arena, ExprId), Diagnostic> {
        let file = format!("x = \"{text}\"\n");
        let source = Source::new("t.toml", file);
        let mut arena = Arena::new();
        let mut scope = Names(vec!["a".into(), "b0".into()]);
        let e = parse_expression(
            &source,
            &ExprText { text, offset: 5 },
            &mut arena,
            &mut scope,
        )?;
        Ok((arena, e))
    }

    #[test]
    fn parses_arithmetic_and_functions() {
        let (a, e) = parse("a/2 + pow(b0, 2) - sqrt(4*a) * cos(0)").unwrap();
        let v = a.eval(e, &[0.5, 0.8]);
        assert!((v - (0.25 + 0.64 - (2.0f64).sqrt())).abs() < 1e-14);
        let (a, e) = parse("-(a - 1.5e-1)").unwrap();
        assert!((a.eval(e, &[0.5]) + 0.35).abs() < 1e-15);
    }

    #[test]
    fn unknown_names_are_located_with_a_suggestion() {
        let err = parse("a + b1").unwrap_err();
        assert_eq!((err.line, err.column), (1, 10));
        assert!(err.message.contains("unknown symbol `b1`"));
        assert!(err.help.unwrap().contains("did you mean `b0`"));
    }

    #[test]
    fn unsupported_syntax_is_refused() {
        for text in [
            "a ^ 2",
            "a.max(1)",
            "k; panic!()",
            "exp(a)",
            "pow(a, a)",
            "a[0]",
            "2u8",
            "a / 0",
            "\"s\"",
        ] {
            let err = parse(text).unwrap_err();
            assert_eq!(err.line, 1, "{text}");
            assert!(err.column >= 6, "{text}: {err}");
        }
        assert!(parse("a ^ 2").unwrap_err().help.unwrap().contains("pow"));
    }
}
