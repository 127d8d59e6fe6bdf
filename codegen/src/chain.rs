//! Families of benchmark models: a planar serial chain of `n` links, each a rigid body with
//! inertia, hinged at a fixed pivot, with one impact event, and a branched tree of `n` such
//! links (used by the scaling benchmark, `cargo bench -p stride-codegen --bench scaling`, and
//! the tests).

/// The model file of a chain of `n` links (n ≥ 1): link `i` turns by `q{i}` relative to
/// link `i − 1`, carries a body of mass `m`, centre at `l/2` and inertia `I`, and the chain's
/// tip striking the ground is an impact that conserves, for every `i`, the angular momentum
/// of links `i … n` about joint `i` (no impulsive joint torques).
pub fn chain_model(n: usize) -> String {
    chain_model_with(n, None)
}

/// [`chain_model`] with `[model] backend` set (`"expanded"`, `"recursive"`, `"auto"`).
pub fn chain_model_with(n: usize, backend: Option<&str>) -> String {
    let mut s = header("planar serial chain benchmark", backend);
    s += concat!(
        "[parameters]\n\
         m = { value = 1.0, unit = \"kg\" }\nl = { value = 0.5, unit = \"m\" }\n\
         I = { value = 0.02, unit = \"kg*m^2\" }\ng = { value = 9.81, unit = \"m/s^2\" }\n\n\
         [base]\nname = \"ground\"\n\n",
    );
    for i in 1..=n {
        let parent = if i == 1 {
            "ground".to_string()
        } else {
            format!("link{}", i - 1)
        };
        let at = if i == 1 { "[0, 0]" } else { "[\"l\", 0]" };
        s += &format!(
            "[[links]]\nname = \"link{i}\"\nparent = \"{parent}\"\njoint = {{ name = \"joint{i}\", kind = \"revolute\", at = {at} }}\n\n\
             [[bodies]]\nname = \"body{i}\"\nlink = \"link{i}\"\nat = [\"l/2\", 0]\nmass = \"m\"\ninertia = \"I\"\n\n\
             [[points]]\nname = \"hinge{i}\"\nlink = \"link{i}\"\n\n"
        );
    }
    s += &format!("[[points]]\nname = \"tip\"\nlink = \"link{n}\"\nat = [\"l\", 0]\n\n");
    let coords: Vec<String> = (1..=n).map(|i| format!("\"q{i}\"")).collect();
    let joints: Vec<String> = (1..=n).map(|i| format!("joint{i} = \"q{i}\"")).collect();
    s += &format!(
        "[phases.swing]\ncoordinates = [{}]\npin = \"hinge1\"\njoints = {{ {} }}\n\n",
        coords.join(", "),
        joints.join(", ")
    );
    let laws: Vec<String> = (1..=n)
        .map(|i| {
            let links: Vec<String> = (i..=n).map(|j| format!("\"link{j}\"")).collect();
            format!(
                "  {{ quantity = \"angular_momentum\", of = [{}], about = \"hinge{i}\" }},",
                links.join(", ")
            )
        })
        .collect();
    s += &format!(
        "[events.strike]\nfrom = \"swing\"\nto = \"swing\"\nguard = \"tip.y\"\ndirection = \"falling\"\nconserve = [\n{}\n]\n",
        laws.join("\n")
    );
    s
}

fn header(description: &str, backend: Option<&str>) -> String {
    let backend = backend.map_or(String::new(), |b| format!("backend = \"{b}\"\n"));
    format!("[model]\ndescription = \"{description}\"\ngravity = \"g\"\n{backend}\n")
}

/// A branched tree of `n` links (n ≥ 1) hinged at a fixed pivot: link `i` hangs from link
/// `i / 2` (link 1 from the ground), at that link's tip for odd `i` and at its middle for even
/// `i`; each carries a body like the chain's and turns by `q{i}` relative to its parent. No
/// events.
pub fn tree_model(n: usize, backend: Option<&str>) -> String {
    let mut s = header("planar branched tree benchmark", backend);
    s += "[parameters]\nm = { value = 1.0, unit = \"kg\" }\nl = { value = 0.5, unit = \"m\" }\n\
          I = { value = 0.02, unit = \"kg*m^2\" }\ng = { value = 9.81, unit = \"m/s^2\" }\n\n\
          [base]\nname = \"ground\"\n\n";
    for i in 1..=n {
        let (parent, at) = match i {
            1 => ("ground".to_string(), "[0, 0]"),
            _ if i % 2 == 1 => (format!("link{}", i / 2), "[\"l\", 0]"),
            _ => (format!("link{}", i / 2), "[\"l/2\", 0]"),
        };
        s += &format!(
            "[[links]]\nname = \"link{i}\"\nparent = \"{parent}\"\njoint = {{ name = \"joint{i}\", kind = \"revolute\", at = {at} }}\n\n\
             [[bodies]]\nname = \"body{i}\"\nlink = \"link{i}\"\nat = [\"l/2\", 0]\nmass = \"m\"\ninertia = \"I\"\n\n"
        );
    }
    s += "[[points]]\nname = \"hinge1\"\nlink = \"link1\"\n\n";
    let coords: Vec<String> = (1..=n).map(|i| format!("\"q{i}\"")).collect();
    let joints: Vec<String> = (1..=n).map(|i| format!("joint{i} = \"q{i}\"")).collect();
    s += &format!(
        "[phases.swing]\ncoordinates = [{}]\npin = \"hinge1\"\njoints = {{ {} }}\n",
        coords.join(", "),
        joints.join(", ")
    );
    s
}
