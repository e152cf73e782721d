//! The `swarm` binary: everything lives in `runtime::cli`.
fn main() {
    std::process::exit(runtime::cli::main());
}
