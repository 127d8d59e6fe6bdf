//! Straight-line programs over `f64`: the recursive backend's intermediate form.
//!
//! A [`Program`] is a hash-consed list of single operations (`a + b`, `a · b`, `sin a`, …) on
//! the state (`q[i]`, `qd[i]`), each operand either an earlier operation or a parameter-only
//! value. Parameter-only values stay expressions of the [`Arena`] ([`Val::P`]), so that
//! arithmetic on them folds into coefficients hoisted into `Model::new`; zeros and ones fold
//! away as a program is built, and equal operations are one node (common subexpressions are
//! shared by construction). Unlike the arena, a program never expands a product of sums: its
//! size is the operation count of the recursion that built it.
//!
//! A program can be differentiated by a coordinate in forward mode ([`Program::tangent`]),
//! evaluated numerically ([`Program::eval`], for the build's checks and the tests), and emitted
//! as `let` statements of the reachable operations only ([`Program::emit`]).

use crate::emit::{f64_tokens, Hoist, OpCount};
use crate::expr::{Arena, ExprId, Node};
use crate::rational::Rational;
use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote};
use std::collections::HashMap;

/// A value of a program: parameter-only (an arena expression) or the result of operation `V(i)`.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub enum Val {
    /// A parameter-only expression or a constant.
    P(ExprId),
    /// The result of the operation with this index.
    V(u32),
}

/// One operation.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
enum Op {
    Q(usize),
    Qd(usize),
    /// Coordinate `i` of the phase after an event (`qp[i]`, in `matrices`).
    Qp(usize),
    Add(Val, Val),
    Sub(Val, Val),
    Mul(Val, Val),
    Div(Val, Val),
    Neg(Val),
    Sin(Val),
    Cos(Val),
    /// `a^n` for an integer `n ≥ 2`.
    Powi(Val, i32),
    /// `a^x` for a non-integer rational `x` (`sqrt` for ½).
    Powf(Val, Rational),
}

/// A straight-line program being built on an arena.
pub struct Program<'a> {
    arena: &'a mut Arena,
    param_mask: u128,
    ops: Vec<Op>,
    /// Whether each operation depends on the coordinates (not only on velocities).
    on_q: Vec<bool>,
    index: HashMap<Op, u32>,
    import_memo: HashMap<ExprId, Val>,
    tangent_memo: HashMap<(u32, usize), Val>,
}

impl<'a> Program<'a> {
    /// An empty program; `param_mask` is the set of parameter symbols.
    pub fn new(arena: &'a mut Arena, param_mask: u128) -> Program<'a> {
        Program {
            arena,
            param_mask,
            ops: Vec::new(),
            on_q: Vec::new(),
            index: HashMap::new(),
            import_memo: HashMap::new(),
            tangent_memo: HashMap::new(),
        }
    }

    /// The arena that parameter-only values live in.
    pub fn arena(&mut self) -> &mut Arena {
        self.arena
    }

    /// The arena, to read.
    pub fn arena_ref(&self) -> &Arena {
        self.arena
    }

    /// Number of operations built (reachable or not).
    pub fn len(&self) -> usize {
        self.ops.len()
    }

    /// True if no operation was built.
    pub fn is_empty(&self) -> bool {
        self.ops.is_empty()
    }

    fn push(&mut self, op: Op) -> Val {
        if let Some(&i) = self.index.get(&op) {
            return Val::V(i);
        }
        let on_q = match op {
            Op::Q(_) | Op::Qp(_) => true,
            Op::Qd(_) => false,
            Op::Add(a, b) | Op::Sub(a, b) | Op::Mul(a, b) | Op::Div(a, b) => {
                self.val_on_q(a) || self.val_on_q(b)
            }
            Op::Neg(a) | Op::Sin(a) | Op::Cos(a) | Op::Powi(a, _) | Op::Powf(a, _) => {
                self.val_on_q(a)
            }
        };
        let i = self.ops.len() as u32;
        self.ops.push(op);
        self.on_q.push(on_q);
        self.index.insert(op, i);
        Val::V(i)
    }

    fn val_on_q(&self, v: Val) -> bool {
        match v {
            Val::P(_) => false,
            Val::V(i) => self.on_q[i as usize],
        }
    }

    /// The constant `q`.
    pub fn num(&mut self, q: Rational) -> Val {
        Val::P(self.arena.num(q))
    }

    /// The integer constant `n`.
    pub fn int(&mut self, n: i128) -> Val {
        Val::P(self.arena.int(n))
    }

    /// Coordinate `i` (`q[i]`).
    pub fn q(&mut self, i: usize) -> Val {
        self.push(Op::Q(i))
    }

    /// Coordinate `i` of the phase after an event (`qp[i]`).
    pub fn qp(&mut self, i: usize) -> Val {
        self.push(Op::Qp(i))
    }

    /// Velocity `i` (`qd[i]`).
    pub fn qd(&mut self, i: usize) -> Val {
        self.push(Op::Qd(i))
    }

    fn constant(&self, v: Val) -> Option<Rational> {
        match v {
            Val::P(e) => self.arena.as_num(e),
            Val::V(_) => None,
        }
    }

    /// True if `v` is the exact zero.
    pub fn is_zero(&self, v: Val) -> bool {
        self.constant(v).is_some_and(|q| q.is_zero())
    }

    /// Orders the operands of a commutative operation, so that `a + b` and `b + a` are one node.
    fn ordered(a: Val, b: Val) -> (Val, Val) {
        let key = |v: Val| match v {
            Val::P(e) => (0, e.index() as u64),
            Val::V(i) => (1, i as u64),
        };
        if key(a) <= key(b) {
            (a, b)
        } else {
            (b, a)
        }
    }

    /// `a + b`.
    pub fn add(&mut self, a: Val, b: Val) -> Val {
        match (a, b) {
            (Val::P(x), Val::P(y)) => Val::P(self.arena.add(x, y)),
            _ if self.is_zero(a) => b,
            _ if self.is_zero(b) => a,
            (_, Val::V(i)) if matches!(self.ops[i as usize], Op::Neg(_)) => {
                let Op::Neg(nb) = self.ops[i as usize] else {
                    unreachable!()
                };
                self.sub(a, nb)
            }
            (Val::V(i), _) if matches!(self.ops[i as usize], Op::Neg(_)) => {
                let Op::Neg(na) = self.ops[i as usize] else {
                    unreachable!()
                };
                self.sub(b, na)
            }
            _ => {
                let (a, b) = Self::ordered(a, b);
                self.push(Op::Add(a, b))
            }
        }
    }

    /// `a − b`.
    pub fn sub(&mut self, a: Val, b: Val) -> Val {
        match (a, b) {
            (Val::P(x), Val::P(y)) => Val::P(self.arena.sub(x, y)),
            _ if self.is_zero(b) => a,
            _ if self.is_zero(a) => self.neg(b),
            _ if a == b => self.int(0),
            (_, Val::V(i)) if matches!(self.ops[i as usize], Op::Neg(_)) => {
                let Op::Neg(nb) = self.ops[i as usize] else {
                    unreachable!()
                };
                self.add(a, nb)
            }
            _ => self.push(Op::Sub(a, b)),
        }
    }

    /// `−a`.
    pub fn neg(&mut self, a: Val) -> Val {
        match a {
            Val::P(x) => Val::P(self.arena.neg(x)),
            Val::V(i) => match self.ops[i as usize] {
                Op::Neg(x) => x,
                Op::Sub(x, y) => self.sub(y, x),
                _ => self.push(Op::Neg(a)),
            },
        }
    }

    /// `a · b`.
    pub fn mul(&mut self, a: Val, b: Val) -> Val {
        if let (Val::P(x), Val::P(y)) = (a, b) {
            return Val::P(self.arena.mul(x, y));
        }
        for (k, other) in [(a, b), (b, a)] {
            if let Some(c) = self.constant(k) {
                if c.is_zero() {
                    return self.int(0);
                }
                if c.is_one() {
                    return other;
                }
                if (-c).is_one() {
                    return self.neg(other);
                }
            }
        }
        // a negation moves out of a product: (−x)·y = −(x·y)
        for (k, other) in [(a, b), (b, a)] {
            if let Val::V(i) = k {
                if let Op::Neg(x) = self.ops[i as usize] {
                    let p = self.mul(x, other);
                    return self.neg(p);
                }
            }
        }
        let (a, b) = Self::ordered(a, b);
        self.push(Op::Mul(a, b))
    }

    /// `a / b`.
    pub fn div(&mut self, a: Val, b: Val) -> Val {
        if let (Val::P(x), Val::P(y)) = (a, b) {
            return Val::P(self.arena.div(x, y));
        }
        if let Val::P(y) = b {
            let inv = self.arena.pow(y, -Rational::ONE);
            return self.mul(a, Val::P(inv));
        }
        if self.is_zero(a) {
            return a;
        }
        self.push(Op::Div(a, b))
    }

    /// `sin a`.
    pub fn sin(&mut self, a: Val) -> Val {
        match a {
            Val::P(x) => Val::P(self.arena.sin(x)),
            _ => self.push(Op::Sin(a)),
        }
    }

    /// `cos a`.
    pub fn cos(&mut self, a: Val) -> Val {
        match a {
            Val::P(x) => Val::P(self.arena.cos(x)),
            _ => self.push(Op::Cos(a)),
        }
    }

    /// `a^x` for a rational `x`.
    pub fn pow(&mut self, a: Val, x: Rational) -> Val {
        if let Val::P(e) = a {
            return Val::P(self.arena.pow(e, x));
        }
        if x.is_zero() {
            return self.int(1);
        }
        if x.is_one() {
            return a;
        }
        if x.is_negative() {
            let p = self.pow(a, -x);
            let one = self.int(1);
            return self.div(one, p);
        }
        if x.is_integer() {
            let n = x.numer();
            if n == 2 {
                return self.mul(a, a);
            }
            return self.push(Op::Powi(a, n as i32));
        }
        self.push(Op::Powf(a, x))
    }

    /// The dot product of two planar vectors.
    pub fn dot(&mut self, a: [Val; 2], b: [Val; 2]) -> Val {
        let x = self.mul(a[0], b[0]);
        let y = self.mul(a[1], b[1]);
        self.add(x, y)
    }

    /// An arena expression of the parameters and a phase's coordinates and velocities, as a
    /// value of this program (`coord(symbol)` is the value a state symbol stands for).
    pub fn import(
        &mut self,
        e: ExprId,
        coord: &dyn Fn(&mut Program<'_>, ExprId) -> Option<Val>,
    ) -> Val {
        if let Some(&v) = self.import_memo.get(&e) {
            return v;
        }
        let v = if self.arena.deps(e) & !self.param_mask == 0 {
            Val::P(e)
        } else {
            match self.arena.node(e).clone() {
                Node::Num(q) => self.num(q),
                Node::Sym(_) => match coord(self, e) {
                    Some(v) => v,
                    None => panic!("internal error: a state symbol of another phase was imported"),
                },
                Node::Add { constant, terms } => {
                    let mut acc = self.num(constant);
                    for (t, k) in terms {
                        let tv = self.import(t, coord);
                        let kv = self.num(k);
                        let kt = self.mul(kv, tv);
                        acc = self.add(acc, kt);
                    }
                    acc
                }
                Node::Mul(fs) => {
                    let mut acc = self.int(1);
                    for (b, x) in fs {
                        let bv = self.import(b, coord);
                        let p = self.pow(bv, x);
                        acc = self.mul(acc, p);
                    }
                    acc
                }
                Node::Sin(a) => {
                    let av = self.import(a, coord);
                    self.sin(av)
                }
                Node::Cos(a) => {
                    let av = self.import(a, coord);
                    self.cos(av)
                }
            }
        };
        self.import_memo.insert(e, v);
        v
    }

    /// `∂v/∂q_m` in forward mode (the velocities held fixed).
    pub fn tangent(&mut self, v: Val, m: usize) -> Val {
        let Val::V(root) = v else {
            return self.int(0);
        };
        if !self.on_q[root as usize] {
            return self.int(0);
        }
        if let Some(&t) = self.tangent_memo.get(&(root, m)) {
            return t;
        }
        // the operations `root` depends on, in index (topological) order, without recursion
        let mut needed = vec![root];
        let mut stack = vec![root];
        let mut seen = std::collections::HashSet::from([root]);
        while let Some(i) = stack.pop() {
            for o in self.operands(i) {
                if let Val::V(j) = o {
                    if self.on_q[j as usize]
                        && !self.tangent_memo.contains_key(&(j, m))
                        && seen.insert(j)
                    {
                        needed.push(j);
                        stack.push(j);
                    }
                }
            }
        }
        needed.sort_unstable();
        for i in needed {
            let t = self.tangent_of_op(i, m);
            self.tangent_memo.insert((i, m), t);
        }
        self.tangent_memo[&(root, m)]
    }

    fn operands(&self, i: u32) -> Vec<Val> {
        match self.ops[i as usize] {
            Op::Q(_) | Op::Qd(_) | Op::Qp(_) => vec![],
            Op::Add(a, b) | Op::Sub(a, b) | Op::Mul(a, b) | Op::Div(a, b) => vec![a, b],
            Op::Neg(a) | Op::Sin(a) | Op::Cos(a) | Op::Powi(a, _) | Op::Powf(a, _) => vec![a],
        }
    }

    /// The tangent of an operand whose operations' tangents are known.
    fn known_tangent(&mut self, v: Val, m: usize) -> Val {
        match v {
            Val::V(j) if self.on_q[j as usize] => self.tangent_memo[&(j, m)],
            _ => self.int(0),
        }
    }

    fn tangent_of_op(&mut self, i: u32, m: usize) -> Val {
        let op = self.ops[i as usize];
        let me = Val::V(i);
        match op {
            Op::Q(k) => self.int((k == m) as i128),
            Op::Qd(_) | Op::Qp(_) => self.int(0),
            Op::Add(a, b) => {
                let (ta, tb) = (self.known_tangent(a, m), self.known_tangent(b, m));
                self.add(ta, tb)
            }
            Op::Sub(a, b) => {
                let (ta, tb) = (self.known_tangent(a, m), self.known_tangent(b, m));
                self.sub(ta, tb)
            }
            Op::Neg(a) => {
                let ta = self.known_tangent(a, m);
                self.neg(ta)
            }
            Op::Mul(a, b) => {
                let (ta, tb) = (self.known_tangent(a, m), self.known_tangent(b, m));
                let x = self.mul(ta, b);
                let y = self.mul(a, tb);
                self.add(x, y)
            }
            Op::Div(a, b) => {
                // (a/b)' = (a' − (a/b) b') / b
                let (ta, tb) = (self.known_tangent(a, m), self.known_tangent(b, m));
                let x = self.mul(me, tb);
                let d = self.sub(ta, x);
                self.div(d, b)
            }
            Op::Sin(a) => {
                let ta = self.known_tangent(a, m);
                let c = self.cos(a);
                self.mul(c, ta)
            }
            Op::Cos(a) => {
                let ta = self.known_tangent(a, m);
                let s = self.sin(a);
                let p = self.mul(s, ta);
                self.neg(p)
            }
            Op::Powi(a, n) => {
                let ta = self.known_tangent(a, m);
                let p = self.pow(a, Rational::int(n as i128 - 1));
                let k = self.int(n as i128);
                let kp = self.mul(k, p);
                self.mul(kp, ta)
            }
            Op::Powf(a, x) => {
                let ta = self.known_tangent(a, m);
                let p = self.pow(a, Rational::new(x.numer() - x.denom(), x.denom()));
                let k = self.num(x);
                let kp = self.mul(k, p);
                self.mul(kp, ta)
            }
        }
    }

    /// The value of every operation at parameter values `vals` (indexed like the arena's
    /// symbols) and state `(q, qd)`.
    pub fn eval(&self, vals: &[f64], q: &[f64], qd: &[f64]) -> Vec<f64> {
        self.eval_with(vals, q, qd, &[])
    }

    /// [`Program::eval`] with the coordinates `qp` of the phase after an event.
    pub fn eval_with(&self, vals: &[f64], q: &[f64], qd: &[f64], qp: &[f64]) -> Vec<f64> {
        let mut out: Vec<f64> = Vec::with_capacity(self.ops.len());
        for op in &self.ops {
            let get = |v: Val, out: &Vec<f64>| match v {
                Val::P(e) => self.arena.eval(e, vals),
                Val::V(j) => out[j as usize],
            };
            let x = match *op {
                Op::Q(i) => q[i],
                Op::Qd(i) => qd[i],
                Op::Qp(i) => qp[i],
                Op::Add(a, b) => get(a, &out) + get(b, &out),
                Op::Sub(a, b) => get(a, &out) - get(b, &out),
                Op::Mul(a, b) => get(a, &out) * get(b, &out),
                Op::Div(a, b) => get(a, &out) / get(b, &out),
                Op::Neg(a) => -get(a, &out),
                Op::Sin(a) => get(a, &out).sin(),
                Op::Cos(a) => get(a, &out).cos(),
                Op::Powi(a, n) => get(a, &out).powi(n),
                Op::Powf(a, x) => get(a, &out).powf(x.to_f64()),
            };
            out.push(x);
        }
        out
    }

    /// The value of `v` given the operations' values from [`Program::eval`].
    pub fn value(&self, v: Val, vals: &[f64], ops: &[f64]) -> f64 {
        match v {
            Val::P(e) => self.arena.eval(e, vals),
            Val::V(i) => ops[i as usize],
        }
    }

    /// Emits the operations that `outputs` need, in order, as `let` statements (parameter-only
    /// values as hoisted coefficients `c[k]`), with their cost; then `outputs` as tokens.
    pub fn emit(&mut self, hoist: &mut Hoist, outputs: &[Val]) -> Emitted {
        let n = self.ops.len();
        let mut live = vec![false; n];
        for o in outputs {
            if let Val::V(i) = o {
                live[*i as usize] = true;
            }
        }
        for i in (0..n).rev() {
            if live[i] {
                for o in self.operands(i as u32) {
                    if let Val::V(j) = o {
                        live[j as usize] = true;
                    }
                }
            }
        }
        // an argument whose sine and cosine are both live costs one sin_cos call
        let mut trig: HashMap<Val, [Option<u32>; 2]> = HashMap::new();
        for (i, op) in self.ops.iter().enumerate() {
            if !live[i] {
                continue;
            }
            match op {
                Op::Sin(a) => trig.entry(*a).or_default()[0] = Some(i as u32),
                Op::Cos(a) => trig.entry(*a).or_default()[1] = Some(i as u32),
                _ => {}
            }
        }
        let mut ops = OpCount::default();
        let mut stmts = Vec::new();
        let mut done = vec![false; n];
        let name = |i: u32| format_ident!("r{}", i);
        for i in 0..n {
            if !live[i] || done[i] {
                continue;
            }
            let t = name(i as u32);
            let op = self.ops[i];
            let value = match op {
                Op::Q(k) => quote!(q[#k]),
                Op::Qd(k) => quote!(qd[#k]),
                Op::Qp(k) => quote!(qp[#k]),
                Op::Add(a, b) => {
                    ops.add += 1;
                    let (a, b) = (self.tokens(hoist, a), self.tokens(hoist, b));
                    quote!(#a + #b)
                }
                Op::Sub(a, b) => {
                    ops.add += 1;
                    let (a, b) = (self.tokens(hoist, a), self.tokens(hoist, b));
                    quote!(#a - #b)
                }
                Op::Neg(a) => {
                    ops.add += 1;
                    let a = self.tokens(hoist, a);
                    quote!(-#a)
                }
                Op::Mul(a, b) => {
                    ops.mul += 1;
                    let (a, b) = (self.tokens(hoist, a), self.tokens(hoist, b));
                    quote!(#a * #b)
                }
                Op::Div(a, b) => {
                    ops.div += 1;
                    let (a, b) = (self.tokens(hoist, a), self.tokens(hoist, b));
                    quote!(#a / #b)
                }
                Op::Sin(a) | Op::Cos(a) => {
                    ops.call += 1;
                    let x = self.receiver(hoist, a);
                    match trig[&a] {
                        [Some(s), Some(c)] => {
                            let (sn, cn) = (name(s), name(c));
                            done[s as usize] = true;
                            done[c as usize] = true;
                            stmts.push(quote!(let (#sn, #cn) = #x.sin_cos();));
                            continue;
                        }
                        _ if matches!(op, Op::Sin(_)) => quote!(#x.sin()),
                        _ => quote!(#x.cos()),
                    }
                }
                Op::Powi(a, k) => {
                    ops.call += 1;
                    let x = self.receiver(hoist, a);
                    quote!(#x.powi(#k))
                }
                Op::Powf(a, x) => {
                    ops.call += 1;
                    let r = self.receiver(hoist, a);
                    if x == Rational::new(1, 2) {
                        quote!(#r.sqrt())
                    } else {
                        let e = f64_tokens(x);
                        quote!(#r.powf(#e))
                    }
                }
            };
            stmts.push(quote!(let #t = #value;));
        }
        let outputs = outputs.iter().map(|v| self.tokens(hoist, *v)).collect();
        Emitted {
            stmts,
            outputs,
            ops,
        }
    }

    fn tokens(&self, hoist: &mut Hoist, v: Val) -> TokenStream {
        match v {
            Val::V(i) => {
                let t = format_ident!("r{}", i);
                quote!(#t)
            }
            Val::P(e) => match self.arena.as_num(e) {
                Some(q) => f64_tokens(q),
                None => {
                    let k = hoist.get(e);
                    quote!(c[#k])
                }
            },
        }
    }

    /// Tokens for the receiver of a method call: a literal gets an `f64` suffix.
    fn receiver(&self, hoist: &mut Hoist, v: Val) -> TokenStream {
        match v {
            Val::P(e) => match self.arena.as_num(e) {
                Some(q) => {
                    let lit = Literal::f64_suffixed(q.to_f64());
                    quote!((#lit))
                }
                None => {
                    let k = hoist.get(e);
                    quote!(c[#k])
                }
            },
            Val::V(_) => self.tokens(hoist, v),
        }
    }
}

/// A program's emitted statements, the tokens of its outputs and their cost.
pub struct Emitted {
    /// `let` statements, in order.
    pub stmts: Vec<TokenStream>,
    /// One token stream per requested output.
    pub outputs: Vec<TokenStream>,
    /// Operations of the statements.
    pub ops: OpCount,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::expr::SymbolKind;

    #[test]
    fn folding_sharing_and_tangents() {
        let mut a = Arena::new();
        let m = a.symbol("m", "m", SymbolKind::Param(0));
        let mask = a.deps(m);
        let mut p = Program::new(&mut a, mask);
        let (q0, q1) = (p.q(0), p.q(1));
        let zero = p.int(0);
        assert_eq!(p.add(q0, zero), q0, "x + 0 folds");
        let one = p.int(1);
        assert_eq!(p.mul(q0, one), q0, "x · 1 folds");
        let s1 = p.add(q0, q1);
        let s2 = p.add(q1, q0);
        assert_eq!(s1, s2, "a + b and b + a are one node");
        let pm = Val::P(m);
        let pm2 = p.mul(pm, pm);
        assert!(
            matches!(pm2, Val::P(_)),
            "parameter products stay coefficients"
        );
        // f = m² sin(q0 + q1) q1 / q0
        let s = p.sin(s1);
        let f0 = p.mul(pm2, s);
        let f1 = p.mul(f0, q1);
        let f = p.div(f1, q0);
        let df = [p.tangent(f, 0), p.tangent(f, 1)];
        let (mv, x0, x1) = (1.3, 0.7, -0.4);
        let vals = [mv];
        let ops = p.eval(&vals, &[x0, x1], &[]);
        let want = |x0: f64, x1: f64| mv * mv * (x0 + x1).sin() * x1 / x0;
        let got = p.value(f, &vals, &ops);
        assert!((got - want(x0, x1)).abs() < 1e-14);
        let h = 1e-6;
        let fd0 = (want(x0 + h, x1) - want(x0 - h, x1)) / (2.0 * h);
        let fd1 = (want(x0, x1 + h) - want(x0, x1 - h)) / (2.0 * h);
        assert!((p.value(df[0], &vals, &ops) - fd0).abs() < 1e-8);
        assert!((p.value(df[1], &vals, &ops) - fd1).abs() < 1e-8);
        let mut hoist = Hoist::default();
        let e = p.emit(&mut hoist, &[f]);
        assert!(e.ops.total() >= 4 && e.ops.call == 1);
        assert_eq!(hoist.exprs.len(), 1, "m² is one hoisted coefficient");
    }
}
