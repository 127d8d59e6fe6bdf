//! stride-codegen: declarative planar robot models to closed-form Rust dynamics, at build time.
//!
//! The pipeline, one module per step:
//! [`schema`] (TOML with spans, and [`urdf`] for the links of a URDF file) → [`lower`]
//! (validated, typed model) →
//! [`mechanics`] (symbolic kinematics, Lagrange, momenta, event maps, on the
//! [`expr`] engine) → [`emit`] / [`generate`] (straight-line Rust, CSE,
//! hoisting, operation counts) → formatted file.
//!
//! Use from a build script:
//! ```no_run
//! stride_codegen::Config::new().models("model").out_dir(std::env::var("OUT_DIR").unwrap()).generate_or_exit();
//! ```
#![warn(missing_docs)]

pub mod backend;
pub mod chain;
mod constants;
pub mod diagnostic;
pub mod emit;
#[allow(missing_docs)]
pub mod expr;
pub mod generate;
pub mod latex;
#[allow(missing_docs)]
pub mod lower;
#[allow(missing_docs)]
pub mod mechanics;
pub mod names;
pub mod parse_expr;
pub mod program;
pub mod rational;
pub mod recursive;
pub mod robot;
mod sanity;
#[allow(missing_docs)]
pub mod schema;
mod tidy;
pub mod units;
pub mod urdf;

pub use diagnostic::{Diagnostic, Source};
pub use emit::OpCount;

use std::path::{Path, PathBuf};

/// The outcome of compiling one model file.
pub struct CompiledModel {
    /// Module name (the file stem).
    pub name: String,
    /// Formatted Rust source of the generated module.
    pub code: String,
    /// Per-function operation counts.
    pub costs: Vec<generate::FunctionCost>,
    /// Sizes `[stance coordinates, stance inputs, flight coordinates, flight inputs]` of a
    /// running robot (a model with a `[robot]` table).
    pub robot: Option<[usize; 4]>,
    /// Number of parameter-only coefficients hoisted into `Model::new`.
    pub coefficients: usize,
    /// The URDF file the model's links come from (`[urdf]`), as its path is shown.
    pub urdf: Option<String>,
}

/// Everything derived from a model, for inspection and tests.
pub struct Derived {
    /// The validated model.
    pub model: lower::Model,
    /// Its expressions.
    pub arena: expr::Arena,
    /// Its equations.
    pub system: mechanics::System,
}

/// Parses, validates and derives a model file's equations.
pub fn derive(path: &str, text: &str) -> Result<Derived, Diagnostic> {
    // A byte-order mark is not part of the model: strip it (line 1 is then counted
    // from the first visible character, as an editor shows it).
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let source = Source::new(path, text);
    let stem = Path::new(path)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("")
        .to_string();
    let name_check = toml::Spanned::new(0..1, stem.clone());
    lower::check_identifier(&source, &name_check, "model (file stem)")
        .map_err(|d| {
            let mut d = d;
            d.message = format!("the model file's name `{stem}` must be a plain identifier (it names the generated module)");
            d.help = Some("rename the file, e.g. model/my_robot.toml".into());
            d
        })?;
    names::check_file_stem(&source, &stem)?;
    let mut arena = expr::Arena::new();
    // an error after an unreported overflow may come from the placeholder the arena put in
    // for the overflowed result: the overflow is then the diagnostic
    let overflow_first =
        |arena: &expr::Arena, d| overflow_checkpoint(&source, arena).err().unwrap_or(d);
    let model = lower::lower(&source, &stem, &mut arena).map_err(|d| overflow_first(&arena, d))?;
    overflow_checkpoint(&source, &arena)?;
    let mut system =
        mechanics::derive(&model, &mut arena).map_err(|d| overflow_first(&arena, d))?;
    overflow_checkpoint(&source, &arena)?;
    sanity::check(&model, &arena, &system)?;
    backend::choose(&model, &arena, &mut system);
    Ok(Derived {
        model,
        arena,
        system,
    })
}

/// The diagnostic for an exact constant that overflowed 128 bits while building `arena`'s
/// expressions (see [`rational::Overflow`]), at the expression whose numbers are the
/// largest, or at the top of the file if none has a fraction.
fn overflow_checkpoint(source: &Source, arena: &expr::Arena) -> Result<(), Diagnostic> {
    arena.check_overflow().map_err(|why| {
        constants::overflow(source).unwrap_or_else(|| {
            source
                .error(0..1, format!("stride-codegen could not derive this model: {why}"))
                .help("check for extreme numbers (e.g. 1e30) in offsets and masses; if the model is reasonable, please report it")
        })
    })
}

/// Compiles one model file's text into a formatted Rust module.
///
/// Never panics on bad input: every problem, including an exact constant that overflows
/// 128 bits (checked arithmetic, see [`rational`]), becomes a located diagnostic.
pub fn compile(path: &str, text: &str) -> Result<CompiledModel, Diagnostic> {
    compile_with(path, text, "crate")
}

/// [`compile`] with the runtime crate at path `runtime` (`crate`, `::stride`, ...).
pub fn compile_with(path: &str, text: &str, runtime: &str) -> Result<CompiledModel, Diagnostic> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let Derived {
        model,
        mut arena,
        system,
    } = derive(path, text)?;
    let rt: proc_macro2::TokenStream = runtime_tokens(runtime).ok_or_else(|| {
        Source::new(path, text).error(
            0..1,
            format!("the runtime path `{runtime}` is not a Rust path"),
        )
    })?;
    let generated = generate::generate_with(&model, &mut arena, &system, &rt);
    overflow_checkpoint(&model.source, &arena)?;
    let mut header = format!(
        "// This file is @generated by stride-codegen from {}. Do not edit: edit the model file and rebuild.\n//\n// Cost per call (after hoisting {} parameter-only coefficients into Model::new):\n//   function                         add   mul   div  call  total\n",
        model.file, generated.coefficients
    );
    for c in &generated.costs {
        header.push_str(&format!(
            "//   {:<32} {:>4}  {:>4}  {:>4}  {:>4}  {:>5}\n",
            c.name,
            c.ops.add,
            c.ops.mul,
            c.ops.div,
            c.ops.call,
            c.ops.total()
        ));
    }
    header.push('\n');
    let names: Vec<&str> = generated.costs.iter().map(|c| c.name.as_str()).collect();
    let counts: Vec<proc_macro2::TokenStream> = generated
        .costs
        .iter()
        .map(|c| {
            let (a, m, d, f) = (c.ops.add, c.ops.mul, c.ops.div, c.ops.call);
            quote::quote!([#a, #m, #d, #f])
        })
        .collect();
    let tokens = generated.tokens;
    let all = quote::quote! {
        #tokens
        /// Per-call cost of each generated function: [additions, multiplications, divisions, calls].
        pub const OPERATION_COUNTS: &[(&str, [usize; 4])] = &[#((#names, #counts)),*];
    };
    let all = tidy::tidy(all);
    let mut file: syn::File = syn::parse2(all).map_err(|e| {
        Source::new(path, text).error(
            0..1,
            format!("internal error: generated code does not parse: {e}"),
        )
    })?;
    tidy::unused_bindings(&mut file);
    let code = format!("{header}{}", prettyplease::unparse(&file));
    let robot = model.robot.as_ref().map(|r| {
        let (st, fl) = (&model.phases[r.stance], &model.phases[r.flight]);
        [
            st.coords.len(),
            st.inputs.len(),
            fl.coords.len(),
            fl.inputs.len(),
        ]
    });
    Ok(CompiledModel {
        urdf: model.urdf.clone(),
        name: model.name,
        robot,
        code,
        costs: generated.costs,
        coefficients: generated.coefficients,
    })
}

/// Build-script configuration: which models to read and where to write.
#[derive(Default)]
pub struct Config {
    models: Option<PathBuf>,
    out_dir: Option<PathBuf>,
    runtime: Option<String>,
    default_model: Option<String>,
}

/// A runtime path (`crate`, `::stride`, `my_crate::stride`) as tokens, if it is one.
fn runtime_tokens(path: &str) -> Option<proc_macro2::TokenStream> {
    let p: syn::Path = syn::parse_str(path).ok()?;
    Some(quote::quote!(#p))
}

impl Config {
    /// A configuration with no paths set.
    pub fn new() -> Config {
        Config::default()
    }

    /// The folder of `*.toml` model files.
    pub fn models(&mut self, dir: impl Into<PathBuf>) -> &mut Config {
        self.models = Some(dir.into());
        self
    }

    /// The folder to write generated files to (`$OUT_DIR`).
    pub fn out_dir(&mut self, dir: impl Into<PathBuf>) -> &mut Config {
        self.out_dir = Some(dir.into());
        self
    }

    /// The path of the stride runtime crate as the generated code sees it: `crate` (the
    /// default, for stride itself) or, in another crate that depends on stride, `::stride`.
    /// Like prost-build's `prost_path`.
    pub fn runtime_path(&mut self, path: impl Into<String>) -> &mut Config {
        self.runtime = Some(path.into());
        self
    }

    /// The running robot the commands use when no `--model` is given (`models::DEFAULT_MODEL`);
    /// by default the first model, by file name, with a `[robot]` table.
    pub fn default_model(&mut self, name: impl Into<String>) -> &mut Config {
        self.default_model = Some(name.into());
        self
    }

    /// Generates one module per model plus `models.rs`, which includes them all.
    /// Files are written only when their bytes change. Prints one
    /// `cargo:rerun-if-changed` line per model file (see [`Config::model_files`]
    /// for why not the folder) and per URDF file a model's `[urdf]` names.
    /// Returns every model's errors.
    pub fn generate(&self) -> Result<Vec<CompiledModel>, Vec<String>> {
        let models = self
            .models
            .clone()
            .unwrap_or_else(|| PathBuf::from("model"));
        let out = self
            .out_dir
            .clone()
            .ok_or_else(|| vec!["stride-codegen: out_dir is not set".to_string()])?;
        let runtime = self.runtime.clone().unwrap_or_else(|| "crate".to_string());
        if runtime_tokens(&runtime).is_none() {
            return Err(vec![format!(
                "stride-codegen: the runtime path `{runtime}` is not a Rust path"
            )]);
        }
        let files = self.model_files()?;
        let mut compiled = Vec::new();
        let mut errors = Vec::new();
        for f in &files {
            println!("cargo:rerun-if-changed={}", f.display());
            let shown = f.display().to_string();
            let text = match std::fs::read_to_string(f) {
                Ok(t) => t,
                Err(e) => {
                    errors.push(format!("error: cannot read {shown}: {e}"));
                    continue;
                }
            };
            match compile_with(&shown, &text, &runtime) {
                Ok(c) => {
                    if let Some(urdf) = &c.urdf {
                        println!("cargo:rerun-if-changed={urdf}");
                    }
                    compiled.push(c)
                }
                Err(d) => errors.push(d.to_string()),
            }
        }
        if files.is_empty() {
            errors.push(format!(
                "error: no model files (*.toml) in {}",
                models.display()
            ));
        }
        if !errors.is_empty() {
            return Err(errors);
        }
        for c in &compiled {
            write_if_changed(&out.join(format!("{}.rs", c.name)), &c.code).map_err(|e| vec![e])?;
        }
        let index = models_index(&compiled, &runtime, self.default_model.as_deref())?;
        write_if_changed(&out.join("models.rs"), &index).map_err(|e| vec![e])?;
        Ok(compiled)
    }

    /// The model files (`*.toml` in the models folder, sorted) that
    /// [`Config::generate`] reads and prints `cargo:rerun-if-changed` for.
    ///
    /// Only these files are watched, not the folder: Cargo checks a folder by
    /// the modification time of every file inside it, so editing
    /// `model/README.md` would rerun the build script and rebuild the whole
    /// runtime. The cost is that Cargo does not notice a *new* model file by
    /// itself: after adding one, `touch build.rs` (documented in
    /// `model/README.md`). A removed or renamed file is noticed, since a
    /// watched path that no longer exists counts as changed.
    pub fn model_files(&self) -> Result<Vec<PathBuf>, Vec<String>> {
        let models = self
            .models
            .clone()
            .unwrap_or_else(|| PathBuf::from("model"));
        let mut files: Vec<PathBuf> = std::fs::read_dir(&models)
            .map_err(|e| {
                vec![format!(
                    "error: cannot read the model folder {}: {e}",
                    models.display()
                )]
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        Ok(files)
    }

    /// [`Config::generate`] for build scripts: on error, prints every
    /// diagnostic and exits with status 1 (no panic backtrace).
    pub fn generate_or_exit(&self) -> Vec<CompiledModel> {
        match self.generate() {
            Ok(c) => c,
            Err(errors) => {
                for e in &errors {
                    eprintln!("{e}");
                }
                eprintln!(
                    "stride-codegen: {} model file error(s); nothing was generated",
                    errors.len()
                );
                std::process::exit(1);
            }
        }
    }
}

/// `models.rs`: one `pub mod` per model including its generated file, `MODELS`, and the
/// running robots' index ([`robot_index`]), formatted.
fn models_index(
    compiled: &[CompiledModel],
    runtime: &str,
    default: Option<&str>,
) -> Result<String, Vec<String>> {
    let rt = runtime_tokens(runtime).ok_or_else(|| {
        vec![format!(
            "stride-codegen: the runtime path `{runtime}` is not a Rust path"
        )]
    })?;
    let modules = compiled.iter().map(|c| {
        let name = emit::ident(&c.name);
        let file = format!("/{}.rs", c.name);
        quote::quote! {
            #[allow(clippy::all, clippy::pedantic, unused_parens, missing_docs, non_snake_case)]
            pub mod #name {
                include!(concat!(env!("OUT_DIR"), #file));
            }
        }
    });
    let entries = compiled.iter().map(|c| emit::ident(&c.name));
    let robots = robot_index(compiled, &rt, default)?;
    let tokens = quote::quote! {
        #(#modules)*

        /// Every model in `model/`, in file-name order.
        pub static MODELS: &[#rt::codegen_api::ModelEntry] = &[#(#entries::ENTRY),*];

        #robots
    };
    let file: syn::File = syn::parse2(tidy::tidy(tokens)).map_err(|e| {
        vec![format!(
            "stride-codegen: internal error: models.rs does not parse: {e}"
        )]
    })?;
    Ok(format!(
        "// This file is @generated by stride-codegen: one module per model file.\n\n{}",
        prettyplease::unparse(&file)
    ))
}

/// `ROBOTS`, `visit_robot` and `DEFAULT_MODEL` in `models.rs`: the running robots by name,
/// a call of a generic visitor with the named robot's type and sizes, and the robot the
/// commands use without `--model`.
fn robot_index(
    compiled: &[CompiledModel],
    rt: &proc_macro2::TokenStream,
    default: Option<&str>,
) -> Result<proc_macro2::TokenStream, Vec<String>> {
    let robots: Vec<(&str, [usize; 4])> = compiled
        .iter()
        .filter_map(|c| c.robot.map(|r| (c.name.as_str(), r)))
        .collect();
    let default = match default {
        Some(d) if robots.iter().any(|(n, _)| *n == d) => d,
        Some(d) => {
            return Err(vec![format!(
                "stride-codegen: the default model `{d}` is not a model file with a [robot] table"
            )])
        }
        None => robots.first().map_or("", |(n, _)| *n),
    };
    let names = robots.iter().map(|(n, _)| *n);
    let arms = robots.iter().map(|(n, [ns, us, nf, uf])| {
        let m = emit::ident(n);
        quote::quote!(#n => Ok(visitor.visit::<#m::Robot, #ns, #us, #nf, #uf>(&#m::ENTRY)),)
    });
    Ok(quote::quote! {
        /// The models with a `[robot]` table: every command runs on these.
        pub const ROBOTS: &[&str] = &[#(#names),*];

        /// Calls `visitor` with the running robot `name`, or returns it if there is none.
        pub fn visit_robot<V: #rt::codegen_api::RobotVisitor>(name: &str, visitor: V) -> Result<V::Output, V> {
            match name {
                #(#arms)*
                _ => Err(visitor),
            }
        }

        /// The running robot the commands use when no `--model` is given.
        pub const DEFAULT_MODEL: &str = #default;
    })
}

fn write_if_changed(path: &Path, contents: &str) -> Result<(), String> {
    if std::fs::read_to_string(path).is_ok_and(|old| old == contents) {
        return Ok(());
    }
    std::fs::write(path, contents)
        .map_err(|e| format!("error: cannot write {}: {e}", path.display()))
}
