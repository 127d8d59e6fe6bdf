//! Exact rational constants for the symbolic engine (reduced `i128` fractions).
//!
//! Model files hold small numbers (`1/2`, `0.8`, `2`), and the mechanics only
//! multiplies and adds them a few times, so 128-bit numerators rarely come close to
//! overflowing. Every operation that can overflow is checked and returns
//! `Result<Rational, Overflow>`: the expression engine records the first [`Overflow`]
//! (see [`crate::expr::Arena::overflow`]) and the pipeline turns it into a diagnostic
//! at the expression whose numbers are too large or too precise
//! (`constants::overflow`), never a panic and never a silently wrapped number.

use std::cmp::Ordering;
use std::fmt;

/// A reduced fraction `num / den` with `den > 0` (and neither equal to `i128::MIN`, so
/// that negation and absolute values cannot overflow).
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub struct Rational {
    num: i128,
    den: i128,
}

/// An exact result that a [`Rational`] cannot hold: its numerator or denominator needs
/// more than 128 bits, or it is a quotient by the exact zero (infinite).
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub struct Overflow;

impl fmt::Display for Overflow {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(
            "rational constant overflowed 128 bits; the model's numbers are too large or too precise",
        )
    }
}

impl std::error::Error for Overflow {}

fn gcd(mut a: i128, mut b: i128) -> i128 {
    // callers never pass i128::MIN (see `Rational::reduced`), so `abs` cannot overflow
    a = a.abs();
    b = b.abs();
    while b != 0 {
        let t = a % b;
        a = b;
        b = t;
    }
    a
}

/// `o`, or [`Overflow`] for `None`.
fn ok(o: Option<i128>) -> Result<i128, Overflow> {
    o.ok_or(Overflow)
}

/// The order of `a/b` and `c/d` for `b, d > 0`, exactly and without overflow: the integer
/// parts first, then (if they agree) the reciprocals of the remainders, as in Euclid's
/// algorithm.
fn cmp_fractions(mut a: i128, mut b: i128, mut c: i128, mut d: i128) -> Ordering {
    let mut flipped = false;
    loop {
        let (qa, ra) = (a.div_euclid(b), a.rem_euclid(b));
        let (qc, rc) = (c.div_euclid(d), c.rem_euclid(d));
        let o = match (qa.cmp(&qc), ra == 0, rc == 0) {
            (Ordering::Equal, true, true) => Ordering::Equal,
            (Ordering::Equal, true, false) => Ordering::Less,
            (Ordering::Equal, false, true) => Ordering::Greater,
            (Ordering::Equal, false, false) => {
                // ra/b vs rc/d with 0 < ra < b, 0 < rc < d: the reverse of b/ra vs d/rc
                (a, b, c, d) = (b, ra, d, rc);
                flipped = !flipped;
                continue;
            }
            (o, _, _) => o,
        };
        return if flipped { o.reverse() } else { o };
    }
}

impl Rational {
    /// Zero.
    pub const ZERO: Rational = Rational { num: 0, den: 1 };
    /// One.
    pub const ONE: Rational = Rational { num: 1, den: 1 };

    /// `num / den`, reduced: for constants written in the code generator.
    ///
    /// Panics if `den == 0` or either is `i128::MIN`; numbers that come from a model file
    /// go through the checked operations instead.
    pub fn new(num: i128, den: i128) -> Rational {
        assert!(den != 0, "rational with zero denominator");
        Rational::reduced(num, den).expect("a constant of the code generator fits 128 bits")
    }

    /// `num / den`, reduced; [`Overflow`] if `den == 0` or either is `i128::MIN`.
    fn reduced(num: i128, den: i128) -> Result<Rational, Overflow> {
        if den == 0 || num == i128::MIN || den == i128::MIN {
            return Err(Overflow);
        }
        let g = gcd(num, den).max(1);
        let sign = if den < 0 { -1 } else { 1 };
        Ok(Rational {
            num: sign * (num / g),
            den: sign * (den / g),
        })
    }

    /// The integer `n` (not `i128::MIN`).
    pub fn int(n: i128) -> Rational {
        Rational::new(n, 1)
    }

    /// The integer `n`, in constants.
    pub const fn int_const(n: i128) -> Rational {
        Rational { num: n, den: 1 }
    }

    /// `self + other`.
    pub fn checked_add(self, o: Rational) -> Result<Rational, Overflow> {
        let g = gcd(self.den, o.den);
        let l = ok((self.den / g).checked_mul(o.den))?;
        let a = ok(self.num.checked_mul(l / self.den))?;
        let b = ok(o.num.checked_mul(l / o.den))?;
        Rational::reduced(ok(a.checked_add(b))?, l)
    }

    /// `self − other`.
    pub fn checked_sub(self, o: Rational) -> Result<Rational, Overflow> {
        self.checked_add(-o)
    }

    /// `self · other`.
    pub fn checked_mul(self, o: Rational) -> Result<Rational, Overflow> {
        let g1 = gcd(self.num, o.den).max(1);
        let g2 = gcd(o.num, self.den).max(1);
        let num = ok((self.num / g1).checked_mul(o.num / g2))?;
        let den = ok((self.den / g2).checked_mul(o.den / g1))?;
        Rational::reduced(num, den)
    }

    /// `self / other` ([`Overflow`] for `other = 0`).
    pub fn checked_div(self, o: Rational) -> Result<Rational, Overflow> {
        self.checked_mul(Rational::reduced(o.den, o.num)?)
    }

    /// Parses a decimal literal such as `0.8`, `12`, `1.5e-3` exactly.
    pub fn parse_decimal(text: &str) -> Option<Rational> {
        let text = text.replace('_', "");
        let (mantissa, exponent) = match text.find(['e', 'E']) {
            Some(i) => (&text[..i], text[i + 1..].parse::<i32>().ok()?),
            None => (&text[..], 0),
        };
        let (int_part, frac_part) = match mantissa.find('.') {
            Some(i) => (&mantissa[..i], &mantissa[i + 1..]),
            None => (mantissa, ""),
        };
        if int_part.is_empty() && frac_part.is_empty() {
            return None;
        }
        if !int_part
            .chars()
            .chain(frac_part.chars())
            .all(|c| c.is_ascii_digit())
        {
            return None;
        }
        let digits = format!("{int_part}{frac_part}");
        let num: i128 = if digits.is_empty() {
            0
        } else {
            digits.parse().ok()?
        };
        let scale = exponent.checked_sub(i32::try_from(frac_part.len()).ok()?)?;
        if scale.unsigned_abs() > 30 {
            return None;
        }
        let pow = 10i128.checked_pow(scale.unsigned_abs())?;
        if scale >= 0 {
            Rational::reduced(num.checked_mul(pow)?, 1).ok()
        } else {
            Rational::reduced(num, pow).ok()
        }
    }

    /// Numerator (carries the sign).
    pub fn numer(self) -> i128 {
        self.num
    }

    /// Denominator (always positive).
    pub fn denom(self) -> i128 {
        self.den
    }

    /// True for zero.
    pub fn is_zero(self) -> bool {
        self.num == 0
    }

    /// True for one.
    pub fn is_one(self) -> bool {
        self.num == 1 && self.den == 1
    }

    /// True for a whole number.
    pub fn is_integer(self) -> bool {
        self.den == 1
    }

    /// True below zero.
    pub fn is_negative(self) -> bool {
        self.num < 0
    }

    /// The nearest `f64`.
    pub fn to_f64(self) -> f64 {
        self.num as f64 / self.den as f64
    }

    /// `self^e` for an integer exponent ([`Overflow`] for `0^negative`, which is infinite).
    ///
    /// By repeated squaring, so a large exponent overflows at once instead of looping:
    /// `1^(2^24)` takes 24 steps, not 16 million.
    pub fn powi(self, e: i128) -> Result<Rational, Overflow> {
        let mut out = Rational::ONE;
        let mut base = if e < 0 {
            Rational::ONE.checked_div(self)?
        } else {
            self
        };
        if base.is_zero() || base.is_one() {
            return Ok(if e == 0 { Rational::ONE } else { base });
        }
        let mut n = e.unsigned_abs();
        while n > 0 {
            if n & 1 == 1 {
                out = out.checked_mul(base)?;
            }
            n >>= 1;
            if n > 0 {
                base = base.checked_mul(base)?;
            }
        }
        Ok(out)
    }

    /// Absolute value.
    pub fn abs(self) -> Rational {
        Rational {
            num: self.num.abs(),
            den: self.den,
        }
    }
}

impl std::ops::Neg for Rational {
    type Output = Rational;
    /// Exact: the numerator is never `i128::MIN`.
    fn neg(self) -> Rational {
        Rational {
            num: -self.num,
            den: self.den,
        }
    }
}

impl PartialOrd for Rational {
    fn partial_cmp(&self, o: &Rational) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

impl Ord for Rational {
    fn cmp(&self, o: &Rational) -> Ordering {
        match (self.num.checked_mul(o.den), o.num.checked_mul(self.den)) {
            (Some(a), Some(b)) => a.cmp(&b),
            _ => cmp_fractions(self.num, self.den, o.num, o.den),
        }
    }
}

impl fmt::Display for Rational {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.den == 1 {
            write!(f, "{}", self.num)
        } else {
            write!(f, "{}/{}", self.num, self.den)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q(n: i128, d: i128) -> Rational {
        Rational::new(n, d)
    }

    #[test]
    fn arithmetic_is_exact_and_reduced() {
        let half = q(1, 2);
        let third = q(-2, -6);
        assert_eq!(half.checked_add(third), Ok(q(5, 6)));
        assert_eq!(half.checked_sub(third), Ok(q(1, 6)));
        assert_eq!(half.checked_mul(third), Ok(q(1, 6)));
        assert_eq!(half.checked_div(third), Ok(q(3, 2)));
        assert_eq!(q(3, -6), q(-1, 2));
        assert_eq!(q(2, 3).powi(-2), Ok(q(9, 4)));
        assert!(q(-1, 3) < q(-1, 4));
        assert_eq!(q(-2, 3).powi(5), Ok(q(-32, 243)));
        assert_eq!(Rational::int(-1).powi(1 << 40), Ok(Rational::ONE));
        assert_eq!(Rational::int(-1).powi((1 << 40) + 1), Ok(Rational::int(-1)));
    }

    #[test]
    fn overflow_is_an_error_not_a_panic_or_a_wrapped_number() {
        let big = Rational::int(i128::MAX / 2 + 1);
        assert_eq!(big.checked_add(big), Err(Overflow));
        assert_eq!(big.checked_mul(Rational::int(2)), Err(Overflow));
        assert_eq!(big.checked_sub(-big), Err(Overflow));
        assert_eq!(Rational::int(10).powi(40), Err(Overflow));
        assert_eq!(q(1, 10).powi(40), Err(Overflow));
        assert_eq!(Rational::ONE.checked_div(Rational::ZERO), Err(Overflow));
        assert_eq!(Rational::ZERO.powi(-1), Err(Overflow));
        // i128::MIN is never a numerator, so negating what the operations return is exact
        let max = Rational::int(i128::MAX);
        assert_eq!((-max).checked_sub(Rational::ONE), Err(Overflow));
        assert_eq!(
            (-max).checked_add(Rational::ONE).map(|x| -x),
            Ok(Rational::int(i128::MAX - 1))
        );
    }

    #[test]
    fn comparison_is_exact_where_cross_products_overflow() {
        let m = i128::MAX;
        // (m-1)/m < m/(m-1) - the cross products overflow
        assert!(q(m - 1, m) < q(m, m - 1));
        assert!(q(-(m - 1), m) > q(-m, m - 1));
        assert!(q(m - 2, m - 1) < q(m - 1, m));
        assert_eq!(q(m, 3).cmp(&q(m, 3)), Ordering::Equal);
        assert!(q(m, 2) > q(m - 1, 2));
        assert!(q(1, m) < q(1, m - 1));
    }

    #[test]
    fn decimals_parse_exactly() {
        assert_eq!(Rational::parse_decimal("0.8"), Some(q(4, 5)));
        assert_eq!(Rational::parse_decimal("9.8"), Some(q(49, 5)));
        assert_eq!(Rational::parse_decimal("1000"), Some(Rational::int(1000)));
        assert_eq!(Rational::parse_decimal("1.5e-3"), Some(q(3, 2000)));
        assert_eq!(Rational::parse_decimal("2E2"), Some(Rational::int(200)));
        assert_eq!(Rational::parse_decimal("x1"), None);
        assert_eq!(Rational::parse_decimal("."), None);
    }
}
