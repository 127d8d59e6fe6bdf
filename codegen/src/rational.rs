//! Exact rational constants for the symbolic engine (reduced `i128` fractions).
//!
//! Model files hold small numbers (`1/2`, `0.8`, `2`), and the mechanics only
//! multiplies and adds them a few times, so 128-bit numerators never come close
//! to overflowing in practice. Should one ever overflow, the operation panics
//! with a clear message rather than wrapping silently; the build script turns
//! that into an error naming the model.

use std::cmp::Ordering;
use std::fmt;

/// A reduced fraction `num / den` with `den > 0`.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub struct Rational {
    num: i128,
    den: i128,
}

fn gcd(mut a: i128, mut b: i128) -> i128 {
    a = a.abs();
    b = b.abs();
    while b != 0 {
        let t = a % b;
        a = b;
        b = t;
    }
    a
}

fn checked(v: Option<i128>) -> i128 {
    v.expect(
        "rational constant overflowed 128 bits; the model's numbers are too large or too precise",
    )
}

impl Rational {
    /// Zero.
    pub const ZERO: Rational = Rational { num: 0, den: 1 };
    /// One.
    pub const ONE: Rational = Rational { num: 1, den: 1 };

    /// `num / den`, reduced. Panics if `den == 0`.
    pub fn new(num: i128, den: i128) -> Rational {
        assert!(den != 0, "rational with zero denominator");
        let g = gcd(num, den).max(1);
        let sign = if den < 0 { -1 } else { 1 };
        Rational {
            num: sign * num / g,
            den: sign * den / g,
        }
    }

    /// The integer `n`.
    pub fn int(n: i128) -> Rational {
        Rational { num: n, den: 1 }
    }

    /// The integer `n`, in constants.
    pub const fn int_const(n: i128) -> Rational {
        Rational { num: n, den: 1 }
    }

    /// `self + other`, or `None` on overflow.
    pub fn checked_add(self, other: Rational) -> Option<Rational> {
        let num = self
            .num
            .checked_mul(other.den)?
            .checked_add(other.num.checked_mul(self.den)?)?;
        Some(Rational::new(num, self.den.checked_mul(other.den)?))
    }

    /// `self * other`, or `None` on overflow.
    pub fn checked_mul(self, other: Rational) -> Option<Rational> {
        Some(Rational::new(
            self.num.checked_mul(other.num)?,
            self.den.checked_mul(other.den)?,
        ))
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
        let scale = exponent - frac_part.len() as i32;
        if scale.unsigned_abs() > 30 {
            return None;
        }
        let pow = 10i128.checked_pow(scale.unsigned_abs())?;
        Some(if scale >= 0 {
            Rational::new(num.checked_mul(pow)?, 1)
        } else {
            Rational::new(num, pow)
        })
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

    /// `self^e` for an integer exponent (`0^negative` panics).
    ///
    /// By repeated squaring, so a large exponent overflows (and panics) at once
    /// instead of looping: `1^(2^24)` takes 24 steps, not 16 million.
    pub fn powi(self, e: i128) -> Rational {
        let mut out = Rational::ONE;
        let mut base = if e < 0 { Rational::ONE / self } else { self };
        if base.is_zero() || base.is_one() {
            return if e == 0 { Rational::ONE } else { base };
        }
        let mut n = e.unsigned_abs();
        while n > 0 {
            if n & 1 == 1 {
                out = out * base;
            }
            n >>= 1;
            if n > 0 {
                base = base * base;
            }
        }
        out
    }

    /// Absolute value.
    pub fn abs(self) -> Rational {
        Rational {
            num: self.num.abs(),
            den: self.den,
        }
    }
}

impl std::ops::Add for Rational {
    type Output = Rational;
    fn add(self, o: Rational) -> Rational {
        let g = gcd(self.den, o.den);
        let l = checked((self.den / g).checked_mul(o.den));
        let a = checked(self.num.checked_mul(l / self.den));
        let b = checked(o.num.checked_mul(l / o.den));
        Rational::new(checked(a.checked_add(b)), l)
    }
}

impl std::ops::Neg for Rational {
    type Output = Rational;
    fn neg(self) -> Rational {
        Rational {
            num: -self.num,
            den: self.den,
        }
    }
}

impl std::ops::Sub for Rational {
    type Output = Rational;
    fn sub(self, o: Rational) -> Rational {
        self + (-o)
    }
}

impl std::ops::Mul for Rational {
    type Output = Rational;
    fn mul(self, o: Rational) -> Rational {
        let g1 = gcd(self.num, o.den).max(1);
        let g2 = gcd(o.num, self.den).max(1);
        let num = checked((self.num / g1).checked_mul(o.num / g2));
        let den = checked((self.den / g2).checked_mul(o.den / g1));
        Rational::new(num, den)
    }
}

impl std::ops::Div for Rational {
    type Output = Rational;
    fn div(self, o: Rational) -> Rational {
        assert!(o.num != 0, "division by the rational zero");
        self * Rational {
            num: o.den,
            den: o.num,
        }
        .normalized()
    }
}

impl Rational {
    fn normalized(self) -> Rational {
        Rational::new(self.num, self.den)
    }
}

impl PartialOrd for Rational {
    fn partial_cmp(&self, o: &Rational) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

impl Ord for Rational {
    fn cmp(&self, o: &Rational) -> Ordering {
        (self.num * o.den).cmp(&(o.num * self.den))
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

    #[test]
    fn arithmetic_is_exact_and_reduced() {
        let half = Rational::new(1, 2);
        let third = Rational::new(-2, -6);
        assert_eq!(half + third, Rational::new(5, 6));
        assert_eq!(half - third, Rational::new(1, 6));
        assert_eq!(half * third, Rational::new(1, 6));
        assert_eq!(half / third, Rational::new(3, 2));
        assert_eq!(Rational::new(3, -6), Rational::new(-1, 2));
        assert_eq!(Rational::new(2, 3).powi(-2), Rational::new(9, 4));
        assert!(Rational::new(-1, 3) < Rational::new(-1, 4));
        assert_eq!(Rational::new(-2, 3).powi(5), Rational::new(-32, 243));
        assert_eq!(Rational::int(-1).powi(1 << 40), Rational::ONE);
        assert_eq!(Rational::int(-1).powi((1 << 40) + 1), Rational::int(-1));
    }

    #[test]
    fn decimals_parse_exactly() {
        assert_eq!(Rational::parse_decimal("0.8"), Some(Rational::new(4, 5)));
        assert_eq!(Rational::parse_decimal("9.8"), Some(Rational::new(49, 5)));
        assert_eq!(Rational::parse_decimal("1000"), Some(Rational::int(1000)));
        assert_eq!(
            Rational::parse_decimal("1.5e-3"),
            Some(Rational::new(3, 2000))
        );
        assert_eq!(Rational::parse_decimal("2E2"), Some(Rational::int(200)));
        assert_eq!(Rational::parse_decimal("x1"), None);
        assert_eq!(Rational::parse_decimal("."), None);
    }
}
