//! Robots from URDF (`[urdf]`): a URDF's planar subset gives the same equations as the model
//! file that writes the same robot by hand, and every URDF that the projection would change
//! is refused at its file, line and column, naming the element and the reason.

use std::path::{Path, PathBuf};
use stride_codegen::expr::SymbolKind;
use stride_codegen::mechanics::VelocityMap;
use stride_codegen::{compile, derive, Derived, Diagnostic};

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/urdf");
const BIPED_TOML: &str = include_str!("../../model/telescopic_biped.toml");
const URDF_BIPED_TOML: &str = include_str!("fixtures/urdf/telescopic_biped.toml");
const URDF_BIPED: &str = include_str!("fixtures/urdf/telescopic_biped.urdf");
const KNEED_TOML: &str = include_str!("fixtures/urdf/kneed_leg.toml");
const KNEED_URDF: &str = include_str!("fixtures/urdf/kneed_leg.urdf");

/// A fresh folder for one test's files.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("urdf")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes `files` (name, text) into `scratch(name)` and returns the model file's path.
fn write(name: &str, model: &str, files: &[(&str, &str)]) -> String {
    let dir = scratch(name);
    for (file, text) in files {
        std::fs::write(dir.join(file), text).unwrap();
    }
    dir.join(model).display().to_string()
}

/// `text` with its only occurrence of `from` replaced by `to`.
fn replace(text: &str, from: &str, to: &str) -> String {
    assert_eq!(text.matches(from).count(), 1, "{from:?} must occur once");
    text.replacen(from, to, 1)
}

/// Derives the model file at `path`, expecting success.
fn derive_file(path: &str) -> Derived {
    let text = std::fs::read_to_string(path).unwrap();
    derive(path, &text).unwrap_or_else(|d| panic!("{path} should derive:\n{d}"))
}

/// Compiles `path`, expecting a diagnostic; fails on success and on panic.
fn refuse(path: &str) -> Diagnostic {
    let text = std::fs::read_to_string(path).unwrap();
    match std::panic::catch_unwind(|| compile(path, &text)) {
        Err(_) => panic!("compile panicked instead of returning a diagnostic"),
        Ok(Ok(_)) => panic!("{path} compiled"),
        Ok(Err(d)) => d,
    }
}

/// 1-based line and column of the start of `needle` in the only occurrence of `context`.
fn at(text: &str, context: &str, needle: &str) -> (usize, usize) {
    assert_eq!(
        text.matches(context).count(),
        1,
        "{context:?} must occur once"
    );
    let offset = text.find(context).unwrap() + context.find(needle).unwrap();
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, before[start..].chars().count() + 1)
}

/// Checks that `d` is in `file` (a path ending so) at `where_`, and says each of `phrases`.
fn check(d: &Diagnostic, file: &str, where_: (usize, usize), phrases: &[&str]) {
    assert!(
        d.file.ends_with(file),
        "expected a diagnostic in {file}, got:\n{d}"
    );
    assert_eq!((d.line, d.column), where_, "location of:\n{d}");
    for p in phrases {
        assert!(
            d.message.contains(p),
            "the message should contain {p:?}:\n{d}"
        );
    }
}

/// The values of a model's symbols: default parameters, and per phase the coordinates and
/// velocities `states[phase]`.
fn values(d: &Derived, states: &[(Vec<f64>, Vec<f64>)]) -> Vec<f64> {
    d.arena
        .symbols()
        .iter()
        .map(|s| match s.kind {
            SymbolKind::Param(i) => d.model.params[i].value,
            SymbolKind::Coord { phase, index } => states[phase].0[index],
            SymbolKind::Velocity { phase, index } => states[phase].1[index],
            SymbolKind::Free => f64::NAN,
        })
        .collect()
}

/// Every number the two models' equations give at one state, in the same order: per phase
/// M, h, G, B, T and V; per event the guard, q⁺ and the velocity map's matrices.
fn equations(d: &Derived, states: &[(Vec<f64>, Vec<f64>)]) -> Vec<f64> {
    let vals = values(d, states);
    let ev = |e| d.arena.eval(e, &vals);
    let mut out = Vec::new();
    for ph in &d.system.phases {
        for row in ph.mass.iter().chain(&ph.coriolis).chain(&ph.input_matrix) {
            out.extend(row.iter().map(|&e| ev(e)));
        }
        out.extend(ph.gravity.iter().map(|&e| ev(e)));
        out.push(ev(ph.kinetic));
        out.push(ev(ph.potential));
    }
    for e in &d.system.events {
        out.push(ev(e.guard));
        out.extend(e.q_plus.iter().map(|&x| ev(x)));
        out.extend(e.frame_shift.iter().map(|&x| ev(x)));
        match &e.velocity {
            VelocityMap::Continuous(rows) => out.extend(rows.iter().map(|&x| ev(x))),
            VelocityMap::Impact {
                a_minus, a_plus, ..
            } => {
                for row in a_minus.iter().chain(a_plus) {
                    out.extend(row.iter().map(|&x| ev(x)));
                }
            }
            VelocityMap::RecursiveImpact { .. } => panic!("the expanded form is derived here"),
        }
    }
    out
}

/// Every named point's position at one state, per phase: `(phase.point, x, y)`.
fn positions(d: &Derived, states: &[(Vec<f64>, Vec<f64>)]) -> Vec<(String, f64, f64)> {
    let vals = values(d, states);
    let mut out = Vec::new();
    for ph in &d.system.phases {
        for p in &ph.points {
            let [x, y] = p.position.map(|e| d.arena.eval(e, &vals));
            out.push((format!("{}.{}", ph.name, p.name), x, y));
        }
    }
    out
}

/// The largest difference between the equations of `a` and `b` over `trials` random states
/// (coordinates in [−2, 2], velocities in [−2, 2]); the phases must match in coordinates.
fn largest_difference(a: &Derived, b: &Derived, trials: usize) -> f64 {
    assert_eq!(a.model.phases.len(), b.model.phases.len());
    for (pa, pb) in a.model.phases.iter().zip(&b.model.phases) {
        assert_eq!((&pa.name, &pa.coords), (&pb.name, &pb.coords));
    }
    let mut seed = 0x2545F4914F6CDD1Du64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        4.0 * ((seed >> 11) as f64 / (1u64 << 53) as f64) - 2.0
    };
    let mut worst: f64 = 0.0;
    for _ in 0..trials {
        let states: Vec<(Vec<f64>, Vec<f64>)> = a
            .model
            .phases
            .iter()
            .map(|p| {
                let q = p.coords.iter().map(|_| next()).collect();
                let qd = p.coords.iter().map(|_| next()).collect();
                (q, qd)
            })
            .collect();
        let (ea, eb) = (equations(a, &states), equations(b, &states));
        assert_eq!(
            ea.len(),
            eb.len(),
            "the two models give different equations"
        );
        for (x, y) in ea.iter().zip(&eb) {
            assert!(x.is_finite() && y.is_finite());
            worst = worst.max((x - y).abs());
        }
        // the points both models name (the massless ones and `com`)
        let pb = positions(b, &states);
        let mut shared = 0;
        for (name, x, y) in positions(a, &states) {
            if let Some((_, xb, yb)) = pb.iter().find(|p| p.0 == name) {
                worst = worst.max((x - xb).abs()).max((y - yb).abs());
                shared += 1;
            }
        }
        assert!(shared >= 2, "the models share no points");
    }
    worst
}

#[test]
fn urdf_biped_has_the_dynamics_of_the_toml_biped() {
    let reference = derive("model/telescopic_biped.toml", BIPED_TOML).unwrap();
    let path = format!("{FIXTURES}/telescopic_biped.toml");
    let from_urdf = derive_file(&path);
    assert_eq!(from_urdf.model.base_name, "pelvis");
    assert_eq!(from_urdf.model.links.len(), 6);
    let worst = largest_difference(&reference, &from_urdf, 20);
    eprintln!("URDF biped against model/telescopic_biped.toml: largest difference {worst:e}");
    assert!(worst < 1e-12, "largest difference {worst:e}");
    // it emits code, and the build watches the URDF
    let compiled = compile(&path, URDF_BIPED_TOML).unwrap();
    assert!(compiled
        .urdf
        .as_deref()
        .unwrap()
        .ends_with("telescopic_biped.urdf"));
    assert_eq!(compiled.robot, Some([3, 3, 4, 1]));
}

#[test]
fn joints_along_the_normal_and_turned_origins_keep_the_dynamics() {
    // axes along the normal -y (counter-clockwise in the x-z plane): the reference's bindings
    let urdf = URDF_BIPED.replace("<axis xyz=\"0 1 0\"/>", "<axis xyz=\"0 -1 0\"/>");
    // the hips start turned by 0.5 rad (rpy about y; the normal is -y, so -0.5 about y is
    // +0.5 counter-clockwise): each leg angle is the URDF joint's value plus 0.5
    let urdf = urdf.replace(
        "<child link=\"thigh1\"/>",
        "<child link=\"thigh1\"/>\n    <origin xyz=\"0 0 0\" rpy=\"0 -0.5 0\"/>",
    );
    let urdf = urdf.replace(
        "<child link=\"thigh2\"/>",
        "<child link=\"thigh2\"/>\n    <origin rpy=\"0 -0.5 0\"/>",
    );
    let mut toml = URDF_BIPED_TOML.to_string();
    for (from, to) in [
        (
            "leg_angle1 = \"-q1\", leg_angle2 = \"-(q1 + q2)\"",
            "leg_angle1 = \"q1 - 0.5\", leg_angle2 = \"q1 + q2 - 0.5\"",
        ),
        (
            "ankle_angle1 = \"q1\", ankle_angle2 = \"q1 + q2\"",
            "ankle_angle1 = \"-q1\", ankle_angle2 = \"-(q1 + q2)\"",
        ),
    ] {
        assert_eq!(toml.matches(from).count(), 2);
        toml = toml.replace(from, to);
    }
    let toml = replace(
        &toml,
        "acts_on = \"ankle_angle1\"",
        "acts_on = \"-ankle_angle1\"",
    );
    let toml = replace(
        &toml,
        "acts_on = \"ankle_angle2\"",
        "acts_on = \"-ankle_angle2\"",
    );
    let toml = replace(
        &toml,
        "\"leg_angle1 - leg_angle2\"",
        "\"leg_angle2 - leg_angle1\"",
    );
    let path = write(
        "turned",
        "telescopic_biped.toml",
        &[
            ("telescopic_biped.toml", &toml),
            ("telescopic_biped.urdf", &urdf),
        ],
    );
    let reference = derive("model/telescopic_biped.toml", BIPED_TOML).unwrap();
    let worst = largest_difference(&reference, &derive_file(&path), 20);
    eprintln!("turned URDF biped: largest difference {worst:e}");
    assert!(worst < 1e-12, "largest difference {worst:e}");
}

/// `kneed_leg.urdf` written by hand: its bodies' inertias about the normal (iyy), centres
/// of mass and the fixed ankle's turn in the plane, the joints about +y turning clockwise.
const KNEED_BY_HAND: &str = r#"
[model]
gravity = "g"

[parameters]
g = { value = 9.81, unit = "m/s^2" }
k = { value = 20.0, unit = "N*m/rad" }

[base]
name = "pelvis"

[[links]]
name = "thigh"
parent = "pelvis"
joint = { name = "hip", kind = "revolute" }

[[links]]
name = "shank"
parent = "thigh"
joint = { name = "knee", kind = "revolute", at = [0, -0.4] }

[[links]]
name = "foot"
parent = "shank"
joint = { name = "ankle", kind = "fixed", at = [0, -0.4], angle = 1.5 }

[[bodies]]
name = "pelvis_com"
link = "pelvis"
mass = 8
inertia = 0.1

[[bodies]]
name = "thigh_com"
link = "thigh"
at = [0.03, -0.2]
mass = 4
inertia = 0.06

[[bodies]]
name = "shank_com"
link = "shank"
at = [0, -0.2]
mass = 3
inertia = 0.045

[[points]]
name = "hip_point"
link = "pelvis"

[[points]]
name = "toe"
link = "foot"
at = [0.1, 0]

[[springs]]
name = "knee_spring"
joint = "knee"
stiffness = "k"
rest_length = -0.2

[[actuators]]
name = "tau_knee"
kind = "torque"
acts_on = "-knee"

[phases.swing]
coordinates = ["q1", "q2"]
pin = "hip_point"
inputs = ["tau_knee"]
joints = { hip = "-q1", knee = "-q2" }
"#;

#[test]
fn kneed_urdf_projects_inertias_offsets_and_fixed_joints() {
    let by_hand = derive("model/kneed_leg.toml", KNEED_BY_HAND).unwrap();
    let from_urdf = derive_file(&format!("{FIXTURES}/kneed_leg.toml"));
    let worst = largest_difference(&by_hand, &from_urdf, 20);
    eprintln!("kneed URDF against the same leg by hand: largest difference {worst:e}");
    assert!(worst < 1e-12, "largest difference {worst:e}");
    // the toe sits where the fixed ankle's turn puts it
    let names: Vec<&str> = from_urdf
        .model
        .points
        .iter()
        .map(|p| p.name.as_str())
        .collect();
    assert_eq!(
        names,
        ["pelvis_com", "thigh_com", "shank_com", "hip_point", "toe"]
    );
}

#[test]
fn kneed_urdf_with_an_out_of_plane_knee_is_refused_at_the_knee() {
    let urdf = replace(
        KNEED_URDF,
        "<origin xyz=\"0 0 -0.4\"/>\n    <axis xyz=\"0 1 0\"/>",
        "<origin xyz=\"0 0 -0.4\"/>\n    <axis xyz=\"1 0 0\"/>",
    );
    let path = write(
        "out_of_plane_knee",
        "kneed_leg.toml",
        &[("kneed_leg.toml", KNEED_TOML), ("kneed_leg.urdf", &urdf)],
    );
    let d = refuse(&path);
    let place = at(&urdf, "<axis xyz=\"1 0 0\"/>", "1 0 0");
    check(
        &d,
        "out_of_plane_knee/kneed_leg.urdf",
        place,
        &["joint `knee`", "out of the plane"],
    );
    let text = d.to_string();
    assert!(text.contains("kneed_leg.urdf:"), "{text}");
}

/// The kneed leg with one URDF fragment replaced, refused in the URDF at `needle` of `to`.
fn urdf_refusal(name: &str, from: &str, to: &str, needle: &str, phrases: &[&str]) {
    let urdf = replace(KNEED_URDF, from, to);
    let path = write(
        name,
        "kneed_leg.toml",
        &[("kneed_leg.toml", KNEED_TOML), ("kneed_leg.urdf", &urdf)],
    );
    let d = refuse(&path);
    check(
        &d,
        &format!("{name}/kneed_leg.urdf"),
        at(&urdf, to, needle),
        phrases,
    );
}

/// The kneed leg's model file with one fragment replaced, refused in the model file.
fn toml_refusal(name: &str, from: &str, to: &str, needle: &str, phrases: &[&str]) -> Diagnostic {
    let toml = replace(KNEED_TOML, from, to);
    let path = write(
        name,
        "kneed_leg.toml",
        &[("kneed_leg.toml", &toml), ("kneed_leg.urdf", KNEED_URDF)],
    );
    let d = refuse(&path);
    check(
        &d,
        &format!("{name}/kneed_leg.toml"),
        at(&toml, to, needle),
        phrases,
    );
    d
}

#[test]
fn joints_that_leave_the_plane_are_refused() {
    urdf_refusal(
        "revolute_about_z",
        "<axis xyz=\"0 1 0\"/>\n  </joint>\n  <joint name=\"knee\"",
        "<axis xyz=\"0 0.5 1\"/>\n  </joint>\n  <joint name=\"knee\"",
        "0 0.5 1",
        &["joint `hip`", "not about the plane's normal -y"],
    );
    urdf_refusal(
        "floating",
        "<joint name=\"hip\" type=\"continuous\">",
        "<joint name=\"hip\" type=\"floating\">",
        "floating",
        &["joint `hip`", "`floating` joint"],
    );
    urdf_refusal(
        "planar",
        "<joint name=\"knee\" type=\"revolute\">",
        "<joint name=\"knee\" type=\"planar\">",
        "planar",
        &["joint `knee`", "`planar` joint"],
    );
    urdf_refusal(
        "origin_off_plane",
        "<origin xyz=\"0 0 -0.4\"/>\n    <axis",
        "<origin xyz=\"0 0.1 -0.4\"/>\n    <axis",
        "0 0.1 -0.4",
        &["joint `knee`", "off the plane"],
    );
    urdf_refusal(
        "origin_turned_out",
        "rpy=\"0 -1.5 0\"",
        "rpy=\"0.1 -1.5 0\"",
        "0.1 -1.5 0",
        &["joint `ankle`", "turns out of the plane"],
    );
    urdf_refusal(
        "mimic",
        "<limit lower=\"0\"",
        "<mimic joint=\"hip\"/>\n    <limit lower=\"0\"",
        "<mimic",
        &["joint `knee`", "mimics"],
    );
    urdf_refusal(
        "damping",
        "<limit lower=\"0\"",
        "<dynamics damping=\"0.5\"/>\n    <limit lower=\"0\"",
        "0.5",
        &["joint `knee`", "damping"],
    );
}

#[test]
fn inertias_and_offsets_the_projection_would_lose_are_refused() {
    urdf_refusal(
        "coupling_product",
        "ixx=\"0.05\" ixy=\"0\"",
        "ixx=\"0.05\" ixy=\"0.002\"",
        "0.002",
        &["link `thigh`", "ixy", "couples the normal with the plane"],
    );
    urdf_refusal(
        "coupling_product_yz",
        "iyy=\"0.045\" iyz=\"0\"",
        "iyy=\"0.045\" iyz=\"-0.001\"",
        "-0.001",
        &["link `shank`", "iyz", "couples the normal"],
    );
    urdf_refusal(
        "com_off_plane",
        "<origin xyz=\"0.03 0 -0.2\"/>\n      <mass value=\"4\"/>",
        "<origin xyz=\"0.03 0.05 -0.2\"/>\n      <mass value=\"4\"/>",
        "0.03 0.05 -0.2",
        &["link `thigh`", "off the plane"],
    );
    urdf_refusal(
        "inertial_turned_out",
        "rpy=\"0 0.3 0\"",
        "rpy=\"0 0.3 0.2\"",
        "0 0.3 0.2",
        &["link `shank`", "turns out of the plane"],
    );
    urdf_refusal(
        "negative_mass",
        "<mass value=\"3\"/>",
        "<mass value=\"-3\"/>",
        "-3",
        &["link `shank`", "mass must be positive"],
    );
    urdf_refusal(
        "too_precise",
        "<mass value=\"3\"/>",
        "<mass value=\"3.00000000001\"/>",
        "3.00000000001",
        &["link `shank`", "too large or too precise"],
    );
    urdf_refusal(
        "huge",
        "<mass value=\"3\"/>",
        "<mass value=\"3e40\"/>",
        "3e40",
        &["link `shank`", "too large or too precise"],
    );
    urdf_refusal(
        "not_a_number",
        "<mass value=\"3\"/>",
        "<mass value=\"three\"/>",
        "three",
        &["link `shank`", "`three` is not a number"],
    );
}

#[test]
fn malformed_urdf_is_refused_where_it_goes_wrong() {
    urdf_refusal(
        "not_an_identifier",
        "<link name=\"foot\"/>",
        "<link name=\"foot 1\"/>",
        "foot 1",
        &["link name `foot 1` is not a plain identifier"],
    );
    urdf_refusal(
        "reserved_name",
        "<link name=\"foot\"/>",
        "<link name=\"type\"/>",
        "type",
        &["link name `type` is reserved"],
    );
    urdf_refusal(
        "unknown_child",
        "<child link=\"foot\"/>",
        "<child link=\"toe\"/>",
        "toe",
        &["joint `ankle`", "`toe` is not a link"],
    );
    urdf_refusal(
        "two_roots",
        "<link name=\"foot\"/>",
        "<link name=\"foot\"/>\n  <link name=\"spare\"/>",
        "spare",
        &["more than one root link", "`spare`"],
    );
    urdf_refusal(
        "xacro",
        "<link name=\"foot\"/>",
        "<xacro:include xmlns:xacro=\"http://www.ros.org/wiki/xacro\" filename=\"leg.xacro\"/>",
        "<xacro",
        &["unknown URDF element"],
    );
    // an unclosed <link>: the parser notices at the </robot> that closes it
    let urdf = replace(KNEED_URDF, "<link name=\"foot\"/>", "<link name=\"foot\">");
    let path = write(
        "not_xml",
        "kneed_leg.toml",
        &[("kneed_leg.toml", KNEED_TOML), ("kneed_leg.urdf", &urdf)],
    );
    check(
        &refuse(&path),
        "not_xml/kneed_leg.urdf",
        at(&urdf, "</robot>", "</robot>"),
        &["not well-formed XML", "expected 'link' tag"],
    );
    urdf_refusal(
        "duplicate_link",
        "<link name=\"foot\"/>",
        "<link name=\"foot\"/>\n  <link name=\"thigh\"/>",
        "thigh\"/>",
        &["link `thigh` is declared twice"],
    );
}

#[test]
fn model_files_with_bad_urdf_tables_are_refused() {
    toml_refusal(
        "bad_plane",
        "plane = \"xz\"",
        "plane = \"xw\"",
        "\"xw\"",
        &["unknown plane `xw`"],
    );
    toml_refusal(
        "same_axis",
        "plane = \"xz\"",
        "plane = \"zz\"",
        "\"zz\"",
        &["unknown plane `zz`"],
    );
    toml_refusal(
        "missing_file",
        "file = \"kneed_leg.urdf\"",
        "file = \"no_such_leg.urdf\"",
        "\"no_such_leg.urdf\"",
        &["cannot read the URDF file", "no_such_leg.urdf"],
    );
    let d = toml_refusal(
        "unknown_link",
        "link = \"foot\"",
        "link = \"shin\"",
        "\"shin\"",
        &["unknown link `shin`"],
    );
    assert!(d.help.as_deref().unwrap().contains("shank"), "{d}");
    toml_refusal(
        "unknown_joint",
        "joints = { hip = \"q1\", knee = \"q2\" }",
        "joints = { hip = \"q1\", kne = \"q2\" }",
        "kne",
        &["unknown joint `kne`"],
    );
    let d = toml_refusal(
        "name_taken",
        "name = \"toe\"",
        "name = \"thigh\"",
        "\"thigh\"",
        &["duplicate name `thigh`"],
    );
    assert!(
        d.help.as_deref().unwrap().contains("kneed_leg.urdf, line"),
        "{d}"
    );
    toml_refusal(
        "links_twice",
        "[[points]]\nname = \"hip_point\"",
        "[[links]]\nname = \"extra\"\nparent = \"pelvis\"\njoint = { name = \"j\", kind = \"fixed\" }\n\n[[points]]\nname = \"hip_point\"",
        "[[links]]",
        &["[[links]] comes from the URDF file"],
    );
    toml_refusal(
        "base_twice",
        "[[points]]\nname = \"hip_point\"",
        "[base]\nname = \"pelvis\"\n\n[[points]]\nname = \"hip_point\"",
        "\"pelvis\"",
        &["[base] comes from the URDF file"],
    );
    toml_refusal(
        "unknown_field",
        "plane = \"xz\"",
        "plane = \"xz\"\nscale = 2",
        "scale",
        &["unknown field `scale`"],
    );
}

#[test]
fn urdf_size_and_element_counts_are_bounded() {
    let big = format!("<!-- {} -->\n{KNEED_URDF}", "x".repeat(1 << 20));
    let path = write(
        "too_big",
        "kneed_leg.toml",
        &[("kneed_leg.toml", KNEED_TOML), ("kneed_leg.urdf", &big)],
    );
    let d = refuse(&path);
    check(
        &d,
        "too_big/kneed_leg.toml",
        at(KNEED_TOML, "file = \"kneed_leg.urdf\"", "\"kneed"),
        &["more than the 1048576"],
    );

    let mut many = String::from("<robot name=\"chain\">\n");
    for i in 0..130 {
        many.push_str(&format!("  <link name=\"l{i}\"/>\n"));
    }
    many.push_str("</robot>\n");
    let path = write(
        "too_many",
        "kneed_leg.toml",
        &[("kneed_leg.toml", KNEED_TOML), ("kneed_leg.urdf", &many)],
    );
    let d = refuse(&path);
    check(
        &d,
        "too_many/kneed_leg.urdf",
        at(&many, "<link name=\"l128\"/>", "<link"),
        &["more than 128 <link> elements"],
    );
}

#[test]
fn truncated_and_mangled_urdfs_never_panic() {
    let dir = scratch("mangled");
    std::fs::write(dir.join("kneed_leg.toml"), KNEED_TOML).unwrap();
    let path = dir.join("kneed_leg.toml").display().to_string();
    let mut cases: Vec<String> = (0..KNEED_URDF.len())
        .step_by(37)
        .map(|n| KNEED_URDF[..n].to_string())
        .collect();
    for (from, to) in [
        ("\"", "'"),
        ("0", "-"),
        ("link", "lnk"),
        ("=", " "),
        ("e", "é"),
        ("\"0", "\"999999999"),
        ("\"0", "\"0.000000001"),
        ("0.", "-0."),
        ("joint>", "link>"),
    ] {
        for (i, _) in KNEED_URDF.match_indices(from).step_by(3) {
            cases.push(format!(
                "{}{to}{}",
                &KNEED_URDF[..i],
                &KNEED_URDF[i + from.len()..]
            ));
        }
    }
    for case in &cases {
        std::fs::write(dir.join("kneed_leg.urdf"), case).unwrap();
        let result = std::panic::catch_unwind(|| compile(&path, KNEED_TOML));
        match result {
            Err(_) => panic!("compile panicked on this URDF:\n{case}"),
            Ok(Err(d)) => assert!(d.line >= 1 && d.column >= 1, "{d}"),
            Ok(Ok(_)) => {}
        }
    }
}

#[test]
fn the_build_generates_a_urdf_model_and_watches_its_urdf() {
    let dir = scratch("build");
    let models = dir.join("model");
    let out = dir.join("out");
    std::fs::create_dir_all(models.join("urdf")).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    let toml = replace(
        URDF_BIPED_TOML,
        "file = \"telescopic_biped.urdf\"",
        "file = \"urdf/biped.urdf\"",
    );
    std::fs::write(models.join("biped.toml"), toml).unwrap();
    std::fs::write(models.join("urdf/biped.urdf"), URDF_BIPED).unwrap();
    let compiled = stride_codegen::Config::new()
        .models(&models)
        .out_dir(&out)
        .generate()
        .unwrap_or_else(|e| panic!("{}", e.join("\n")));
    assert_eq!(compiled.len(), 1);
    let urdf = compiled[0].urdf.as_deref().unwrap();
    assert_eq!(Path::new(urdf), models.join("urdf/biped.urdf"));
    let code = std::fs::read_to_string(out.join("biped.rs")).unwrap();
    assert!(code.contains("pub mod stance"), "the generated module");
    assert!(
        code.contains("\"thigh1_com\""),
        "the URDF's bodies are points"
    );
}
