//! Embed libtorch's rpath so the `il` binary starts without LD_LIBRARY_PATH.
fn main() {
    flypipe_build::rpath_for(&["torch"]);
}
