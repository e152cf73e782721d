//! The scenario reference, docs/scenario-reference.md: every field with its type, default,
//! range and unit, written from the table of fields ([`super::fields::FIELDS`]) and the default
//! scenario by `swarm scenario --reference` (a test keeps the committed file equal to it).

use super::fields::{Field, Range, Ty, FIELDS};
use super::{Fault, FaultKind, HostsParams, RemoteHost, Scenario};
use agents::policy::PolicySpec;
use std::fmt::Write;

const HEAD: &str = "# Scenario reference

Written by `swarm scenario --reference` from the table of fields in
`runtime/src/scenario/fields.rs`; do not edit it by hand (a test checks that it is what the
code writes: `swarm scenario --reference > docs/scenario-reference.md` after a change).

A scenario is a TOML file. Every field is optional and takes the default shown here, the
embedded default scenario's (`swarm scenario` prints it); an unknown field is an error. A
command applies its flags to the scenario first and then checks every range below once, before
any process starts: a value out of range is refused with its field, its value and its range.
Integers are never negative. The model the fields describe is docs/model.md.
";

/// The reference, as Markdown.
pub fn reference() -> String {
    let defaults = defaults();
    let mut out = String::from(HEAD);
    let mut section = None;
    for f in FIELDS {
        let (sec, key) = f.path.rsplit_once('.').unwrap_or(("", f.path));
        if section != Some(sec) {
            section = Some(sec);
            let title = match sec {
                "" => "Top level".to_string(),
                s => match s.strip_suffix("[]") {
                    Some(array) => format!("`[[{array}]]` (each entry)"),
                    None => format!("`[{s}]`"),
                },
            };
            let _ =
                write!(out, "\n## {title}\n\n| field | type | default | range | unit | meaning |\n| --- | --- | --- | --- | --- | --- |\n");
        }
        let _ = writeln!(out, "| `{key}` | {} | {} | {} | {} | {} |", ty(f.ty), default(f, &defaults), range(f), f.unit, f.doc);
    }
    out.push_str("\n## Policies (`run.policy`, `--policy`)\n\n| policy | what it is |\n| --- | --- |\n");
    for (form, _, what) in PolicySpec::FORMS {
        let _ = writeln!(out, "| `{form}` | {what} |");
    }
    out
}

fn ty(t: Ty) -> String {
    match t {
        Ty::Int => "integer".into(),
        Ty::Float => "number".into(),
        Ty::Bool => "bool".into(),
        Ty::Text => "string".into(),
        Ty::Choice(c) => c.iter().map(|v| format!("`\"{v}\"`")).collect::<Vec<_>>().join(", "),
        Ty::Point => "`[x, y]`".into(),
        Ty::Region => "`{ min = [x, y], max = [x, y] }`".into(),
        Ty::Policy => "policy (below)".into(),
        Ty::Ints => "list of integers".into(),
        Ty::Texts => "list of strings".into(),
        Ty::File => "path".into(),
    }
}

fn range(f: &Field) -> String {
    let mut parts = vec![];
    if f.range != Range::Any {
        parts.push(f.expected());
    }
    if !f.note.is_empty() {
        parts.push(f.note.to_string());
    }
    if parts.is_empty() {
        "any".into()
    } else {
        parts.join("; ")
    }
}

fn default(f: &Field, defaults: &toml::Value) -> String {
    if let Some(d) = f.default {
        return d.into();
    }
    match super::fields::values(defaults, f.path).first() {
        // a region as it is written, min first
        Some((_, v)) if f.ty == Ty::Region => match (v.get("min"), v.get("max")) {
            (Some(min), Some(max)) => format!("`{{ min = {min}, max = {max} }}`"),
            _ => format!("`{v}`"),
        },
        Some((_, v)) => format!("`{v}`"),
        None => "none".into(),
    }
}

/// The default scenario with one `[[faults]]` and one `[[hosts.remote]]` entry of default
/// fields, as TOML: where the defaults are read from.
fn defaults() -> toml::Value {
    let s = Scenario {
        hosts: Some(HostsParams { remote: vec![RemoteHost::default()], ..HostsParams::default() }),
        faults: vec![Fault { target: String::new(), kind: FaultKind::Kill, at: 0, duration_ms: 0, ticks: super::one() }],
        ..Scenario::default()
    };
    toml::Value::try_from(&s).unwrap_or_else(|e| toml::Value::String(format!("the default scenario is no TOML: {e}")))
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_committed_reference_is_what_the_code_writes() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/scenario-reference.md");
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            committed == super::reference(),
            "{} is stale: write it anew with `swarm scenario --reference > docs/scenario-reference.md`",
            path.display()
        );
    }

    #[test]
    fn the_reference_shows_the_defaults_ranges_and_units() {
        let r = super::reference();
        for row in [
            "| `arenas` | integer | `1` | 1 to 64 | arenas |",
            "| `rate_hz` | number | `20.0` | above 0, at most 10000 (when mode = \"real-time\") | Hz |",
            "| `host_silence_ms` | integer | `0` | 0, or at least 400 | ms |",
            "| `target` | string | required |",
            "| `credentials` | path | none |",
        ] {
            assert!(r.contains(row), "no {row:?} in\n{r}");
        }
        for (form, _, _) in agents::policy::PolicySpec::FORMS {
            assert!(r.contains(&format!("| `{form}` |")), "{form}");
        }
    }
}
