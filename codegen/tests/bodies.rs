//! Rigid bodies: a body with mass m, centre c and moment of inertia I about c is the same,
//! in every derived quantity, as point masses with that total mass, centre and inertia
//! (the parallel-axis identity); and bad bodies are refused where they stand.

use stride_codegen::Derived;

/// A double pendulum hinged at the origin: `upper` on the first link, the second link's mass
/// given by `second` (TOML of one or more `[[bodies]]` / `[[masses]]` entries on `arm2`).
fn double_pendulum(second: &str) -> String {
    format!(
        r#"
[model]
gravity = "g"

[parameters]
m = {{ value = 2.0, unit = "kg" }}
l = {{ value = 0.7, unit = "m" }}
g = {{ value = 9.81, unit = "m/s^2" }}

[base]
name = "ground"

[[links]]
name = "arm1"
parent = "ground"
joint = {{ name = "hinge1", kind = "revolute" }}

[[links]]
name = "arm2"
parent = "arm1"
joint = {{ name = "hinge2", kind = "revolute", at = ["l", 0] }}

[[masses]]
name = "upper"
link = "arm1"
at = ["l/2", 0]
mass = "m"

{second}

[[points]]
name = "pivot"
link = "ground"

[[points]]
name = "tip"
link = "arm2"
at = ["l", 0]

[phases.swing]
coordinates = ["a", "b"]
pin = "pivot"
joints = {{ hinge1 = "a", hinge2 = "b" }}
"#
    )
}

/// The second link's mass as a body: 2 kg at 0.5 m with I = 2 · 0.3² kg m².
const BODY: &str = r#"[[bodies]]
name = "lower"
link = "arm2"
at = [0.5, 0]
mass = "m"
inertia = 0.18"#;

/// The same as two 1 kg point masses 0.3 m either side of the centre along the link.
const SPLIT: &str = r#"[[masses]]
name = "lower_a"
link = "arm2"
at = [0.2, 0]
mass = "m/2"

[[masses]]
name = "lower_b"
link = "arm2"
at = [0.8, 0]
mass = "m/2""#;

fn derive(text: &str) -> Derived {
    stride_codegen::derive("model/test_body.toml", text).unwrap_or_else(|d| panic!("{d}"))
}

/// M, h and G of the only phase at a state, evaluated numerically.
fn matrices(d: &Derived, q: [f64; 2], qd: [f64; 2]) -> Vec<f64> {
    let ph = &d.model.phases[0];
    let mut vals = vec![0.0; d.arena.symbols().len()];
    for p in &d.model.params {
        vals[d.arena.symbol_index(p.sym).unwrap() as usize] = p.value;
    }
    for i in 0..2 {
        vals[d.arena.symbol_index(ph.coord_syms[i]).unwrap() as usize] = q[i];
        vals[d.arena.symbol_index(ph.vel_syms[i]).unwrap() as usize] = qd[i];
    }
    let sys = &d.system.phases[0];
    sys.mass
        .iter()
        .flatten()
        .chain(sys.coriolis.iter().flatten())
        .chain(&sys.gravity)
        .map(|e| d.arena.eval(*e, &vals))
        .collect()
}

#[test]
fn a_body_equals_point_masses_with_the_same_mass_centre_and_inertia() {
    // the body: 2 kg at 0.5 m along arm2 with I = 2 · 0.3² kg m²; the same as two 1 kg masses
    // 0.3 m either side of the centre along the link (parallel-axis identity)
    let body = derive(&double_pendulum(BODY));
    let split = derive(&double_pendulum(SPLIT));
    // without the inertia it is a different robot: the test can fail
    let point = derive(&double_pendulum(
        r#"[[bodies]]
name = "lower"
link = "arm2"
at = [0.5, 0]
mass = "m"
inertia = 0"#,
    ));
    for (q, qd) in [
        ([0.3, 1.1], [0.7, -1.9]),
        ([-2.0, 0.4], [2.5, 0.3]),
        ([1.0, -1.0], [0.0, 1.0]),
    ] {
        let (a, b, c) = (
            matrices(&body, q, qd),
            matrices(&split, q, qd),
            matrices(&point, q, qd),
        );
        for (x, y) in a.iter().zip(&b) {
            assert!(
                (x - y).abs() <= 1e-12 * x.abs().max(1.0),
                "body {a:?} vs split masses {b:?}"
            );
        }
        assert!(
            a.iter().zip(&c).any(|(x, y)| (x - y).abs() > 0.1),
            "the inertia must change M: {a:?} vs {c:?}"
        );
    }
}

#[test]
fn a_body_spins_in_its_link_s_angular_momentum() {
    // the whole robot's angular momentum about the pivot, with the body, equals that with the
    // split masses: check through an impact law into the same phase
    let law = r#"
[events.bump]
from = "swing"
to = "swing"
guard = "a"
direction = "falling"
conserve = [
  { quantity = "angular_momentum", of = "all", about = "pivot" },
  { quantity = "angular_momentum", of = ["arm2"], about = "tip" },
]"#;
    let body = derive(&(double_pendulum(BODY) + law));
    let split = derive(&(double_pendulum(SPLIT) + law));
    let rows = |d: &Derived, q: [f64; 2]| -> Vec<f64> {
        let ph = &d.model.phases[0];
        let mut vals = vec![0.0; d.arena.symbols().len()];
        for p in &d.model.params {
            vals[d.arena.symbol_index(p.sym).unwrap() as usize] = p.value;
        }
        for i in 0..2 {
            vals[d.arena.symbol_index(ph.coord_syms[i]).unwrap() as usize] = q[i];
        }
        match &d.system.events[0].velocity {
            stride_codegen::mechanics::VelocityMap::Impact { a_minus, .. } => a_minus
                .iter()
                .flatten()
                .map(|e| d.arena.eval(*e, &vals))
                .collect(),
            _ => panic!("an impact"),
        }
    };
    for q in [[0.3, 1.1], [-2.0, 0.4]] {
        let (a, b) = (rows(&body, q), rows(&split, q));
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-12 * x.abs().max(1.0), "{a:?} vs {b:?}");
        }
    }
}

fn refused(second: &str, needle: &str, phrase: &str) {
    let text = double_pendulum(second);
    let d = match stride_codegen::derive("model/test_body.toml", &text) {
        Ok(_) => panic!("accepted: {second}"),
        Err(d) => d,
    };
    let shown = d.to_string();
    assert!(shown.contains(phrase), "message `{shown}` lacks `{phrase}`");
    let at = text.find(needle).expect("needle in text");
    let line = text[..at].matches('\n').count() + 1;
    assert!(
        shown.contains(&format!("model/test_body.toml:{line}:")),
        "`{shown}` is not located at line {line}"
    );
}

#[test]
fn bad_bodies_are_refused_at_the_field() {
    refused(
        "[[bodies]]\nname = \"lower\"\nlink = \"arm2\"\nmass = \"m\"\ninertia = -0.5",
        "inertia = -0.5",
        "moment of inertia of body `lower` must be zero or positive",
    );
    refused(
        "[[bodies]]\nname = \"lower\"\nlink = \"arm3\"\nmass = \"m\"\ninertia = 0.1",
        "link = \"arm3\"",
        "unknown link `arm3`",
    );
    refused(
        "[[bodies]]\nname = \"lower\"\nlink = \"arm2\"\nmass = \"m\"\ninertia = \"m*l\"",
        "inertia = \"m*l\"",
        "a moment of inertia must be in kg*m^2, but it is in kg*m",
    );
    refused(
        "[[bodies]]\nname = \"lower\"\nlink = \"arm2\"\nmass = \"l\"\ninertia = 0.1",
        "mass = \"l\"",
        "a body's mass must be in kg, but it is in m",
    );
    refused(
        "[[bodies]]\nname = \"lower\"\nlink = \"arm2\"\nat = [\"m\", 0]\nmass = \"m\"\ninertia = 0.1",
        "at = [\"m\", 0]",
        "the centre of mass must be in m, but it is in kg",
    );
    refused(
        "[[bodies]]\nname = \"lower\"\nlink = \"arm2\"\nmass = \"m\"\ninertia = \"m*l*l + m\"",
        "inertia = \"m*l*l + m\"",
        "it adds a quantity in",
    );
    refused(
        "[[bodies]]\nname = \"lower\"\nlink = \"arm2\"\nmass = \"m - 3\"\ninertia = 0.1",
        "mass = \"m - 3\"",
        "the mass of body `lower` must be positive",
    );
}

/// Depth of nested binary operations in an expression (parentheses and signs see through).
fn binary_depth(e: &syn::Expr) -> usize {
    match e {
        syn::Expr::Binary(b) => 1 + binary_depth(&b.left).max(binary_depth(&b.right)),
        syn::Expr::Paren(p) => binary_depth(&p.expr),
        syn::Expr::Unary(u) => binary_depth(&u.expr),
        _ => 0,
    }
}

#[test]
fn long_sums_are_emitted_as_statements_not_deep_expressions() {
    // a chain of 8 bodies: its Coriolis entries have hundreds of terms; each `let` of the
    // generated code nests at most a few dozen operations, whatever the model's size
    let c = stride_codegen::compile("model/chain8.toml", &stride_codegen::chain::chain_model(8))
        .unwrap_or_else(|d| panic!("{d}"));
    let file: syn::File = syn::parse_str(&c.code).unwrap();
    let mut deepest = 0;
    let mut lets = 0;
    fn walk(stmts: &[syn::Stmt], deepest: &mut usize, lets: &mut usize) {
        for s in stmts {
            if let syn::Stmt::Local(l) = s {
                if let Some(init) = &l.init {
                    *lets += 1;
                    *deepest = (*deepest).max(binary_depth(&init.expr));
                }
            }
        }
    }
    for item in &file.items {
        match item {
            syn::Item::Fn(f) => walk(&f.block.stmts, &mut deepest, &mut lets),
            syn::Item::Mod(m) => {
                for it in m.content.iter().flat_map(|(_, items)| items) {
                    if let syn::Item::Fn(f) = it {
                        walk(&f.block.stmts, &mut deepest, &mut lets);
                    }
                    if let syn::Item::Impl(i) = it {
                        for ii in &i.items {
                            if let syn::ImplItem::Fn(f) = ii {
                                walk(&f.block.stmts, &mut deepest, &mut lets);
                            }
                        }
                    }
                }
            }
            _ => {}
        }
    }
    assert!(lets > 1000, "the chain's code has {lets} statements");
    assert!(
        deepest <= 40,
        "an expression nests {deepest} operations deep"
    );
    assert!(deepest >= 10, "long sums still read as sums: {deepest}");
}
