//! The binary's code layout: the functions of a tick listed in `link/hot-symbols.txt` sit
//! together, in the listed order, at the start of the code (build.rs gives the list to the
//! linker). Fails when the list no longer names this build's functions: a toolchain or
//! dependency update changed their mangled names, and `scripts/hot-symbols.py` must be run again.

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

#[test]
fn hot_symbols_are_packed_in_the_binary() {
    if option_env!("SWARM_HOT_LAYOUT") == Some("0") {
        eprintln!("SWARM_HOT_LAYOUT=0: the binary is linked in the default order; nothing to check");
        return;
    }
    let list = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/link/hot-symbols.txt")).unwrap();
    let listed: Vec<&str> = list.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    assert!(listed.len() >= 50, "link/hot-symbols.txt lists {} functions", listed.len());
    let elf = std::fs::read(env!("CARGO_BIN_EXE_swarm")).unwrap();
    let funcs = functions(&elf);
    assert!(funcs.len() > 2_000, "the symbol table of the swarm binary has {} functions (stripped?)", funcs.len());
    let found: Vec<(&str, u64, u64)> = listed.iter().filter_map(|n| funcs.get(*n).map(|&(a, s)| (*n, a, s))).collect();
    // the robot's tick is the head of the list; a few names of the world's and the supervisor's
    // (ThinLTO's .llvm.<hash> suffixes) may change with any edit
    let head = &listed[..40];
    let missing: Vec<&&str> = head.iter().filter(|n| !funcs.contains_key(**n)).collect();
    assert!(
        missing.len() <= 2 && found.len() * 10 >= listed.len() * 9,
        "link/hot-symbols.txt names functions this build does not have ({} of the first 40 missing, {} of {} found): \
         run scripts/hot-symbols.py again. Missing: {missing:?}",
        missing.len(),
        found.len(),
        listed.len()
    );
    // in the listed order (identical functions folded into one share an address)
    for w in found.windows(2) {
        assert!(w[0].1 <= w[1].1, "{} at {:#x} comes after {} at {:#x}: the ordering file was not applied", w[0].0, w[0].1, w[1].0, w[1].1);
    }
    // and together: the first 40 found span little more than their own sizes
    let first = &found[..40.min(found.len())];
    let span = first.last().map(|l| l.1 + l.2).unwrap_or(0) - first[0].1;
    let sizes: u64 = first.iter().map(|f| f.2).sum();
    assert!(span <= sizes + 4096 * 2, "the first {} hot functions span {span} bytes for {sizes} bytes of code", first.len());
    assert!(span <= 96 * 1024, "the robot's tick code spans {span} bytes");
}
