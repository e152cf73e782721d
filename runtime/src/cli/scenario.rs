//! `swarm scenario`: the embedded default scenario (a template), or `--reference`: the
//! reference of every field (docs/scenario-reference.md is its output).

use super::CliError;
use clap::Args;

/// The arguments of `swarm scenario`.
#[derive(Debug, Args)]
pub struct ScenarioArgs {
    /// Print the reference of every field instead (Markdown: type, default, range, unit and
    /// meaning; docs/scenario-reference.md is this output).
    #[arg(long)]
    reference: bool,
}

/// `swarm scenario`.
pub fn scenario(a: ScenarioArgs) -> Result<(), CliError> {
    if a.reference {
        print!("{}", crate::scenario::reference());
    } else {
        print!("{}", crate::scenario::DEFAULT_SCENARIO);
    }
    Ok(())
}
