//! Links the `swarm` binary with the functions of a tick packed together: `link/hot-symbols.txt`
//! (written by `scripts/hot-symbols.py` from a profile of a 1000-robot run) goes to the linker as
//! its symbol ordering file. Every robot is a process of this binary, and at 1000 robots each
//! robot's tick starts with cold TLBs: the 50-odd functions it runs cost a page walk per page they
//! sit on (ARCHITECTURE.md, "Code layout"). Only the order of functions changes, not the code.
//!
//! Applied on x86_64-unknown-linux-gnu, whose default linker is rust-lld (Rust >= 1.90); set
//! `SWARM_HOT_LAYOUT=0` to link in the default order (for a linker without
//! `--symbol-ordering-file`, e.g. GNU ld).
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=link/hot-symbols.txt");
    println!("cargo:rerun-if-env-changed=SWARM_HOT_LAYOUT");
    if std::env::var("SWARM_HOT_LAYOUT").is_ok_and(|v| v == "0") {
        return;
    }
    if std::env::var("TARGET").ok().as_deref() != Some("x86_64-unknown-linux-gnu") {
        return;
    }
    let Some(dir) = std::env::var_os("CARGO_MANIFEST_DIR") else { return };
    let file = PathBuf::from(dir).join("link").join("hot-symbols.txt");
    if !file.exists() {
        return;
    }
    println!("cargo:rustc-link-arg-bins=-Wl,--symbol-ordering-file={}", file.display());
    // names that are not in this build (another toolchain's hashes) are skipped, not errors
    println!("cargo:rustc-link-arg-bins=-Wl,--no-warn-symbol-ordering");
}
