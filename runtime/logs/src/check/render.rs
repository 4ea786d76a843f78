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

/// A per-atom timeline of every log as one SVG document (no fonts or scripts needed): one row
/// for the goal and one per atom, time running left to right over the log's frames; green true,
/// grey false, yellow unknown, orange a bin holding more than one value.
pub fn timeline_svg(reports: &[LogReport]) -> String {
    const LABEL_W: f64 = 430.0;
    const STRIP_W: f64 = 640.0;
    const ROW_H: f64 = 16.0;
    const GAP: f64 = 10.0;
    let rows: usize = reports.iter().map(|r| r.atoms.len() + 2).sum();
    let height = rows as f64 * ROW_H + reports.len() as f64 * GAP + 30.0;
    let width = LABEL_W + STRIP_W + 20.0;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="monospace" font-size="11">"#
    );
    let _ = writeln!(
        s,
        r##"<text x="4" y="14">evwm check timeline: <tspan fill="#2e9d4c">true</tspan> <tspan fill="#9a9a9a">false</tspan> <tspan fill="#d9b300">unknown</tspan> <tspan fill="#e07b00">mixed</tspan></text>"##
    );
    let mut y = 24.0;
    for r in reports {
        let _ = writeln!(
            s,
            r#"<text x="4" y="{:.1}" font-weight="bold">{} ({} frames, t {}..{} s)</text>"#,
            y + 12.0,
            xml(&r.log),
            r.frames,
            time(r.t_first),
            time(r.t_last)
        );
        y += ROW_H;
        let tracks = std::iter::once(("(goal)", &r.goal))
            .chain(r.atoms.iter().map(|a| (a.atom.as_str(), &a.track)));
        for (name, t) in tracks {
            let _ = writeln!(
                s,
                r#"<text x="12" y="{:.1}">{}</text>"#,
                y + 11.0,
                xml(name)
            );
            let tl = &t.timeline;
            if tl.frames > 0 {
                let per = STRIP_W / tl.frames as f64;
                // Runs of equal bins become one rectangle.
                let mut i = 0;
                while i < tl.bins.len() {
                    let m = tl.bins[i];
                    let mut j = i + 1;
                    while j < tl.bins.len() && tl.bins[j] == m {
                        j += 1;
                    }
                    let a = i as u64 * tl.frames_per_bin;
                    let b = (j as u64 * tl.frames_per_bin).min(tl.frames);
                    let colour = match m {
                        Timeline::TRUE => "#2e9d4c",
                        Timeline::FALSE => "#9a9a9a",
                        Timeline::UNKNOWN => "#d9b300",
                        _ => "#e07b00",
                    };
                    let _ = writeln!(
                        s,
                        r#"<rect x="{:.2}" y="{:.1}" width="{:.2}" height="{:.1}" fill="{colour}"><title>frames {a}..{}</title></rect>"#,
                        LABEL_W + a as f64 * per,
                        y + 2.0,
                        ((b - a) as f64 * per).max(0.5),
                        ROW_H - 4.0,
                        b.saturating_sub(1)
                    );
                    i = j;
                }
            }
            y += ROW_H;
        }
        y += GAP;
    }
    s.push_str("</svg>\n");
    s
}
