//! The herding core every process of the swarm runs: the model of docs/model.md, the Q-networks, the
//! learners, the policies and baselines, and the evaluator. Plain Rust: no IPC, no physics
//! engine, no rerun, so that tests, benchmarks and the robot processes share one implementation.
#![warn(missing_docs)]

pub mod eval;
pub mod kernels;
pub mod learn;
pub mod model;
pub mod nets;
pub mod policy;

pub use kernels::{mlp32, peak};

use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` through a temporary file and a rename, so that a reader (or a crash)
/// never sees half a file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod layers {
    //! The rooms' imports: each room (a folder of `src/`) may use only the rooms below it, so that
    //! no import circle can come back.

    use std::path::{Path, PathBuf};

    /// The rooms from the bottom up: each may import only the rooms before it.
    const ROOMS: &[&str] = &["model", "kernels", "nets", "policy", "learn", "eval"];
    /// What the crate root holds besides the rooms: any room may use it.
    const ROOT_ITEMS: &[&str] = &["write_atomic"];

    /// The leading identifier of `s`.
    fn ident(s: &str) -> String {
        s.trim_start().chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect()
    }

    /// Every `crate::<name>` a source text names outside comments, each name of a group
    /// (`crate::{a::X, b}`, over several lines too) included.
    fn imports(text: &str) -> Vec<String> {
        // a trailing comment ends the code of a line (a `//` inside a string would too: none
        // of this crate's strings that hold one also name a room)
        let code: Vec<&str> = text.lines().map(|l| l.split("//").next().unwrap_or_default()).collect();
        let code = code.join("\n");
        let mut out = vec![];
        for (at, _) in code.match_indices("crate::") {
            if code[..at].ends_with(|c: char| c.is_ascii_alphanumeric() || c == '_') {
                continue; // another crate's path (`my_crate::`)
            }
            let rest = &code[at + "crate::".len()..];
            let Some(group) = rest.strip_prefix('{') else {
                out.push(ident(rest));
                continue;
            };
            let (mut depth, mut item) = (0, String::new());
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.push(ident(&item));
                        item.clear();
                        continue;
                    }
                    _ => {}
                }
                item.push(c);
            }
            if !ident(&item).is_empty() {
                out.push(ident(&item));
            }
        }
        out
    }

    /// The imports of `text` that a file of `room` may not make: of its room's betters, or of a
    /// name that is neither a room nor an item of the crate root.
    fn wrong(room: &str, text: &str) -> Vec<String> {
        let below = &ROOMS[..ROOMS.iter().position(|r| *r == room).expect("a room")];
        let allowed = |m: &str| m == room || below.contains(&m) || ROOT_ITEMS.contains(&m);
        imports(text).into_iter().filter(|m| !allowed(m)).map(|m| format!("crate::{m}")).collect()
    }

    /// Every `.rs` file under `dir`, at any depth.
    fn sources(dir: &Path) -> Vec<PathBuf> {
        let mut out = vec![];
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                out.extend(sources(&path));
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
        out
    }

    #[test]
    fn no_room_imports_a_room_above_it() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut wrongs = vec![];
        for room in ROOMS {
            let files = sources(&src.join(room));
            assert!(files.iter().any(|f| f.ends_with("mod.rs")), "{room}: {files:?}");
            for f in files {
                let text = std::fs::read_to_string(&f).unwrap();
                wrongs.extend(wrong(room, &text).into_iter().map(|m| format!("{} uses {m}", f.display())));
            }
        }
        assert!(wrongs.is_empty(), "{wrongs:#?}");
    }

    /// Every source file lies in a room (or is the crate root), so the check above sees it.
    #[test]
    fn every_source_file_is_in_a_room() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let outside: Vec<PathBuf> =
            sources(&src).into_iter().filter(|f| f != &src.join("lib.rs") && !ROOMS.iter().any(|r| f.starts_with(src.join(r)))).collect();
        assert!(outside.is_empty(), "{outside:?}");
    }

    /// The check finds what it is there to find.
    #[test]
    fn the_check_reports_an_import_from_above() {
        let text = "use crate::model::Rng; // crate::eval\n/// [`crate::policy`]\nuse crate::{\n    nets::QNet,\n    learn::{Learner, Transition},\n};\nlet x = my_crate::eval::f();";
        assert_eq!(imports(text), ["model", "nets", "learn"]);
        assert_eq!(wrong("nets", text), ["crate::learn"]);
        assert_eq!(wrong("policy", text), ["crate::learn"]);
        assert!(wrong("learn", text).is_empty());
        assert!(wrong("learn", "use crate::policy::SearchBound;").is_empty());
        assert_eq!(wrong("model", "let q = crate::nets::QNet::random(2, 3, rng);"), ["crate::nets"]);
        assert_eq!(wrong("eval", "use crate::hidden::Thing;"), ["crate::hidden"]);
        assert!(wrong("model", "crate::write_atomic(path, bytes)").is_empty());
    }
}
