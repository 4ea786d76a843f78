//! Text forms of check reports: the readable table, explanations, disagreements and totals.

use super::{CheckOptions, Explain, LogReport, Outcome, Timeline, Track, Verdict};
use std::fmt::Write;

/// Width of a timeline strip in the table, in characters.
pub const STRIP_WIDTH: usize = 40;

fn value(v: Option<bool>) -> &'static str {
    match v {
        Some(true) => "true",
        Some(false) => "false",
        None => "unknown",
    }
}

fn margin(m: Option<f64>) -> String {
    match m {
        Some(m) => format!("{m:.4}"),
        None => "-".into(),
    }
}

/// `true (margin 0.0100)`; an unknown verdict has no margin.
fn verdict(v: &Verdict) -> String {
    match v.value {
        None => value(None).into(),
        Some(_) => format!("{} (margin {})", value(v.value), margin(v.margin)),
    }
}

/// One character per cell: `#` true, `.` false, `?` unknown, `+` mixed.
pub fn strip(t: &Timeline, width: usize) -> String {
    t.cells(width).into_iter().map(Timeline::char).collect()
}

fn track_line(name: &str, width: usize, t: &Track) -> String {
    format!(
        "    {name:<width$}  {:<7}  {:>5}  {:>10}  {:>10}  {}\n",
        value(t.last.value),
        t.flips,
        margin(t.min_margin),
        margin(t.max_margin),
        strip(&t.timeline, STRIP_WIDTH)
    )
}

fn time(t: Option<f64>) -> String {
    t.map_or("-".into(), |t| format!("{t:.3}"))
}

/// The readable summary of one log.
pub fn log_table(r: &LogReport, spec_origin: &str) -> String {
    let mut s = String::new();
    let tag = match (r.outcome, r.labels.is_some()) {
        (Outcome::Pass, false) => "ok",
        (Outcome::Fail, false) => "FAIL",
        (Outcome::Pass, true) => "labels agree",
        (Outcome::Fail, true) => "labels DISAGREE",
        (Outcome::Error, _) => "ERROR",
    };
    let _ = writeln!(
        s,
        "{}: {tag}: {} frame{}, t {}..{} s{}",
        r.log,
        r.frames,
        if r.frames == 1 { "" } else { "s" },
        time(r.t_first),
        time(r.t_last),
        r.format.map(|f| format!(" ({f})")).unwrap_or_default()
    );
    if let Some(e) = &r.error {
        let _ = writeln!(
            s,
            "  error: reading stopped at byte {} after {} frame{}: {}",
            e.offset,
            e.frames_read,
            if e.frames_read == 1 { "" } else { "s" },
            e.message
        );
    }
    if r.frames > 0 {
        let g = &r.goal;
        let first = match &g.first_true {
            Some(a) => format!(
                "first true at frame {} (t={:.3} s), {}",
                a.frame,
                a.t,
                if g.stayed_true {
                    "stayed true"
                } else {
                    "did not stay true"
                }
            ),
            None => "never true".into(),
        };
        let _ = writeln!(
            s,
            "  goal: {} at the last frame; {first}; {} flip{}",
            verdict(&g.last),
            g.flips,
            if g.flips == 1 { "" } else { "s" }
        );
        if r.subgoals.len() > 1 || !r.never_reached.is_empty() {
            let _ = writeln!(
                s,
                "  subgoals never reached: {}",
                if r.never_reached.is_empty() {
                    "none".into()
                } else {
                    r.never_reached.join(", ")
                }
            );
        }
        let width = r
            .atoms
            .iter()
            .map(|a| a.atom.len())
            .chain([4, "(goal)".len()])
            .max()
            .unwrap_or(4);
        let _ = writeln!(
            s,
            "    {:<width$}  {:<7}  {:>5}  {:>10}  {:>10}  timeline",
            "atom", "final", "flips", "min margin", "max margin"
        );
        s.push_str(&track_line("(goal)", width, &r.goal));
        for a in &r.atoms {
            s.push_str(&track_line(&a.atom, width, &a.track));
        }
    }
    if !r.constraints.is_empty() {
        let _ = writeln!(s, "  constraints:");
        for c in &r.constraints {
            let _ = writeln!(
                s,
                "    {spec_origin}:{}: {}: {}{}",
                c.at,
                c.text,
                verdict(&c.verdict),
                if c.clipped {
                    "; window clipped at the end of the log"
                } else {
                    ""
                }
            );
        }
    }
    if let Some(l) = &r.labels {
        s.push_str(&labels(r, l));
    }
    for e in &r.explain {
        s.push_str(&explain(e, spec_origin));
    }
    for n in r.warnings.iter().chain(&r.notes) {
        let _ = writeln!(s, "  note: {n}");
    }
    s
}

fn labels(r: &LogReport, l: &super::LabelReport) -> String {
    let mut s = String::new();
    for d in &l.disagreements {
        let _ = writeln!(
            s,
            "  disagree: {} frame {} t={:.3}: {}: label {}, evwm {} (margin {})",
            r.log,
            d.frame,
            d.t,
            d.label,
            value(d.expected),
            value(d.got),
            margin(d.margin)
        );
    }
    if l.disagree as usize > l.disagreements.len() {
        let _ = writeln!(
            s,
            "  ... {} more disagreements",
            l.disagree as usize - l.disagreements.len()
        );
    }
    for (k, why) in &l.unevaluable {
        let _ = writeln!(
            s,
            "  error: {}: label `{k}` cannot be evaluated: {why}",
            r.log
        );
    }
    let _ = writeln!(
        s,
        "  labels: {} compared, {} agree, {} disagree{}",
        l.compared,
        l.agree,
        l.disagree,
        if l.numeric_skipped > 0 {
            format!(" ({} numeric labels skipped)", l.numeric_skipped)
        } else {
            String::new()
        }
    );
    s
}

/// Only what a quiet run prints for one log: read errors, disagreements, unevaluable labels.
pub fn log_quiet(r: &LogReport) -> String {
    let mut s = String::new();
    if let Some(e) = &r.error {
        let _ = writeln!(
            s,
            "{}: error: reading stopped at byte {} after {} frame{}: {}",
            r.log,
            e.offset,
            e.frames_read,
            if e.frames_read == 1 { "" } else { "s" },
            e.message
        );
    }
    if r.frames == 0 && r.error.is_none() {
        let _ = writeln!(s, "{}: error: the log has no frames", r.log);
    }
    if let Some(l) = &r.labels {
        for d in &l.disagreements {
            let _ = writeln!(
                s,
                "{} frame {} t={:.3}: {}: label {}, evwm {} (margin {})",
                r.log,
                d.frame,
                d.t,
                d.label,
                value(d.expected),
                value(d.got),
                margin(d.margin)
            );
        }
        for (k, why) in &l.unevaluable {
            let _ = writeln!(
                s,
                "{}: error: label `{k}` cannot be evaluated: {why}",
                r.log
            );
        }
    } else if r.outcome == Outcome::Fail {
        if r.goal.last.value != Some(true) {
            let _ = writeln!(
                s,
                "{}: FAIL: goal {} at the last frame",
                r.log,
                verdict(&r.goal.last)
            );
        }
        for c in r
            .constraints
            .iter()
            .filter(|c| c.verdict.value != Some(true))
        {
            let _ = writeln!(
                s,
                "{}: FAIL: constraint at {}: {}: {}",
                r.log,
                c.at,
                c.text,
                verdict(&c.verdict)
            );
        }
    }
    s
}

/// The goal's verdict tree at one frame, each line pointing at the spec.
pub fn explain(e: &Explain, spec_origin: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "  explain frame {} (t={:.3} s){} [{spec_origin} line:col]:",
        e.frame,
        e.t,
        if e.reason == "final" {
            ", the last frame"
        } else {
            ""
        }
    );
    for l in &e.lines {
        let _ = writeln!(
            s,
            "    {:indent$}{}  = {}  [{}]",
            "",
            l.text,
            verdict(&l.verdict),
            l.at,
            indent = 2 * l.depth
        );
    }
    if e.truncated > 0 {
        let _ = writeln!(s, "    ... {} more lines", e.truncated);
    }
    s
}

/// The last line(s) of a run.
pub fn totals(reports: &[LogReport], opts: &CheckOptions) -> String {
    let n = reports.len();
    let frames: u64 = reports.iter().map(|r| r.frames).sum();
    let ok = reports.iter().filter(|r| r.satisfied()).count();
    let errors = reports
        .iter()
        .filter(|r| r.outcome == Outcome::Error)
        .count();
    let mut s = format!(
        "checked {n} log{} ({frames} frames, profile {}): {ok} satisfy the spec, {} do not, {errors} with errors\n",
        if n == 1 { "" } else { "s" },
        opts.profile.name(),
        n - ok - errors,
    );
    if opts.compare_labels {
        let (mut compared, mut disagree) = (0, 0);
        for l in reports.iter().filter_map(|r| r.labels.as_ref()) {
            compared += l.compared;
            disagree += l.disagree;
        }
        let _ = writeln!(
            s,
            "labels: {compared} compared, {disagree} disagreement{}",
            if disagree == 1 { "" } else { "s" }
        );
    }
    s
}

/// The legend of the timeline strips.
pub fn legend() -> &'static str {
    "timeline: # true, . false, ? unknown, + mixed within a cell\n"
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A per-atom timeline of every log as one SVG document, drawn with plotters: for each log, a
/// panel for the goal and one per atom, with the log's time on a labelled axis, the margin over
/// time (the least and greatest margin of each bin of frames, and the line through their
/// middles), the zero line (the decision boundary) marked, and the spans where the verdict is
/// unknown shaded. A near miss shows as a line that approaches zero from below.
pub fn timeline_svg(reports: &[LogReport]) -> String {
    timeline_svg_with_skills(reports, &[])
}

/// [`timeline_svg`] with, above each log's goal panel, the simulator expert's skills as labelled
/// spans on the same time axis: `skills[i]` holds log `i`'s `(t_start, t_end, skill)` spans
/// ([`crate::skills::spans`]); a log with none (or beyond `skills`) gets no skill panel.
pub fn timeline_svg_with_skills(
    reports: &[LogReport],
    skills: &[Vec<(f64, f64, String)>],
) -> String {
    let mut buf = String::new();
    if let Err(e) = draw_timelines(&mut buf, reports, skills) {
        // Plotting never fails on data (every range is made finite and non-empty first); if
        // the backend does, say so in the picture rather than writing nothing.
        buf = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"640\" height=\"40\"><text x=\"4\" y=\"20\">evwm check timeline: could not draw: {}</text></svg>\n",
            xml(&e)
        );
    }
    buf
}

/// One panel's height and the plot's width, in pixels.
const PANEL_H: u32 = 120;
const PLOT_W: u32 = 960;
const LOG_TITLE_H: u32 = 28;
/// The skill panel's height.
const SKILL_H: u32 = 64;

fn draw_timelines(
    buf: &mut String,
    reports: &[LogReport],
    skills: &[Vec<(f64, f64, String)>],
) -> Result<(), String> {
    use plotters::prelude::*;
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let no_skills = Vec::new();
    let skills_of = |i: usize| skills.get(i).unwrap_or(&no_skills);
    let skill_h = |i: usize| if skills_of(i).is_empty() { 0 } else { SKILL_H };
    let panels: u32 = reports.iter().map(|r| r.atoms.len() as u32 + 1).sum();
    let skill_total: u32 = (0..reports.len()).map(skill_h).sum();
    let height = (panels * PANEL_H + reports.len() as u32 * LOG_TITLE_H + skill_total).max(40);
    let root = SVGBackend::with_string(buf, (PLOT_W, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut rest = root;
    for (i, r) in reports.iter().enumerate() {
        let n = r.atoms.len() as u32 + 1;
        let (log_area, below) = rest.split_vertically(LOG_TITLE_H + skill_h(i) + n * PANEL_H);
        rest = below;
        let (title, body) = log_area.split_vertically(LOG_TITLE_H);
        title
            .draw(&Text::new(
                format!(
                    "{}: {} frames, t {}..{} s (shaded: unknown; red: margin 0)",
                    r.log,
                    r.frames,
                    time(r.t_first),
                    time(r.t_last)
                ),
                (6, 8),
                ("sans-serif", 14).into_font(),
            ))
            .map_err(|e| err(&e))?;
        let body = if skill_h(i) > 0 {
            let (sk, body) = body.split_vertically(SKILL_H);
            draw_skills(&sk, skills_of(i), r.t_first, r.t_last)?;
            body
        } else {
            body
        };
        let tracks = std::iter::once(("(goal)", &r.goal))
            .chain(r.atoms.iter().map(|a| (a.atom.as_str(), &a.track)));
        let areas = body.split_evenly((n as usize, 1));
        for ((name, track), area) in tracks.zip(areas.iter()) {
            draw_track(area, name, &track.timeline, r.t_first, r.t_last)?;
        }
    }
    rest.present().map_err(|e| err(&e))?;
    Ok(())
}

/// A log's time axis: from its first to its last frame's time, one second wide when that span is
/// empty or unknown (a log of one frame, or none).
fn time_axis(t_first: Option<f64>, t_last: Option<f64>) -> (f64, f64) {
    let (t0, t1) = (t_first.unwrap_or(0.0), t_last.unwrap_or(0.0));
    if t1 > t0 {
        (t0, t1)
    } else {
        (t0, t0 + 1.0)
    }
}

/// The skill spans as coloured boxes with their names, on the log's time axis.
fn draw_skills<DB: plotters::prelude::DrawingBackend>(
    area: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    spans: &[(f64, f64, String)],
    t_first: Option<f64>,
    t_last: Option<f64>,
) -> Result<(), String> {
    use plotters::prelude::*;
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let (t0, t1) = time_axis(t_first, t_last);
    let mut chart = ChartBuilder::on(area)
        .caption("(skill)", ("monospace", 12))
        .margin_left(6)
        .margin_right(16)
        .y_label_area_size(64)
        .build_cartesian_2d(t0..t1, 0.0..1.0)
        .map_err(|e| err(&e))?;
    let palette = [
        RGBColor(141, 211, 199),
        RGBColor(190, 186, 218),
        RGBColor(251, 128, 114),
        RGBColor(128, 177, 211),
        RGBColor(253, 180, 98),
        RGBColor(179, 222, 105),
    ];
    for (k, (a, b, name)) in spans.iter().enumerate() {
        let (a, b) = (a.clamp(t0, t1), b.clamp(t0, t1));
        let fill = palette[k % palette.len()].filled();
        chart
            .draw_series([Rectangle::new([(a, 0.1), (b.max(a), 0.9)], fill)])
            .map_err(|e| err(&e))?;
        chart
            .draw_series([Text::new(
                name.clone(),
                (a, 0.6),
                ("sans-serif", 11).into_font(),
            )])
            .map_err(|e| err(&e))?;
    }
    Ok(())
}

fn draw_track<DB: plotters::prelude::DrawingBackend>(
    area: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    name: &str,
    tl: &Timeline,
    t_first: Option<f64>,
    t_last: Option<f64>,
) -> Result<(), String> {
    use plotters::prelude::*;
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let (t0, t1) = time_axis(t_first, t_last);
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for m in tl.margins.iter().flatten() {
        lo = lo.min(m[0]);
        hi = hi.max(m[1]);
    }
    let pad = ((hi - lo) * 0.1).max(1e-3);
    let (lo, hi) = (lo - pad, hi + pad);
    let mut chart = ChartBuilder::on(area)
        .caption(name, ("monospace", 12))
        .margin_left(6)
        .margin_right(16)
        .x_label_area_size(30)
        .y_label_area_size(64)
        .build_cartesian_2d(t0..t1, lo..hi)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("margin")
        .x_labels(10)
        .y_labels(4)
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| err(&e))?;
    // Unknown spans, shaded across the panel.
    let unknown = RGBColor(217, 179, 0).mix(0.25).filled();
    chart
        .draw_series(
            tl.bins
                .iter()
                .zip(&tl.times)
                .filter(|(&b, _)| b & Timeline::UNKNOWN != 0)
                .map(|(_, t)| Rectangle::new([(t[0], lo), (t[1].max(t[0]), hi)], unknown)),
        )
        .map_err(|e| err(&e))?;
    // The decision boundary.
    chart
        .draw_series(LineSeries::new([(t0, 0.0), (t1, 0.0)], RED.stroke_width(1)))
        .map_err(|e| err(&e))?;
    // Each bin's margin range, and the line through the middles of consecutive known bins.
    let band = RGBColor(70, 110, 200).mix(0.35).filled();
    chart
        .draw_series(tl.times.iter().zip(&tl.margins).filter_map(|(t, m)| {
            m.map(|m| Rectangle::new([(t[0], m[0]), (t[1].max(t[0]), m[1])], band))
        }))
        .map_err(|e| err(&e))?;
    let mut run: Vec<(f64, f64)> = Vec::new();
    let line = RGBColor(40, 80, 170).stroke_width(2);
    for (t, m) in tl.times.iter().zip(&tl.margins) {
        match m {
            Some(m) => run.push(((t[0] + t[1]) / 2.0, (m[0] + m[1]) / 2.0)),
            None if !run.is_empty() => {
                chart
                    .draw_series(LineSeries::new(std::mem::take(&mut run), line))
                    .map_err(|e| err(&e))?;
            }
            None => {}
        }
    }
    if !run.is_empty() {
        chart
            .draw_series(LineSeries::new(run, line))
            .map_err(|e| err(&e))?;
    }
    Ok(())
}
