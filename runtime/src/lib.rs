//! The swarm runtime: the processes of a run, each in its own module ([`world`], [`robot`],
//! [`learner`], [`supervisor`]), what they exchange ([`msg`] over [`transport`]), what they
//! leave ([`rundir`]), how the supervisor starts them ([`child`]), the scenario they all read
//! ([`scenario`]), the measurements ([`bench`]) and the `swarm` command line ([`cli`]).
#![warn(missing_docs)]

pub mod bench;
pub mod child;
pub mod cli;
pub mod learner;
pub mod live;
pub mod msg;
pub mod os;
pub mod progress;
pub mod robot;
pub mod rundir;
pub mod scenario;
pub mod supervisor;
pub mod transport;
pub mod world;

#[cfg(test)]
mod layers {
    //! The rooms' imports: each may use only the rooms below it, so that no import circle can
    //! come back.

    /// The modules a room may import (`crate::<module>`), its own aside.
    const ALLOWED: &[(&str, &[&str])] = &[
        ("msg", &[]),
        ("os", &[]),
        ("progress", &[]),
        ("child", &[]),
        ("scenario", &["msg"]),
        ("transport", &["msg"]),
        ("rundir", &["msg", "scenario"]),
        ("live", &["msg", "os", "rundir", "scenario", "transport"]),
        ("world", &["msg", "os", "rundir", "scenario", "transport"]),
        ("robot", &["msg", "os", "rundir", "scenario", "transport"]),
        ("learner", &["msg", "os", "rundir", "scenario", "transport"]),
        ("supervisor", &["child", "learner", "live", "msg", "os", "robot", "rundir", "scenario", "transport"]),
        ("bench", &["child", "msg", "os", "progress", "rundir", "scenario", "supervisor", "transport"]),
    ];

    /// Every `crate::<module>` a source file names outside comments.
    fn imports(text: &str) -> Vec<String> {
        let mut out = vec![];
        // a trailing comment ends the code of a line (a `//` inside a string would too: none
        // of this crate's strings that hold one also name a module)
        for line in text.lines().filter_map(|l| l.split("//").next()) {
            for (at, _) in line.match_indices("crate::") {
                let name: String = line[at + 7..].chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
                out.push(name);
            }
        }
        out
    }

    #[test]
    fn no_room_imports_a_room_above_it() {
        let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut wrong = vec![];
        for (room, allowed) in ALLOWED {
            let dir = src.join(room);
            let files: Vec<std::path::PathBuf> = if dir.is_dir() {
                std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect()
            } else {
                vec![src.join(format!("{room}.rs"))]
            };
            assert!(!files.is_empty() && files.iter().all(|f| f.exists()), "{room}: {files:?}");
            for f in files {
                for m in imports(&std::fs::read_to_string(&f).unwrap()) {
                    if m != *room && !allowed.contains(&m.as_str()) {
                        wrong.push(format!("{} uses crate::{m}", f.display()));
                    }
                }
            }
        }
        assert!(wrong.is_empty(), "{wrong:#?}");
        assert_eq!(imports("use crate::world::Arena; // crate::cli\n// crate::bench"), ["world"]);
    }
}
