//! Embed MuJoCo's rpath so binaries and tests start without LD_LIBRARY_PATH.
fn main() {
    flypipe_build::rpath_for(&["mujoco"]);
}
