//! Links the `swarm` binary with the functions of a tick packed together: `link/hot-text.ld`
//! (written by `scripts/hot-symbols.py` from a profile of a 1000-robot run) is a linker script
//! that gathers them, a robot's first, into one section before the rest of the code. Every robot
//! is a process of this binary, and at 1000 robots each robot's tick starts with cold TLBs: the
//! 50-odd functions it runs cost a page walk per page they sit on (ARCHITECTURE.md, "Code
//! layout"). Only where functions sit changes, not the code.
//!
//! Applied on Linux (ELF; rust-lld and GNU ld both take `INSERT BEFORE`); `SWARM_HOT_LAYOUT=0`
//! links in the default order.
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=link/hot-text.ld");
    println!("cargo:rerun-if-env-changed=SWARM_HOT_LAYOUT");
    if std::env::var("SWARM_HOT_LAYOUT").is_ok_and(|v| v == "0") || std::env::var("CARGO_CFG_TARGET_OS").ok().as_deref() != Some("linux") {
        return;
    }
    let (Some(dir), Some(out)) = (std::env::var_os("CARGO_MANIFEST_DIR"), std::env::var_os("OUT_DIR")) else { return };
    let source = PathBuf::from(dir).join("link").join("hot-text.ld");
    if !source.exists() {
        return;
    }
    // The linker gets a copy in OUT_DIR, not the source's path: cargo does not rerun a build
    // script when the same sources are built from another folder into the same target folder
    // (CI's clone and a work tree sharing CARGO_TARGET_DIR), and the link would then name the
    // other folder's script, which may be gone.
    let script = PathBuf::from(out).join("hot-text.ld");
    if let Err(e) = std::fs::copy(&source, &script) {
        println!("cargo:warning=linking in the default order: cannot copy {} to {}: {e}", source.display(), script.display());
        return;
    }
    // -Wl, splits its argument at commas
    if script.to_string_lossy().contains(',') {
        println!(
            "cargo:warning=linking in the default order: the path of the build's copy of link/hot-text.ld contains a comma ({})",
            script.display()
        );
        return;
    }
    println!("cargo:rustc-link-arg-bins=-Wl,-T,{}", script.display());
}
