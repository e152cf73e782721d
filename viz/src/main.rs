//! `swarm-recorder`: logs a running swarm to rerun; see the `viz` library.

fn main() -> std::process::ExitCode {
    viz::main()
}
