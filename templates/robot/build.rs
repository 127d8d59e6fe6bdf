//! Generates the dynamics of every model in `model/` into `$OUT_DIR` (`src/main.rs` includes them).
fn main() {
    let out = std::env::var("OUT_DIR").expect("cargo sets OUT_DIR");
    // a new file in model/ is picked up too (the generator itself watches each model file)
    println!("cargo:rerun-if-changed=model");
    stride_codegen::Config::new()
        .models("model")
        .out_dir(out)
        // the generated code names the runtime as this crate's dependency
        .runtime_path("::stride")
        // the robot `cargo run` takes when none is named (a model file's stem)
        .default_model("my_biped")
        .generate_or_exit();
}
