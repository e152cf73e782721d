//! The `swarm` binary: everything lives in `runtime::cli`; with the feature `hosts` (the
//! default) the `hosts` crate's zenoh agent and relays are installed first.
fn main() {
    #[cfg(feature = "hosts")]
    hosts::install();
    std::process::exit(runtime::cli::main());
}
