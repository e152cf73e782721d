//! `swarm bench`: the speed figures.

use super::CliError;
use clap::Args;

/// `swarm bench`.
pub fn bench(a: BenchArgs) -> Result<(), CliError> {
    match a.what {
        BenchWhat::Model => crate::bench::model::model(a.episodes),
        BenchWhat::Ipc => crate::bench::ipc::ipc(a.ticks),
        BenchWhat::Train => crate::bench::train::train(a.episodes),
        BenchWhat::Record => crate::bench::record::record(a.ticks, a.episodes, a.repeats),
    }
}

/// The arguments of `swarm bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// What to measure.
    #[arg(value_enum)]
    what: BenchWhat,
    /// Training episodes for the protocol timing.
    #[arg(long, default_value_t = 4000)]
    episodes: usize,
    /// Ticks per measured configuration (ipc, record).
    #[arg(long, default_value_t = 2000)]
    ticks: usize,
    /// Runs per configuration, interleaved (record).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
}

/// What `swarm bench` measures.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum BenchWhat {
    /// Model steps, Q forward/backward, and the whole paper protocol in process.
    Model,
    /// Raw iceoryx2 round trip between two processes vs the runtime's tick, B = 1, 4 and 32.
    Ipc,
    /// The default training through the processes vs in process, B = 1, 4 and 32, the weights compared.
    Train,
    /// The recorder's cost: tick latency and training throughput with the recorder off and
    /// on, interleaved in one session (`--episodes` training episodes, default 4000).
    Record,
}
