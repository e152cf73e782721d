//! Tests of the flags' rules on the parsed arguments: numbers refused out of range, flags not
//! given leaving the scenario alone, flags applied before the one validation, `--episodes`
//! counting every arena, generated policy and bench lists, units in duration flags.

use super::*;
use crate::scenario::{Engine, Mode};
use clap::CommandFactory;

fn try_parse(args: &str) -> Result<Command, clap::Error> {
    Cli::try_parse_from(std::iter::once("swarm").chain(args.split_whitespace())).map(|c| c.command)
}

fn parse(args: &str) -> Command {
    try_parse(args).unwrap_or_else(|e| panic!("swarm {args}: {e}"))
}

/// A scenario file in a fresh folder, removed with it when dropped.
struct ScenarioFile(PathBuf);

impl std::ops::Deref for ScenarioFile {
    type Target = PathBuf;
    fn deref(&self) -> &PathBuf {
        &self.0
    }
}

impl Drop for ScenarioFile {
    fn drop(&mut self) {
        if let Some(dir) = self.0.parent() {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

/// A scenario file of `text` in a fresh folder.
fn scenario_file(name: &str, text: &str) -> ScenarioFile {
    let dir = std::env::temp_dir().join(format!("swarm-flags-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("s.toml");
    std::fs::write(&p, text).unwrap();
    ScenarioFile(p)
}

fn stress(args: &str) -> Result<Scenario, CliError> {
    let Command::Stress(a) = parse(&format!("stress {args}")) else { unreachable!() };
    stress::stress_scenario(&a)
}

fn train(args: &str) -> Result<Scenario, CliError> {
    let Command::Train(a) = parse(&format!("train {args}")) else { unreachable!() };
    train::train_scenario(&a).map(|(s, _)| s)
}

fn eval(args: &str) -> Result<Scenario, CliError> {
    let Command::Eval(a) = parse(&format!("eval --policy drive {args}")) else { unreachable!() };
    eval::eval_scenario(&a)
}

fn rollout(args: &str) -> Result<Scenario, CliError> {
    let Command::Rollout(a) = parse(&format!("rollout --policy drive {args}")) else { unreachable!() };
    rollout::rollout_scenario(&a)
}

fn run(args: &str) -> Result<Scenario, CliError> {
    let Command::Run(a) = parse(&format!("run {args}")) else { unreachable!() };
    run::run_scenario(&a).map(|(s, _)| s)
}

#[test]
fn a_number_out_of_range_is_refused_in_one_line_naming_the_flag_and_value() {
    for (args, flag, value) in [
        ("train --episodes 0", "--episodes", "0"),
        ("train --arenas 65", "--arenas", "65"),
        ("run --episodes 0", "--episodes", "0"),
        ("run --arenas 0", "--arenas", "0"),
        ("run --record-every 0", "--record-every", "0"),
        ("stress --ticks 0", "--ticks", "0"),
        ("stress --leaders 0", "--leaders", "0"),
        ("stress --followers 0", "--followers", "0"),
        ("stress --deadline-ms 0", "--deadline-ms", "0"),
        ("stress --kill-rate -1", "--kill-rate", "-1"),
        ("stress --kill-rate NaN", "--kill-rate", "NaN"),
        ("stress --rate 0", "--rate", "0"),
        ("stress --rate 20000", "--rate", "20000"),
        ("stress --arenas 65", "--arenas", "65"),
        ("eval --policy drive --episodes 0", "--episodes", "0"),
        ("eval --policy drive --horizon 0", "--horizon", "0"),
        ("rollout --policy drive --horizon 0", "--horizon", "0"),
        ("bench model --episodes 0", "--episodes", "0"),
        ("bench ipc --ticks 0", "--ticks", "0"),
        ("bench record --repeats 0", "--repeats", "0"),
        ("echo r state -n 0", "--count", "0"),
        ("stop r --wait-s -1", "--wait-s", "-1"),
        ("top --refresh-ms 10", "--refresh-ms", "10"),
        ("run --seed 18446744073709551616", "--seed", "18446744073709551616"),
    ] {
        let e = try_parse(args).expect_err(args);
        assert_eq!(e.kind(), clap::error::ErrorKind::ValueValidation, "{args}: {e}");
        let line = one_line(&e);
        assert!(line.contains(flag) && line.contains(&format!("'{value}'")) && !line.contains('\n'), "{args}: {line}");
    }
    let line = one_line(&try_parse("train --episodes 0").unwrap_err());
    assert_eq!(line, "invalid value '0' for '--episodes <EPISODES>': at least 1 (the scenario's `train.episodes`)");
    // what only the whole scenario can say is refused by its validation, naming the flag
    let e = run("--seed 9223372036854775808").unwrap_err().to_string();
    assert!(e.contains("with --seed 9223372036854775808: invalid `seed`"), "{e}");
    let e = stress("--leaders 24 --followers 1001").unwrap_err().to_string();
    assert!(e.contains("--followers 1001") && e.contains("at most 1024"), "{e}");
}

/// The flags whose value may be 0 (or any string): every other flag that takes a value
/// refuses `0`.
const ZERO_IS_A_VALUE: &[&str] = &[
    "out",
    "recorder",
    "connect",
    "resume",
    "seed",
    "episode",
    "kill",
    "kill-rate",
    "wait-s",
    "secret",
    "name",
    "work",
    "listen",
    "zenoh-ping",
    "zenoh-pong",
    "sizes",
    "font",
    "episodes-out",
    "init",
    "scenario",
];

#[test]
fn every_flag_that_takes_a_number_has_a_range() {
    // what each command needs besides the flag tried
    let prefix = |cmd: &str| match cmd {
        "eval" | "rollout" => "--policy drive",
        "bench" => "model",
        "echo" | "hz" => "r state",
        "logs" | "stop" | "plot" => "r",
        "completions" => "bash",
        _ => "",
    };
    let mut tried = 0;
    for sub in Cli::command().get_subcommands().filter(|s| !s.is_hide_set() && s.get_name() != "host") {
        for arg in sub.get_arguments().filter(|a| a.get_long().is_some() && a.get_action().takes_values()) {
            let long = arg.get_long().unwrap_or_default();
            let pre = prefix(sub.get_name());
            let pre = if pre.contains(&format!("--{long}")) { "" } else { pre };
            let args = format!("{} {pre} --{long} 0", sub.get_name());
            let refused = match try_parse(&args) {
                Ok(_) => false,
                Err(e) if matches!(e.kind(), clap::error::ErrorKind::ValueValidation | clap::error::ErrorKind::InvalidValue) => true,
                Err(e) => panic!("swarm {args}: {e}"),
            };
            assert_eq!(!refused, ZERO_IS_A_VALUE.contains(&long), "swarm {args}: 0 {}", if refused { "refused" } else { "accepted" });
            tried += 1;
        }
    }
    assert!(tried > 40, "{tried} flags tried");
}

#[test]
fn durations_say_their_unit_in_the_flag_name() {
    let timed = ["wait", "timeout", "deadline", "refresh", "interval", "delay", "duration", "period", "silence"];
    for sub in Cli::command().get_subcommands() {
        for arg in sub.get_arguments() {
            let Some(long) = arg.get_long() else { continue };
            if timed.iter().any(|t| long.contains(t)) {
                assert!(long.ends_with("-ms") || long.ends_with("-s"), "swarm {} --{long}: a duration without its unit", sub.get_name());
            }
        }
    }
    let Command::Stop(a) = parse("stop r --wait 3") else { panic!() };
    assert_eq!(a.wait_s, 3.0, "the old name is an alias");
    assert!(!Cli::command().find_subcommand_mut("stop").unwrap().render_help().to_string().contains("--wait "));
}

#[test]
fn a_flag_not_given_leaves_the_scenario_as_its_file_writes_it() {
    let text = "[herding]\nhorizon = 37\n[run]\nengine = \"ideal\"\ntick_deadline_ms = 1500\nkill_rate_hz = 0.25\nmode = \"real-time\"\nrate_hz = 30.0\n[restart.robot]\npolicy = \"always\"\n";
    let file = scenario_file("kept", text);
    let f = file.display();
    let s = stress(&format!("{f}")).unwrap();
    assert_eq!((s.herding.horizon, s.run.engine, s.run.tick_deadline_ms, s.run.kill_rate_hz), (37, Engine::Ideal, 1500, 0.25));
    assert_eq!((s.run.mode, s.run.rate_hz, s.restart.robot.policy), (Mode::RealTime, 30.0, crate::scenario::RestartKind::Always));
    let s = stress(&format!("{f} --ticks 5 --engine rapier --deadline-ms 9 --kill-rate 0 --rate 40")).unwrap();
    assert_eq!(
        (s.herding.horizon, s.run.engine, s.run.tick_deadline_ms, s.run.kill_rate_hz, s.run.rate_hz),
        (5, Engine::Rapier, 9, 0.0, 40.0)
    );
    let s = run(&format!("{f}")).unwrap();
    assert_eq!((s.run.engine, s.run.tick_deadline_ms, s.run.record), (Engine::Ideal, 1500, true));
}

#[test]
fn the_world_and_its_radius_follow_the_scenario_unless_a_flag_is_given() {
    use crate::scenario::Kinematics::{Holonomic, Unicycle};
    use agents::model::RadiusRule;
    let world = |s: &Scenario| (s.run.engine, s.run.collisions, s.herding.success_radius, s.herding.success_radius_rule);
    let written = "[herding]\nsuccess_radius = 0.6\nsuccess_radius_rule = \"density\"\n[run]\nengine = \"ideal\"\ncollisions = false\n";
    let file = scenario_file("world", written);
    let f = file.display().to_string();
    let flags = format!("{f} --engine rapier --collisions on --radius 0.4 --radius-rule fixed");
    let gritsbots = scenario_file("gritsbots", &format!("{written}kinematics = \"unicycle\"\n"));
    let g = gritsbots.display().to_string();
    type Parse = fn(&str) -> Result<Scenario, CliError>;
    for (cmd, parse) in [("run", run as Parse), ("eval", eval), ("rollout", rollout), ("train", train)] {
        if cmd != "train" {
            assert_eq!(world(&parse(&f).unwrap()), (Engine::Ideal, false, 0.6, RadiusRule::Density), "swarm {cmd} without the flags");
            assert_eq!(world(&parse(&flags).unwrap()), (Engine::Rapier, true, 0.4, RadiusRule::Fixed), "swarm {cmd} with them");
            // the embedded default: rapier discs, r = 0.5 m for every flock
            assert_eq!(world(&parse("").unwrap()), (Engine::Rapier, true, 0.5, RadiusRule::Fixed), "swarm {cmd}");
        }
        // the robots' kinematics: the file's unless --kinematics is given
        assert_eq!(parse(&g).unwrap().run.kinematics, Unicycle, "swarm {cmd}");
        assert_eq!(parse(&format!("{g} --engine rapier")).unwrap().run.kinematics, Unicycle, "swarm {cmd}");
        assert_eq!(parse(&format!("{g} --kinematics holonomic")).unwrap().run.kinematics, Holonomic, "swarm {cmd}");
        assert_eq!(parse(&format!("{f} --kinematics unicycle")).unwrap().run.kinematics, Unicycle, "swarm {cmd}");
        assert_eq!(parse(&f).unwrap().run.kinematics, Holonomic, "swarm {cmd}");
        // the anchor: the file's unless --anchor is given, and only inside the arena
        assert_eq!(parse(&f).unwrap().herding.anchor, [0.0, 0.0], "swarm {cmd}");
        assert_eq!(parse(&format!("{f} --anchor 1.5,1")).unwrap().herding.anchor, [1.5, 1.0], "swarm {cmd}");
        let outside = parse(&format!("{f} --anchor 3.5,1")).unwrap_err().to_string();
        assert!(outside.contains("--anchor 3.5,1") && outside.contains("inside the arena"), "swarm {cmd}: {outside}");
    }
    // a training plays in the scenario's train_engine, the embedded default's ideal model
    let trains_file = scenario_file("trains", &format!("{written}train_engine = \"rapier\"\n"));
    let trains = trains_file.display().to_string();
    assert_eq!(world(&train(&trains).unwrap()), (Engine::Rapier, false, 0.6, RadiusRule::Density));
    assert_eq!(world(&train(&f).unwrap()), (Engine::Ideal, false, 0.6, RadiusRule::Density));
    assert_eq!(world(&train(&format!("{trains} --engine ideal --collisions on")).unwrap()).0, Engine::Ideal);
    assert_eq!(world(&train(&flags).unwrap()), (Engine::Rapier, true, 0.4, RadiusRule::Fixed));
    assert_eq!(world(&train("").unwrap()), (Engine::Ideal, true, 0.5, RadiusRule::Fixed));
}

#[test]
fn flags_are_applied_before_the_scenario_is_validated() {
    let hosts = "[hosts]\nlisten = [\"quic/127.0.0.1:7447\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 40\n";
    let f = scenario_file("hosts", hosts);
    let s = stress(&format!("{} --leaders 4 --followers 76", f.display())).expect("80 robots, 40 of them on b");
    let placed = s.hosts.as_ref().unwrap().placement(80).unwrap();
    assert_eq!(placed.iter().filter(|p| p.is_some()).count(), 40);
    // with the file's own 6 robots the placement cannot be, and the error says so
    let e = stress(&f.display().to_string()).unwrap_err().to_string();
    assert!(e.contains("hosts.remote[0].count") && e.contains("no more robots than the scenario has"), "{e}");
    let e = stress(&format!("{} --followers 20", f.display())).unwrap_err().to_string();
    assert!(e.contains("with --followers 20: invalid `hosts.remote[0].count`"), "{e}");
}

#[test]
fn episodes_count_every_arena_in_every_command() {
    let s = run("--episodes 6 --arenas 3").unwrap();
    assert_eq!((s.run.episodes, s.run.arenas), (2, 3), "6 episodes: 2 rounds of 3 arenas");
    assert_eq!(run("--episodes 4").unwrap().run.episodes, 4);
    let e = run("--episodes 5 --arenas 2").unwrap_err().to_string();
    assert!(e.contains("--episodes 5") && e.contains("(4 or 6)"), "{e}");
    assert!(run("--episodes 1 --arenas 2").unwrap_err().to_string().contains("(2)"));
    let s = train("--episodes 10 --arenas 4").unwrap();
    assert_eq!((s.train.episodes, s.train.arenas, s.run.arenas), (10, 4, 4));
    let long_help = |cmd: &str| Cli::command().find_subcommand_mut(cmd).unwrap().render_long_help().to_string();
    for cmd in ["run", "train"] {
        assert!(long_help(cmd).contains("all arenas together"), "swarm {cmd} --help");
    }
}

/// The variant of a policy, by number: the match has no wildcard, so a new variant breaks the
/// build until it is listed here (and in `PolicySpec::FORMS`).
fn variant(p: &PolicySpec) -> usize {
    match p {
        PolicySpec::Random => 0,
        PolicySpec::OneStep => 1,
        PolicySpec::Drive => 2,
        PolicySpec::Plan { .. } => 3,
        PolicySpec::QFile(_) => 4,
        PolicySpec::Split => 5,
        PolicySpec::GreedyView => 6,
        PolicySpec::DriveView => 7,
        PolicySpec::Search { .. } => 8,
        PolicySpec::Lookahead { .. } => 9,
    }
}

#[test]
fn every_policy_help_lists_every_policy_the_parser_takes() {
    let mut seen: Vec<usize> = PolicySpec::FORMS.iter().map(|(_, example, _)| variant(&example.parse().unwrap())).collect();
    seen.sort();
    seen.dedup();
    assert_eq!(seen, (0..10).collect::<Vec<_>>(), "PolicySpec::FORMS has an example of every policy");
    for cmd in ["run", "stress", "eval", "rollout"] {
        let mut c = Cli::command();
        let sub = c.find_subcommand_mut(cmd).unwrap();
        let (short, long) = (sub.render_help().to_string(), sub.render_long_help().to_string());
        for (form, _, doc) in PolicySpec::FORMS {
            assert!(short.contains(form) && long.contains(doc), "swarm {cmd} --help leaves out {form}");
        }
    }
}

#[test]
fn the_bench_list_is_every_measurement() {
    let help = Cli::command().render_help().to_string();
    let mut c = Cli::command();
    let bench = c.find_subcommand_mut("bench").unwrap().render_long_help().to_string();
    for w in <bench::BenchWhat as clap::ValueEnum>::value_variants() {
        let name = clap::ValueEnum::to_possible_value(w).unwrap().get_name().to_string();
        assert!(help.contains(&format!("`{name}`")) && bench.contains(&name), "{name}");
    }
}

#[test]
fn the_help_cites_the_model_not_a_spec() {
    let mut all = vec![Cli::command().render_long_help().to_string()];
    for sub in Cli::command().get_subcommands_mut() {
        all.push(sub.render_long_help().to_string());
    }
    for h in &all {
        assert!(!h.to_lowercase().contains("spec"), "{h}");
    }
    assert!(all[0].contains("docs/model.md"));
}

#[test]
fn completions_cover_every_command_and_flag() {
    let mut out = vec![];
    clap_complete::generate(clap_complete::Shell::Bash, &mut Cli::command(), "swarm", &mut out);
    let script = String::from_utf8(out).unwrap();
    for word in ["stress", "completions", "--kill-rate", "--deadline-ms", "--reference", "--wait-s"] {
        assert!(script.contains(word), "{word}");
    }
    assert!(matches!(parse("completions zsh"), Command::Completions(_)));
    assert!(matches!(parse("scenario --reference"), Command::Scenario(_)));
}
