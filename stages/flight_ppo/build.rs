//! Embed libtorch's and MuJoCo's rpaths so the `flight_ppo` binary starts without LD_LIBRARY_PATH.
fn main() {
    flypipe_build::rpath_for(&["torch", "mujoco"]);
}
