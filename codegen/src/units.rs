//! Units of parameters and the dimension of expressions built from them.
//!
//! A parameter's `unit` string (`"kg"`, `"N/m"`, `"kg*m^2"`, `"m/s^2"`) is read into
//! exponents of kilogram, metre and second. The dimension of an expression follows from
//! its parameters': sums need equal dimensions (a bare number takes the unit of the rest), products add exponents, `sin` and `cos`
//! take dimensionless arguments. A parameter whose unit is empty or not understood makes
//! every expression it appears in of unknown dimension: nothing is checked there.

use crate::expr::{Arena, ExprId, Node};
use crate::rational::Rational;

/// Exponents of kg, m and s.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dim(pub [Rational; 3]);

impl Dim {
    /// A dimensionless quantity.
    pub const NONE: Dim = Dim([Rational::ZERO; 3]);
    /// Kilogram.
    pub const MASS: Dim = Dim([Rational::ONE, Rational::ZERO, Rational::ZERO]);
    /// Metre.
    pub const LENGTH: Dim = Dim([Rational::ZERO, Rational::ONE, Rational::ZERO]);
    /// kg m².
    pub const INERTIA: Dim = Dim([Rational::ONE, Rational::int_const(2), Rational::ZERO]);

    fn add(self, other: Dim, times: Rational) -> Option<Dim> {
        let mut out = self.0;
        for (o, x) in out.iter_mut().zip(other.0) {
            *o = o.checked_add(x.checked_mul(times).ok()?).ok()?;
        }
        Some(Dim(out))
    }

    /// The unit in the model files' notation (`kg*m^2`).
    pub fn text(self) -> String {
        let mut parts = Vec::new();
        for (name, e) in ["kg", "m", "s"].iter().zip(self.0) {
            if e == Rational::ONE {
                parts.push(name.to_string());
            } else if e != Rational::ZERO {
                parts.push(format!("{name}^{e}"));
            }
        }
        if parts.is_empty() {
            "no unit".to_string()
        } else {
            parts.join("*")
        }
    }
}

/// Reads a unit string; `None` if it is empty or uses a unit this module does not know.
pub fn parse_unit(unit: &str) -> Option<Dim> {
    let unit = unit.trim();
    if unit.is_empty() {
        return None;
    }
    let mut dim = Dim::NONE;
    let mut sign = Rational::ONE;
    let mut word = String::new();
    let flush = |word: &mut String, sign: Rational, dim: &mut Dim| -> Option<()> {
        if word.is_empty() {
            return Some(());
        }
        let (base, exp) = match word.split_once('^') {
            Some((b, e)) => (b, e.parse::<i128>().ok().filter(|&e| e != i128::MIN)?),
            None => (word.as_str(), 1),
        };
        let d = match base {
            "kg" => Dim::MASS,
            "m" => Dim::LENGTH,
            "s" => Dim([Rational::ZERO, Rational::ZERO, Rational::ONE]),
            "N" => Dim([Rational::ONE, Rational::ONE, Rational::int(-2)]),
            "J" => Dim([Rational::ONE, Rational::int(2), Rational::int(-2)]),
            "rad" => Dim::NONE,
            _ => return None,
        };
        *dim = dim.add(d, sign.checked_mul(Rational::int(exp)).ok()?)?;
        word.clear();
        Some(())
    };
    for c in unit.chars() {
        match c {
            '*' | '.' | ' ' | '·' => flush(&mut word, sign, &mut dim)?,
            '/' => {
                flush(&mut word, sign, &mut dim)?;
                sign = -Rational::ONE;
            }
            _ => word.push(c),
        }
    }
    flush(&mut word, sign, &mut dim)?;
    Some(dim)
}

/// The dimension of `e`, given each symbol's (by symbol index); `Ok(None)` if some symbol's
/// is unknown, `Err` with a sentence if the expression mixes dimensions.
pub fn dimension(
    arena: &Arena,
    e: ExprId,
    symbol_dim: &dyn Fn(u32) -> Option<Dim>,
) -> Result<Option<Dim>, String> {
    Ok(match arena.node(e) {
        // a bare number takes the unit its place needs (`at = [0.3, 0]`, `a + 0.1`)
        Node::Num(_) => None,
        Node::Sym(s) => symbol_dim(*s),
        Node::Add { terms, .. } => {
            let mut seen: Option<Dim> = None;
            let mut unknown = false;
            for (t, _) in terms {
                match dimension(arena, *t, symbol_dim)? {
                    None => unknown = true,
                    Some(d) => match seen {
                        Some(s) if s != d => {
                            return Err(format!(
                                "it adds a quantity in {} to one in {}",
                                s.text(),
                                d.text()
                            ))
                        }
                        _ => seen = Some(d),
                    },
                }
            }
            if unknown {
                None
            } else {
                seen
            }
        }
        Node::Mul(factors) => {
            let mut out = Dim::NONE;
            for (b, x) in factors {
                match dimension(arena, *b, symbol_dim)? {
                    None => return Ok(None),
                    Some(d) => match out.add(d, *x) {
                        Some(o) => out = o,
                        None => return Ok(None),
                    },
                }
            }
            Some(out)
        }
        Node::Sin(a) | Node::Cos(a) => {
            if let Some(d) = dimension(arena, *a, symbol_dim)? {
                if d != Dim::NONE {
                    return Err(format!(
                        "it takes the sine or cosine of a quantity in {}",
                        d.text()
                    ));
                }
            }
            Some(Dim::NONE)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_are_read_into_exponents() {
        assert_eq!(parse_unit("kg"), Some(Dim::MASS));
        assert_eq!(parse_unit("kg*m^2"), Some(Dim::INERTIA));
        assert_eq!(parse_unit("kg m^2"), Some(Dim::INERTIA));
        assert_eq!(
            parse_unit("N/m"),
            Some(Dim([Rational::ONE, Rational::ZERO, Rational::int(-2)]))
        );
        assert_eq!(
            parse_unit("m/s^2"),
            Some(Dim([Rational::ZERO, Rational::ONE, Rational::int(-2)]))
        );
        assert_eq!(parse_unit("N*m*s"), parse_unit("kg*m^2/s"));
        assert_eq!(parse_unit(""), None);
        assert_eq!(parse_unit("furlong"), None);
        assert_eq!(parse_unit("m^x"), None);
    }
}
