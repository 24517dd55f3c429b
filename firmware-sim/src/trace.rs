//! A run's trace as CSV and as an SVG plot of position and force against time.
//!
//! # The CSV
//!
//! One header line, then one row per control period (the controller's step, and every
//! period of the idle gaps between switches and of a power loss), in time order. The
//! columns, in this order (docs/simulator-trace.md says the same):
//!
//! | column | unit | meaning |
//! |---|---|---|
//! | `time_us` | us | simulated time of the control step, from 0 at the start of the run |
//! | `x_um` | um | the shuttle's true position (the plant's), after the step's reading and command, before the period is integrated |
//! | `force_uN` | uN | the actuator force on the shuttle then (the comb drives' output, lagging the command through the amplifier; 0 without power) |
//! | `state` | - | what the controller was doing: `idle-S` (at rest, believing S), `A->B-PHASE` (switching the leg A -> B, PHASE `locating`, `driving` or `settling`), `fault`, or `off` (no power) |
//! | `command_uN` | uN | the force the controller last commanded (0 without power) |
//! | `sensor_um` | um | the position reading the controller was given at this step; empty when it got none (a dropout, open loop, which reads no sensor, or no power); `NaN` for a corrupted sample |
//! | `switch` | - | the number of the switch running (0-based, as in the `switch N:` lines); empty between switches |
//!
//! Columns are only ever added at the end, so a reader that takes the first five by
//! position keeps working.
//!
//! # The plot
//!
//! The plot uses dttm-tables' SVG writer ([`dttm_tables::plot`]): position above, force
//! below, sharing the time axis, with the simulated device's stable and unstable
//! positions as rules. Each switch's start is a vertical rule labelled with its number
//! (when there is room) and a symbol on the shuttle's curve; so are the closed loop's
//! releases, retries, releases that fell back (at the rest where the controller found
//! it), wrong claims, reported faults, misses and timeouts (at the end of their switch),
//! each kind named once in the legend ([`markers`]). [`headline`] makes a title that
//! says what the shuttle did.

use crate::releases::ReleaseOutcome;
use crate::sim::{SwitchOutcome, TracePoint, Verdict};
use dttm_core::controller::Event;
use dttm_core::table::State;
use dttm_tables::analysis::Tristable;
use dttm_tables::plot::{palette, Figure, Marker, Panel, Rule, Series, Shape, Side};
use std::fmt::Write as _;

/// The CSV's header line (without its newline): the columns in order.
pub const CSV_HEADER: &str = "time_us,x_um,force_uN,state,command_uN,sensor_um,switch";

/// The trace as CSV text (the columns of [`CSV_HEADER`], described in the module's
/// documentation).
pub fn to_csv(trace: &[TracePoint]) -> String {
    let mut s = String::with_capacity(64 * trace.len() + 64);
    s.push_str(CSV_HEADER);
    s.push('\n');
    for p in trace {
        let _ = write!(
            s,
            "{},{:.5},{:.4},{},{:.4},",
            p.t_us, p.x_um, p.force_un, p.state, p.command_un
        );
        match p.sensor_um {
            Some(x) if x.is_nan() => s.push_str("NaN"),
            Some(x) => {
                let _ = write!(s, "{x:.4}");
            }
            None => {}
        }
        s.push(',');
        if let Some(i) = p.switch {
            let _ = write!(s, "{i}");
        }
        s.push('\n');
    }
    s
}

/// At most `max` points of `pts`, keeping each bucket's extremes so that peaks survive.
fn decimate(pts: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    if pts.len() <= max || max < 4 {
        return pts;
    }
    let bucket = pts.len().div_ceil(max / 2);
    let mut out = Vec::with_capacity(max + 2);
    for chunk in pts.chunks(bucket) {
        let (mut lo, mut hi) = (chunk[0], chunk[0]);
        for &p in chunk {
            if p.1 < lo.1 {
                lo = p;
            }
            if p.1 > hi.1 {
                hi = p;
            }
        }
        if lo.0 <= hi.0 {
            out.push(lo);
            out.push(hi);
        } else {
            out.push(hi);
            out.push(lo);
        }
    }
    out
}

/// What a plot marker marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum MarkKind {
    /// A switch was commanded.
    SwitchStart,
    /// The drive was released (closed loop: at the release point; open loop: the end of
    /// the hold).
    Release,
    /// A try failed and another started.
    Retry,
    /// A release fell back: the shuttle came to rest where the leg started (marked at
    /// that rest).
    FellBack,
    /// A release went through the target's well and back.
    ThroughAndBack,
    /// The switch ended with the controller claiming a state the shuttle is not in.
    WrongClaim,
    /// The switch ended in a reported fault.
    FaultReported,
    /// The controller reported, truthfully, a state other than the target.
    Missed,
    /// The simulation's watchdog ended the switch.
    Timeout,
}

impl MarkKind {
    /// Its legend text.
    pub fn legend(self) -> &'static str {
        match self {
            MarkKind::SwitchStart => "switch start",
            MarkKind::Release => "release",
            MarkKind::Retry => "retry",
            MarkKind::FellBack => "fell back",
            MarkKind::ThroughAndBack => "through and back",
            MarkKind::WrongClaim => "wrong claim",
            MarkKind::FaultReported => "fault reported",
            MarkKind::Missed => "missed",
            MarkKind::Timeout => "timeout",
        }
    }

    fn style(self) -> (&'static str, Shape, bool) {
        match self {
            MarkKind::SwitchStart => (palette::GREY, Shape::Circle, false),
            MarkKind::Release => (palette::PURPLE, Shape::TriangleDown, true),
            MarkKind::Retry => (palette::ORANGE, Shape::Diamond, true),
            MarkKind::FellBack => (palette::RED, Shape::Circle, false),
            MarkKind::ThroughAndBack => (palette::RED, Shape::Diamond, false),
            MarkKind::WrongClaim => (palette::RED, Shape::TriangleUp, true),
            MarkKind::FaultReported => (palette::INK, Shape::Diamond, true),
            MarkKind::Missed => (palette::INK, Shape::TriangleUp, false),
            MarkKind::Timeout => (palette::INK, Shape::Circle, true),
        }
    }
}

/// One instant the plot marks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mark {
    /// What happened.
    pub kind: MarkKind,
    /// When, us.
    pub t_us: f64,
    /// The switch it belongs to.
    pub switch: usize,
}

/// The instants a plot marks, in time order (kinds in [`MarkKind`] order at the same
/// instant): every switch's start, the controller's releases and retries (its events),
/// the rests at which a release was found to have fallen back or gone through and back
/// (its [`crate::releases::Release`] outcomes, paired in order with the releases), and
/// the end of every switch that ended in a wrong claim, a fault, a miss or a timeout.
pub fn markers(outcomes: &[SwitchOutcome]) -> Vec<Mark> {
    let mut out = Vec::new();
    for o in outcomes {
        let mark = |kind, t_us: u64| Mark {
            kind,
            t_us: t_us as f64,
            switch: o.index,
        };
        out.push(mark(MarkKind::SwitchStart, o.start_us));
        // The closed loop's releases in order, and the judged rest after each.
        let mut releases = 0usize;
        let mut open = false;
        for ev in &o.events {
            match *ev {
                Event::PointOfNoReturn { at_us, .. } => {
                    out.push(mark(MarkKind::Release, at_us));
                    releases += 1;
                    open = true;
                }
                Event::Released { at_us, .. } => out.push(mark(MarkKind::Release, at_us)),
                Event::Retry { at_us, .. } => out.push(mark(MarkKind::Retry, at_us)),
                Event::Settled { at_us, .. } | Event::Verified { at_us, .. } if open => {
                    open = false;
                    let kind = match o.releases.get(releases - 1).map(|r| r.outcome) {
                        Some(ReleaseOutcome::FellBack) => Some(MarkKind::FellBack),
                        Some(ReleaseOutcome::ThroughAndBack) => Some(MarkKind::ThroughAndBack),
                        _ => None,
                    };
                    if let Some(k) = kind {
                        out.push(mark(k, at_us));
                    }
                }
                Event::Fault { .. } => open = false,
                _ => {}
            }
        }
        let end = o.start_us + o.duration_us;
        let kind = match o.verdict {
            Verdict::FalseClaim { .. } => Some(MarkKind::WrongClaim),
            Verdict::Fault(_) => Some(MarkKind::FaultReported),
            Verdict::Missed(_) => Some(MarkKind::Missed),
            Verdict::Timeout => Some(MarkKind::Timeout),
            // Nothing started: nothing to mark.
            Verdict::Verified | Verdict::Reached | Verdict::Refused(_) => None,
            Verdict::PlantFailed(never) => match never {},
        };
        if let Some(k) = kind {
            out.push(mark(k, end));
        }
    }
    out.sort_by(|a, b| a.t_us.total_cmp(&b.t_us).then(a.kind.cmp(&b.kind)));
    out
}

/// The shuttle's position at `t_us`: the trace point nearest in time (NaN for no trace).
fn x_at(trace: &[TracePoint], t_us: f64) -> f64 {
    let i = trace.partition_point(|p| p.t_us < t_us);
    let near = [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter_map(|j| trace.get(j))
        .min_by(|a, b| (a.t_us - t_us).abs().total_cmp(&(b.t_us - t_us).abs()));
    near.map_or(f64::NAN, |p| p.x_um)
}

/// Approximate width of a text in the plot's sans-serif font, px (as
/// [`dttm_tables::plot`] estimates it).
fn text_width(s: &str, font_px: f64) -> f64 {
    s.chars()
        .map(|c| match c {
            'i' | 'l' | 'j' | '.' | ',' | ':' | ';' | '\'' | '|' | '!' | ' ' => 0.30,
            'f' | 't' | 'r' | '(' | ')' | '[' | ']' | '-' => 0.38,
            'm' | 'w' | 'M' | 'W' | '\u{2192}' => 0.85,
            c if c.is_uppercase() => 0.68,
            _ => 0.56,
        })
        .sum::<f64>()
        * font_px
}

/// How much wider than [`text_width`] a text may render (DejaVu Sans, the PNG's font,
/// is wider than the estimate's Helvetica).
const SAFETY: f64 = 1.2;

/// Width of the plot's text column (a 960 px figure less its margins), px.
const TEXT_WIDTH_PX: f64 = 960.0 - 84.0 - 32.0;

/// `words` joined by `sep` into lines no wider than the plot's text column at `font_px`;
/// lines after the first start with `indent`.
fn wrap(words: &[String], sep: &str, indent: &str, font_px: f64) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    let mut line = String::new();
    for (i, w) in words.iter().enumerate() {
        let piece = if i + 1 < words.len() {
            format!("{w}{sep}")
        } else {
            w.clone()
        };
        if !line.trim().is_empty()
            && SAFETY * text_width(&(line.clone() + &piece), font_px) > TEXT_WIDTH_PX
        {
            lines.push(line.trim_end().to_string());
            line = indent.to_string();
        }
        line.push_str(&piece);
    }
    if !line.trim().is_empty() {
        lines.push(line.trim_end().to_string());
    }
    lines
}

/// A title and subtitle lines that say what a run did: the states the shuttle truly
/// reached (a switch that missed its target shows `REACHED (not TARGET)`) against the
/// commanded ones, how many switches reached their target, how many the sensor verified
/// (closed loop) and how many claims were false. The title names the reached states
/// when they fit on its line, else how many switches reached their target (the reached
/// states then lead the subtitle); the subtitle's lines give the commanded states and
/// the counts.
pub fn headline(
    start: State,
    outcomes: &[SwitchOutcome],
    open_loop: bool,
) -> (String, Vec<String>) {
    let t = crate::sim::Summary::of(outcomes).tally;
    let (n, reached_n, verified, wrong) = (t.switches, t.successes, t.verified, t.false_claims);
    let count =
        |k: usize, one: &str, many: &str| format!("{k} {}", if k == 1 { one } else { many });
    let mut tally = vec![if open_loop {
        format!("{reached_n} of {n} reached (open loop: unverified)")
    } else {
        format!("{reached_n} of {n} reached, {verified} verified by the sensor")
    }];
    tally.push(if wrong == 0 {
        "no false claim".to_string()
    } else {
        count(wrong, "false claim", "false claims")
    });
    for (k, one, many) in [
        (t.fault_count(), "fault reported", "faults reported"),
        (t.missed, "missed", "missed"),
        (t.timeouts, "timeout", "timeouts"),
        (t.refused, "refused", "refused"),
    ] {
        if k > 0 {
            tally.push(count(k, one, many));
        }
    }
    let tally = tally.join(", ");
    let first = outcomes.first().map_or(start, |o| o.from);
    let mut reached = vec![first.as_str().to_string()];
    let mut commanded = vec![start.as_str().to_string()];
    for o in outcomes {
        commanded.push(o.to.as_str().to_string());
        reached.push(if o.actual == o.to {
            o.actual.as_str().to_string()
        } else {
            format!("{} (not {})", o.actual.as_str(), o.to.as_str())
        });
    }
    let arrow = " \u{2192} ";
    let went = format!("dttm-sim: the shuttle went {}", reached.join(arrow));
    let mut sub = Vec::new();
    // The title is bold: about 10 % wider again.
    let fits = |t: &str| 1.1 * SAFETY * text_width(t, 20.0) <= TEXT_WIDTH_PX;
    let title = if fits(&went) {
        went
    } else {
        let mut w = wrap(&reached, arrow, "    ", 13.0);
        if let Some(l) = w.first_mut() {
            *l = format!("went {l}");
        }
        sub.extend(w);
        let short = format!(
            "dttm-sim: {reached_n} of {n} switches reached their target, {}",
            if wrong == 0 {
                "no false claim".to_string()
            } else {
                count(wrong, "false claim", "false claims")
            }
        );
        if fits(&short) {
            short
        } else {
            format!("dttm-sim: {reached_n} of {n} switches reached their target")
        }
    };
    let mut cmd = wrap(&commanded, arrow, "    ", 13.0);
    if let Some(l) = cmd.first_mut() {
        *l = format!("commanded {l}");
    }
    sub.extend(cmd);
    sub.push(format!("{}: {tally}", count(n, "switch", "switches")));
    (title, sub)
}

/// The plot of a trace, as one standalone SVG document: `title` and the lines of
/// `subtitle`, position and force against time, the switches' starts and the instants of
/// [`markers`].
pub fn to_svg(
    title: &str,
    subtitle: &str,
    trace: &[TracePoint],
    truth: &Tristable,
    outcomes: &[SwitchOutcome],
) -> String {
    let x: Vec<(f64, f64)> = trace.iter().map(|p| (p.t_us, p.x_um)).collect();
    let f: Vec<(f64, f64)> = trace.iter().map(|p| (p.t_us, p.force_un)).collect();
    let c: Vec<(f64, f64)> = trace.iter().map(|p| (p.t_us, p.command_un)).collect();
    let mut pos = Panel::new("time (µs)", "position (µm)").series(Series::line(
        "shuttle",
        decimate(x, 4000),
        palette::BLUE,
    ));
    for (v, name, col) in [
        (truth.down_um, "down", palette::GREEN),
        (truth.center_um, "center", palette::GREEN),
        (truth.up_um, "up", palette::GREEN),
        (truth.unstable_low_um, "u-", palette::RED),
        (truth.unstable_high_um, "u+", palette::RED),
    ] {
        pos = pos.rule(Rule::horizontal(v, col).label(name));
    }
    let mut force = Panel::new("time (µs)", "force (µN)")
        .series(Series::steps("commanded", decimate(c, 4000), palette::GREY).dashed())
        .series(Series::line(
            "on the shuttle",
            decimate(f, 4000),
            palette::ORANGE,
        ));
    // Switch starts: a rule across both panels, numbered where the labels do not crowd
    // (a label needs about 30 px of the 844 px wide panel).
    let t_end = trace.last().map_or(0.0, |p| p.t_us);
    let t_start = trace.first().map_or(0.0, |p| p.t_us);
    let min_gap = (t_end - t_start) * 30.0 / TEXT_WIDTH_PX;
    let mut last_label = f64::NEG_INFINITY;
    for o in outcomes {
        let t = o.start_us as f64;
        let mut rule = Rule::vertical(t, "#9aa1ab");
        if t - last_label >= min_gap && t_end - t >= min_gap {
            rule = rule.label(format!("s{}", o.index));
            last_label = t;
        }
        pos = pos.rule(rule);
        force = force.rule(Rule::vertical(t, "#9aa1ab"));
    }
    let marks = markers(outcomes);
    let mut kinds: Vec<MarkKind> = marks.iter().map(|m| m.kind).collect();
    kinds.sort();
    kinds.dedup();
    // Grouped by kind, so that the legend lists the kinds in a fixed order.
    for k in kinds {
        let (color, shape, filled) = k.style();
        for m in marks.iter().filter(|m| m.kind == k) {
            let mut mk = Marker::new(m.t_us, x_at(trace, m.t_us), color)
                .shape(shape)
                .size(if k == MarkKind::SwitchStart { 3.5 } else { 5.0 })
                .legend(k.legend());
            if !filled {
                mk = mk.open();
            }
            if k == MarkKind::WrongClaim {
                if let Some(o) = outcomes.get(m.switch) {
                    if let Some(Ok(claim)) = o.reported {
                        mk = mk.label(format!("claims {claim}"), Side::Below);
                    }
                }
            }
            pos = pos.marker(mk);
        }
    }
    let mut footer = String::new();
    let ok = outcomes.iter().filter(|o| o.verdict.is_success()).count();
    let _ = write!(
        footer,
        "{} switches, {} reached; dttm-sim",
        outcomes.len(),
        ok
    );
    Figure::new(title)
        .subtitle(subtitle)
        .footer(footer)
        .share_x()
        .panel(pos)
        .panel(force)
        .to_svg()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_the_peaks_and_bounds_the_size() {
        let pts: Vec<(f64, f64)> = (0..100_000)
            .map(|i| (i as f64, if i == 4321 { 99.0 } else { (i % 7) as f64 }))
            .collect();
        let d = decimate(pts, 1000);
        assert!(d.len() <= 1002);
        assert!(d.iter().any(|p| p.1 == 99.0));
        assert!(d.windows(2).all(|w| w[0].0 <= w[1].0));
    }

    #[test]
    fn csv_rows_leave_a_missing_reading_and_switch_empty_and_write_nan() {
        use crate::sim::TraceState;
        let p = |sensor_um, switch| TracePoint {
            t_us: 4.0,
            x_um: 1.5,
            force_un: -2.0,
            command_un: -2.25,
            state: TraceState::Idle(State::Up),
            sensor_um,
            switch,
        };
        let csv = to_csv(&[
            p(Some(1.5312), Some(3)),
            p(None, None),
            p(Some(f32::NAN), Some(0)),
        ]);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], CSV_HEADER);
        assert_eq!(lines[1], "4,1.50000,-2.0000,idle-up,-2.2500,1.5312,3");
        assert_eq!(lines[2], "4,1.50000,-2.0000,idle-up,-2.2500,,");
        assert_eq!(lines[3], "4,1.50000,-2.0000,idle-up,-2.2500,NaN,0");
    }

    #[test]
    fn long_sequences_wrap_within_the_text_column() {
        let words: Vec<String> = (0..60)
            .map(|i| ["center", "up", "down"][i % 3].into())
            .collect();
        let lines = wrap(&words, " \u{2192} ", "    ", 13.0);
        assert!(lines.len() > 2, "{lines:?}");
        assert!(
            lines
                .iter()
                .all(|l| SAFETY * text_width(l, 13.0) <= TEXT_WIDTH_PX),
            "{lines:?}"
        );
        assert_eq!(lines.join(" ").matches("up").count(), 20);
    }
}
