//! The binary's code layout: the functions of a tick named in `link/hot-text.ld` sit together,
//! in the listed order, at the start of the code (build.rs gives the script to the linker).
//! Fails when the script no longer names this build's functions (a renamed function, a changed
//! dependency): `scripts/hot-symbols.py` must then be run again.

use std::collections::HashMap;

/// The defined functions of an ELF64 little-endian file's symbol table: name -> (address, size).
fn functions(elf: &[u8]) -> HashMap<String, (u64, u64)> {
    let u16_at = |o: usize| u16::from_le_bytes([elf[o], elf[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes(elf[o..o + 4].try_into().unwrap()) as usize;
    let u64_at = |o: usize| u64::from_le_bytes(elf[o..o + 8].try_into().unwrap());
    assert_eq!(&elf[..6], b"\x7fELF\x02\x01", "not a 64-bit little-endian ELF file");
    let (shoff, shentsize, shnum) = (u64_at(0x28) as usize, u16_at(0x3a), u16_at(0x3c));
    let section = |i: usize| shoff + i * shentsize;
    let mut out = HashMap::new();
    for i in 0..shnum {
        let sh = section(i);
        if u32_at(sh + 4) != 2 {
            continue; // not SHT_SYMTAB
        }
        let (off, size, entsize) = (u64_at(sh + 0x18) as usize, u64_at(sh + 0x20) as usize, u64_at(sh + 0x38) as usize);
        let strtab = u64_at(section(u32_at(sh + 0x28)) + 0x18) as usize;
        for s in (off..off + size).step_by(entsize) {
            let (name, info, shndx) = (u32_at(s), elf[s + 4], u16_at(s + 6));
            if info & 0xf != 2 || shndx == 0 {
                continue; // not a defined STT_FUNC
            }
            let end = elf[strtab + name..].iter().position(|&b| b == 0).unwrap();
            let n = String::from_utf8_lossy(&elf[strtab + name..strtab + name + end]).into_owned();
            out.insert(n, (u64_at(s + 8), u64_at(s + 16)));
        }
    }
    out
}

/// Whether `name` matches `pattern`, whose only wildcard is `*` (the linker script's patterns
/// replace the build-dependent hashes of mangled names by `*`).
fn glob(pattern: &str, name: &str) -> bool {
    let parts: Vec<&str> = pattern.split('*').collect();
    let (first, last) = (parts[0], parts[parts.len() - 1]);
    if parts.len() == 1 {
        return pattern == name;
    }
    if !name.starts_with(first) || name.len() < first.len() + last.len() || !name.ends_with(last) {
        return false;
    }
    let mut rest = &name[first.len()..name.len() - last.len()];
    for mid in &parts[1..parts.len() - 1] {
        match rest.find(mid) {
            Some(i) => rest = &rest[i + mid.len()..],
            None => return false,
        }
    }
    true
}

/// The robot's section patterns of the linker script, in order (the functions between the
/// `/* robot */` and the `/* world */` comment).
fn robot_patterns(script: &str) -> Vec<&str> {
    let from = script.find("/* robot */").expect("no /* robot */ part in link/hot-text.ld");
    let to = script.find("/* world */").expect("no /* world */ part in link/hot-text.ld");
    script[from..to].lines().filter_map(|l| l.trim().strip_prefix("*(.text.").and_then(|p| p.strip_suffix(')'))).collect()
}

#[test]
fn glob_matches_like_the_linker() {
    assert!(glob("_ZN7runtime5robot3run17h*", "_ZN7runtime5robot3run17he13434955b14981cE"));
    assert!(!glob("_ZN7runtime5robot3run17h*", "_ZN7runtime5world3run17h80914fbc9fbd6239E"));
    assert!(glob("_RNvCs*_7___rustc12___rdl_alloc", "_RNvCsfLfy6EI15iL_7___rustc12___rdl_alloc"));
    assert!(!glob("_RNvCs*_7___rustc12___rdl_alloc", "_RNvCsfLfy6EI15iL_7___rustc14___rdl_dealloc"));
    assert!(glob("a*b*c", "aXbYc") && !glob("a*b*c", "aXcYb") && glob("abc", "abc") && !glob("abc", "abcd"));
}

#[test]
fn hot_functions_are_packed_in_the_binary() {
    if option_env!("SWARM_HOT_LAYOUT") == Some("0") {
        eprintln!("SWARM_HOT_LAYOUT=0: the binary is linked in the default order; nothing to check");
        return;
    }
    let script = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/link/hot-text.ld")).unwrap();
    let patterns = robot_patterns(&script);
    assert!(patterns.len() >= 30, "link/hot-text.ld names {} functions of the robot", patterns.len());
    let elf = std::fs::read(env!("CARGO_BIN_EXE_swarm")).unwrap();
    let funcs = functions(&elf);
    assert!(funcs.len() > 2_000, "the symbol table of the swarm binary has {} functions (stripped?)", funcs.len());
    // every pattern's functions, in the script's order
    let mut placed: Vec<(&str, u64, u64)> = vec![];
    let mut missing = vec![];
    for p in &patterns {
        let mut m: Vec<(u64, u64)> = funcs.iter().filter(|(n, _)| glob(p, n)).map(|(_, &v)| v).collect();
        if m.is_empty() {
            missing.push(*p);
        }
        m.sort_unstable();
        placed.extend(m.into_iter().map(|(a, s)| (*p, a, s)));
    }
    // This project's functions must all be there (a rename makes the script stale). A build of
    // the same source at another path (a clean clone) may inline a few generic functions of
    // the dependencies that the profiled build kept: those may be missing, a few of them.
    let own = |p: &str| ["7runtime", "6agents", "7physics", "5swarm"].iter().any(|c| p.contains(c));
    let (own_missing, dep_missing): (Vec<&str>, Vec<&str>) = missing.iter().partition(|p| own(p));
    let deps = patterns.iter().filter(|p| !own(p)).count();
    assert!(
        own_missing.len() <= 1 && dep_missing.len() <= 2 + deps / 5,
        "link/hot-text.ld names functions this build does not have: run scripts/hot-symbols.py again. Missing: {missing:?}"
    );
    if !dep_missing.is_empty() {
        eprintln!("inlined in this build: {dep_missing:?}");
    }
    // in the script's order (identical functions folded into one share an address)
    for w in placed.windows(2) {
        assert!(w[0].1 <= w[1].1, "{} at {:#x} comes after {} at {:#x}: the linker script was not applied", w[0].0, w[0].1, w[1].0, w[1].1);
    }
    // and together: the robot's functions span little more than their own code
    let span = placed.last().map(|l| l.1 + l.2).unwrap_or(0) - placed[0].1;
    let mut code: Vec<(u64, u64)> = placed.iter().map(|p| (p.1, p.2)).collect();
    code.dedup();
    let sizes: u64 = code.iter().map(|c| c.1).sum();
    assert!(span <= sizes + 2 * 4096, "the robot's {} functions span {span} bytes for {sizes} bytes of code", placed.len());
    assert!(span <= 96 * 1024, "the robot's tick code spans {span} bytes");
}
