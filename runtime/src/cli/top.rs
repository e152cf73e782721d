//! `swarm top [RUN]`: a live terminal view of one running swarm (ratatui on crossterm). It only
//! subscribes (`live::watch`), draws a few times a second what `live::top` made of it, and
//! quits on `q`, Esc or Ctrl-C, or once the run has ended, with the terminal restored.

use super::CliError;
use crate::live::top::{rows, LastCommand, SortBy, TickStats, TopModel};
use crate::live::watch::{Ending, Watch};
use crate::live::{self, RunInfo};
use anyhow::{anyhow, bail, Context};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Paragraph, Row, Table};
use ratatui::{DefaultTerminal, Frame};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// `swarm top`'s arguments.
#[derive(Debug, clap::Args)]
pub struct TopArgs {
    /// The run: its folder, the folder's name or its namespace tag; the one running swarm when
    /// omitted.
    #[arg(value_name = "RUN")]
    pub run: Option<String>,
    /// Milliseconds between two redraws.
    #[arg(long, value_name = "MS", default_value_t = 250, value_parser = refresh_ms)]
    pub refresh_ms: u64,
}

/// `--refresh-ms`: 50 ms to 10 s.
fn refresh_ms(s: &str) -> Result<u64, String> {
    super::flags::within(s, crate::scenario::fields::Range::Within(50.0, 10_000.0))
}

/// How long a wait for a key lasts: the subscriptions are drained at this pace (the world's stop
/// is seen within it) while the screen is redrawn every `--refresh-ms`.
const KEY_WAIT: Duration = Duration::from_millis(50);

/// The run `what` names, or the only one running; an error lists the runs when there are
/// several.
pub fn choose(what: Option<&str>) -> Result<RunInfo, CliError> {
    if let Some(w) = what {
        return live::find(w).map_err(|e| anyhow!(e));
    }
    match live::running().as_slice() {
        [] => bail!("no swarm runs on this host (swarm run, train or stress start one)"),
        [one] => Ok(one.clone()),
        many => {
            for r in many {
                eprintln!("  {}  ({} of {}, started {} UTC)", r.run_dir.display(), r.command, r.scenario, r.started);
            }
            bail!("{} swarm runs are running (above): say which, `swarm top RUN` with its folder, the folder's name or its tag", many.len())
        }
    }
}

/// Runs `swarm top`.
pub fn top(a: TopArgs) -> Result<(), CliError> {
    let info = choose(a.run.as_deref())?;
    let name = info.run_dir.file_name().map_or_else(|| info.run_dir.display().to_string(), |n| n.to_string_lossy().into_owned());
    if !std::io::stdout().is_terminal() {
        bail!("swarm top draws on a terminal, and its output is not one");
    }
    let mut watch = Watch::open(info).with_context(|| format!("cannot watch the run {name}"))?;
    let outcome = {
        let mut screen = Screen::open()?;
        view(&mut screen.0, &mut watch, Duration::from_millis(a.refresh_ms))
    };
    // the node leaves the run's namespace before anything is said
    drop(watch);
    match outcome? {
        Outcome::Quit => {}
        Outcome::Ended(Ending::Finished { tick }) => println!("swarm top: the run {name} has ended (the world stopped at tick {tick})"),
        Outcome::Ended(Ending::Gone) => println!("swarm top: the run {name} has ended (its supervisor is gone)"),
    }
    Ok(())
}

/// The terminal in raw mode on the alternate screen, given back as it was when dropped (an error
/// or a panic on the way out included: ratatui's panic hook restores it too).
struct Screen(DefaultTerminal);

impl Screen {
    fn open() -> Result<Self, CliError> {
        ratatui::try_init().map(Screen).map_err(|e| {
            ratatui::restore();
            anyhow!("cannot set up the terminal: {e}")
        })
    }
}

impl Drop for Screen {
    fn drop(&mut self) {
        ratatui::restore();
    }
}

enum Outcome {
    Quit,
    Ended(Ending),
}

/// What the person at the keys chose: the order and the first row shown.
#[derive(Debug, Default)]
struct Ui {
    sort: SortBy,
    scroll: usize,
}

fn view(term: &mut DefaultTerminal, w: &mut Watch, refresh: Duration) -> Result<Outcome, CliError> {
    let mut ui = Ui::default();
    let mut next_draw = Instant::now();
    loop {
        if w.terminated() {
            return Ok(Outcome::Quit);
        }
        if let Some(end) = w.poll() {
            return Ok(Outcome::Ended(end));
        }
        if Instant::now() >= next_draw {
            let stats = w.model.ticks.stats(w.now());
            term.draw(|f| draw(f, w, &stats, &mut ui)).context("cannot draw on the terminal")?;
            next_draw = Instant::now() + refresh;
        }
        if !event::poll(KEY_WAIT).context("cannot read the terminal")? {
            continue;
        }
        let Event::Key(k) = event::read().context("cannot read the terminal")? else { continue };
        if k.kind != KeyEventKind::Press {
            continue;
        }
        match k.code {
            KeyCode::Char('q') | KeyCode::Esc => return Ok(Outcome::Quit),
            KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => return Ok(Outcome::Quit),
            KeyCode::Char('s') => (ui.sort, ui.scroll) = (ui.sort.next(), 0),
            KeyCode::Up | KeyCode::Char('k') => ui.scroll = ui.scroll.saturating_sub(1),
            KeyCode::Down | KeyCode::Char('j') => ui.scroll += 1,
            KeyCode::PageUp => ui.scroll = ui.scroll.saturating_sub(20),
            KeyCode::PageDown => ui.scroll += 20,
            KeyCode::Home => ui.scroll = 0,
            _ => continue,
        }
        next_draw = Instant::now();
    }
}

fn draw(f: &mut Frame, w: &Watch, stats: &TickStats, ui: &mut Ui) {
    let [head, table, foot] = Layout::vertical([Constraint::Length(6), Constraint::Min(3), Constraint::Length(1)]).areas(f.area());
    f.render_widget(Paragraph::new(header(w.info(), &w.model, stats)).block(Block::bordered().title(" swarm top ")), head);
    let shown = draw_table(f, table, &w.model, ui);
    let mut keys = format!(" q quit  s sort (by {})  \u{2191}\u{2193} PgUp PgDn Home scroll  {shown}", ui.sort.name());
    if let Some(note) = &w.note {
        keys.push_str("  | ");
        keys.push_str(note);
    }
    f.render_widget(Paragraph::new(keys).style(Style::new().add_modifier(Modifier::DIM)), foot);
}

fn header(info: &RunInfo, m: &TopModel, s: &TickStats) -> Vec<Line<'static>> {
    let name = info.run_dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let alive = m.table.alive();
    let state = if s.stopped { "  the world has stopped: the run is finishing" } else { "" };
    let mut lines = vec![
        Line::from(format!(
            "{name}  {} of {}, started {} UTC, supervisor pid {}, {} arena(s) of {} robots",
            info.command, info.scenario, info.started, info.pid, s.arenas, s.robots
        )),
        Line::from(format!(
            "tick {}  round {} tick {}  {} ticks/s  latency p50 {} p99 {}  whole tick p50 {} p99 {}  (last second){state}",
            s.tick,
            s.round,
            s.episode_tick,
            if s.rate_hz.is_finite() { format!("{:.1}", s.rate_hz) } else { "-".into() },
            us(s.latency.p50, s.latency.count),
            us(s.latency.p99, s.latency.count),
            us(s.total.p50, s.total.count),
            us(s.total.p99, s.total.count),
        ))
        .style(Style::new().add_modifier(Modifier::BOLD)),
        Line::from(format!(
            "deadline misses {}  refused commands {}  late commands {}  restarts {}  processes alive {alive}",
            s.deadline_misses, s.rejected, s.stale, m.table.restarts
        )),
    ];
    lines.push(Line::from(match (&m.learner, m.table.processes.iter().any(|p| p.role == "learner")) {
        (Some(p), _) => format!(
            "learner: episodes fitted {}  loss {:.5}  return {:.3} (mean of the last 100 {:.3})  transitions {}{}",
            p.episodes,
            p.loss,
            p.last_return,
            p.mean_return,
            p.transitions,
            if p.done == 1 { "  done" } else { "" }
        ),
        (None, true) => "learner: no episode fitted yet".into(),
        (None, false) => "learner: none (not a training run)".into(),
    }));
    lines
}

/// Draws the process table from row `ui.scroll` on (kept within the table); says which rows
/// are shown.
fn draw_table(f: &mut Frame, area: Rect, m: &TopModel, ui: &mut Ui) -> String {
    let all = rows(&m.table, &m.usage, &m.arrivals, ui.sort);
    // the borders and the column names take three lines
    let fit = (area.height as usize).saturating_sub(3).max(1);
    ui.scroll = ui.scroll.min(all.len().saturating_sub(fit));
    let lines = all.iter().skip(ui.scroll).take(fit).map(|r| {
        let usage = r.usage;
        Row::new(vec![
            r.role.clone(),
            r.id.to_string(),
            r.pid.to_string(),
            r.host.clone().unwrap_or_else(|| "local".into()),
            usage.and_then(|u| u.cpu).map_or_else(|| "-".into(), |c| format!("{c:.1}")),
            usage.map_or_else(|| "-".into(), |u| mib(u.rss_kib)),
            match r.last {
                LastCommand::Unknown => "-".into(),
                LastCommand::Missed => "missed".into(),
                LastCommand::Us(v) => us(f64::from(v), 1),
            },
        ])
    });
    let widths = [
        Constraint::Length(9),
        Constraint::Length(6),
        Constraint::Length(8),
        Constraint::Length(10),
        Constraint::Length(7),
        Constraint::Length(10),
        Constraint::Length(14),
    ];
    let head = Row::new(["role", "id", "pid", "host", "CPU %", "RSS", "last command"]).style(Style::new().add_modifier(Modifier::BOLD));
    let title = format!(" processes (last command: after the tick's start, tick {}) ", m.arrivals.tick);
    f.render_widget(Table::new(lines, widths).header(head).block(Block::bordered().title(title)), area);
    if all.is_empty() {
        "no process yet".into()
    } else {
        format!("rows {}-{} of {}", ui.scroll + 1, (ui.scroll + fit).min(all.len()), all.len())
    }
}

/// Microseconds as a person reads them; `-` with no sample.
fn us(v: f64, count: usize) -> String {
    match v {
        _ if count == 0 || !v.is_finite() => "-".into(),
        v if v >= 10_000.0 => format!("{:.1} ms", v / 1000.0),
        v if v >= 1_000.0 => format!("{:.2} ms", v / 1000.0),
        v => format!("{v:.1} us"),
    }
}

fn mib(kib: u64) -> String {
    format!("{:.1} MiB", kib as f64 / 1024.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_read_as_a_person_reads_them() {
        assert_eq!(us(41.24, 3), "41.2 us");
        assert_eq!(us(1234.0, 3), "1.23 ms");
        assert_eq!(us(12_500.0, 3), "12.5 ms");
        assert_eq!(us(5.0, 0), "-");
        assert_eq!(us(f64::NAN, 3), "-");
        assert_eq!(mib(1536), "1.5 MiB");
    }
}
