//! `swarm completions SHELL`: the shell's completion script of every command and flag, written
//! by clap_complete from the command line's own definition.

use super::CliError;
use clap::{Args, CommandFactory};

/// The arguments of `swarm completions`.
#[derive(Debug, Args)]
pub struct CompletionsArgs {
    /// The shell.
    #[arg(value_enum)]
    shell: clap_complete::Shell,
}

/// `swarm completions`.
pub fn completions(a: CompletionsArgs) -> Result<(), CliError> {
    clap_complete::generate(a.shell, &mut super::Cli::command(), "swarm", &mut std::io::stdout());
    Ok(())
}
