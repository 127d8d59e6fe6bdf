//! The recursive backend against the expanded closed form: M, h and G agree to 1e-12 on every
//! shipped model and on chains of n = 2…12 bodies, at several states.

use stride_codegen::mechanics::VelocityMap;
use stride_codegen::program::Program;
use stride_codegen::{
    chain::{chain_model_with, tree_model},
    derive, recursive, Derived,
};

/// Largest |recursive − expanded| of M, h and G over a phase, relative to the largest entry.
fn disagreement(d: &mut Derived, phase: usize, trials: usize) -> f64 {
    let ph = &d.model.phases[phase];
    let sys = &d.system.phases[phase];
    let mut worst: f64 = 0.0;
    let mut seed = 0x5DEECE66Du64 + phase as u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..trials {
        let mut vals = vec![0.0; d.arena.symbols().len()];
        for p in &d.model.params {
            vals[d.arena.symbol_index(p.sym).unwrap() as usize] = p.value;
        }
        let q: Vec<f64> = ph.coords.iter().map(|_| 4.0 * next() - 2.0).collect();
        let qd: Vec<f64> = ph.coords.iter().map(|_| 4.0 * next() - 2.0).collect();
        for (i, s) in ph.coord_syms.iter().enumerate() {
            vals[d.arena.symbol_index(*s).unwrap() as usize] = q[i];
        }
        for (i, s) in ph.vel_syms.iter().enumerate() {
            vals[d.arena.symbol_index(*s).unwrap() as usize] = qd[i];
        }
        let (m, h, g) = recursive::evaluate(
            &d.model,
            &mut d.arena,
            phase,
            &sys.input_matrix,
            &vals,
            &q,
            &qd,
        );
        let scale = m
            .iter()
            .flatten()
            .chain(&g)
            .fold(1.0f64, |a, v| a.max(v.abs()));
        // h q̇ by Newton–Euler equals the Christoffel matrix times q̇
        {
            let mask = d.model.param_mask(&d.arena);
            let mut p = Program::new(&mut d.arena, mask);
            let f = recursive::velocity_forces(&d.model, phase, &mut p);
            let ops = p.eval(&vals, &q, &qd);
            for (k, fk) in f.iter().enumerate() {
                let hq: f64 = (0..q.len()).map(|j| h[k][j] * qd[j]).sum();
                worst = worst.max((p.value(*fk, &vals, &ops) - hq).abs() / scale);
            }
        }
        let n = q.len();
        for j in 0..n {
            for k in 0..n {
                let em = d.arena.eval(sys.mass[j][k], &vals);
                let eh = d.arena.eval(sys.coriolis[j][k], &vals);
                worst = worst.max((m[j][k] - em).abs() / scale);
                worst = worst.max((h[j][k] - eh).abs() / scale);
            }
            let eg = d.arena.eval(sys.gravity[j], &vals);
            worst = worst.max((g[j] - eg).abs() / scale);
        }
    }
    worst
}

#[test]
fn backends_agree_on_every_shipped_model() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../model");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 4, "the shipped models");
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let mut d = derive(&f.display().to_string(), &text).unwrap();
        for p in 0..d.model.phases.len() {
            let e = disagreement(&mut d, p, 6);
            eprintln!("{} {}: {e:e}", f.display(), d.model.phases[p].name);
            assert!(
                e < 1e-12,
                "{} phase {}: {e:e}",
                f.display(),
                d.model.phases[p].name
            );
        }
    }
}

#[test]
fn backends_agree_on_chains() {
    for n in 2..=12 {
        let text = chain_model_with(n, Some("expanded"));
        let mut d = derive(&format!("model/chain{n}.toml"), &text).unwrap();
        let e = disagreement(&mut d, 0, 3);
        eprintln!("chain {n}: {e:e}");
        assert!(e < 1e-12, "chain of {n}: {e:e}");
    }
}

#[test]
fn backends_agree_on_branched_trees() {
    for n in [3, 6, 9] {
        let text = tree_model(n, Some("expanded"));
        let mut d = derive(&format!("model/tree{n}.toml"), &text).unwrap();
        let e = disagreement(&mut d, 0, 3);
        assert!(e < 1e-12, "tree of {n}: {e:e}");
    }
}

/// Largest |recursive − expanded| of an impact's A⁻ and A⁺ rows, relative to the largest entry.
fn impact_disagreement(d: &mut Derived, ei: usize) -> f64 {
    let ev = &d.model.events[ei];
    let VelocityMap::Impact {
        a_minus, a_plus, ..
    } = &d.system.events[ei].velocity
    else {
        return 0.0;
    };
    let (from, to) = (&d.model.phases[ev.from], &d.model.phases[ev.to]);
    let mut vals = vec![0.0; d.arena.symbols().len()];
    for p in &d.model.params {
        vals[d.arena.symbol_index(p.sym).unwrap() as usize] = p.value;
    }
    let q: Vec<f64> = (0..from.coords.len())
        .map(|i| 0.3 + 0.41 * i as f64)
        .collect();
    let qp: Vec<f64> = if ev.from == ev.to {
        q.clone()
    } else {
        (0..to.coords.len())
            .map(|i| -0.5 + 0.37 * i as f64)
            .collect()
    };
    for (s, v) in from
        .coord_syms
        .iter()
        .zip(&q)
        .chain(to.coord_syms.iter().zip(&qp))
    {
        vals[d.arena.symbol_index(*s).unwrap() as usize] = *v;
    }
    let want_m: Vec<Vec<f64>> = a_minus
        .iter()
        .map(|r| r.iter().map(|e| d.arena.eval(*e, &vals)).collect())
        .collect();
    let want_p: Vec<Vec<f64>> = a_plus
        .iter()
        .map(|r| r.iter().map(|e| d.arena.eval(*e, &vals)).collect())
        .collect();
    let mask = d.model.param_mask(&d.arena);
    let mut p = Program::new(&mut d.arena, mask);
    let before: Vec<_> = (0..q.len()).map(|i| p.q(i)).collect();
    let after: Vec<_> = (0..qp.len()).map(|i| p.qp(i)).collect();
    let (rm, rp) = recursive::impact_rows(&d.model, ei, &mut p, &before, &after);
    let ops = p.eval_with(&vals, &q, &[], &qp);
    let scale = want_m
        .iter()
        .chain(&want_p)
        .flatten()
        .fold(1.0f64, |a, v| a.max(v.abs()));
    let mut worst: f64 = 0.0;
    for (rows, want) in [(&rm, &want_m), (&rp, &want_p)] {
        assert_eq!(rows.len(), want.len());
        for (r, w) in rows.iter().zip(want) {
            for (v, w) in r.iter().zip(w) {
                worst = worst.max((p.value(*v, &vals, &ops) - w).abs() / scale);
            }
        }
    }
    worst
}

#[test]
fn impact_matrices_agree() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../model");
    let mut cases: Vec<(String, String)> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|f| {
            (
                f.display().to_string(),
                std::fs::read_to_string(&f).unwrap(),
            )
        })
        .collect();
    cases.sort();
    for n in [2, 5, 8] {
        cases.push((
            format!("model/chain{n}.toml"),
            chain_model_with(n, Some("expanded")),
        ));
    }
    let mut impacts = 0;
    for (path, text) in cases {
        let mut d = derive(&path, &text).unwrap();
        for ei in 0..d.model.events.len() {
            if d.model.events[ei].laws.is_empty() {
                continue;
            }
            impacts += 1;
            let e = impact_disagreement(&mut d, ei);
            assert!(e < 1e-12, "{path} event {}: {e:e}", d.model.events[ei].name);
        }
    }
    assert!(impacts >= 7, "{impacts} impacts compared");
}

/// Largest |recursive − expanded| of every point's position, Jacobian and J̇ q̇ in a phase.
fn point_disagreement(d: &mut Derived, phase: usize) -> f64 {
    let ph = &d.model.phases[phase];
    let n = ph.coords.len();
    let mut vals = vec![0.0; d.arena.symbols().len()];
    for p in &d.model.params {
        vals[d.arena.symbol_index(p.sym).unwrap() as usize] = p.value;
    }
    let q: Vec<f64> = (0..n).map(|i| 0.9 - 0.33 * i as f64).collect();
    let qd: Vec<f64> = (0..n).map(|i| -0.4 + 0.29 * i as f64).collect();
    for (s, v) in ph
        .coord_syms
        .iter()
        .zip(&q)
        .chain(ph.vel_syms.iter().zip(&qd))
    {
        vals[d.arena.symbol_index(*s).unwrap() as usize] = *v;
    }
    let points = d.system.phases[phase].points.clone();
    let mask = d.model.param_mask(&d.arena);
    let mut worst: f64 = 0.0;
    for (i, pk) in points.iter().enumerate() {
        let want: Vec<f64> = pk
            .position
            .iter()
            .chain(pk.jacobian.iter().flatten())
            .chain(&pk.jdot_qd)
            .map(|e| d.arena.eval(*e, &vals))
            .collect();
        let mut p = Program::new(&mut d.arena, mask);
        let v = recursive::point_values(&d.model, phase, &mut p, i, true);
        let got: Vec<_> = v
            .position
            .iter()
            .chain(v.jacobian.iter().flatten())
            .chain(&v.jdot_qd)
            .copied()
            .collect();
        let ops = p.eval(&vals, &q, &qd);
        let scale = want.iter().fold(1.0f64, |a, v| a.max(v.abs()));
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(&want) {
            worst = worst.max((p.value(*g, &vals, &ops) - w).abs() / scale);
        }
    }
    worst
}

#[test]
fn point_kinematics_agree() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../model");
    let mut cases: Vec<(String, String)> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|f| {
            (
                f.display().to_string(),
                std::fs::read_to_string(&f).unwrap(),
            )
        })
        .collect();
    cases.sort();
    cases.push((
        "model/chain6.toml".into(),
        chain_model_with(6, Some("expanded")),
    ));
    cases.push(("model/tree7.toml".into(), tree_model(7, Some("expanded"))));
    for (path, text) in cases {
        let mut d = derive(&path, &text).unwrap();
        for ph in 0..d.model.phases.len() {
            let e = point_disagreement(&mut d, ph);
            assert!(e < 1e-12, "{path} phase {}: {e:e}", d.model.phases[ph].name);
        }
    }
}

#[test]
fn every_shipped_model_compiles_with_either_backend() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../model");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    for f in files {
        let path = f.display().to_string();
        let text = std::fs::read_to_string(&f).unwrap();
        assert_eq!(text.matches("[model]\n").count(), 1, "{path}");
        let with =
            |b: &str| text.replacen("[model]\n", &format!("[model]\nbackend = \"{b}\"\n"), 1);
        let auto = stride_codegen::compile(&path, &text).unwrap();
        let expanded = stride_codegen::compile(&path, &with("expanded")).unwrap();
        // "auto" keeps the expanded form for every shipped phase: the same code
        assert_eq!(
            auto.code, expanded.code,
            "{path}: auto differs from expanded"
        );
        let rec = stride_codegen::compile(&path, &with("recursive")).unwrap();
        assert!(
            rec.code.contains("computed by the recursive backend"),
            "{path}"
        );
        for c in rec.costs.iter().filter(|c| c.name.ends_with("::dynamics")) {
            let e = expanded.costs.iter().find(|x| x.name == c.name).unwrap();
            assert!(
                c.ops.total() > 0 && e.ops.total() <= c.ops.total(),
                "{path} {}",
                c.name
            );
        }
    }
}
