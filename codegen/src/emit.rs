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
    /// The index of coefficient `e`, added if new.
    pub(crate) fn get(&mut self, e: ExprId) -> usize {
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

    /// Tokens for the receiver of a method call such as `(x).sin()`: a literal
    /// gets an `f64` suffix, since rustc cannot call a method on a `{float}`.
    fn receiver(&self) -> TokenStream {
        match self {
            Operand::Num(q) => {
                let v = q.to_f64();
                let lit = Literal::f64_suffixed(v.abs());
                if v < 0.0 {
                    quote!((-#lit))
                } else {
                    quote!(#lit)
                }
            }
            Operand::Tok(t) => t.clone(),
        }
    }
}

/// Terms per statement of a long sum (see [`Emitter::expr`]).
const SUM_CHUNK: usize = 24;

/// Fewest terms of a sum worth reusing inside a larger one.
const MIN_REUSED_SUM: usize = 3;

/// Emits one function body: straight-line Rust for expressions, sharing common
/// subexpressions (equal nodes once, and sums built on sums already emitted).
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
    /// Sums emitted so far: their sorted (coefficient, term) pairs and where their value is.
    sums: Vec<(Vec<(ExprId, Option<ExprId>)>, Operand)>,
    /// For each (coefficient, term) pair, the sums in [`Emitter::sums`] that contain it.
    sum_index: HashMap<(ExprId, Option<ExprId>), Vec<usize>>,
}

impl<'a> Emitter<'a> {
    /// A new emitter. With `hoisting`, parameter-only subexpressions become `c[k]`.
    pub fn new(
        arena: &'a mut Arena,
        hoist: &'a mut Hoist,
        param_mask: u128,
        hoisting: bool,
    ) -> Emitter<'a> {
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
            sums: Vec::new(),
            sum_index: HashMap::new(),
        }
    }

    /// Scans the outputs of one function so that an argument whose sine and
    /// cosine are both used costs one `sin_cos` call.
    pub fn prepare(&mut self, roots: &[ExprId]) {
        let (mut sins, mut coss) = (
            std::collections::HashSet::new(),
            std::collections::HashSet::new(),
        );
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
        // sin/cos of a sum a + b whose parts' sines and cosines are computed anyway:
        // the angle-addition formulas cost 2 multiplications and 1 addition, not a call
        if let Node::Add { constant, terms } = self.arena.node(u).clone() {
            if constant.is_zero()
                && terms.len() == 2
                && terms
                    .iter()
                    .all(|(t, k)| k.is_one() && self.both.contains(t))
            {
                let (a, b) = (terms[0].0, terms[1].0);
                let (sa, ca, sb, cb) = (
                    self.arena.sin(a),
                    self.arena.cos(a),
                    self.arena.sin(b),
                    self.arena.cos(b),
                );
                let (sa, ca, sb, cb) = (self.expr(sa), self.expr(ca), self.expr(sb), self.expr(cb));
                self.ops.mul += 2;
                self.ops.add += 1;
                return if want_sin {
                    self.fresh(quote!(#sa * #cb + #ca * #sb))
                } else {
                    self.fresh(quote!(#ca * #cb - #sa * #sb))
                };
            }
        }
        let a = self.operand(u).receiver();
        self.ops.call += 1;
        if self.both.contains(&u) {
            let (s, c) = (
                format_ident!("s{}", self.tmp),
                format_ident!("c{}", self.tmp),
            );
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

    /// The arena the emitted expressions live in.
    pub fn arena(&self) -> &Arena {
        self.arena
    }

    /// The arena, to build expressions to emit (derived ones such as `2·∂Γ/∂q`).
    pub fn arena_mut(&mut self) -> &mut Arena {
        self.arena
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
                panic!(
                    "internal error: symbol `{}` is not bound in this function",
                    self.arena.symbols()[s as usize].name
                )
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
        let se = if s.is_empty() {
            None
        } else {
            Some(self.arena.product(s))
        };
        (pe, se)
    }

    /// A sum's (coefficient, state part) pairs, the state part `None` for the constant group:
    /// with hoisting, the terms grouped by state part (their coefficients summed, vanishing
    /// groups dropped); without, one pair per term.
    fn sum_items(
        &mut self,
        constant: Rational,
        terms: &[(ExprId, Rational)],
    ) -> Vec<(ExprId, Option<ExprId>)> {
        let mut items: Vec<(ExprId, Option<ExprId>)> = Vec::new();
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
                items.push((coeff, s));
            }
        } else {
            if !constant.is_zero() {
                items.push((self.arena.num(constant), None));
            }
            for &(t, k) in terms {
                items.push((self.arena.num(k), Some(t)));
            }
        }
        items
    }

    /// One term of an emitted sum, as (negative, tokens of its absolute value).
    fn sum_term(&mut self, c: Operand, s: Option<Operand>) -> (bool, TokenStream) {
        match (c, s) {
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
        }
    }

    fn sum(&mut self, constant: Rational, terms: &[(ExprId, Rational)]) -> Operand {
        let mut items = self.sum_items(constant, terms);
        // reuse the largest sum already emitted in this function whose terms are all among
        // these (M_jk of a chain is M_(j+1)k plus a few terms): the rest is added to it
        let reused = self.largest_contained_sum(&items);
        let mut parts: Vec<(Operand, Option<Operand>)> = Vec::new();
        if let Some(r) = reused {
            let (done, value) = self.sums[r].clone();
            items.retain(|it| done.binary_search(it).is_err());
            parts.push((Operand::Num(Rational::ONE), Some(value)));
        }
        let key_all = {
            let mut k = items.clone();
            if let Some(r) = reused {
                k.extend(self.sums[r].0.iter().copied());
            }
            k.sort();
            k
        };
        for (c, st) in items {
            let c = match self.arena.as_num(c) {
                Some(q) => Operand::Num(q),
                None => self.operand(c),
            };
            let st = st.map(|s| self.operand(s));
            parts.push((c, st));
        }
        // constant group last reads better: c0 + ... is fine either way
        let mut acc: Option<TokenStream> = None;
        for (i, (c, s)) in parts.into_iter().enumerate() {
            // a long sum is emitted as partial sums, so that no expression nests deeper than
            // SUM_CHUNK terms (syn, prettyplease and rustc recurse along a + b + c + ...)
            if i > 0 && i % SUM_CHUNK == 0 {
                if let Some(a) = acc.take() {
                    acc = Some(self.fresh(a).tokens());
                }
            }
            let (negative, term) = self.sum_term(c, s);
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
        let Some(acc) = acc else {
            return Operand::Num(Rational::ZERO);
        };
        let result = self.fresh(acc);
        if key_all.len() >= MIN_REUSED_SUM {
            let index = self.sums.len();
            for k in &key_all {
                self.sum_index.entry(*k).or_default().push(index);
            }
            self.sums.push((key_all, result.clone()));
        }
        result
    }

    /// The largest sum emitted so far whose (coefficient, term) pairs are all in `items`.
    fn largest_contained_sum(&self, items: &[(ExprId, Option<ExprId>)]) -> Option<usize> {
        if items.len() < MIN_REUSED_SUM {
            return None;
        }
        let mut hits: HashMap<usize, usize> = HashMap::new();
        for it in items {
            for &s in self.sum_index.get(it).into_iter().flatten() {
                *hits.entry(s).or_default() += 1;
            }
        }
        hits.into_iter()
            .filter(|&(s, h)| h == self.sums[s].0.len() && h < items.len())
            .max_by_key(|&(s, h)| (h, std::cmp::Reverse(s)))
            .map(|(s, _)| s)
    }

    fn product(&mut self, factors: &[(ExprId, Rational)]) -> Operand {
        let (coeff, state): (Option<Operand>, Vec<(ExprId, Rational)>) = if self.hoisting {
            let (p, _) = self.split(factors);
            let state: Vec<(ExprId, Rational)> = factors
                .iter()
                .filter(|(b, _)| !self.param_only(*b))
                .copied()
                .collect();
            let c = if self.arena.as_num(p).is_some_and(|q| q.is_one()) {
                None
            } else {
                Some(self.operand(p))
            };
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
        let n = if num.is_empty() {
            quote!(1.0)
        } else {
            chain(&num, &mut self.ops)
        };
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
            let t = self.operand(b).receiver();
            let n = x.numer() as i32;
            self.ops.call += 1;
            self.fresh(quote!((#t).powi(#n)))
        } else if x == Rational::new(1, 2) {
            let t = self.operand(b).receiver();
            self.ops.call += 1;
            self.fresh(quote!((#t).sqrt()))
        } else {
            let t = self.operand(b).receiver();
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

#[cfg(test)]
mod tests {
    //! Emitted code, interpreted, equals the un-eliminated expressions it came from.
    use super::*;
    use crate::expr::SymbolKind;
    use std::collections::HashMap as Map;

    /// Evaluates emitted statements and an output expression with syn.
    struct Interp<'a> {
        vars: Map<String, f64>,
        arrays: Map<String, Vec<f64>>,
        fields: &'a Map<String, f64>,
    }

    impl Interp<'_> {
        fn eval(&self, e: &syn::Expr) -> f64 {
            use syn::{BinOp, Expr};
            match e {
                Expr::Paren(p) => self.eval(&p.expr),
                Expr::Group(g) => self.eval(&g.expr),
                Expr::Lit(l) => match &l.lit {
                    syn::Lit::Float(f) => f.base10_parse().unwrap(),
                    syn::Lit::Int(i) => i.base10_parse::<u64>().unwrap() as f64,
                    _ => panic!("literal"),
                },
                Expr::Unary(u) => -self.eval(&u.expr),
                Expr::Binary(b) => {
                    let (l, r) = (self.eval(&b.left), self.eval(&b.right));
                    match b.op {
                        BinOp::Add(_) => l + r,
                        BinOp::Sub(_) => l - r,
                        BinOp::Mul(_) => l * r,
                        BinOp::Div(_) => l / r,
                        _ => panic!("op"),
                    }
                }
                Expr::Path(p) => self.vars[&p.path.get_ident().unwrap().to_string()],
                Expr::Index(i) => {
                    let name = match &*i.expr {
                        Expr::Path(p) => p.path.get_ident().unwrap().to_string(),
                        _ => panic!("index base"),
                    };
                    let k = match &*i.index {
                        Expr::Lit(l) => match &l.lit {
                            syn::Lit::Int(v) => v.base10_parse::<usize>().unwrap(),
                            _ => panic!(),
                        },
                        _ => panic!(),
                    };
                    self.arrays[&name][k]
                }
                Expr::Field(f) => match &f.member {
                    syn::Member::Named(n) => self.fields[&n.to_string()],
                    _ => panic!(),
                },
                Expr::MethodCall(m) => {
                    let x = self.eval(&m.receiver);
                    match m.method.to_string().as_str() {
                        "sin" => x.sin(),
                        "cos" => x.cos(),
                        "sqrt" => x.sqrt(),
                        "powi" => x.powi(self.eval(&m.args[0]) as i32),
                        "powf" => x.powf(self.eval(&m.args[0])),
                        other => panic!("method {other}"),
                    }
                }
                other => panic!("unexpected {}", quote!(#other)),
            }
        }

        fn run(&mut self, stmts: &[TokenStream]) {
            for s in stmts {
                let stmt: syn::Stmt = syn::parse2(s.clone()).unwrap();
                let syn::Stmt::Local(local) = stmt else {
                    panic!("let")
                };
                let init = &local.init.as_ref().unwrap().expr;
                match &local.pat {
                    syn::Pat::Ident(i) => {
                        let v = self.eval(init);
                        self.vars.insert(i.ident.to_string(), v);
                    }
                    syn::Pat::Tuple(t) => {
                        // let (s, c) = (x).sin_cos();
                        let syn::Expr::MethodCall(m) = &**init else {
                            panic!()
                        };
                        let x = self.eval(&m.receiver);
                        let names: Vec<String> =
                            t.elems.iter().map(|p| quote!(#p).to_string()).collect();
                        self.vars.insert(names[0].clone(), x.sin());
                        self.vars.insert(names[1].clone(), x.cos());
                    }
                    syn::Pat::Type(t) => {
                        // let qp: [f64; N] = [...];
                        let name = quote!(#t).to_string();
                        let name = name.split(':').next().unwrap().trim().to_string();
                        let syn::Expr::Array(a) = &**init else {
                            panic!()
                        };
                        let vals = a.elems.iter().map(|e| self.eval(e)).collect();
                        self.arrays.insert(name, vals);
                    }
                    _ => panic!("pattern"),
                }
            }
        }
    }

    #[test]
    fn emitted_code_equals_the_expressions() {
        let mut a = Arena::new();
        let m = a.symbol("m", "m", SymbolKind::Param(0));
        let l = a.symbol("l", "l", SymbolKind::Param(1));
        let q0 = a.symbol("q0", "q0", SymbolKind::Coord { phase: 0, index: 0 });
        let q1 = a.symbol("q1", "q1", SymbolKind::Coord { phase: 0, index: 1 });
        let v0 = a.symbol("v0", "v0", SymbolKind::Velocity { phase: 0, index: 0 });
        let param_mask = a.deps(m) | a.deps(l);
        // a few expressions with shared pieces, powers, divisions, trig of sums
        let s01 = a.add(q0, q1);
        let (c, s) = (a.cos(s01), a.sin(s01));
        let ml = a.mul(m, l);
        let l2 = a.pow(l, Rational::int(2));
        let e1 = {
            let t = a.product([ml, c, v0]);
            let u = a.mul(l2, s);
            let w = a.pow(q1, Rational::int(3));
            a.sum([t, u, w, m])
        };
        let e2 = {
            let inv = a.pow(s01, Rational::int(-2));
            let r = a.sqrt(q0);
            let t = a.product([inv, r, m]);
            let half = a.num(Rational::new(1, 2));
            let d = a.div(l, m);
            let dc = a.mul(d, c);
            a.sum([t, half, dc])
        };
        let e3 = {
            let p = a.pow(q0, Rational::new(3, 2));
            let t = a.mul(p, s);
            let mlt = a.mul(ml, t);
            a.sub(mlt, v0)
        };
        let outputs = [e1, e2, e3];
        let mut hoist = Hoist::default();
        let (stmts, outs, ops) = {
            let mut em = Emitter::new(&mut a, &mut hoist, param_mask, true);
            em.bind(q0, quote!(q[0]));
            em.bind(q1, quote!(q[1]));
            em.bind(v0, quote!(qd[0]));
            em.prepare(&outputs);
            let outs: Vec<TokenStream> = outputs.iter().map(|e| em.expr(*e)).collect();
            (em.take_statements(), outs, em.ops)
        };
        assert!(ops.total() > 0);
        assert!(hoist.exprs.len() >= 2, "parameter-only parts hoisted");
        assert!(
            stmts.iter().any(|s| s.to_string().contains("sin_cos")),
            "sin and cos of q0+q1 share one call"
        );
        let hoisted = hoist.exprs.clone();
        let (cstmts, couts) = {
            let mut h2 = Hoist::default();
            let mut em = Emitter::new(&mut a, &mut h2, param_mask, false);
            em.bind(m, quote!(p.m));
            em.bind(l, quote!(p.l));
            let outs: Vec<TokenStream> = hoisted.iter().map(|e| em.expr(*e)).collect();
            (em.take_statements(), outs)
        };
        let mut seed = 7u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            0.3 + (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..50 {
            let vals: Vec<f64> = (0..a.symbols().len()).map(|_| next()).collect();
            let fields: Map<String, f64> =
                [("m".to_string(), vals[0]), ("l".to_string(), vals[1])].into();
            let mut coeff = Interp {
                vars: Map::new(),
                arrays: Map::new(),
                fields: &fields,
            };
            coeff.run(&cstmts);
            let cvals: Vec<f64> = couts
                .iter()
                .map(|t| coeff.eval(&syn::parse2(t.clone()).unwrap()))
                .collect();
            let mut it = Interp {
                vars: Map::new(),
                arrays: Map::new(),
                fields: &fields,
            };
            it.arrays.insert("c".into(), cvals);
            it.arrays.insert("q".into(), vec![vals[2], vals[3]]);
            it.arrays.insert("qd".into(), vec![vals[4]]);
            it.run(&stmts);
            for (e, t) in outputs.iter().zip(&outs) {
                let got = it.eval(&syn::parse2(t.clone()).unwrap());
                let want = a.eval(*e, &vals);
                assert!(
                    (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                    "{got} vs {want} for {t}"
                );
            }
        }
    }
}
