//! Generates the closed-form dynamics of every model in `model/` (see `codegen/`).
fn main() {
    let out = std::env::var("OUT_DIR").expect("cargo sets OUT_DIR");
    stride_codegen::Config::new()
        .models("model")
        .out_dir(out)
        // the paper's robot: what every command runs without --model
        .default_model("telescopic_biped")
        .generate_or_exit();
}
