//! `swarm plot RUN [--out FILE.png]`: a training run's learning curves from its `progress.csv`,
//! drawn to a PNG with plotters: the return per episode and its moving mean, the fit's loss,
//! and the validation successes against episodes trained.
//!
//! What is drawn is computed first ([`Curves::of`]: the points of each line, testable without
//! pixels), then drawn ([`render`]). Text needs a font: `--font FILE`, else the first of a few
//! usual system fonts (DejaVu Sans, Liberation Sans), else any `.ttf` under the system's font
//! folders; plotters' `ab_glyph` renders it, so no font library is linked.

use super::CliError;
use crate::rundir::{read_progress, ProgressRow, RunDir};
use anyhow::{anyhow, bail, Context};
use clap::Args;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// The arguments of `swarm plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// The run: a run folder (running or not), a running run's folder name or tag, or a
    /// `progress.csv` itself.
    pub run: String,
    /// The PNG to write (default: progress.png beside progress.csv).
    #[arg(long, value_name = "FILE.png")]
    pub out: Option<PathBuf>,
    /// The font for the text (TrueType or OpenType; default: a system font, DejaVu Sans first).
    #[arg(long, value_name = "FILE")]
    pub font: Option<PathBuf>,
}

/// The PNG's size in pixels (width, height).
pub const SIZE: (u32, u32) = (1200, 1050);
/// Episodes in the moving mean of the return (as `swarm train`'s `return(100)`).
pub const WINDOW: usize = 100;

/// The points of every line, as (episodes trained, value).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Curves {
    /// Each episode's return.
    pub returns: Vec<(f64, f64)>,
    /// The mean return of the last [`WINDOW`] episodes.
    pub mean_return: Vec<(f64, f64)>,
    /// Each fit's mean minibatch loss.
    pub loss: Vec<(f64, f64)>,
    /// Validation success at T: a point per validation.
    pub success: Vec<(f64, f64)>,
    /// Validation success at `validation_horizon`: a point per validation.
    pub success_long: Vec<(f64, f64)>,
}

impl Curves {
    /// The curves of the rows of a `progress.csv`.
    pub fn of(rows: &[ProgressRow]) -> Self {
        let x = |r: &ProgressRow| (r.episode + 1) as f64;
        let mut c = Curves::default();
        let mut sum = 0.0;
        for (i, r) in rows.iter().enumerate() {
            sum += r.episode_return;
            if i >= WINDOW {
                sum -= rows[i - WINDOW].episode_return;
            }
            c.returns.push((x(r), r.episode_return));
            c.mean_return.push((x(r), sum / (i + 1).min(WINDOW) as f64));
            c.loss.push((x(r), r.loss));
            c.success.extend(r.val_success.map(|v| (x(r), v)));
            c.success_long.extend(r.val_success_long.map(|v| (x(r), v)));
        }
        c
    }
}

/// `swarm plot`.
pub fn plot(a: PlotArgs) -> Result<(), CliError> {
    let csv = progress_file(&a.run)?;
    let rows = read_progress(&csv)?;
    let Some(last) = rows.last() else { bail!("{}: no episode fitted yet", csv.display()) };
    let curves = Curves::of(&rows);
    let out = a.out.unwrap_or_else(|| csv.with_file_name("progress.png"));
    let font = find_font(a.font.as_deref())?;
    let bytes = std::fs::read(&font).with_context(|| format!("cannot read the font {}", font.display()))?;
    // plotters keeps its fonts for the whole process; this command draws once and exits
    plotters::style::register_font("sans-serif", FontStyle::Normal, Box::leak(bytes.into_boxed_slice()))
        .map_err(|_| anyhow!("{} is not a TrueType or OpenType font", font.display()))?;
    let title = format!("{}: {} episodes fitted", csv.parent().unwrap_or(&csv).display(), last.episode + 1);
    let png = render(&curves, &title)?;
    RunDir::write(&out, &png)?;
    let (mean, validations) = (curves.mean_return.last().map_or(0.0, |p| p.1), curves.success.len());
    print!("{}: {} episodes, return({WINDOW}) {mean:+.4}, {validations} validations", out.display(), rows.len());
    match (curves.success.last(), curves.success_long.last()) {
        (Some(s), Some(l)) => println!(" (last after {}: success {:.3} at T, {:.3} at the validation horizon)", s.0, s.1, l.1),
        _ => println!(),
    }
    Ok(())
}

/// The `progress.csv` that `run` names: the file itself, a run folder's, or a running run's.
fn progress_file(run: &str) -> Result<PathBuf, CliError> {
    let given = PathBuf::from(run);
    if given.is_file() {
        return Ok(given);
    }
    if given.is_dir() {
        return Ok(RunDir::new(given).progress());
    }
    let info = crate::live::find(run).map_err(|e| anyhow!("no run folder or file {run}, and no running run of that name ({e})"))?;
    Ok(RunDir::new(info.run_dir).progress())
}

/// The usual places of a sans-serif system font, the first found is used.
const FONTS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
];
/// The folders searched for any `.ttf` when none of [`FONTS`] is there.
const FONT_DIRS: &[&str] = &["/usr/share/fonts", "/usr/local/share/fonts"];

/// The font to draw the text with: `given`, a usual system font, or any `.ttf` of the system.
fn find_font(given: Option<&Path>) -> Result<PathBuf, CliError> {
    if let Some(f) = given {
        return Ok(f.to_path_buf());
    }
    if let Some(f) = FONTS.iter().map(PathBuf::from).find(|f| f.is_file()) {
        return Ok(f);
    }
    FONT_DIRS.iter().find_map(|d| any_ttf(Path::new(d))).ok_or_else(|| {
        anyhow!(
            "no font for the plot's text: none of {} and no .ttf under {}; install one (Debian: apt-get install fonts-dejavu-core) or pass --font FILE",
            FONTS.join(", "),
            FONT_DIRS.join(", ")
        )
    })
}

/// The first `.ttf` under `dir` (by name, depth first).
fn any_ttf(dir: &Path) -> Option<PathBuf> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir).ok()?.flatten().map(|e| e.path()).collect();
    entries.sort();
    entries
        .iter()
        .find(|p| p.is_file() && p.extension().is_some_and(|e| e.eq_ignore_ascii_case("ttf")))
        .cloned()
        .or_else(|| entries.iter().filter(|p| p.is_dir()).find_map(|p| any_ttf(p)))
}

/// The curves drawn as a PNG of [`SIZE`] (a font must be registered as "sans-serif").
pub fn render(c: &Curves, title: &str) -> Result<Vec<u8>, CliError> {
    let (w, h) = SIZE;
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        draw(&root, c, title).map_err(|e| anyhow!("cannot draw the plot: {e}"))?;
        root.present().map_err(|e| anyhow!("cannot draw the plot: {e}"))?;
    }
    let mut png = vec![];
    let mut enc = png::Encoder::new(&mut png, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().context("cannot encode the PNG")?;
    writer.write_image_data(&rgb).context("cannot encode the PNG")?;
    writer.finish().context("cannot encode the PNG")?;
    Ok(png)
}

/// One line of a panel.
struct Line<'a> {
    label: &'a str,
    points: &'a [(f64, f64)],
    color: RGBColor,
    /// Its width in pixels: 1 for a noisy line (plotters joins wide segments with miters,
    /// which spike at sharp turns).
    width: u32,
    /// A dot at every point (the validations), not only the line through them.
    dots: bool,
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// The three panels under the title.
fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, c: &Curves, title: &str) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 22))?;
    let panels = root.split_evenly((3, 1));
    let x = 0.0..c.returns.last().map_or(1.0, |p| p.0).max(1.0);
    let (light, dark, green) = (RGBColor(150, 170, 220), RGBColor(20, 50, 160), RGBColor(20, 130, 60));
    let returns = [
        Line { label: "return", points: &c.returns, color: light, width: 1, dots: false },
        Line { label: "mean of the last 100", points: &c.mean_return, color: dark, width: 2, dots: false },
    ];
    // each legend where its curve tends not to be: returns rise, losses fall, successes rise
    panel(&panels[0], "return per episode", x.clone(), span(&c.returns), &returns, SeriesLabelPosition::LowerRight)?;
    let loss = [Line { label: "loss", points: &c.loss, color: RGBColor(180, 60, 30), width: 1, dots: false }];
    let at = SeriesLabelPosition::UpperRight;
    match log_span(&c.loss) {
        Some(y) => panel(&panels[1], "loss of the episode's fit (log scale)", x.clone(), y.log_scale(), &loss, at)?,
        None => panel(&panels[1], "loss of the episode's fit", x.clone(), span(&c.loss), &loss, at)?,
    }
    let caption = if c.success.is_empty() { "validation success (none: train.validate_every = 0)" } else { "validation success" };
    let validation = [
        Line { label: "success at T", points: &c.success, color: dark, width: 2, dots: true },
        Line { label: "success at the validation horizon", points: &c.success_long, color: green, width: 2, dots: true },
    ];
    panel(&panels[2], caption, x, -0.02..1.02, &validation, SeriesLabelPosition::UpperLeft)
}

/// A range holding every value of `points`, with a margin.
fn span(points: &[(f64, f64)]) -> Range<f64> {
    let ys = points.iter().map(|p| p.1).filter(|y| y.is_finite());
    let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| (lo.min(y), hi.max(y)));
    if lo > hi {
        return 0.0..1.0;
    }
    let pad = if hi > lo { (hi - lo) * 0.05 } else { lo.abs().max(1.0) * 0.5 };
    lo - pad..hi + pad
}

/// A range for a log scale holding every value of `points`, when they are all finite and
/// positive and span more than a factor of ten.
fn log_span(points: &[(f64, f64)]) -> Option<Range<f64>> {
    if points.iter().any(|p| !p.1.is_finite() || p.1 <= 0.0) {
        return None;
    }
    let (lo, hi) = points.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    (hi > 10.0 * lo).then(|| lo / 1.2..hi * 1.2)
}

/// One panel: its caption, axes, lines and their legend.
fn panel<DB: DrawingBackend, Y: AsRangedCoord<Value = f64>>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    x: Range<f64>,
    y: Y,
    lines: &[Line],
    legend: SeriesLabelPosition,
) -> DrawResult<DB>
where
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc("episodes trained")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .label_style(("sans-serif", 14))
        .light_line_style(WHITE)
        .draw()?;
    for l in lines.iter().filter(|l| !l.points.is_empty()) {
        let style = l.color.stroke_width(l.width);
        chart
            .draw_series(LineSeries::new(l.points.iter().copied(), style))?
            .label(l.label)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style.stroke_width(2)));
        if l.dots {
            chart.draw_series(l.points.iter().map(|&p| Circle::new(p, 4, l.color.filled())))?;
        }
    }
    if lines.iter().any(|l| !l.points.is_empty()) {
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(legend)
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(episode: u64, validated: bool) -> ProgressRow {
        ProgressRow {
            episode,
            episode_return: episode as f64,
            loss: 1.0,
            samples: 0,
            val_success: validated.then_some(0.5),
            val_success_long: validated.then_some(0.75),
            val_j_ratio: validated.then_some(0.1),
            wall_s: 0.0,
        }
    }

    #[test]
    fn the_curves_have_a_point_per_episode_and_per_validation() {
        let rows: Vec<ProgressRow> = (0..250).map(|e| row(e, (e + 1) % 50 == 0)).collect();
        let c = Curves::of(&rows);
        assert_eq!((c.returns.len(), c.loss.len(), c.mean_return.len()), (250, 250, 250));
        assert_eq!(c.success, [(50.0, 0.5), (100.0, 0.5), (150.0, 0.5), (200.0, 0.5), (250.0, 0.5)]);
        assert_eq!(c.success_long.len(), 5);
        // the moving mean: of episodes 0..=9 at 10 trained, of the last 100 at 250
        assert_eq!(c.mean_return[9], (10.0, 4.5));
        assert_eq!(c.mean_return[249], (250.0, 199.5));
    }

    #[test]
    fn a_span_holds_its_values_and_is_never_empty() {
        let r = span(&[(1.0, -2.0), (2.0, 3.0), (3.0, f64::NAN)]);
        assert!(r.start < -2.0 && r.end > 3.0 && r.end - r.start < 6.0, "{r:?}");
        let flat = span(&[(1.0, 0.0)]);
        assert!(flat.start < 0.0 && flat.end > 0.0);
        assert_eq!(span(&[]), 0.0..1.0);
        assert_eq!(log_span(&[(1.0, 0.5), (2.0, 0.01)]), Some(0.01 / 1.2..0.5 * 1.2));
        assert_eq!(log_span(&[(1.0, 0.5), (2.0, 0.1)]), None, "within a factor of ten: linear");
        assert_eq!(log_span(&[(1.0, 0.5), (2.0, 0.0)]), None, "a zero has no log");
    }
}
