//! LaTeX rendering of symbolic expressions and matrices, for papers.

use crate::expr::{Arena, ExprId, Node, SymbolKind};
use crate::rational::Rational;

/// A symbol name in LaTeX: `m_h` → `m_{h}`, `q1` → `q_{1}`, velocities dotted.
fn symbol(arena: &Arena, s: u32) -> String {
    let sym = &arena.symbols()[s as usize];
    let base = match sym.kind {
        SymbolKind::Velocity { .. } => sym.name.trim_end_matches("_dot").to_string(),
        _ => sym.name.clone(),
    };
    let tex = name_tex(&base);
    match sym.kind {
        SymbolKind::Velocity { .. } => format!("\\dot{{{tex}}}"),
        _ => tex,
    }
}

const GREEK: &[&str] = &[
    "alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta", "theta", "iota", "kappa",
    "lambda", "mu", "nu", "xi", "rho", "sigma", "tau", "upsilon", "phi", "chi", "psi", "omega",
    "Gamma", "Delta", "Theta", "Lambda", "Xi", "Sigma", "Phi", "Psi", "Omega",
];

fn greek(part: &str) -> String {
    if GREEK.contains(&part) {
        format!("\\{part}")
    } else {
        part.replace('_', "\\_")
    }
}

fn name_tex(name: &str) -> String {
    // split a trailing digit run or the part after the first underscore into a subscript
    let escape = |s: &str| greek(s);
    if let Some((head, tail)) = name.split_once('_') {
        return format!("{}_{{{}}}", escape(head), escape(tail));
    }
    let digits = name.trim_start_matches(|c: char| !c.is_ascii_digit());
    if !digits.is_empty() && digits.len() < name.len() && digits.chars().all(|c| c.is_ascii_digit())
    {
        let head = &name[..name.len() - digits.len()];
        return format!("{head}_{{{digits}}}");
    }
    escape(name)
}

fn rational(q: Rational) -> String {
    if q.is_integer() {
        format!("{}", q.numer())
    } else {
        format!("\\frac{{{}}}{{{}}}", q.numer(), q.denom())
    }
}

/// Renders an expression.
pub fn render(arena: &Arena, e: ExprId) -> String {
    match arena.node(e) {
        Node::Num(q) => {
            if q.is_negative() {
                format!("-{}", rational(q.abs()))
            } else {
                rational(*q)
            }
        }
        Node::Sym(s) => symbol(arena, *s),
        Node::Add { constant, terms } => {
            let mut out = String::new();
            for (i, (t, k)) in terms.iter().enumerate() {
                let body = render_factor_product(arena, *t);
                let coeff = if k.abs().is_one() {
                    String::new()
                } else {
                    rational(k.abs()) + " "
                };
                let sign = if k.is_negative() {
                    "-"
                } else if i == 0 {
                    ""
                } else {
                    "+"
                };
                let sep = if i == 0 { "" } else { " " };
                out.push_str(&format!(
                    "{sep}{sign}{}{coeff}{body}",
                    if i == 0 || sign.is_empty() { "" } else { " " }
                ));
            }
            if !constant.is_zero() {
                let sign = if constant.is_negative() { " - " } else { " + " };
                out.push_str(&format!("{sign}{}", rational(constant.abs())));
            }
            out
        }
        Node::Mul(_) => render_factor_product(arena, e),
        Node::Sin(u) => format!("\\sin\\left({}\\right)", render(arena, *u)),
        Node::Cos(u) => format!("\\cos\\left({}\\right)", render(arena, *u)),
    }
}

fn atom(arena: &Arena, b: ExprId) -> String {
    match arena.node(b) {
        Node::Add { .. } => format!("\\left({}\\right)", render(arena, b)),
        _ => render(arena, b),
    }
}

fn power(arena: &Arena, b: ExprId, x: Rational) -> String {
    if x.is_one() {
        return atom(arena, b);
    }
    if x == Rational::new(1, 2) {
        return format!("\\sqrt{{{}}}", render(arena, b));
    }
    match arena.node(b) {
        Node::Sin(u) if x.is_integer() => format!(
            "\\sin^{{{}}}\\left({}\\right)",
            x.numer(),
            render(arena, *u)
        ),
        Node::Cos(u) if x.is_integer() => format!(
            "\\cos^{{{}}}\\left({}\\right)",
            x.numer(),
            render(arena, *u)
        ),
        _ => format!("{}^{{{}}}", atom(arena, b), rational(x)),
    }
}

fn render_factor_product(arena: &Arena, e: ExprId) -> String {
    let factors = arena.factors_of(e);
    let num: Vec<String> = factors
        .iter()
        .filter(|(_, x)| !x.is_negative())
        .map(|(b, x)| power(arena, *b, *x))
        .collect();
    let den: Vec<String> = factors
        .iter()
        .filter(|(_, x)| x.is_negative())
        .map(|(b, x)| power(arena, *b, -*x))
        .collect();
    if factors.len() == 1 && den.is_empty() && matches!(arena.node(e), Node::Add { .. }) {
        return atom(arena, e);
    }
    let n = if num.is_empty() {
        "1".to_string()
    } else {
        num.join(" ")
    };
    if den.is_empty() {
        n
    } else {
        format!("\\frac{{{n}}}{{{}}}", den.join(" "))
    }
}

/// A matrix as `\begin{bmatrix} … \end{bmatrix}`.
pub fn matrix(arena: &Arena, rows: &[Vec<ExprId>]) -> String {
    let body: Vec<String> = rows
        .iter()
        .map(|r| {
            r.iter()
                .map(|e| render(arena, *e))
                .collect::<Vec<_>>()
                .join(" & ")
        })
        .collect();
    format!(
        "\\begin{{bmatrix}}\n{}\n\\end{{bmatrix}}",
        body.join(" \\\\\n")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_sums_products_and_functions() {
        let mut a = Arena::new();
        let m = a.symbol("m_h", "m_h", SymbolKind::Param(0));
        let q = a.symbol("q1", "q1", SymbolKind::Coord { phase: 0, index: 0 });
        let c = a.cos(q);
        let two = a.int(2);
        let t = a.product([m, c, two]);
        let half = a.num(Rational::new(1, 2));
        let e = a.sub(t, half);
        let s = render(&a, e);
        assert!(s.contains("m_{h}"), "{s}");
        assert!(s.contains("\\cos\\left(q_{1}\\right)"), "{s}");
        assert!(s.contains("\\frac{1}{2}"), "{s}");
    }
}
