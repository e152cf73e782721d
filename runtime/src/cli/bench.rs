//! `swarm bench`: the speed figures.

use super::{flags, CliError};
use clap::{Args, ValueEnum};

/// The line `swarm --help` shows for `swarm bench`: every measurement, from [`BenchWhat`].
pub fn about() -> String {
    let names: Vec<String> =
        BenchWhat::value_variants().iter().filter_map(|w| w.to_possible_value()).map(|v| format!("`{}`", v.get_name())).collect();
    format!("Measure speed: {} (`swarm bench --help` says what each measures)", names.join(", "))
}

/// `swarm bench`.
pub fn bench(a: BenchArgs) -> Result<(), CliError> {
    if a.scenario.is_some() && !matches!(a.what, BenchWhat::Train) {
        return Err(anyhow::anyhow!("--scenario is taken by `swarm bench train` only"));
    }
    match a.what {
        BenchWhat::Model => crate::bench::model::model(a.episodes),
        BenchWhat::Ipc => crate::bench::ipc::ipc(a.ticks),
        BenchWhat::Train => {
            let scenario = match &a.scenario {
                Some(path) => {
                    let s = crate::scenario::Scenario::load(Some(path))?;
                    if s.run.kinematics == crate::scenario::Kinematics::Unicycle {
                        return Err(anyhow::anyhow!(
                            "{}: run.kinematics = \"unicycle\": `swarm bench train --scenario` times the ideal model against rapier discs",
                            path.display()
                        ));
                    }
                    Some(s)
                }
                None => None,
            };
            crate::bench::train::train(a.episodes, scenario)
        }
        BenchWhat::Record => crate::bench::record::record(a.ticks, a.episodes, a.repeats),
        BenchWhat::Hosts => match crate::supervisor::remote::plugin() {
            Some(p) => p.bench(crate::supervisor::remote::HostsBench {
                ticks: a.ticks,
                repeats: a.repeats,
                ping: a.zenoh_ping,
                pong: a.zenoh_pong,
                secret: a.secret,
                sizes: a.sizes,
            }),
            None => Err(anyhow::anyhow!("this swarm binary is built without hosts (the cargo feature `hosts` of the swarm package)")),
        },
    }
}

/// The arguments of `swarm bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// What to measure.
    #[arg(value_enum)]
    pub what: BenchWhat,
    /// Training episodes, all arenas together (model, train, record).
    #[arg(long, default_value_t = 4000, value_parser = flags::field::<usize>("train.episodes"))]
    episodes: usize,
    /// (train) Time this scenario's training (its network, validations and arenas) in the ideal
    /// model and in rapier discs instead of the default protocol's configurations.
    #[arg(long, value_name = "SCENARIO.toml")]
    scenario: Option<std::path::PathBuf>,
    /// Ticks per measured configuration (ipc, record, hosts).
    #[arg(long, default_value_t = 2000, value_parser = flags::at_least_one::<usize>)]
    ticks: usize,
    /// Runs per configuration, interleaved (record; hosts: of 1 + 5 robots).
    #[arg(long, default_value_t = 3, value_parser = flags::at_least_one::<usize>)]
    repeats: usize,
    /// (internal, hosts) The ping side of the raw zenoh round trip, listening here.
    #[arg(long, hide = true, value_name = "ENDPOINT")]
    zenoh_ping: Option<String>,
    /// (internal, hosts) The pong side of the raw zenoh round trip, connecting here.
    #[arg(long, hide = true, value_name = "ENDPOINT")]
    zenoh_pong: Option<String>,
    /// (internal, hosts) The secret of the round trip's sessions.
    #[arg(long, hide = true, value_name = "FILE")]
    secret: Option<std::path::PathBuf>,
    /// (internal, hosts) Bytes out and back of the ping, as OUT:BACK.
    #[arg(long, hide = true)]
    sizes: Option<String>,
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
    /// Robots on other hosts (four network namespaces, root): zenoh's raw round trip between
    /// two vs the tick of 1 + 5 robots on 1 and 2 hosts, and of 200 robots on 1, 2 and 4 hosts,
    /// B = 1 and 32.
    Hosts,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Bench {
        #[command(flatten)]
        a: BenchArgs,
    }

    fn refusal(args: &[&str]) -> String {
        let a = Bench::try_parse_from(std::iter::once("bench").chain(args.iter().copied())).expect("the flags parse").a;
        bench(a).expect_err("refused").to_string()
    }

    #[test]
    fn a_scenario_is_refused_by_the_benches_that_do_not_take_one_and_in_the_unicycle_world() {
        let e = refusal(&["model", "--scenario", "x.toml"]);
        assert!(e.contains("--scenario") && e.contains("bench train"), "{e}");
        let e = refusal(&["train", "--scenario", "/nonexistent/x.toml", "--episodes", "4"]);
        assert!(e.contains("/nonexistent/x.toml") && e.contains("cannot read"), "{e}");
        let unicycle = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/robotarium/leader.toml");
        let e = refusal(&["train", "--scenario", unicycle, "--episodes", "4"]);
        assert!(e.contains("unicycle") && e.contains("rapier"), "{e}");
    }
}
