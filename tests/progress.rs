//! End-to-end tests of a training run's learning curve: the `progress.csv` that `swarm train`
//! writes (through the processes, in process, across a restart of the learner) and the PNG
//! that `swarm plot` draws from it.

mod common;
use common::*;
use runtime::rundir::{read_progress, ProgressRow};
use std::path::Path;

/// 24 episodes of 40 ticks, validated every 5 episodes (and after the last): 5 validations.
const CURVE: &str = "name = \"curve\"\nseed = 7\n[herding]\nhorizon = 40\n[train]\nepisodes = 24\narenas = 1\nfit_steps = 10\nvalidate_every = 5\nvalidation_episodes = 8\nvalidation_horizon = 60\n[run]\ncheckpoint_every = 6\n";
const VALIDATIONS: usize = 5;

/// A row without its wall time, which differs between two runs.
fn timeless(r: &ProgressRow) -> ProgressRow {
    ProgressRow { wall_s: 0.0, ..*r }
}

/// The rows of `progress.csv` in `dir`, without their wall times.
fn rows_of(dir: &Path) -> Vec<ProgressRow> {
    read_progress(&dir.join("progress.csv")).unwrap().iter().map(timeless).collect()
}

/// Decodes a PNG: its width, height and RGB bytes.
fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut reader = png::Decoder::new(file).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

#[test]
fn training_writes_a_row_per_episode_and_plot_draws_every_validation() {
    let dir = temp_dir("progress-curve");
    let sc = scenario(&dir, CURVE);
    let run = dir.join("run");
    let out = ok(&["train", sc.to_str().unwrap(), "--out", run.to_str().unwrap(), "--no-eval", "--no-record"]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("progress.csv"), "train names its learning curve");
    let text = std::fs::read_to_string(run.join("progress.csv")).unwrap();
    assert_eq!(text.lines().next(), Some(runtime::rundir::PROGRESS_HEADER));
    let rows = read_progress(&run.join("progress.csv")).unwrap();
    assert_eq!(rows.iter().map(|r| r.episode).collect::<Vec<_>>(), (0..24).collect::<Vec<_>>(), "a row per episode, in order");
    let validated: Vec<u64> = rows.iter().filter(|r| r.val_success.is_some()).map(|r| r.episode + 1).collect();
    assert_eq!(validated, [5, 10, 15, 20, 24], "validations every 5 episodes and after the last");
    assert!(rows.iter().all(|r| r.val_success.is_some() == r.val_success_long.is_some() && r.loss.is_finite() && r.samples > 0));
    assert!(rows.windows(2).all(|w| w[0].wall_s <= w[1].wall_s));
    // in process, into a folder: the same rows but for the wall times
    let inproc = dir.join("inproc");
    ok(&["train", sc.to_str().unwrap(), "--in-process", "--out", inproc.to_str().unwrap(), "--no-eval"]);
    assert_eq!(rows_of(&inproc), rows.iter().map(timeless).collect::<Vec<_>>());
    // a different seed gives different rows (the comparison above can fail)
    let other = dir.join("seed8");
    ok(&["train", sc.to_str().unwrap(), "--in-process", "--seed", "8", "--out", other.to_str().unwrap(), "--no-eval"]);
    assert_ne!(rows_of(&other), rows_of(&inproc));

    let out = ok(&["plot", run.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(said.contains("24 episodes") && said.contains(&format!("{VALIDATIONS} validations")), "{said}");
    let (w, h, rgb) = decode(&run.join("progress.png"));
    assert_eq!((w, h), runtime::cli::plot::SIZE);
    // every panel has something drawn in it besides the white page
    for third in rgb.chunks(rgb.len() / 3).take(3) {
        let inked = third.chunks(3).filter(|p| p.iter().any(|&c| c < 200)).count();
        assert!(inked > 1000, "{inked} inked pixels in a panel");
    }
    // a progress.csv named as a file, and --out
    let png = dir.join("elsewhere/curve.png");
    std::fs::create_dir_all(png.parent().unwrap()).unwrap();
    let csv = inproc.join("progress.csv");
    ok(&["plot", csv.to_str().unwrap(), "--out", png.to_str().unwrap()]);
    assert_eq!((decode(&png).0, decode(&png).1), runtime::cli::plot::SIZE);
}

#[test]
fn a_restarted_learner_writes_each_episode_once_in_order() {
    let dir = temp_dir("progress-restart");
    let sc = scenario(
        &dir,
        "name = \"relearn\"\nseed = 3\n[herding]\nhorizon = 30\n[train]\nepisodes = 20\narenas = 1\nfit_steps = 5\nvalidate_every = 4\nvalidation_episodes = 4\nvalidation_horizon = 40\n[run]\ncheckpoint_every = 5\n[restart.learner]\npolicy = \"on-failure\"\n[[faults]]\ntarget = \"learner\"\nkind = \"kill\"\nat = 13\n",
    );
    let run = dir.join("run");
    ok(&["train", sc.to_str().unwrap(), "--out", run.to_str().unwrap(), "--no-eval", "--no-record"]);
    assert_eq!(summary(&run)["restarts"], 1, "the learner was killed and restarted");
    // the killed learner had written episodes 10..13 after its checkpoint at 10; its successor
    // fitted them again: each is there once, as an uninterrupted run has it
    let rows = read_progress(&run.join("progress.csv")).unwrap();
    assert_eq!(rows.iter().map(|r| r.episode).collect::<Vec<_>>(), (0..20).collect::<Vec<_>>());
    assert!(rows.windows(2).all(|w| w[0].wall_s <= w[1].wall_s), "wall times count from the run's start");
    let inproc = dir.join("inproc");
    ok(&["train", sc.to_str().unwrap(), "--in-process", "--out", inproc.to_str().unwrap(), "--no-eval"]);
    assert_eq!(rows.iter().map(timeless).collect::<Vec<_>>(), rows_of(&inproc));
}

#[test]
fn plot_refuses_a_malformed_or_missing_curve_naming_the_file_and_line() {
    let dir = temp_dir("progress-bad");
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    let fail = |args: &[&str]| {
        let out = swarm().args(args).output().unwrap();
        assert!(!out.status.success(), "swarm {args:?} succeeded");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let e = fail(&["plot", run.to_str().unwrap()]);
    assert!(e.contains("progress.csv is missing"), "{e}");
    let header = runtime::rundir::PROGRESS_HEADER;
    std::fs::write(
        run.join("progress.csv"),
        format!("{header}\n0,1.5,0.25,40,,,,0.1\n1,1.5,0.25,80,0.5,0.5,0.9,0.2\n2,1.5,oops,120,,,,0.3\n"),
    )
    .unwrap();
    let e = fail(&["plot", run.to_str().unwrap()]);
    assert!(e.contains(&format!("{} is malformed: line 4: column 3", run.join("progress.csv").display())), "{e}");
    assert!(!run.join("progress.png").exists());
    std::fs::write(run.join("progress.csv"), format!("{header}\n")).unwrap();
    assert!(fail(&["plot", run.to_str().unwrap()]).contains("no episode fitted yet"));
    std::fs::write(run.join("progress.csv"), format!("{header}\n0,1.5,0.25,40,,,,0.1\n")).unwrap();
    let e = fail(&["plot", run.to_str().unwrap(), "--font", dir.join("none.ttf").to_str().unwrap()]);
    assert!(e.contains("cannot read the font") && e.contains("none.ttf"), "{e}");
    let e = fail(&["plot", dir.join("nothing-here").to_str().unwrap()]);
    assert!(e.contains("no run folder or file"), "{e}");
}
