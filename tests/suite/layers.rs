//! The house's layout: the runtime's folders form layers, each file names only files of its
//! own folder or of the layers below, and no file imports form a cycle (in the library and in
//! the binary). The import graph is read from the source: every `crate::…` and `super::…`
//! path outside comments, resolved to the module file it names.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The library's layers, lowest first. The generated models implement the model interface and
/// name the types above it through `codegen_api`; `catalog` looks them up by name.
const LAYERS: &[&str] = &[
    "numerics",
    "model",
    "sim",
    "gaits",
    "active",
    "control",
    "experiments",
    "paper",
    "codegen_api",
    "models",
    "catalog",
];

type Graph = BTreeMap<String, BTreeSet<String>>;

/// Every `.rs` file under `dir` (not under `skip`), by module path (`gaits::atlas`).
fn modules(root: &Path, dir: &Path, skip: Option<&Path>, out: &mut BTreeMap<String, String>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if Some(path.as_path()) == skip {
            continue;
        }
        if path.is_dir() {
            modules(root, &path, skip, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            let rel = path.strip_prefix(root).unwrap().with_extension("");
            let name = rel
                .to_string_lossy()
                .replace(std::path::MAIN_SEPARATOR, "::");
            let name = name.strip_suffix("::mod").unwrap_or(&name).to_string();
            out.insert(name, std::fs::read_to_string(&path).unwrap());
        }
    }
}

/// The code of a file without its comments (line comments, and doc comments, whose links
/// are not imports).
fn code(text: &str) -> String {
    text.lines()
        .map(|l| {
            if l.trim_start().starts_with("//") {
                ""
            } else if let Some(i) = l.find("//").filter(|_| !l.contains('"')) {
                &l[..i]
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The paths after each occurrence of `prefix` (`crate::`): their `::`-separated segments.
fn paths_after<'a>(text: &'a str, prefix: &str) -> Vec<Vec<&'a str>> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find(prefix) {
        let before = rest[..i].chars().last();
        rest = &rest[i + prefix.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let mut segs = Vec::new();
        let mut s = rest;
        loop {
            let end = s
                .find(|c: char| !(c.is_alphanumeric() || c == '_'))
                .unwrap_or(s.len());
            if end == 0 {
                break;
            }
            segs.push(&s[..end]);
            if s[end..].starts_with("::") {
                s = &s[end + 2..];
            } else {
                break;
            }
        }
        // a group, `super::{a, b::C}`: one path per item
        if let Some(group) = s.strip_prefix('{').and_then(|g| g.split('}').next()) {
            for item in group.split(',') {
                let mut path = segs.clone();
                path.extend(
                    item.trim()
                        .split("::")
                        .map(str::trim)
                        .filter(|x| !x.is_empty()),
                );
                out.push(path);
            }
            continue;
        }
        out.push(segs);
    }
    out
}

/// The longest module prefix of `segs` that names a known module, else its first segment.
fn resolve(known: &BTreeMap<String, String>, segs: &[&str]) -> Option<String> {
    (1..=segs.len())
        .rev()
        .map(|n| segs[..n].join("::"))
        .find(|m| known.contains_key(m))
        .or_else(|| segs.first().map(|s| s.to_string()))
}

/// File-level imports: `crate::` and `super::` paths, leaving out a file's own ancestors (a
/// folder's file only declares its modules).
fn graph(known: &BTreeMap<String, String>) -> Graph {
    let mut g = Graph::new();
    for (name, text) in known {
        let text = code(text);
        let parent: Vec<&str> = name.split("::").collect();
        let parent = &parent[..parent.len() - 1];
        let mut targets: Vec<Vec<String>> = paths_after(&text, "crate::")
            .into_iter()
            .map(|p| p.iter().map(|s| s.to_string()).collect())
            .collect();
        for p in paths_after(&text, "super::") {
            // `super::` of a module file `a::b` is `a`
            let mut full: Vec<String> = parent.iter().map(|s| s.to_string()).collect();
            full.extend(p.iter().map(|s| s.to_string()));
            targets.push(full);
        }
        let deps = g.entry(name.clone()).or_default();
        for t in targets {
            let segs: Vec<&str> = t.iter().map(String::as_str).collect();
            let Some(target) = resolve(known, &segs) else {
                continue;
            };
            let ancestor = name.starts_with(&format!("{target}::"));
            if target != *name && !ancestor && !target.is_empty() {
                deps.insert(target);
            }
        }
    }
    g
}

/// A cycle in `g`, if there is one, as the modules along it.
fn cycle(g: &Graph) -> Option<Vec<String>> {
    fn visit(
        g: &Graph,
        v: &str,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(v.to_string(), 1);
        stack.push(v.to_string());
        for w in g.get(v).into_iter().flatten() {
            match state.get(w.as_str()).copied().unwrap_or(0) {
                1 => {
                    let i = stack.iter().position(|s| s == w).unwrap();
                    let mut c = stack[i..].to_vec();
                    c.push(w.clone());
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(g, w, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(v.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for v in g.keys() {
        if !state.contains_key(v.as_str()) {
            let mut stack = Vec::new();
            if let Some(c) = visit(g, v, &mut state, &mut stack) {
                return Some(c);
            }
        }
    }
    None
}

/// The folder-level graph: `gaits::atlas → sim::hybrid` becomes `gaits → sim`.
fn folders(g: &Graph) -> Graph {
    let top = |m: &str| m.split("::").next().unwrap().to_string();
    let mut f = Graph::new();
    for (a, bs) in g {
        for b in bs {
            if top(a) != top(b) {
                f.entry(top(a)).or_default().insert(top(b));
            }
        }
    }
    f
}

fn library() -> BTreeMap<String, String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut known = BTreeMap::new();
    modules(&root, &root, Some(&root.join("bin")), &mut known);
    known.remove("lib");
    // the generated models are a module of the crate root
    known.insert("models".to_string(), String::new());
    known
}

#[test]
fn the_library_has_no_import_cycle_between_files_or_folders() {
    let known = library();
    assert!(known.len() > 30, "read only {} files", known.len());
    let g = graph(&known);
    assert_eq!(cycle(&g), None, "an import cycle between files");
    let f = folders(&g);
    assert_eq!(cycle(&f), None, "an import cycle between folders");
    // the graph is printed for people (cargo test -- --nocapture layers)
    for (a, bs) in &f {
        println!(
            "{a} -> {}",
            bs.iter().cloned().collect::<Vec<_>>().join(" ")
        );
    }
}

#[test]
fn each_folder_names_only_itself_and_the_layers_below() {
    let f = folders(&graph(&library()));
    let rank = |m: &str| {
        LAYERS
            .iter()
            .position(|l| *l == m)
            .unwrap_or_else(|| panic!("`{m}` is in no layer: add it to LAYERS"))
    };
    for (a, bs) in &f {
        for b in bs {
            assert!(
                rank(b) < rank(a),
                "`{a}` names `{b}`, a layer above it ({LAYERS:?})"
            );
        }
    }
    // the check can fail: the layers do import each other
    assert!(f["paper"].contains("gaits") && f["control"].contains("sim"));
}

#[test]
fn the_binary_has_no_import_cycle() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/bin/stride");
    let mut known = BTreeMap::new();
    modules(&root, &root, None, &mut known);
    let mut g = graph(&known);
    // `crate::` in the binary's modules names its root, main.rs, or a sibling module
    g.remove("main");
    for deps in g.values_mut() {
        deps.retain(|d| known.contains_key(d) && d != "main");
    }
    assert_eq!(cycle(&g), None, "an import cycle in the binary");
}

#[test]
fn a_cycle_is_found_when_there_is_one() {
    let mut known = BTreeMap::new();
    known.insert("a::x".to_string(), "use crate::b::y::Thing;".to_string());
    known.insert(
        "b::y".to_string(),
        "fn f() { crate::a::x::g() }".to_string(),
    );
    known.insert("b::z".to_string(), "// use crate::a::x;".to_string());
    known.insert("b::w".to_string(), "use super::{y, z::Q};".to_string());
    let g = graph(&known);
    assert!(cycle(&g).is_some());
    assert!(g["b::z"].is_empty(), "a comment is not an import");
    assert_eq!(g["b::w"].len(), 2, "{:?}", g["b::w"]);
}
