//! A run's trace as CSV and as an SVG plot of position and force against time.
//!
//! The CSV's first four columns are `time_us,x_um,force_uN,state` (the actuator force on
//! the shuttle, and what the controller was doing); `command_uN` follows. The plot uses
//! dttm-tables' SVG writer ([`dttm_tables::plot`]): position above, force below, sharing
//! the time axis, with the simulated device's stable and unstable positions as rules.

use crate::sim::{SwitchOutcome, TracePoint};
use dttm_tables::analysis::Tristable;
use dttm_tables::plot::{palette, Figure, Panel, Rule, Series};
use std::fmt::Write as _;

/// The trace as CSV text.
pub fn to_csv(trace: &[TracePoint]) -> String {
    let mut s = String::with_capacity(48 * trace.len() + 64);
    s.push_str("time_us,x_um,force_uN,state,command_uN\n");
    for p in trace {
        let _ = writeln!(
            s,
            "{},{:.5},{:.4},{},{:.4}",
            p.t_us, p.x_um, p.force_un, p.state, p.command_un
        );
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

/// The plot of a trace, as one standalone SVG document.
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
    let force = Panel::new("time (µs)", "force (µN)")
        .series(Series::steps("commanded", decimate(c, 4000), palette::GREY).dashed())
        .series(Series::line(
            "on the shuttle",
            decimate(f, 4000),
            palette::ORANGE,
        ));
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
}
