//! Embed libtorch's rpath, and compile the small C++ shim (a libtorch custom autograd function)
//! against the same libtorch that torch-sys found.

use std::path::PathBuf;

fn main() {
    flypipe_build::rpath_for(&["torch"]);

    // torch-sys (links = "tch") exports its libtorch lib/ folder; the headers sit beside it.
    let lib = PathBuf::from(
        std::env::var("DEP_TCH_LIBTORCH_LIB").expect("torch-sys did not export DEP_TCH_LIBTORCH_LIB"),
    );
    let root = lib.parent().expect("libtorch lib dir has a parent").to_path_buf();
    let include = match std::env::var("LIBTORCH_INCLUDE") {
        Ok(d) if std::env::var("LIBTORCH_USE_PYTORCH").is_err() => PathBuf::from(d).join("include"),
        _ => root.join("include"),
    };
    let abi = std::env::var("LIBTORCH_CXX11_ABI").unwrap_or_else(|_| "1".to_owned());
    println!("cargo:rerun-if-env-changed=LIBTORCH_INCLUDE");
    println!("cargo:rerun-if-env-changed=LIBTORCH_CXX11_ABI");
    for f in ["csrc/csr_matmul.cpp", "csrc/linear_act.cpp", "csrc/kernels.h"] {
        println!("cargo:rerun-if-changed={f}");
    }

    cc::Build::new()
        .cpp(true)
        .pic(true)
        .warnings(false)
        .include(&include)
        .flag("-std=c++17")
        // The kernels pass 32- and 64-byte vectors between inlined functions only.
        .flag("-Wno-psabi")
        .opt_level(3)
        .flag(format!("-D_GLIBCXX_USE_CXX11_ABI={abi}"))
        .flag("-DGLOG_USE_GLOG_EXPORT")
        .file("csrc/csr_matmul.cpp")
        .file("csrc/linear_act.cpp")
        .compile("flypipe_nn_shim");
}
