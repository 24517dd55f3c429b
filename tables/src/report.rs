//! The person's summary of a design (`dttm report`): equilibria, switching thresholds and
//! windows, the paper's table 4 beside our prediction, and the force and energy plot.
//!
//! Everything here is pure: text and [`Figure`]s are built from a [`Design`] and its
//! [`Analysis`]; the tool decides where they go. All forces are whole-device forces
//! (twice the half model's), in uN, positive upwards, and the text says so.

use crate::analysis::{Analysis, Extreme, Stability, State, Transition};
use crate::design::{Damping, Design};
use crate::dynamics::{DeviceDynamics, DynamicsError, SAMPLES_PER_CROSSING};
use crate::force_model::CurvePoint;
use crate::model::PartName;
use crate::path::{PathKind, SolvedPath};
use crate::plot::{palette, Band, Figure, LegendPlace, Marker, Panel, Series, Shape, Side};
use std::fmt::Write as _;

/// One row of the paper's table 4: a stable position, predicted and measured, um.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperPosition {
    /// The paper's name for it.
    pub name: &'static str,
    /// Which of our states it is.
    pub state: State,
    /// The paper's model, um.
    pub predicted_um: f64,
    /// The paper's measurement, um.
    pub measured_um: f64,
}

/// Table 4 of Chen, Wilcox & Howell 2009: predicted and measured stable positions.
pub const PAPER_TABLE_4: [PaperPosition; 3] = [
    PaperPosition {
        name: "first",
        state: State::Center,
        predicted_um: 0.0,
        measured_um: 0.0,
    },
    PaperPosition {
        name: "second",
        state: State::Up,
        predicted_um: 21.1,
        measured_um: 19.6,
    },
    PaperPosition {
        name: "third",
        state: State::Down,
        predicted_um: -21.1,
        measured_um: -19.7,
    },
];

/// A signed number with `d` decimals, without a negative zero.
fn signed(v: f64, d: usize) -> String {
    let tiny = 0.5 * 10f64.powi(-(d as i32));
    let v = if v.abs() < tiny { 0.0 } else { v };
    format!("{v:+.d$}")
}

fn bound(e: Option<Extreme>) -> (String, String) {
    match e {
        Some(e) => (signed(e.force_un, 3), signed(e.x_um, 3)),
        None => ("none".into(), "-".into()),
    }
}

/// The window of a transition in words.
pub fn window_words(t: &Transition) -> String {
    match (t.force_min_un(), t.force_max_un()) {
        (Some(_), Some(_)) if !t.is_possible() => format!(
            "EMPTY: the bounds cross by {:.3} uN, no constant force makes this switch",
            -t.width_un()
        ),
        (Some(_), Some(_)) => format!("window {:.3} uN wide", t.width_un()),
        (Some(lo), None) => format!("unbounded above: any force over {}", signed(lo, 3)),
        (None, Some(hi)) => format!("unbounded below: any force under {}", signed(hi, 3)),
        (None, None) => "any force".into(),
    }
}

/// The summary text of `dttm report` (without the plot path, which the tool adds).
pub fn summary(design: &Design, analysis: &Analysis) -> String {
    let mut s = String::new();
    verdict(&mut s, design, analysis);
    against_table_4(&mut s, design, analysis);
    equilibria_words(&mut s, analysis);
    snap_words(&mut s, analysis);
    let peak = peak_force(analysis);
    let _ = writeln!(
        s,
        "Peak force: {} uN at x = {} um (largest |F| over the range above)",
        signed(peak.force_un, 3),
        signed(peak.x_um, 3)
    );
    let _ = writeln!(s);
    switching_words(&mut s, analysis);
    s
}

/// The design, its model and units, and whether it is tristable.
fn verdict(s: &mut String, design: &Design, analysis: &Analysis) {
    let _ = writeln!(
        s,
        "DTTM design \"{}\"  fingerprint {:016x}",
        design.name,
        design.fingerprint()
    );
    let _ = writeln!(s, "Model: {}", design.model_kind.describe());
    let _ = writeln!(
        s,
        "All forces are whole-device forces (both halves: twice the half model of the paper's"
    );
    let _ = writeln!(
        s,
        "figure 4), in uN, positive upwards; positions in um; stiffness in uN/um (= N/m)."
    );
    let _ = writeln!(s);
    match (&analysis.tristable, &analysis.not_tristable_because) {
        (Some(t), _) => {
            let _ = writeln!(
                s,
                "TRISTABLE: stable at {} (down), {} (center), {} (up) um; unstable at {} and {} um.",
                signed(t.down_um, 3),
                signed(t.center_um, 3),
                signed(t.up_um, 3),
                signed(t.unstable_low_um, 3),
                signed(t.unstable_high_um, 3)
            );
        }
        (None, why) => {
            let _ = writeln!(
                s,
                "NOT TRISTABLE: {}.",
                why.as_deref()
                    .unwrap_or("the equilibria are not those of a tristable device")
            );
            let _ = writeln!(
                s,
                "This design cannot hold three positions, so it has no switching thresholds."
            );
        }
    }
    let _ = writeln!(s);
}

/// The stable positions against the paper's table 4.
fn against_table_4(s: &mut String, design: &Design, analysis: &Analysis) {
    let _ = writeln!(
        s,
        "Stable positions against the paper's table 4 (um){}",
        if design.fingerprint() == Design::paper_2009().fingerprint() {
            ""
        } else {
            "\n  (this is not the paper's design: the comparison is for orientation only)"
        }
    );
    let _ = writeln!(
        s,
        "  {:<16}  {:>15}  {:>14}  {:>9}  {:>16}  {:>15}",
        "position",
        "paper predicted",
        "paper measured",
        "ours",
        "ours - predicted",
        "ours - measured"
    );
    for row in PAPER_TABLE_4 {
        // Without three states, the as-fabricated position may still be stable.
        let ours = match &analysis.tristable {
            Some(t) => Some(t.position_um(row.state)),
            None if row.state == State::Center => analysis
                .equilibria
                .iter()
                .find(|e| e.kind == Stability::Stable && e.x_um.abs() < 1e-9)
                .map(|e| e.x_um),
            None => None,
        };
        let (o, dp, dm) = match ours {
            Some(x) => (
                signed(x, 3),
                signed(x - row.predicted_um, 3),
                signed(x - row.measured_um, 3),
            ),
            None => ("none".into(), "-".into(), "-".into()),
        };
        let _ = writeln!(
            s,
            "  {:<16}  {:>15}  {:>14}  {:>9}  {:>16}  {:>15}",
            format!("{} ({})", row.name, row.state),
            signed(row.predicted_um, 1),
            signed(row.measured_um, 1),
            o,
            dp,
            dm
        );
    }
    let _ = writeln!(s);
}

/// Every equilibrium over the range: where, its kind, stiffness, energy and state.
fn equilibria_words(s: &mut String, analysis: &Analysis) {
    let _ = writeln!(
        s,
        "Equilibria ({}) over {} .. {} um",
        analysis.equilibria.len(),
        signed(analysis.range_um.0, 2),
        signed(analysis.range_um.1, 2)
    );
    let _ = writeln!(
        s,
        "  {:>11}  {:<9} {:>18} {:>12}  state",
        "x (um)", "kind", "stiffness (uN/um)", "energy (pJ)"
    );
    for e in &analysis.equilibria {
        let state = match (&analysis.tristable, e.kind) {
            (Some(t), Stability::Stable) => t.classify(e.x_um).as_str(),
            (Some(_), Stability::Unstable) => "(point of no return)",
            _ => "",
        };
        let _ = writeln!(
            s,
            "  {:>11}  {:<9} {:>18} {:>12}  {}",
            signed(e.x_um, 4),
            e.kind.as_str(),
            signed(e.stiffness_un_per_um, 4),
            format!("{:.3}", e.energy_pj),
            state
        );
    }
    let _ = writeln!(s);
}

/// The switching windows by a constant force, and how to use them.
fn switching_words(s: &mut String, analysis: &Analysis) {
    let transitions = analysis.transitions();
    if transitions.is_empty() {
        let _ = writeln!(s, "Switching: none (the device is not tristable).");
        return;
    }
    let _ = writeln!(
        s,
        "Switching by a constant force: the switch happens for forces strictly between the"
    );
    let _ = writeln!(
        s,
        "bounds (uN, whole device; a push downwards is negative). \"at x\" is where on the force"
    );
    let _ = writeln!(s, "curve each bound comes from (um).");
    let _ = writeln!(
        s,
        "  {:<16}  {:>11}  {:>9}  {:>11}  {:>9}  window",
        "transition", "lower bound", "at x", "upper bound", "at x"
    );
    for t in &transitions {
        let (lo, lox) = bound(t.force_min());
        let (hi, hix) = bound(t.force_max());
        let _ = writeln!(
            s,
            "  {:<16}  {:>11}  {:>9}  {:>11}  {:>9}  {}",
            format!("{} -> {}", t.from, t.to),
            lo,
            lox,
            hi,
            hix,
            window_words(t)
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "up -> center and down -> center are windows: a force beyond the far bound carries the"
    );
    let _ = writeln!(
        s,
        "shuttle on through center to the other side. Pick a force inside with margin; with a"
    );
    let _ = writeln!(
        s,
        "position sensor, drive past the unstable position and release instead. up -> down and"
    );
    let _ = writeln!(
        s,
        "down -> up are one push beyond both thresholds, or two switches through center."
    );
    let empty: Vec<String> = transitions
        .iter()
        .filter(|t| !t.is_possible())
        .map(|t| format!("{} -> {}", t.from, t.to))
        .collect();
    if !empty.is_empty() {
        let _ = writeln!(
            s,
            "WARNING: empty window for {}: these switches cannot be made open-loop.",
            empty.join(", ")
        );
    }
}

/// What the report says about parts that snap (nothing when none does).
fn snap_words(s: &mut String, analysis: &Analysis) {
    if analysis.snaps.is_empty() {
        return;
    }
    let part = |p: PartName| match p {
        PartName::Upper => "upper part",
        PartName::Lower => "lower part",
    };
    let _ = writeln!(
        s,
        "A part snaps: at a fixed position its energy over its two angles has two minima, and"
    );
    let _ = writeln!(
        s,
        "the one it sits on ends at a fold, where it jumps to the other. So the force depends"
    );
    let _ = writeln!(
        s,
        "on the direction of travel: the loading path (out from center) and the return path"
    );
    let _ = writeln!(s, "(in from an outer stable state) differ.");
    for path in [PathKind::Loading, PathKind::Return] {
        for sn in analysis.snaps.iter().filter(|sn| sn.path == path) {
            let through = if sn.crosses_zero() {
                "; the force changes sign through the snap, so the snap itself is the point of no return"
            } else {
                ""
            };
            let _ = writeln!(
                s,
                "  on the {} path the {} snaps at x = {} um: force {} -> {} uN, {:.3} pJ released{through}.",
                path.as_str(),
                part(sn.part),
                signed(sn.x_um, 3),
                signed(sn.force_before_un, 3),
                signed(sn.force_after_un, 3),
                sn.energy_released_pj
            );
        }
    }
    if let Some(t) = &analysis.tristable {
        let _ = writeln!(
            s,
            "Points of no return: loading path {} and {} um, return path {} and {} um ({:.3} and {:.3} um apart).",
            signed(t.unstable_low_um, 3),
            signed(t.unstable_high_um, 3),
            signed(t.return_unstable_low_um, 3),
            signed(t.return_unstable_high_um, 3),
            (t.return_unstable_low_um - t.unstable_low_um).abs(),
            (t.return_unstable_high_um - t.unstable_high_um).abs()
        );
        let _ = writeln!(
            s,
            "Leaving center the loading path decides (the center -> up and center -> down thresholds);"
        );
        let _ = writeln!(
            s,
            "leaving an outer state the return path decides (its point of no return and the near bound"
        );
        let _ = writeln!(
            s,
            "of the up -> center and down -> center windows); a closed loop releases at the point"
        );
        let _ = writeln!(s, "of no return of the direction it travels.");
        if analysis.has_return_path() {
            let list = analysis
                .return_equilibria
                .iter()
                .map(|e| format!("{} ({})", signed(e.x_um, 3), e.kind.as_str()))
                .collect::<Vec<_>>()
                .join(", ");
            let _ = writeln!(s, "Return-path equilibria (um): {list}.");
        }
    }
    let _ = writeln!(s);
}

/// The dynamics part of `dttm report` (from [`crate::dynamics::of_design`]): per stable
/// state the natural frequency, Q and ring-down; the center-well crossing; the longest
/// control period; whether open loop can switch to center. `None`: the design has no
/// `[dynamics]`, and the text says the dynamics are unknown.
pub fn dynamics_summary(dynamics: Option<&Result<DeviceDynamics, DynamicsError>>) -> String {
    let mut s = String::new();
    let d = match dynamics {
        None => {
            let _ = writeln!(s, "dynamics: unknown (the design file has no [dynamics])");
            return s;
        }
        Some(Err(e)) => {
            let _ = writeln!(s, "dynamics: not worked out: {e}");
            return s;
        }
        Some(Ok(d)) => d,
    };
    let given = match d.damping_given {
        Damping::Coefficient(_) => "as given".to_string(),
        Damping::QualityFactor(q) => format!("from Q = {q} at center"),
    };
    let _ = writeln!(
        s,
        "Dynamics (m x'' + c x' + F(x) = f): mass {} ng, damping c = {:.4} uN us/um ({given})",
        d.mass_ng, d.damping_un_us_per_um
    );
    let _ = writeln!(
        s,
        "  {:<8}  {:>9}  {:>17}  {:>18}  {:>6}  {:>14}  {:>13}",
        "state",
        "x (um)",
        "stiffness (uN/um)",
        "natural freq (kHz)",
        "Q",
        "ring-down (us)",
        "to 1 % (us)"
    );
    for st in &d.states {
        let _ = writeln!(
            s,
            "  {:<8}  {:>9}  {:>17}  {:>18.2}  {:>6.1}  {:>14.1}  {:>13.1}",
            st.state.as_str(),
            signed(st.x_um, 3),
            signed(st.stiffness_un_per_um, 4),
            st.natural_frequency_khz,
            st.quality_factor,
            st.ring_down_us,
            st.settle_us
        );
    }
    let _ = writeln!(
        s,
        "  (ring-down: the amplitude's 1/e time, 2m/c when underdamped; then the time to settle within 1 %)"
    );
    let side = d.crossing_side();
    let c = if side == State::Up {
        &d.crossing_from_up
    } else {
        &d.crossing_from_down
    };
    let _ = writeln!(
        s,
        "Center-well crossing: released at rest at {} um (5 % past the point of no return, in from {side}),",
        signed(c.release_um, 3)
    );
    if c.left_range {
        let _ = writeln!(
            s,
            "  the shuttle passes center and leaves the model's range at {} um after {:.3} us before it turns (peak speed {:.2} um/us): the crossing is taken to end there.",
            signed(c.turned_at_um, 3),
            c.crossing_us,
            c.peak_speed_um_per_us
        );
    } else if c.passed_center {
        let _ = writeln!(
            s,
            "  the shuttle first turns around beyond center after {:.3} us, at {} um (peak speed {:.2} um/us).",
            c.crossing_us,
            signed(c.turned_at_um, 3),
            c.peak_speed_um_per_us
        );
    } else {
        let _ = writeln!(
            s,
            "  the overdamped shuttle never passes center; it comes near it ({} um) after {:.3} us.",
            signed(c.turned_at_um, 3),
            c.crossing_us
        );
    }
    let _ = writeln!(
        s,
        "Longest control period for the closed loop: {:.3} us (the crossing time / {} samples per crossing).",
        d.max_period_us, SAMPLES_PER_CROSSING
    );
    let _ = writeln!(
        s,
        "Open loop to center (a constant force held, then released):"
    );
    for ol in &d.open_loop_to_center {
        let verdict = format!(
            "{} -> center: {}: {}.",
            ol.from,
            if ol.works { "CAN WORK" } else { "CANNOT WORK" },
            ol.why
        );
        for (i, line) in wrap(&verdict, 88).iter().enumerate() {
            let _ = writeln!(s, "{}{line}", if i == 0 { "  " } else { "    " });
        }
    }
    s
}

/// The shaped open-loop section of the report ([`crate::dynamics::shaped`]): where a
/// constant force cannot switch the device to center, whether a push and a brake can
/// (on every corner of the default tolerance box, at actuator gains 0.9 to 1.1), and if
/// none can, the damping that would let open loop reach center. Empty when the device
/// has no dynamics or a constant force already works both ways.
pub fn shaped_summary(
    design: &Design,
    dynamics: Option<&Result<DeviceDynamics, DynamicsError>>,
) -> String {
    let Some(Ok(d)) = dynamics else {
        return String::new();
    };
    if d.open_loop_to_center.iter().all(|o| o.works) {
        return String::new();
    }
    let tick = crate::dynamics::shaped::default_tick_us(d.max_period_us);
    let text = crate::dynamics::shaped::shaped_summary(design, tick);
    let mut s = String::new();
    for (n, line) in text.lines().filter(|l| !l.trim().is_empty()).enumerate() {
        let (first, rest) = if n == 0 { ("", "  ") } else { ("  ", "    ") };
        for (i, w) in wrap(line.trim_start(), 88).iter().enumerate() {
            let _ = writeln!(s, "{}{w}", if i == 0 { first } else { rest });
        }
    }
    s
}

/// `text` broken at spaces into lines of at most `width` characters (a longer word
/// stays whole).
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        if !line.is_empty() && line.len() + 1 + word.len() > width {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// The largest |F| over the analysed range: the sampled peak, or a refined threshold
/// extreme when that is larger (the sampled grid can miss the top by a little).
pub fn peak_force(analysis: &Analysis) -> Extreme {
    let mut best = analysis.peak_force;
    if let Some(t) = &analysis.tristable {
        for e in [
            t.max_center_high,
            t.min_low_center,
            t.max_down_low,
            t.min_high_up,
        ] {
            if e.force_un.abs() > best.force_un.abs() {
                best = e;
            }
        }
    }
    best
}

/// The displacement range the report plots: for a tristable device the equilibria with a
/// margin on each side, at least +/-10 um, within the analysed range; otherwise the whole
/// analysed range.
pub fn plot_range_um(analysis: &Analysis) -> (f64, f64) {
    if analysis.tristable.is_none() {
        // Show everything that was searched: where the missing states were looked for.
        return analysis.range_um;
    }
    let reach = analysis
        .equilibria
        .iter()
        .map(|e| e.x_um.abs())
        .fold(0.0, f64::max);
    let half = (1.4 * reach).max(10.0);
    // A round number makes round ticks.
    let half = (half / 5.0).ceil() * 5.0;
    (
        (-half).max(analysis.range_um.0),
        half.min(analysis.range_um.1),
    )
}

/// The report's figure: force (top) and energy (bottom) against displacement, sharing x,
/// with equilibria (stable filled, unstable open) and the threshold extremes labelled.
pub fn figure<P: CurvePoint>(design: &Design, analysis: &Analysis, curve: &[P]) -> Figure {
    let path = SolvedPath {
        points: curve.to_vec(),
        snaps: Vec::new(),
    };
    figure_paths(design, analysis, &path, None)
}

/// Points of a drawn line.
type Polyline = Vec<(f64, f64)>;

/// A path's (x, F) and (x, E) polylines in increasing x, each snap drawn as the jump it
/// is (two points at its x).
fn polylines<P: CurvePoint>(path: &SolvedPath<P>) -> (Polyline, Polyline) {
    let mut pts: Vec<(f64, f64, f64, u8)> = path
        .points
        .iter()
        .map(|p| (p.x_um(), p.force_un(), p.energy_pj(), 1))
        .collect();
    for sn in &path.snaps {
        // In increasing x: the branch covering the smaller x first.
        let outward = match sn.path {
            PathKind::Loading => sn.x_um > 0.0,
            PathKind::Return => sn.x_um < 0.0,
        };
        let (l, r) = if outward {
            (&sn.before, &sn.after)
        } else {
            (&sn.after, &sn.before)
        };
        pts.push((l.x_um(), l.force_un(), l.energy_pj(), 0));
        pts.push((r.x_um(), r.force_un(), r.energy_pj(), 2));
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.3.cmp(&b.3)));
    (
        pts.iter().map(|p| (p.0, p.1)).collect(),
        pts.iter().map(|p| (p.0, p.2)).collect(),
    )
}

/// [`figure`] from the loading path and, for a design whose parts snap, the return path
/// (drawn dashed beside it), every snap marked.
pub fn figure_paths<P: CurvePoint>(
    design: &Design,
    analysis: &Analysis,
    loading: &SolvedPath<P>,
    ret: Option<&SolvedPath<P>>,
) -> Figure {
    let (fp, ep) = path_panels(analysis, loading, ret);
    let fp = mark_snaps(fp, loading, ret);
    let fp = mark_switching(fp, analysis);
    let (fp, ep) = mark_equilibria(fp, ep, analysis);
    let (fp, ep) = if ret.is_some_and(|r| !r.snaps.is_empty()) {
        mark_return_points(fp, ep, analysis)
    } else {
        (fp, ep)
    };
    let verdict = match (&analysis.tristable, &analysis.not_tristable_because) {
        (Some(t), _) => format!(
            "tristable: stable at {}, {}, {} µm",
            pretty(t.down_um, 2),
            pretty(t.center_um, 2),
            pretty(t.up_um, 2)
        ),
        (None, why) => format!(
            "NOT tristable: {}",
            why.as_deref().unwrap_or("not three stable positions")
        ),
    };
    Figure::new(format!("DTTM “{}”: force and energy against displacement", design.name))
        .subtitle(format!(
            "{verdict}.\nWhole-device force (both halves), positive upwards. Design fingerprint {:016x}.",
            design.fingerprint()
        ))
        .footer(format!(
            "dttm {} · PRBM of Chen, Wilcox & Howell 2009",
            env!("CARGO_PKG_VERSION")
        ))
        .share_x()
        .size(980.0, 330.0)
        .panel(fp.legend(LegendPlace::Above))
        .panel(ep.legend(LegendPlace::Above))
}

/// The force and energy panels with the loading path and, where a part snaps, the return
/// path dashed beside it.
fn path_panels<P: CurvePoint>(
    analysis: &Analysis,
    loading: &SolvedPath<P>,
    ret: Option<&SolvedPath<P>>,
) -> (Panel, Panel) {
    let curve = &loading.points;
    let (force, energy) = polylines(loading);
    let (lo, hi) = curve
        .first()
        .zip(curve.last())
        .map(|(a, b)| (a.x_um(), b.x_um()))
        .unwrap_or_else(|| plot_range_um(analysis));

    let mut fp = Panel::new(
        "shuttle displacement x (µm), positive upwards",
        "force F (µN)",
    )
    .x_range(lo, hi)
    .x_zero_line()
    .series(Series::line("whole-device force", force, palette::BLUE).width(2.25));
    let mut ep = Panel::new(
        "shuttle displacement x (µm), positive upwards",
        "energy E (pJ)",
    )
    .x_range(lo, hi)
    .x_zero_line()
    .series(Series::line("strain energy", energy, palette::ORANGE).width(2.25));
    if let Some(r) = ret.filter(|r| !r.snaps.is_empty()) {
        let (rf, re) = polylines(r);
        fp = fp.series(
            Series::line("return path (in from up / down)", rf, palette::BLUE)
                .width(1.5)
                .dashed(),
        );
        ep = ep.series(
            Series::line("return path", re, palette::ORANGE)
                .width(1.5)
                .dashed(),
        );
    }
    (fp, ep)
}

/// Every snap of both paths, marked on the force panel.
fn mark_snaps<P: CurvePoint>(
    mut fp: Panel,
    loading: &SolvedPath<P>,
    ret: Option<&SolvedPath<P>>,
) -> Panel {
    let snaps = loading
        .snaps
        .iter()
        .chain(ret.map(|r| r.snaps.as_slice()).unwrap_or_default());
    for sn in snaps {
        let who = match sn.part {
            PartName::Upper => "upper",
            PartName::Lower => "lower",
        };
        fp = fp.marker(
            Marker::new(sn.x_um, sn.before.force_un(), palette::PURPLE)
                .shape(Shape::Diamond)
                .size(4.5)
                .label(
                    format!("{who} part snaps ({})", sn.path.as_str()),
                    Side::Right,
                )
                .legend("a part snaps"),
        );
    }

    fp
}

/// The two return windows as bands and the four thresholds as markers (a tristable
/// device only).
fn mark_switching(mut fp: Panel, analysis: &Analysis) -> Panel {
    if let Some(t) = &analysis.tristable {
        let tr = t.transitions();
        let uc = tr
            .iter()
            .find(|x| x.from == State::Up && x.to == State::Center);
        let dc = tr
            .iter()
            .find(|x| x.from == State::Down && x.to == State::Center);
        for (w, name, side) in [
            (uc, "up → center window", Side::Left),
            (dc, "down → center window", Side::Right),
        ] {
            if let Some(w) = w {
                if let (Some(a), Some(b)) = (w.force_min_un(), w.force_max_un()) {
                    let color = if w.is_possible() {
                        palette::PURPLE
                    } else {
                        palette::RED
                    };
                    let label = if w.is_possible() {
                        format!("{name}: {:.2} µN wide", w.width_un())
                    } else {
                        format!("{name}: EMPTY")
                    };
                    fp = fp.band(Band::horizontal(a, b, color).label(label).label_at(side));
                }
            }
        }
        let thresholds = [
            (
                t.max_center_high,
                "center → up",
                "push above",
                Side::Above,
                Shape::TriangleUp,
            ),
            (
                t.min_low_center,
                "center → down",
                "push below",
                Side::Below,
                Shape::TriangleDown,
            ),
            (
                t.min_high_up,
                "up → center",
                "pull below",
                Side::Below,
                Shape::TriangleDown,
            ),
            (
                t.max_down_low,
                "down → center",
                "push above",
                Side::Above,
                Shape::TriangleUp,
            ),
        ];
        for (e, name, verb, side, shape) in thresholds {
            fp = fp.marker(
                Marker::new(e.x_um, e.force_un, palette::RED)
                    .shape(shape)
                    .label(
                        format!(
                            "{name}\n{verb} {} µN\nat x = {} µm",
                            pretty(e.force_un, 2),
                            pretty(e.x_um, 2)
                        ),
                        side,
                    )
                    .legend("force extreme (threshold)"),
            );
        }
    }
    fp
}

/// The equilibria: on the zero force, and on the energy with their names.
fn mark_equilibria(mut fp: Panel, mut ep: Panel, analysis: &Analysis) -> (Panel, Panel) {
    for e in &analysis.equilibria {
        let stable = e.kind == Stability::Stable;
        let (legend, color) = if stable {
            ("stable equilibrium", palette::GREEN)
        } else {
            ("unstable equilibrium", palette::INK)
        };
        let mk = |y: f64| {
            let m = Marker::new(e.x_um, y, color).size(5.5).legend(legend);
            if stable {
                m
            } else {
                m.open()
            }
        };
        fp = fp.marker(mk(0.0));
        let mut m = mk(e.energy_pj);
        if let (Some(t), true) = (&analysis.tristable, stable) {
            m = m.label(
                format!("{} {} µm", t.classify(e.x_um), pretty(e.x_um, 2)),
                Side::Below,
            );
        } else if !stable {
            m = m.label(format!("unstable {} µm", pretty(e.x_um, 2)), Side::Above);
        }
        ep = ep.marker(m);
    }
    (fp, ep)
}

/// The return path's points of no return, where it differs from the loading path.
fn mark_return_points(mut fp: Panel, mut ep: Panel, analysis: &Analysis) -> (Panel, Panel) {
    // The return path's points of no return, where it differs from the loading path:
    // open circles in the return path's colours, on the zero force and on its energy.
    let loading_pnr: Vec<f64> = analysis
        .equilibria
        .iter()
        .filter(|e| e.kind == Stability::Unstable)
        .map(|e| e.x_um)
        .collect();
    for e in analysis
        .return_equilibria
        .iter()
        .filter(|e| e.kind == Stability::Unstable)
        .filter(|e| loading_pnr.iter().all(|x| (x - e.x_um).abs() > 1e-3))
    {
        let legend = "return path's point of no return";
        fp = fp.marker(
            Marker::new(e.x_um, 0.0, palette::BLUE)
                .open()
                .size(5.5)
                .legend(legend),
        );
        ep = ep.marker(
            Marker::new(e.x_um, e.energy_pj, palette::ORANGE)
                .open()
                .size(5.5)
                .legend(legend)
                .label(format!("return {} µm", pretty(e.x_um, 2)), Side::Below),
        );
    }
    (fp, ep)
}

/// A number with a true minus sign (for the plot).
fn pretty(v: f64, d: usize) -> String {
    let s = signed(v, d);
    match s.strip_prefix('-') {
        Some(rest) => format!("\u{2212}{rest}"),
        None => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::analyse;
    use crate::model::Device;

    #[test]
    fn summary_of_the_paper_device() {
        let d = Design::paper_2009();
        let a = analyse(&Device::new(&d)).unwrap();
        let s = summary(&d, &a);
        assert!(s.contains("TRISTABLE"), "{s}");
        assert!(s.contains("whole-device"), "{s}");
        assert!(s.contains("up -> center"), "{s}");
        assert!(s.contains("window 10.1"), "{s}");
        assert!(s.contains("unbounded above"), "{s}");
        assert!(!s.contains("orientation only"), "{s}");
        assert_eq!(signed(-0.0001, 3), "+0.000");
    }

    #[test]
    fn figure_marks_every_equilibrium_twice() {
        let d = Design::paper_2009();
        let dev = Device::new(&d);
        let a = analyse(&dev).unwrap();
        let (lo, hi) = plot_range_um(&a);
        assert_eq!((lo, hi), (-30.0, 30.0));
        let f = figure(&d, &a, &dev.curve(lo, hi, 121).unwrap());
        assert_eq!(f.panels.len(), 2);
        assert_eq!(f.panels[1].markers.len(), 5);
        assert_eq!(f.panels[0].markers.len(), 5 + 4);
        assert_eq!(f.panels[0].bands.len(), 2);
    }
}
