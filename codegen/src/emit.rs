//! Emission: derived equations to straight-line Rust with common subexpressions eliminated.
//!
//! Each generated function binds its inputs (`q[i]`, `qd[i]`), then one `let`
//! per distinct subexpression (the DAG is interned, so sharing is exact).
//! Sums are regrouped as `Σ C(params) · S(state)`, and every subexpression that
//! depends on parameters alone is hoisted into `Model::new`, computed once per
//! parameter set. Each function's cost is counted as it is emitted.

use crate::expr::{Arena, ExprId, Node};
use crate::rational::Rational;
use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::{format_ident, quote};
use std::collections::{BTreeMap, HashMap};

/// Operation counts of one generated function (per call, after hoisting).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OpCount {
    /// Additions and subtractions.
    pub add: usize,
    /// Multiplications.
    pub mul: usize,
    /// Divisions.
    pub div: usize,
    /// Calls of sin, cos, sin_cos (one call for both), sqrt, powi, powf.
    pub call: usize,
}

impl OpCount {
    /// All operations.
    pub fn total(&self) -> usize {
        self.add + self.mul + self.div + self.call
    }
}

/// The parameter-only coefficients hoisted out of per-state code.
#[derive(Default)]
pub struct Hoist {
    /// Expressions, in index order.
    pub exprs: Vec<ExprId>,
    index: HashMap<ExprId, usize>,
}

impl Hoist {
    fn get(&mut self, e: ExprId) -> usize {
        if let Some(&i) = self.index.get(&e) {
            return i;
        }
        self.exprs.push(e);
        self.index.insert(e, self.exprs.len() - 1);
        self.exprs.len() - 1
    }
}

#[derive(Clone)]
enum Operand {
    Num(Rational),
    Tok(TokenStream),
}

/// A literal `f64` token for a rational (negatives as unary minus).
pub fn f64_tokens(q: Rational) -> TokenStream {
    let v = q.to_f64();
    let lit = Literal::f64_unsuffixed(v.abs());
    if v < 0.0 {
        quote!((-#lit))
    } else {
        quote!(#lit)
    }
}

impl Operand {
    fn tokens(&self) -> TokenStream {
        match self {
            Operand::Num(q) => f64_tokens(*q),
            Operand::Tok(t) => t.clone(),
        }
    }
}

/// Emits one function body.
pub struct Emitter<'a> {
    arena: &'a mut Arena,
    hoist: &'a mut Hoist,
    /// Symbols that are parameters: hoisted unless `hoisting` is off.
    param_mask: u128,
    hoisting: bool,
    bind: HashMap<u32, TokenStream>,
    stmts: Vec<TokenStream>,
    memo: HashMap<ExprId, Operand>,
    pow_memo: HashMap<(ExprId, Rational), Operand>,
    /// Arguments whose sine and cosine are both needed: one `sin_cos` call.
    both: std::collections::HashSet<ExprId>,
    /// Cost so far.
    pub ops: OpCount,
    tmp: usize,
}

impl<'a> Emitter<'a> {
    /// A new emitter. With `hoisting`, parameter-only subexpressions become `c[k]`.
    pub fn new(arena: &'a mut Arena, hoist: &'a mut Hoist, param_mask: u128, hoisting: bool) -> Emitter<'a> {
        Emitter {
            arena,
            hoist,
            param_mask,
            hoisting,
            bind: HashMap::new(),
            stmts: Vec::new(),
            memo: HashMap::new(),
            pow_memo: HashMap::new(),
            both: Default::default(),
            ops: OpCount::default(),
            tmp: 0,
        }
    }

    /// Scans the outputs of one function so that an argument whose sine and
    /// cosine are both used costs one `sin_cos` call.
    pub fn prepare(&mut self, roots: &[ExprId]) {
        let (mut sins, mut coss) = (std::collections::HashSet::new(), std::collections::HashSet::new());
        let mut seen = std::collections::HashSet::new();
        let mut stack = roots.to_vec();
        while let Some(e) = stack.pop() {
            if !seen.insert(e) || (self.hoisting && self.param_only(e)) {
                continue;
            }
            match self.arena.node(e) {
                Node::Add { terms, .. } => stack.extend(terms.iter().map(|t| t.0)),
                Node::Mul(fs) => stack.extend(fs.iter().map(|f| f.0)),
                Node::Sin(u) => {
                    sins.insert(*u);
                    stack.push(*u);
                }
                Node::Cos(u) => {
                    coss.insert(*u);
                    stack.push(*u);
                }
                _ => {}
            }
        }
        self.both = sins.intersection(&coss).copied().collect();
    }

    fn sin_cos(&mut self, u: ExprId, want_sin: bool) -> Operand {
        let a = self.operand(u).tokens();
        self.ops.call += 1;
        if self.both.contains(&u) {
            let (s, c) = (format_ident!("s{}", self.tmp), format_ident!("c{}", self.tmp));
            self.tmp += 1;
            self.stmts.push(quote!(let (#s, #c) = (#a).sin_cos();));
            let sin_e = self.arena.sin(u);
            let cos_e = self.arena.cos(u);
            self.memo.insert(sin_e, Operand::Tok(quote!(#s)));
            self.memo.insert(cos_e, Operand::Tok(quote!(#c)));
            return Operand::Tok(if want_sin { quote!(#s) } else { quote!(#c) });
        }
        if want_sin {
            self.fresh(quote!((#a).sin()))
        } else {
            self.fresh(quote!((#a).cos()))
        }
    }

    /// Binds a symbol to the tokens that read it (`q[0]`, `p.m_h`).
    pub fn bind(&mut self, sym: ExprId, tokens: TokenStream) {
        let s = self.arena.symbol_index(sym).expect("bind a symbol");
        self.bind.insert(s, tokens);
    }

    /// Appends a statement of the caller's (e.g. a local array of results).
    pub fn push_statement(&mut self, stmt: TokenStream) {
        self.stmts.push(stmt);
    }

    /// The `let` statements so far.
    pub fn take_statements(&mut self) -> Vec<TokenStream> {
        std::mem::take(&mut self.stmts)
    }

    fn fresh(&mut self, value: TokenStream) -> Operand {
        let t = format_ident!("t{}", self.tmp);
        self.tmp += 1;
        self.stmts.push(quote!(let #t = #value;));
        Operand::Tok(quote!(#t))
    }

    fn param_only(&self, e: ExprId) -> bool {
        self.arena.deps(e) & !self.param_mask == 0
    }

    /// Tokens that evaluate `e`.
    pub fn expr(&mut self, e: ExprId) -> TokenStream {
        self.operand(e).tokens()
    }

    fn operand(&mut self, e: ExprId) -> Operand {
        if let Some(o) = self.memo.get(&e) {
            return o.clone();
        }
        let node = self.arena.node(e).clone();
        let o = match node {
            Node::Num(q) => Operand::Num(q),
            _ if self.hoisting && self.param_only(e) => {
                let k = self.hoist.get(e);
                Operand::Tok(quote!(c[#k]))
            }
            Node::Sym(s) => Operand::Tok(self.bind.get(&s).cloned().unwrap_or_else(|| {
                panic!("internal error: symbol `{}` is not bound in this function", self.arena.symbols()[s as usize].name)
            })),
            Node::Add { constant, terms } => self.sum(constant, &terms),
            Node::Mul(fs) => self.product(&fs),
            Node::Sin(u) => self.sin_cos(u, true),
            Node::Cos(u) => self.sin_cos(u, false),
        };
        self.memo.insert(e, o.clone());
        o
    }

    /// Splits a monomial into (parameter-only factors, state factors).
    fn split(&mut self, factors: &[(ExprId, Rational)]) -> (ExprId, Option<ExprId>) {
        let mut p = Vec::new();
        let mut s = Vec::new();
        for &(b, x) in factors {
            let f = self.arena.pow(b, x);
            if self.param_only(b) {
                p.push(f);
            } else {
                s.push(f);
            }
        }
        let pe = self.arena.product(p);
        let se = if s.is_empty() { None } else { Some(self.arena.product(s)) };
        (pe, se)
    }

    fn sum(&mut self, constant: Rational, terms: &[(ExprId, Rational)]) -> Operand {
        // (coefficient, state part); the state part None is the constant group
        let mut parts: Vec<(Operand, Option<Operand>)> = Vec::new();
        if self.hoisting {
            let mut groups: BTreeMap<Option<ExprId>, Vec<ExprId>> = BTreeMap::new();
            let c = self.arena.num(constant);
            groups.entry(None).or_default().push(c);
            for &(t, k) in terms {
                let fs = self.arena.factors_of(t);
                let (p, s) = self.split(&fs);
                let pk = self.arena.scale(p, k);
                groups.entry(s).or_default().push(pk);
            }
            for (s, ps) in groups {
                let coeff = self.arena.sum(ps);
                if self.arena.as_num(coeff).is_some_and(|q| q.is_zero()) {
                    continue;
                }
                let c = self.operand(coeff);
                let st = s.map(|s| self.operand(s));
                parts.push((c, st));
            }
        } else {
            if !constant.is_zero() {
                parts.push((Operand::Num(constant), None));
            }
            for &(t, k) in terms {
                let st = self.operand(t);
                parts.push((Operand::Num(k), Some(st)));
            }
        }
        if parts.is_empty() {
            return Operand::Num(Rational::ZERO);
        }
        // constant group last reads better: c0 + ... is fine either way
        let mut acc: Option<TokenStream> = None;
        for (c, s) in parts {
            let (negative, term) = match (c, s) {
                (Operand::Num(q), None) => (q.is_negative(), f64_tokens(q.abs())),
                (Operand::Num(q), Some(s)) => {
                    let st = s.tokens();
                    if q.abs().is_one() {
                        (q.is_negative(), st)
                    } else {
                        self.ops.mul += 1;
                        let l = f64_tokens(q.abs());
                        (q.is_negative(), quote!(#l * #st))
                    }
                }
                (Operand::Tok(c), None) => (false, c),
                (Operand::Tok(c), Some(s)) => {
                    self.ops.mul += 1;
                    let st = s.tokens();
                    (false, quote!(#c * #st))
                }
            };
            acc = Some(match acc {
                None => {
                    if negative {
                        quote!(-(#term))
                    } else {
                        term
                    }
                }
                Some(a) => {
                    self.ops.add += 1;
                    if negative {
                        quote!(#a - #term)
                    } else {
                        quote!(#a + #term)
                    }
                }
            });
        }
        self.fresh(acc.unwrap())
    }

    fn product(&mut self, factors: &[(ExprId, Rational)]) -> Operand {
        let (coeff, state): (Option<Operand>, Vec<(ExprId, Rational)>) = if self.hoisting {
            let (p, _) = self.split(factors);
            let state: Vec<(ExprId, Rational)> = factors.iter().filter(|(b, _)| !self.param_only(*b)).copied().collect();
            let c = if self.arena.as_num(p).is_some_and(|q| q.is_one()) { None } else { Some(self.operand(p)) };
            (c, state)
        } else {
            (None, factors.to_vec())
        };
        let mut num: Vec<TokenStream> = coeff.into_iter().map(|c| c.tokens()).collect();
        let mut den: Vec<TokenStream> = Vec::new();
        for (b, x) in state {
            if x.is_negative() {
                den.push(self.power(b, -x).tokens());
            } else {
                num.push(self.power(b, x).tokens());
            }
        }
        let chain = |list: &[TokenStream], ops: &mut OpCount| -> TokenStream {
            let mut it = list.iter();
            let first = it.next().unwrap().clone();
            it.fold(first, |a, t| {
                ops.mul += 1;
                quote!(#a * #t)
            })
        };
        let n = if num.is_empty() { quote!(1.0) } else { chain(&num, &mut self.ops) };
        if den.is_empty() {
            if num.len() == 1 {
                return Operand::Tok(n);
            }
            return self.fresh(n);
        }
        let d = chain(&den, &mut self.ops);
        self.ops.div += 1;
        self.fresh(quote!(#n / (#d)))
    }

    /// `base^x` for a positive exponent.
    fn power(&mut self, b: ExprId, x: Rational) -> Operand {
        if x.is_one() {
            return self.operand(b);
        }
        if let Some(o) = self.pow_memo.get(&(b, x)) {
            return o.clone();
        }
        let o = if x.is_integer() && x.numer() <= 4 {
            let n = x.numer();
            if n == 2 || n == 3 {
                let t = self.operand(b).tokens();
                let sq = {
                    self.ops.mul += 1;
                    self.fresh(quote!(#t * #t))
                };
                if n == 2 {
                    sq
                } else {
                    self.ops.mul += 1;
                    let s = sq.tokens();
                    self.fresh(quote!(#s * #t))
                }
            } else {
                let sq = self.power(b, Rational::int(2)).tokens();
                self.ops.mul += 1;
                self.fresh(quote!(#sq * #sq))
            }
        } else if x.is_integer() {
            let t = self.operand(b).tokens();
            let n = x.numer() as i32;
            self.ops.call += 1;
            self.fresh(quote!((#t).powi(#n)))
        } else if x == Rational::new(1, 2) {
            let t = self.operand(b).tokens();
            self.ops.call += 1;
            self.fresh(quote!((#t).sqrt()))
        } else {
            let t = self.operand(b).tokens();
            let e = f64_tokens(x);
            self.ops.call += 1;
            self.fresh(quote!((#t).powf(#e)))
        };
        self.pow_memo.insert((b, x), o.clone());
        o
    }
}

/// An identifier token from a validated name.
pub fn ident(name: &str) -> Ident {
    Ident::new(name, Span::call_site())
}
