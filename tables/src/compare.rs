//! The paper's PRBM against the beam model on one design: `dttm compare`.
//!
//! Both models are analysed with the same [`crate::analysis`]; [`rows`] lines up their
//! equilibria, switching thresholds and windows, with the PRBM's error in percent of the
//! beam model's value (the beam model is the reference: it has no fitted constants), and
//! [`figure`] draws both force and energy curves on one plot.

use crate::analysis::{Analysis, State, Transition};
use crate::design::Design;
use crate::force_model::CurvePoint;
use crate::plot::{palette, Figure, LegendPlace, Panel, Series};
use std::fmt::Write as _;

/// One compared quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// What it is (`stable up`, `center -> up threshold`, ...).
    pub quantity: String,
    /// Its unit (`um`, `uN`).
    pub unit: &'static str,
    /// The PRBM's value.
    pub prbm: f64,
    /// The beam model's value.
    pub beam: f64,
}

impl Row {
    /// PRBM minus beam.
    pub fn difference(&self) -> f64 {
        self.prbm - self.beam
    }

    /// The PRBM's error in percent of the beam model's value (positive: the PRBM's
    /// value is larger in magnitude, on the same side); `None` where the beam model's
    /// value is zero (the center position).
    pub fn prbm_error_percent(&self) -> Option<f64> {
        (self.beam.abs() > 1e-9).then(|| 100.0 * (self.prbm - self.beam) / self.beam)
    }
}

fn transition_name(t: &Transition) -> String {
    format!("{} -> {}", t.from, t.to)
}

/// The quantities both analyses have: every equilibrium when both have the same number,
/// the peak force, and for two tristable devices every threshold and window.
pub fn rows(prbm: &Analysis, beam: &Analysis) -> Vec<Row> {
    let mut out = Vec::new();
    let row = |quantity: String, unit, prbm, beam| Row {
        quantity,
        unit,
        prbm,
        beam,
    };
    match (&prbm.tristable, &beam.tristable) {
        (Some(p), Some(b)) => {
            for (name, f) in [
                ("stable down", State::Down),
                ("stable center", State::Center),
                ("stable up", State::Up),
            ] {
                out.push(row(name.into(), "um", p.position_um(f), b.position_um(f)));
            }
            out.push(row(
                "unstable low (u-)".into(),
                "um",
                p.unstable_low_um,
                b.unstable_low_um,
            ));
            out.push(row(
                "unstable high (u+)".into(),
                "um",
                p.unstable_high_um,
                b.unstable_high_um,
            ));
            for (tp, tb) in p.transitions().iter().zip(b.transitions().iter()) {
                let name = transition_name(tp);
                if let (Some(x), Some(y)) = (tp.force_min_un(), tb.force_min_un()) {
                    out.push(row(format!("{name}: force above"), "uN", x, y));
                }
                if let (Some(x), Some(y)) = (tp.force_max_un(), tb.force_max_un()) {
                    out.push(row(format!("{name}: force below"), "uN", x, y));
                }
                if tp.width_un().is_finite() && tb.width_un().is_finite() {
                    out.push(row(
                        format!("{name}: window width"),
                        "uN",
                        tp.width_un(),
                        tb.width_un(),
                    ));
                }
            }
        }
        _ => {
            if prbm.equilibria.len() == beam.equilibria.len() {
                for (i, (p, b)) in prbm.equilibria.iter().zip(&beam.equilibria).enumerate() {
                    out.push(row(
                        format!("equilibrium {} ({})", i + 1, b.kind.as_str()),
                        "um",
                        p.x_um,
                        b.x_um,
                    ));
                }
            }
        }
    }
    out.push(row(
        "peak |force| on the range".into(),
        "uN",
        crate::report::peak_force(prbm).force_un.abs(),
        crate::report::peak_force(beam).force_un.abs(),
    ));
    out
}

/// The table of a person's `dttm compare`.
pub fn table_text(design: &Design, prbm: &Analysis, beam: &Analysis) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "DTTM design \"{}\": the paper's PRBM (gamma = {}, K_Theta = {}) against the beam model",
        design.name, design.gamma, design.k_theta
    );
    let _ = writeln!(
        s,
        "(co-rotational beam elements, no fitted constants; the reference for the error)."
    );
    let _ = writeln!(
        s,
        "Whole-device forces in uN, positive upwards; positions in um."
    );
    let verdict = |a: &Analysis| match &a.not_tristable_because {
        None => "tristable".to_string(),
        Some(why) => format!("NOT tristable: {why}"),
    };
    let _ = writeln!(s, "  PRBM: {}", verdict(prbm));
    let _ = writeln!(s, "  beam: {}", verdict(beam));
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<36} {:>4} {:>11} {:>11} {:>11} {:>10}",
        "quantity", "unit", "PRBM", "beam", "PRBM-beam", "PRBM err"
    );
    for r in rows(prbm, beam) {
        let pct = r
            .prbm_error_percent()
            .map_or("-".to_string(), |p| format!("{p:+.1} %"));
        let _ = writeln!(
            s,
            "{:<36} {:>4} {:>+11.4} {:>+11.4} {:>+11.4} {:>10}",
            r.quantity,
            r.unit,
            r.prbm,
            r.beam,
            r.difference(),
            pct
        );
    }
    s
}

/// Both models' force (top) and energy (bottom) against displacement on one plot.
pub fn figure<P: CurvePoint, Q: CurvePoint>(
    design: &Design,
    prbm: &[P],
    beam: &[Q],
    subtitle: &str,
) -> Figure {
    let line = |c: &dyn Fn(usize) -> (f64, f64), n: usize| (0..n).map(c).collect::<Vec<_>>();
    let pf = line(&|i| (prbm[i].x_um(), prbm[i].force_un()), prbm.len());
    let bf = line(&|i| (beam[i].x_um(), beam[i].force_un()), beam.len());
    let pe = line(&|i| (prbm[i].x_um(), prbm[i].energy_pj()), prbm.len());
    let be = line(&|i| (beam[i].x_um(), beam[i].energy_pj()), beam.len());
    let lo = prbm.first().map_or(-25.0, |p| p.x_um());
    let hi = prbm.last().map_or(25.0, |p| p.x_um());
    let xl = "shuttle displacement x (µm), positive upwards";
    let fp = Panel::new(xl, "force F (µN)")
        .x_range(lo, hi)
        .x_zero_line()
        .series(Series::line("PRBM (paper)", pf, palette::BLUE).width(2.0))
        .series(
            Series::line("beam model", bf, palette::RED)
                .width(2.0)
                .dashed(),
        );
    let ep = Panel::new(xl, "energy E (pJ)")
        .x_range(lo, hi)
        .x_zero_line()
        .series(Series::line("PRBM (paper)", pe, palette::BLUE).width(2.0))
        .series(
            Series::line("beam model", be, palette::RED)
                .width(2.0)
                .dashed(),
        );
    Figure::new(format!(
        "DTTM “{}”: the paper's PRBM against the beam model",
        design.name
    ))
    .subtitle(subtitle.to_string())
    .footer(format!(
        "dttm {} · whole-device force (both halves), positive upwards",
        env!("CARGO_PKG_VERSION")
    ))
    .share_x()
    .size(980.0, 330.0)
    .panel(fp.legend(LegendPlace::Above))
    .panel(ep.legend(LegendPlace::Above))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::analyse;
    use crate::beam::BeamDevice;
    use crate::model::Device;

    #[test]
    fn paper_device_rows() {
        let d = Design::paper_2009();
        let (p, b) = (
            analyse(&Device::new(&d)).unwrap(),
            analyse(&BeamDevice::new(&d)).unwrap(),
        );
        let r = rows(&p, &b);
        let up = r.iter().find(|r| r.quantity == "stable up").unwrap();
        assert!((up.prbm - 20.96).abs() < 0.02 && (up.beam - 18.08).abs() < 0.05);
        assert!(
            (up.prbm_error_percent().unwrap() - 16.0).abs() < 1.0,
            "{up:?}"
        );
        let text = table_text(&d, &p, &b);
        assert!(text.contains("center -> up: force above"), "{text}");
        assert!(text.contains("up -> center: window width"), "{text}");
    }
}
