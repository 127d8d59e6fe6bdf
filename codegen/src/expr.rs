//! The symbolic engine: an interned expression DAG with exact rational constants.
//!
//! Every expression is built through [`Arena`], which keeps it in a canonical
//! form, so that equal expressions are the same node ([`ExprId`]):
//! - sums are `constant + Σ cᵢ·tᵢ` with rational `cᵢ ≠ 0` and distinct terms `tᵢ`
//!   sorted by id (like terms are collected, constants folded);
//! - products are `Π bᵢ^eᵢ` with rational exponents, distinct bases sorted by id;
//!   products of sums are expanded, so that like terms meet and cancel;
//! - `sin` and `cos` take arguments whose leading coefficient is positive
//!   (`cos(−x) = cos x`, `sin(−x) = −sin x`);
//! - inside a sum, `c·X·sin²u + c·X·cos²u → c·X`,
//!   `c·X·cos u·cos v ∓ c·X·sin u·sin v → c·X·cos(u ± v)` and
//!   `c·X·sin u·cos v ± c·X·cos u·sin v → c·X·sin(u ± v)`.
//!
//! Differentiation, substitution and evaluation work on this form; common
//! subexpressions are shared by construction and eliminated at emission.
//!
//! The constants are exact and checked ([`Rational`]'s operations return
//! `Result<_, Overflow>`). The simplifications propagate an [`Overflow`] with `?` up to
//! the public constructor that met it, which records the first one
//! ([`Arena::overflow`]) and stands the constant `1` in for the unrepresentable result,
//! so that the derivation runs on to the next checkpoint without panicking; each stage
//! of the pipeline (lowering, derivation, emission) checks the record and reports the
//! overflow as a located diagnostic.

use crate::rational::{Overflow, Rational};
use std::collections::{BTreeMap, HashMap};

/// A handle to an interned expression.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Debug)]
pub struct ExprId(u32);

impl ExprId {
    /// Position in the arena (creation order).
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// What a symbol stands for; emission binds each kind differently.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub enum SymbolKind {
    /// A model parameter (a field of the generated `Params`).
    Param(usize),
    /// Generalized coordinate `index` of phase `phase`.
    Coord { phase: usize, index: usize },
    /// Generalized velocity `index` of phase `phase`.
    Velocity { phase: usize, index: usize },
    /// Anything else (tests, intermediate unknowns).
    Free,
}

/// A named symbol.
#[derive(Clone, Debug)]
pub struct Symbol {
    /// Display name (a validated identifier).
    pub name: String,
    /// What it stands for.
    pub kind: SymbolKind,
}

/// One node of the DAG, in canonical form.
#[derive(Clone, PartialEq, Eq, Hash, Debug)]
pub enum Node {
    /// An exact constant.
    Num(Rational),
    /// A symbol, by index into [`Arena::symbols`].
    Sym(u32),
    /// `constant + Σ coeff·term`.
    Add {
        constant: Rational,
        terms: Vec<(ExprId, Rational)>,
    },
    /// `Π base^exponent`.
    Mul(Vec<(ExprId, Rational)>),
    /// `sin(arg)`.
    Sin(ExprId),
    /// `cos(arg)`.
    Cos(ExprId),
}

/// Owner of all expressions and symbols of one model.
#[derive(Clone, Default, Debug)]
pub struct Arena {
    nodes: Vec<Node>,
    deps: Vec<u128>,
    interned: HashMap<Node, ExprId>,
    symbols: Vec<Symbol>,
    symbol_ids: HashMap<String, ExprId>,
    diff_memo: HashMap<(ExprId, u32), ExprId>,
    overflow: Option<Overflow>,
}

/// A term that combines with another into one sine or cosine of a sum of angles.
struct AngleSum {
    /// The other term.
    partner: ExprId,
    /// What multiplies both besides the two sines or cosines (`None` for 1).
    rest: Option<ExprId>,
    /// The coefficient of `rest·f1·f2`.
    base: Rational,
    /// The combined sine or cosine.
    trig: ExprId,
}

/// Upper bound on symbols per model (dependency sets are 128-bit masks).
pub const MAX_SYMBOLS: usize = 128;

impl Arena {
    /// An empty arena.
    pub fn new() -> Arena {
        Arena::default()
    }

    /// The node behind an id.
    pub fn node(&self, e: ExprId) -> &Node {
        &self.nodes[e.index()]
    }

    /// All symbols, in creation order.
    pub fn symbols(&self) -> &[Symbol] {
        &self.symbols
    }

    /// Number of interned nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// True if no node was interned yet.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The first exact-arithmetic overflow met by a constructor, if any: its result was
    /// replaced by `1`, so the expressions built since are not the model's.
    pub fn overflow(&self) -> Option<Overflow> {
        self.overflow
    }

    /// Takes the recorded overflow, once a diagnostic reports it.
    pub fn take_overflow(&mut self) -> Option<Overflow> {
        self.overflow.take()
    }

    /// [`Arena::overflow`] as a `Result`, for the checkpoints of the pipeline.
    pub fn check_overflow(&self) -> Result<(), Overflow> {
        self.overflow.map_or(Ok(()), Err)
    }

    /// The result of a checked construction: the expression, or `1` after recording the
    /// overflow.
    fn settle(&mut self, r: Result<ExprId, Overflow>) -> ExprId {
        match r {
            Ok(e) => e,
            Err(o) => {
                self.overflow.get_or_insert(o);
                self.int(1)
            }
        }
    }

    /// The set of symbols an expression depends on, as a bit mask.
    pub fn deps(&self, e: ExprId) -> u128 {
        self.deps[e.index()]
    }

    fn intern(&mut self, node: Node) -> ExprId {
        if let Some(&id) = self.interned.get(&node) {
            return id;
        }
        let deps = match &node {
            Node::Num(_) => 0,
            Node::Sym(s) => 1u128 << s,
            Node::Add { terms, .. } => terms.iter().fold(0, |m, (t, _)| m | self.deps(*t)),
            Node::Mul(fs) => fs.iter().fold(0, |m, (b, _)| m | self.deps(*b)),
            Node::Sin(a) | Node::Cos(a) => self.deps(*a),
        };
        let id = ExprId(self.nodes.len() as u32);
        self.nodes.push(node.clone());
        self.deps.push(deps);
        self.interned.insert(node, id);
        id
    }

    /// The constant `q`.
    pub fn num(&mut self, q: Rational) -> ExprId {
        self.intern(Node::Num(q))
    }

    /// The integer constant `n`.
    pub fn int(&mut self, n: i128) -> ExprId {
        self.num(Rational::int(n))
    }

    /// The symbol with this unique key, created on first use.
    ///
    /// `key` distinguishes symbols of the same display name (a coordinate `q1`
    /// exists once per phase); `name` is what printing shows.
    pub fn symbol(&mut self, key: &str, name: &str, kind: SymbolKind) -> ExprId {
        if let Some(&id) = self.symbol_ids.get(key) {
            return id;
        }
        assert!(
            self.symbols.len() < MAX_SYMBOLS,
            "more than {MAX_SYMBOLS} symbols in one model"
        );
        let index = self.symbols.len() as u32;
        self.symbols.push(Symbol {
            name: name.to_string(),
            kind,
        });
        let id = self.intern(Node::Sym(index));
        self.symbol_ids.insert(key.to_string(), id);
        id
    }

    /// The symbol index of a `Sym` node.
    pub fn symbol_index(&self, e: ExprId) -> Option<u32> {
        match self.node(e) {
            Node::Sym(s) => Some(*s),
            _ => None,
        }
    }

    /// The constant value, if `e` is a number.
    pub fn as_num(&self, e: ExprId) -> Option<Rational> {
        match self.node(e) {
            Node::Num(q) => Some(*q),
            _ => None,
        }
    }

    /// `e` as `constant + Σ coeff·term`.
    pub fn terms_of(&self, e: ExprId) -> (Rational, Vec<(ExprId, Rational)>) {
        match self.node(e) {
            Node::Num(q) => (*q, vec![]),
            Node::Add { constant, terms } => (*constant, terms.clone()),
            _ => (Rational::ZERO, vec![(e, Rational::ONE)]),
        }
    }

    /// `e` as `Π base^exponent` (a non-product is one factor).
    pub fn factors_of(&self, e: ExprId) -> Vec<(ExprId, Rational)> {
        match self.node(e) {
            Node::Mul(fs) => fs.clone(),
            _ => vec![(e, Rational::ONE)],
        }
    }

    // ----- sums -------------------------------------------------------------

    /// `a + b`.
    pub fn add(&mut self, a: ExprId, b: ExprId) -> ExprId {
        self.sum([a, b])
    }

    /// `a − b`.
    pub fn sub(&mut self, a: ExprId, b: ExprId) -> ExprId {
        let nb = self.neg(b);
        self.sum([a, nb])
    }

    /// `−e`.
    pub fn neg(&mut self, e: ExprId) -> ExprId {
        self.scale(e, -Rational::ONE)
    }

    /// `q·e`.
    pub fn scale(&mut self, e: ExprId, q: Rational) -> ExprId {
        let r = self.try_scale(e, q);
        self.settle(r)
    }

    fn try_scale(&mut self, e: ExprId, q: Rational) -> Result<ExprId, Overflow> {
        let (c, ts) = self.terms_of(e);
        let mut map = BTreeMap::new();
        for (t, k) in ts {
            map.insert(t, k.checked_mul(q)?);
        }
        self.build_sum(c.checked_mul(q)?, map)
    }

    /// The sum of all items.
    pub fn sum<I: IntoIterator<Item = ExprId>>(&mut self, items: I) -> ExprId {
        let r = self.try_sum(items);
        self.settle(r)
    }

    fn try_sum<I: IntoIterator<Item = ExprId>>(&mut self, items: I) -> Result<ExprId, Overflow> {
        let mut constant = Rational::ZERO;
        let mut map: BTreeMap<ExprId, Rational> = BTreeMap::new();
        for e in items {
            let (c, ts) = self.terms_of(e);
            constant = constant.checked_add(c)?;
            for (t, k) in ts {
                let v = map
                    .get(&t)
                    .copied()
                    .unwrap_or(Rational::ZERO)
                    .checked_add(k)?;
                map.insert(t, v);
            }
        }
        self.build_sum(constant, map)
    }

    fn build_sum(
        &mut self,
        mut constant: Rational,
        mut map: BTreeMap<ExprId, Rational>,
    ) -> Result<ExprId, Overflow> {
        map.retain(|_, k| !k.is_zero());
        for _ in 0..64 {
            if !self.apply_trig_identities(&mut constant, &mut map)? {
                break;
            }
            map.retain(|_, k| !k.is_zero());
        }
        if map.is_empty() {
            return Ok(self.num(constant));
        }
        if constant.is_zero() && map.len() == 1 {
            let (&t, &k) = map.iter().next().unwrap();
            if k.is_one() {
                return Ok(t);
            }
        }
        let terms = map.into_iter().collect();
        Ok(self.intern(Node::Add { constant, terms }))
    }

    /// Adds `k·mono` (or `k` if `mono` is `None`) into a term map.
    fn accumulate(
        constant: &mut Rational,
        map: &mut BTreeMap<ExprId, Rational>,
        k: Rational,
        mono: Option<ExprId>,
    ) -> Result<(), Overflow> {
        match mono {
            None => *constant = constant.checked_add(k)?,
            Some(m) => {
                let v = map
                    .get(&m)
                    .copied()
                    .unwrap_or(Rational::ZERO)
                    .checked_add(k)?;
                map.insert(m, v);
            }
        }
        Ok(())
    }

    /// One pass of the trigonometric identities over a sum; true if it changed.
    fn apply_trig_identities(
        &mut self,
        constant: &mut Rational,
        map: &mut BTreeMap<ExprId, Rational>,
    ) -> Result<bool, Overflow> {
        let terms: Vec<(ExprId, Rational)> = map.iter().map(|(t, k)| (*t, *k)).collect();
        for &term in &terms {
            if self.pythagorean_identity(constant, map, term)?
                || self.angle_sum_identity(constant, map, term)?
            {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// `c·X·sin²u + c·X·cos²u → c·X` for the term `(m, c)` of the sum; true if it applied.
    fn pythagorean_identity(
        &mut self,
        constant: &mut Rational,
        map: &mut BTreeMap<ExprId, Rational>,
        (m, c): (ExprId, Rational),
    ) -> Result<bool, Overflow> {
        let factors = self.factors_of(m);
        for &(base, e) in &factors {
            let Node::Sin(u) = *self.node(base) else {
                continue;
            };
            if !(e.is_integer() && e >= Rational::int(2)) {
                continue;
            }
            let cos_u = self.cos(u);
            let (rest_k, rest) = self.mono_with(&factors, &[(base, -Rational::int(2))])?;
            let (pk, partner) = self.mono_times(rest, &[(cos_u, Rational::int(2))])?;
            let Some(partner) = partner else {
                continue; // cos² is never constant
            };
            let k = c.checked_mul(rest_k)?;
            if map.get(&partner).copied() == Some(k.checked_div(pk)?) && partner != m {
                map.remove(&m);
                map.remove(&partner);
                Self::accumulate(constant, map, k, rest)?;
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// `c·X·cos u·cos v ∓ c·X·sin u·sin v → c·X·cos(u ± v)` and
    /// `c·X·sin u·cos v ± c·X·cos u·sin v → c·X·sin(u ± v)` for the term `(m, c)` of the sum;
    /// true if one applied.
    fn angle_sum_identity(
        &mut self,
        constant: &mut Rational,
        map: &mut BTreeMap<ExprId, Rational>,
        (m, c): (ExprId, Rational),
    ) -> Result<bool, Overflow> {
        let factors = self.factors_of(m);
        let singles: Vec<ExprId> = factors
            .iter()
            .filter(|(_, e)| e.is_one())
            .map(|(b, _)| *b)
            .collect();
        for (i, &f1) in singles.iter().enumerate() {
            for &f2 in singles.iter().skip(i + 1) {
                let Some(found) = self.angle_sum_partner(map, (m, c), &factors, (f1, f2))? else {
                    continue;
                };
                let AngleSum {
                    partner,
                    rest,
                    base,
                    trig,
                } = found;
                map.remove(&m);
                map.remove(&partner);
                let rest_e = match rest {
                    Some(r) => r,
                    None => self.int(1),
                };
                let prod = self.mul(rest_e, trig);
                let (pc0, pts) = self.terms_of(prod);
                *constant = constant.checked_add(pc0.checked_mul(base)?)?;
                for (t, k) in pts {
                    Self::accumulate(constant, map, k.checked_mul(base)?, Some(t))?;
                }
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// The term of the sum that combines with `(m, c)`'s factors `f1·f2` (two sines or
    /// cosines) into one sine or cosine of a sum of angles, if there is one.
    fn angle_sum_partner(
        &mut self,
        map: &BTreeMap<ExprId, Rational>,
        (m, c): (ExprId, Rational),
        factors: &[(ExprId, Rational)],
        (f1, f2): (ExprId, ExprId),
    ) -> Result<Option<AngleSum>, Overflow> {
        let (n1, n2) = (self.node(f1).clone(), self.node(f2).clone());
        let (u, v, kind) = match (n1, n2) {
            (Node::Cos(u), Node::Cos(v)) => (u, v, 0),
            (Node::Sin(u), Node::Cos(v)) => (u, v, 1),
            (Node::Cos(v), Node::Sin(u)) => (u, v, 1),
            _ => return Ok(None),
        };
        let (rest_k, rest) =
            self.mono_with(factors, &[(f1, -Rational::ONE), (f2, -Rational::ONE)])?;
        let (su, sv, cu) = (self.sin(u), self.sin(v), self.cos(u));
        let partner_factors = if kind == 0 { [su, sv] } else { [cu, sv] };
        // sin/cos with negative arguments flip sign: normalize the partner.
        let mut pf = Vec::new();
        let mut sign = Rational::ONE;
        for p in partner_factors {
            let (pc, pt) = self.terms_of(p);
            debug_assert!(pc.is_zero());
            let Some(&(pt, pk)) = pt.first() else {
                return Ok(None);
            };
            sign = sign.checked_mul(pk)?;
            pf.push((pt, Rational::ONE));
        }
        let (pk, partner) = self.mono_times(rest, &pf)?;
        let Some(partner) = partner else {
            return Ok(None);
        };
        if partner == m {
            return Ok(None);
        }
        let Some(&pc) = map.get(&partner) else {
            return Ok(None);
        };
        // coefficient of rest·(partner factors as written)
        let pc = pc.checked_mul(pk)?.checked_mul(sign)?;
        let base = c.checked_mul(rest_k)?; // coefficient of rest·f1·f2
        let trig = if kind == 0 {
            if pc == -base {
                let s = self.add(u, v);
                self.cos(s)
            } else if pc == base {
                let s = self.sub(u, v);
                self.cos(s)
            } else {
                return Ok(None);
            }
        } else if pc == base {
            let s = self.add(u, v);
            self.sin(s)
        } else if pc == -base {
            let s = self.sub(u, v);
            self.sin(s)
        } else {
            return Ok(None);
        };
        Ok(Some(AngleSum {
            partner,
            rest,
            base,
            trig,
        }))
    }

    // ----- products ---------------------------------------------------------

    /// Builds a monomial from merged factors: `(coefficient, monomial or None for 1)`.
    fn build_mono(
        &mut self,
        mut fs: BTreeMap<ExprId, Rational>,
    ) -> Result<(Rational, Option<ExprId>), Overflow> {
        let mut coeff = Rational::ONE;
        fs.retain(|_, e| !e.is_zero());
        // integer powers of numbers fold into the coefficient
        let nums: Vec<ExprId> = fs
            .iter()
            .filter(|(b, e)| {
                // 0^negative stays a visible power (validation refuses it), not an overflow
                e.is_integer()
                    && self
                        .as_num(**b)
                        .is_some_and(|q| !(q.is_zero() && e.is_negative()))
            })
            .map(|(b, _)| *b)
            .collect();
        for b in nums {
            let (Some(e), Some(q)) = (fs.remove(&b), self.as_num(b)) else {
                continue;
            };
            coeff = coeff.checked_mul(q.powi(e.numer())?)?;
        }
        if fs.is_empty() {
            return Ok((coeff, None));
        }
        if fs.len() == 1 {
            let (&b, &e) = fs.iter().next().unwrap();
            if e.is_one() {
                return Ok((coeff, Some(b)));
            }
        }
        let id = self.intern(Node::Mul(fs.into_iter().collect()));
        Ok((coeff, Some(id)))
    }

    /// `factors · Π extra` as a monomial.
    fn mono_with(
        &mut self,
        factors: &[(ExprId, Rational)],
        extra: &[(ExprId, Rational)],
    ) -> Result<(Rational, Option<ExprId>), Overflow> {
        let mut fs: BTreeMap<ExprId, Rational> = BTreeMap::new();
        for &(b, e) in factors.iter().chain(extra) {
            let v = fs
                .get(&b)
                .copied()
                .unwrap_or(Rational::ZERO)
                .checked_add(e)?;
            fs.insert(b, v);
        }
        self.build_mono(fs)
    }

    fn mono_times(
        &mut self,
        mono: Option<ExprId>,
        extra: &[(ExprId, Rational)],
    ) -> Result<(Rational, Option<ExprId>), Overflow> {
        let factors = match mono {
            Some(m) => self.factors_of(m),
            None => vec![],
        };
        self.mono_with(&factors, extra)
    }

    /// `a · b`, expanding sums.
    pub fn mul(&mut self, a: ExprId, b: ExprId) -> ExprId {
        let r = self.try_mul(a, b);
        self.settle(r)
    }

    fn try_mul(&mut self, a: ExprId, b: ExprId) -> Result<ExprId, Overflow> {
        let (ca, ta) = self.terms_of(a);
        let (cb, tb) = self.terms_of(b);
        let mut constant = ca.checked_mul(cb)?;
        let mut map: BTreeMap<ExprId, Rational> = BTreeMap::new();
        if !ca.is_zero() {
            for &(t, k) in &tb {
                Self::accumulate(&mut constant, &mut map, k.checked_mul(ca)?, Some(t))?;
            }
        }
        if !cb.is_zero() {
            for &(t, k) in &ta {
                Self::accumulate(&mut constant, &mut map, k.checked_mul(cb)?, Some(t))?;
            }
        }
        for &(x, kx) in &ta {
            let fx = self.factors_of(x);
            for &(y, ky) in &tb {
                let fy = self.factors_of(y);
                let (k, mono) = self.mono_with(&fx, &fy)?;
                let k = k.checked_mul(kx)?.checked_mul(ky)?;
                Self::accumulate(&mut constant, &mut map, k, mono)?;
            }
        }
        self.build_sum(constant, map)
    }

    /// The product of all items.
    pub fn product<I: IntoIterator<Item = ExprId>>(&mut self, items: I) -> ExprId {
        let mut acc = self.int(1);
        for e in items {
            acc = self.mul(acc, e);
        }
        acc
    }

    /// `a / b`.
    pub fn div(&mut self, a: ExprId, b: ExprId) -> ExprId {
        let inv = self.pow(b, -Rational::ONE);
        self.mul(a, inv)
    }

    /// `e^q` for a rational exponent (`sqrt` is `q = 1/2`).
    ///
    /// Positive integer powers of sums are expanded (up to the fourth power);
    /// other powers of sums, and non-integer powers of products, stay whole.
    pub fn pow(&mut self, e: ExprId, q: Rational) -> ExprId {
        let r = self.try_pow(e, q);
        self.settle(r)
    }

    fn try_pow(&mut self, e: ExprId, q: Rational) -> Result<ExprId, Overflow> {
        if q.is_zero() {
            return Ok(self.int(1));
        }
        if q.is_one() {
            return Ok(e);
        }
        if let Some(c) = self.as_num(e) {
            if q.is_integer() {
                if c.is_zero() && q.is_negative() {
                    // Division by an exact zero: keep it visible rather than panic;
                    // validation rejects models that produce it.
                    return self.opaque_power(e, q);
                }
                return Ok(self.num(c.powi(q.numer())?));
            }
            return self.opaque_power(e, q);
        }
        let (c, ts) = self.terms_of(e);
        if c.is_zero() && ts.len() == 1 {
            let (t, k) = ts[0];
            // (k·t)^q = k^q · t^q when k^q is exact
            let kq = if q.is_integer() {
                Some(k.powi(q.numer())?)
            } else if k.is_one() {
                Some(Rational::ONE)
            } else {
                None
            };
            if let Some(kq) = kq {
                let factors = self.factors_of(t);
                let inner_ok = q.is_integer() || factors.len() == 1;
                if inner_ok {
                    let fs: Vec<(ExprId, Rational)> = if q.is_integer() {
                        factors
                            .iter()
                            .map(|(b, x)| Ok((*b, x.checked_mul(q)?)))
                            .collect::<Result<_, Overflow>>()?
                    } else {
                        // a single base raised to x, then to q: only exact if x = 1
                        if !factors[0].1.is_one() {
                            return self.opaque_power(e, q);
                        }
                        vec![(factors[0].0, q)]
                    };
                    let (k2, mono) = self.mono_with(&fs, &[])?;
                    let m = match mono {
                        Some(m) => m,
                        None => self.int(1),
                    };
                    return self.try_scale(m, kq.checked_mul(k2)?);
                }
            }
            return self.opaque_power(e, q);
        }
        // a genuine sum
        if q.is_integer() && !q.is_negative() && q <= Rational::int(4) {
            let mut acc = e;
            for _ in 1..q.numer() {
                acc = self.try_mul(acc, e)?;
            }
            return Ok(acc);
        }
        self.opaque_power(e, q)
    }

    fn opaque_power(&mut self, e: ExprId, q: Rational) -> Result<ExprId, Overflow> {
        let mut fs = BTreeMap::new();
        fs.insert(e, q);
        let (k, m) = self.build_mono(fs)?;
        // a power with a non-zero exponent of a non-number is never constant
        let m = m.unwrap_or(e);
        self.try_scale(m, k)
    }

    /// `sqrt(e)`.
    pub fn sqrt(&mut self, e: ExprId) -> ExprId {
        self.pow(e, Rational::new(1, 2))
    }

    // ----- trigonometry -----------------------------------------------------

    /// True if the canonical form of `e` leads with a negative coefficient.
    fn leads_negative(&self, e: ExprId) -> bool {
        match self.node(e) {
            Node::Num(q) => q.is_negative(),
            Node::Add { constant, terms } => match terms.first() {
                Some((_, k)) => k.is_negative(),
                None => constant.is_negative(),
            },
            _ => false,
        }
    }

    /// `sin(e)`.
    pub fn sin(&mut self, e: ExprId) -> ExprId {
        if self.as_num(e).is_some_and(|q| q.is_zero()) {
            return self.int(0);
        }
        if self.leads_negative(e) {
            let n = self.neg(e);
            let s = self.sin(n);
            return self.neg(s);
        }
        self.intern(Node::Sin(e))
    }

    /// `cos(e)`.
    pub fn cos(&mut self, e: ExprId) -> ExprId {
        if self.as_num(e).is_some_and(|q| q.is_zero()) {
            return self.int(1);
        }
        if self.leads_negative(e) {
            let n = self.neg(e);
            return self.cos(n);
        }
        self.intern(Node::Cos(e))
    }

    // ----- calculus and evaluation ------------------------------------------

    /// `∂e/∂sym` for a symbol node `sym`.
    pub fn diff(&mut self, e: ExprId, sym: ExprId) -> ExprId {
        let s = self
            .symbol_index(sym)
            .expect("differentiation variable must be a symbol");
        self.diff_by(e, s)
    }

    fn diff_by(&mut self, e: ExprId, s: u32) -> ExprId {
        if self.deps(e) & (1u128 << s) == 0 {
            return self.int(0);
        }
        if let Some(&d) = self.diff_memo.get(&(e, s)) {
            return d;
        }
        let d = match self.node(e).clone() {
            Node::Num(_) => self.int(0),
            Node::Sym(x) => self.int(if x == s { 1 } else { 0 }),
            Node::Add { terms, .. } => {
                let parts: Vec<ExprId> = terms
                    .iter()
                    .map(|&(t, k)| {
                        let dt = self.diff_by(t, s);
                        self.scale(dt, k)
                    })
                    .collect();
                self.sum(parts)
            }
            Node::Mul(fs) => {
                let mut parts = Vec::new();
                for (i, &(b, _)) in fs.iter().enumerate() {
                    let db = self.diff_by(b, s);
                    if self.as_num(db).is_some_and(|q| q.is_zero()) {
                        continue;
                    }
                    let r = self.diff_factor(&fs, i, db);
                    parts.push(self.settle(r));
                }
                self.sum(parts)
            }
            Node::Sin(u) => {
                let du = self.diff_by(u, s);
                let c = self.cos(u);
                self.mul(c, du)
            }
            Node::Cos(u) => {
                let du = self.diff_by(u, s);
                let sn = self.sin(u);
                let p = self.mul(sn, du);
                self.neg(p)
            }
        };
        self.diff_memo.insert((e, s), d);
        d
    }

    /// `∂(Π bᵢ^xᵢ)/∂b_i · ∂b_i` for factor `i` with derivative `db`: `x_i b_i^(x_i − 1) Π_(j≠i) b_j^x_j · db`.
    fn diff_factor(
        &mut self,
        fs: &[(ExprId, Rational)],
        i: usize,
        db: ExprId,
    ) -> Result<ExprId, Overflow> {
        let x = fs[i].1;
        let mut others: Vec<(ExprId, Rational)> = fs.to_vec();
        others[i].1 = x.checked_sub(Rational::ONE)?;
        let (k, mono) = self.mono_with(&others, &[])?;
        let m = match mono {
            Some(m) => m,
            None => self.int(1),
        };
        let term = self.try_mul(m, db)?;
        self.try_scale(term, k.checked_mul(x)?)
    }

    /// Replaces symbols by expressions (`map` from symbol node to replacement).
    pub fn substitute(&mut self, e: ExprId, map: &HashMap<ExprId, ExprId>) -> ExprId {
        let mut memo = HashMap::new();
        let mask = map.keys().fold(0u128, |m, k| m | self.deps(*k));
        self.subst_rec(e, map, mask, &mut memo)
    }

    fn subst_rec(
        &mut self,
        e: ExprId,
        map: &HashMap<ExprId, ExprId>,
        mask: u128,
        memo: &mut HashMap<ExprId, ExprId>,
    ) -> ExprId {
        if self.deps(e) & mask == 0 {
            return e;
        }
        if let Some(&r) = memo.get(&e) {
            return r;
        }
        let r = match self.node(e).clone() {
            Node::Num(_) => e,
            Node::Sym(_) => map.get(&e).copied().unwrap_or(e),
            Node::Add { constant, terms } => {
                let mut parts = vec![self.num(constant)];
                for (t, k) in terms {
                    let st = self.subst_rec(t, map, mask, memo);
                    parts.push(self.scale(st, k));
                }
                self.sum(parts)
            }
            Node::Mul(fs) => {
                let mut acc = self.int(1);
                for (b, x) in fs {
                    let sb = self.subst_rec(b, map, mask, memo);
                    let p = self.pow(sb, x);
                    acc = self.mul(acc, p);
                }
                acc
            }
            Node::Sin(u) => {
                let su = self.subst_rec(u, map, mask, memo);
                self.sin(su)
            }
            Node::Cos(u) => {
                let su = self.subst_rec(u, map, mask, memo);
                self.cos(su)
            }
        };
        memo.insert(e, r);
        r
    }

    /// Numerical value with `values[i]` for symbol `i`.
    pub fn eval(&self, e: ExprId, values: &[f64]) -> f64 {
        let mut memo = HashMap::new();
        self.eval_rec(e, values, &mut memo)
    }

    fn eval_rec(&self, e: ExprId, values: &[f64], memo: &mut HashMap<ExprId, f64>) -> f64 {
        if let Some(&v) = memo.get(&e) {
            return v;
        }
        let v = match self.node(e) {
            Node::Num(q) => q.to_f64(),
            Node::Sym(s) => values[*s as usize],
            Node::Add { constant, terms } => terms.iter().fold(constant.to_f64(), |acc, (t, k)| {
                acc + k.to_f64() * self.eval_rec(*t, values, memo)
            }),
            Node::Mul(fs) => fs.iter().fold(1.0, |acc, (b, x)| {
                let bv = self.eval_rec(*b, values, memo);
                acc * if x.is_integer() {
                    bv.powi(x.numer() as i32)
                } else {
                    bv.powf(x.to_f64())
                }
            }),
            Node::Sin(u) => self.eval_rec(*u, values, memo).sin(),
            Node::Cos(u) => self.eval_rec(*u, values, memo).cos(),
        };
        memo.insert(e, v);
        v
    }

    /// Regroups a sum as `Σ C(params) · S(state)` and drops the groups whose
    /// parameter-only coefficient `C` vanishes identically.
    ///
    /// Canonical forms do not cancel rational functions of the parameters
    /// (`m_h/(m_h + 2m) + 2m/(m_h + 2m) − 1`), so each coefficient is tested by
    /// evaluation at the given parameter samples (a Schwartz–Zippel test: a
    /// non-zero rational function vanishes at random points with probability 0).
    /// `samples[k]` holds a value for every symbol (only parameters are read).
    pub fn drop_vanishing(&mut self, e: ExprId, param_mask: u128, samples: &[Vec<f64>]) -> ExprId {
        let Node::Add { constant, terms } = self.node(e).clone() else {
            return e;
        };
        let mut groups: BTreeMap<Option<ExprId>, Vec<ExprId>> = BTreeMap::new();
        let c = self.num(constant);
        groups.entry(None).or_default().push(c);
        for (t, k) in terms {
            let mut p = Vec::new();
            let mut s = Vec::new();
            for (b, x) in self.factors_of(t) {
                let f = self.pow(b, x);
                if self.deps(b) & !param_mask == 0 {
                    p.push(f);
                } else {
                    s.push(f);
                }
            }
            let pe = self.product(p);
            let pe = self.scale(pe, k);
            let se = if s.is_empty() {
                None
            } else {
                Some(self.product(s))
            };
            groups.entry(se).or_default().push(pe);
        }
        let mut out = Vec::new();
        let mut changed = false;
        for (s, parts) in groups {
            let vanishes = parts.len() > 1
                && samples.iter().all(|vals| {
                    let scale: f64 = parts.iter().map(|p| self.eval(*p, vals).abs()).sum();
                    let total: f64 = parts.iter().map(|p| self.eval(*p, vals)).sum();
                    total.abs() <= 1e-12 * scale
                });
            if vanishes {
                changed = true;
                continue;
            }
            let coeff = self.sum(parts);
            out.push(match s {
                Some(s) => self.mul(coeff, s),
                None => coeff,
            });
        }
        if changed {
            self.sum(out)
        } else {
            e
        }
    }

    /// Number of distinct nodes reachable from `e` (a size measure).
    pub fn dag_size(&self, roots: &[ExprId]) -> usize {
        let mut seen = std::collections::HashSet::new();
        let mut stack: Vec<ExprId> = roots.to_vec();
        while let Some(e) = stack.pop() {
            if !seen.insert(e) {
                continue;
            }
            match self.node(e) {
                Node::Add { terms, .. } => stack.extend(terms.iter().map(|t| t.0)),
                Node::Mul(fs) => stack.extend(fs.iter().map(|f| f.0)),
                Node::Sin(u) | Node::Cos(u) => stack.push(*u),
                _ => {}
            }
        }
        seen.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        }
    }

    fn setup() -> (Arena, ExprId, ExprId, ExprId) {
        let mut a = Arena::new();
        let x = a.symbol("x", "x", SymbolKind::Free);
        let y = a.symbol("y", "y", SymbolKind::Free);
        let z = a.symbol("z", "z", SymbolKind::Free);
        (a, x, y, z)
    }

    fn agree(a: &Arena, e1: ExprId, e2: ExprId) {
        let mut rng = Rng(0x9e3779b97f4a7c15);
        for _ in 0..50 {
            let vals: Vec<f64> = (0..a.symbols().len()).map(|_| rng.next()).collect();
            let (v1, v2) = (a.eval(e1, &vals), a.eval(e2, &vals));
            assert!((v1 - v2).abs() <= 1e-12 * (1.0 + v1.abs()), "{v1} vs {v2}");
        }
    }

    #[test]
    fn an_overflowing_constant_is_recorded_not_a_panic() {
        let (mut a, x, _, _) = setup();
        assert_eq!(a.overflow(), None);
        let big = a.num(Rational::int(i128::MAX / 3));
        let bx = a.mul(big, x);
        let e = a.mul(bx, bx);
        assert_eq!(a.overflow(), Some(Overflow));
        assert_eq!(a.check_overflow(), Err(Overflow));
        // the unrepresentable result stands as 1, and building goes on
        assert_eq!(a.as_num(e), Some(Rational::ONE));
        let s = a.add(e, x);
        assert!(a.as_num(s).is_none());
    }

    #[test]
    fn like_terms_collect_and_cancel() {
        let (mut a, x, y, _) = setup();
        let e1 = a.add(x, y);
        let e2 = a.sub(e1, x);
        assert_eq!(e2, y);
        let two = a.int(2);
        let xx = a.add(x, x);
        let two_x = a.mul(two, x);
        assert_eq!(xx, two_x);
        let zero = a.sub(two_x, xx);
        assert_eq!(a.as_num(zero), Some(Rational::ZERO));
    }

    #[test]
    fn products_expand_and_powers_merge() {
        let (mut a, x, y, _) = setup();
        let s = a.add(x, y);
        let d = a.sub(x, y);
        let p = a.mul(s, d); // x² − y²
        let x2 = a.pow(x, Rational::int(2));
        let y2 = a.pow(y, Rational::int(2));
        let expect = a.sub(x2, y2);
        assert_eq!(p, expect);
        let inv = a.div(x, x);
        assert_eq!(a.as_num(inv), Some(Rational::ONE));
        let r = a.sqrt(x);
        let rr = a.mul(r, r);
        assert_eq!(rr, x);
        let sq = a.pow(s, Rational::int(2));
        let t = a.mul(s, s);
        agree(&a, sq, t);
    }

    #[test]
    fn pythagorean_identity() {
        let (mut a, x, y, z) = setup();
        let u = a.sub(x, y);
        let (s, c) = (a.sin(u), a.cos(u));
        let s2 = a.pow(s, Rational::int(2));
        let c2 = a.pow(c, Rational::int(2));
        let zs2 = a.mul(z, s2);
        let zc2 = a.mul(z, c2);
        let sum = a.add(zs2, zc2);
        assert_eq!(sum, z);
        let plain = a.add(s2, c2);
        assert_eq!(a.as_num(plain), Some(Rational::ONE));
    }

    #[test]
    fn angle_sum_identities_hold_and_shorten() {
        let (mut a, x, y, z) = setup();
        let (cx, cy, sx, sy) = (a.cos(x), a.cos(y), a.sin(x), a.sin(y));
        let cc = a.product([z, cx, cy]);
        let ss = a.product([z, sx, sy]);
        let cos_sum = a.sub(cc, ss);
        let xy = a.add(x, y);
        let expect = {
            let c = a.cos(xy);
            a.mul(z, c)
        };
        assert_eq!(cos_sum, expect);
        let cos_diff = a.add(cc, ss);
        let expect_diff = {
            let d = a.sub(x, y);
            let c = a.cos(d);
            a.mul(z, c)
        };
        agree(&a, cos_diff, expect_diff);
        assert!(matches!(a.node(cos_diff), Node::Mul(_)));
        let sc = a.mul(sx, cy);
        let cs = a.mul(cx, sy);
        let sin_sum = a.add(sc, cs);
        let expect = a.sin(xy);
        assert_eq!(sin_sum, expect);
        let sin_diff = a.sub(sc, cs);
        let expect_sd = {
            let d = a.sub(x, y);
            a.sin(d)
        };
        agree(&a, sin_diff, expect_sd);
    }

    #[test]
    fn trig_parity_is_canonical() {
        let (mut a, x, y, _) = setup();
        let u = a.sub(x, y);
        let v = a.sub(y, x);
        let (cu, cv) = (a.cos(u), a.cos(v));
        assert_eq!(cu, cv);
        let (su, sv) = (a.sin(u), a.sin(v));
        let s = a.add(su, sv);
        assert_eq!(a.as_num(s), Some(Rational::ZERO));
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let (mut a, x, y, z) = setup();
        // f = x² sin(x y) / (1 + z²) + sqrt(2 + cos y)
        let xy = a.mul(x, y);
        let s = a.sin(xy);
        let x2 = a.pow(x, Rational::int(2));
        let z2 = a.pow(z, Rational::int(2));
        let one = a.int(1);
        let den = a.add(one, z2);
        let num = a.mul(x2, s);
        let f1 = a.div(num, den);
        let two = a.int(2);
        let cy = a.cos(y);
        let inner = a.add(two, cy);
        let f2 = a.sqrt(inner);
        let f = a.add(f1, f2);
        let mut rng = Rng(42);
        for var in [x, y, z] {
            let df = a.diff(f, var);
            let vi = a.symbol_index(var).unwrap() as usize;
            for _ in 0..20 {
                let vals: Vec<f64> = (0..3).map(|_| rng.next()).collect();
                let h = 1e-6;
                let (mut p, mut m) = (vals.clone(), vals.clone());
                p[vi] += h;
                m[vi] -= h;
                let fd = (a.eval(f, &p) - a.eval(f, &m)) / (2.0 * h);
                let an = a.eval(df, &vals);
                assert!((fd - an).abs() < 1e-6 * (1.0 + an.abs()), "{fd} vs {an}");
            }
        }
    }

    #[test]
    fn product_and_chain_rules_are_exact() {
        let (mut a, x, y, _) = setup();
        let s = a.sin(x);
        let c = a.cos(x);
        let ds = a.diff(s, x);
        assert_eq!(ds, c);
        let dc = a.diff(c, x);
        let ns = a.neg(s);
        assert_eq!(dc, ns);
        let xy = a.mul(x, y);
        let d = a.diff(xy, x);
        assert_eq!(d, y);
        let x3 = a.pow(x, Rational::int(3));
        let d3 = a.diff(x3, x);
        let x2 = a.pow(x, Rational::int(2));
        let expect = a.scale(x2, Rational::int(3));
        assert_eq!(d3, expect);
    }

    #[test]
    fn substitution_replaces_symbols() {
        let (mut a, x, y, z) = setup();
        let e = {
            let s = a.sin(x);
            a.mul(s, y)
        };
        let mut map = HashMap::new();
        let yz = a.add(y, z);
        map.insert(x, yz);
        let r = a.substitute(e, &map);
        let expect = {
            let s = a.sin(yz);
            a.mul(s, y)
        };
        agree(&a, r, expect);
    }
}
