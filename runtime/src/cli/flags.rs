//! The command line's one set of rules for flags: every number a flag takes is parsed against
//! the range of the scenario field it sets (the table of fields, `scenario::fields`) or a range
//! of its own, so a zero or a value out of range is refused before anything starts; a flag not
//! given leaves the scenario as its file writes it; and a command builds its scenario from the
//! file and the flags given, then validates it once ([`Build`]).

use super::{CliError, ScenarioArg};
use crate::scenario::fields::{self, Number, Range};
use crate::scenario::{Draft, Scenario, ScenarioError};
use std::fmt::Display;

/// A value parser (clap's) for a flag that sets the scenario field `path`: the field's range.
pub fn field<T: Number + Send + Sync + 'static>(path: &'static str) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync {
    move |s: &str| fields::field(path).parse_flag(s)
}

/// A point of the arena a flag names, `X,Y` in metres (`--anchor 1.5,1`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point(pub [f64; 2]);

impl std::str::FromStr for Point {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("{s:?} is not a point X,Y in metres (e.g. 1.5,1)");
        let (x, y) = s.split_once(',').ok_or_else(bad)?;
        let (x, y): (f64, f64) = (x.trim().parse().map_err(|_| bad())?, y.trim().parse().map_err(|_| bad())?);
        if x.is_finite() && y.is_finite() {
            Ok(Point([x, y]))
        } else {
            Err(bad())
        }
    }
}

impl Display for Point {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{},{}", self.0[0], self.0[1])
    }
}

/// A value parser (clap's) for a number of the command's own: at least 1.
pub fn at_least_one<T: Number + Send + Sync + 'static>(s: &str) -> Result<T, String> {
    within(s, Range::AtLeast(1.0))
}

/// `s` as a number in `range`.
pub fn within<T: Number>(s: &str, range: Range) -> Result<T, String> {
    let v: T = s.trim().parse().map_err(|e| format!("{e}"))?;
    if range.holds(v.as_f64()) {
        Ok(v)
    } else {
        Err(range.to_string())
    }
}

/// A scenario built from its file and the flags given: each flag given is applied and
/// remembered, and [`Build::check`] validates the result once, naming the flags in an error.
pub struct Build {
    draft: Draft,
    /// The flags applied (`--arenas 4`), with the field each set.
    flags: Vec<(String, &'static str)>,
}

impl Build {
    /// The scenario `arg` names, read but not validated.
    pub fn read(arg: &ScenarioArg) -> Result<Self, CliError> {
        Ok(Self { draft: Scenario::draft(arg.scenario.as_deref())?, flags: vec![] })
    }

    /// The scenario being built, for the changes a command makes of its own.
    pub fn scenario(&mut self) -> &mut Scenario {
        &mut self.draft.scenario
    }

    /// True when the scenario's text writes the field at `path`.
    pub fn writes(&self, path: &str) -> bool {
        self.draft.writes(path)
    }

    /// Applies the flag `--name value` to the field `path` when it was given.
    pub fn set<T: Display>(&mut self, name: &str, path: &'static str, value: Option<T>, apply: impl FnOnce(&mut Scenario, T)) {
        if let Some(v) = value {
            self.flags.push((format!("--{name} {v}"), path));
            apply(&mut self.draft.scenario, v);
        }
    }

    /// Records a flag given without a value of its own (`--visibility delta`) as setting `path`.
    pub fn given(&mut self, flag: String, path: &'static str) {
        self.flags.push((flag, path));
    }

    /// The scenario, validated; an error names the flags that set the field it is about (or
    /// every flag given, when none did).
    pub fn check(self) -> Result<Scenario, CliError> {
        let flags = self.flags;
        self.draft.check().map_err(|e| match e {
            ScenarioError::Invalid(source, bad) if !flags.is_empty() => {
                let mine: Vec<&str> = flags.iter().filter(|(_, p)| bad.field.starts_with(p)).map(|(f, _)| f.as_str()).collect();
                let named = if mine.is_empty() { flags.iter().map(|(f, _)| f.as_str()).collect() } else { mine };
                anyhow::anyhow!("scenario {source} with {}: {bad}", named.join(" "))
            }
            e => e.into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scenario_error_names_the_flags_that_set_the_field() {
        let mut b = Build::read(&ScenarioArg { scenario: None }).unwrap();
        b.set("followers", "herding.followers", Some(2000usize), |s, v| s.herding.followers = v);
        b.set("seed", "seed", Some(3u64), |s, v| s.seed = v);
        let e = b.check().unwrap_err().to_string();
        assert!(e.contains("with --followers 2000: invalid `herding.followers` = 2001"), "{e}");
        let mut b = Build::read(&ScenarioArg { scenario: None }).unwrap();
        b.set("seed", "seed", Some(3u64), |s, v| s.seed = v);
        b.scenario().herding.followers = 2000;
        assert!(b.check().unwrap_err().to_string().contains("with --seed 3: invalid `herding.followers`"));
        assert_eq!(at_least_one::<usize>("0").unwrap_err(), "at least 1");
        assert_eq!(field::<usize>("run.arenas")("3"), Ok(3));
    }
}
