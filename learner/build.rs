//! With the `cuda` feature, links libtorch_cuda into this crate's test and example
//! binaries even though no symbol of it is referenced (the default `--as-needed` link
//! drops it, and libtorch then reports no GPU). Link arguments do not propagate to
//! dependents, so `Runtime::resolve` also loads the library at run time.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_CUDA").is_some() {
        println!("cargo:rustc-link-arg=-Wl,--no-as-needed");
        println!("cargo:rustc-link-arg=-ltorch_cuda");
    }
}
