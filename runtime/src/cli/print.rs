//! What the commands print for a person: summaries, reports, progress.

use crate::rundir::Summary;
use agents::eval::EvalReport;

/// Prints a run summary for a person.
pub fn print_summary(s: &Summary) {
    println!("run folder        {}", s.run_dir.display());
    println!("status            {}", s.status);
    let robots = s.processes.iter().filter(|p| p.role == "leader" || p.role == "follower").count();
    let others: Vec<&str> = s.processes.iter().filter(|p| p.role == "learner" || p.role == "recorder").map(|p| p.role.as_str()).collect();
    let others = if others.is_empty() { String::new() } else { format!(" + {}", others.join(" + ")) };
    println!("processes         1 world + {robots} robots{others} (pids {}..)", s.processes.first().map(|p| p.pid).unwrap_or(0));
    println!("ticks             {} ({} rounds x {} arenas)", s.ticks, s.rounds, s.arenas);
    println!(
        "tick latency      p50 {:.0} us, p99 {:.0} us, max {:.0} us",
        s.tick_latency_us.p50, s.tick_latency_us.p99, s.tick_latency_us.max
    );
    println!("deadline misses   {}", s.deadline_misses);
    println!("rejected commands {}", s.rejected_commands);
    if let Some(m) = &s.metrics {
        println!(
            "episodes          {}: success {:.3} [{:.3}, {:.3}], chi {:.3}, J(T)/J(0) {:.3}",
            m.episodes, m.success, m.success_low, m.success_high, m.chi, m.j_ratio
        );
    }
    println!("wall time         {:.2} s", s.wall_s);
    print_recording(s);
}

/// Prints where the recording is and how to open it (or why there is none).
pub fn print_recording(s: &Summary) {
    match &s.recording {
        Some(r) => println!("recording         {}\n                  {}", r.display(), s.recording_note),
        None => println!("recording         {}", s.recording_note),
    }
}

/// Prints an evaluation report as a table.
pub fn print_report(policy: &str, r: &EvalReport) {
    println!("policy            {policy}");
    println!("episodes          {}", r.episodes);
    println!("horizon T         {}", r.horizon);
    println!("world             {}", r.world);
    println!("success radius    {:.3} m", r.radius);
    println!("success@T         {:.3}  (95% Wilson {:.3} .. {:.3})", r.success, r.success_low, r.success_high);
    println!("chi(T)            {:.3}", r.chi);
    println!("J(T)/J(0)         {:.3}", r.j_ratio);
    match r.median_first_success {
        Some(t) => println!("first success     median tick {t} ({} of {} episodes got there)", r.ever_success, r.episodes),
        None => println!("first success     never"),
    }
}
