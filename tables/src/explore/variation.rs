//! Monte Carlo over process tolerances (`dttm variation`).
//!
//! The tolerances and what they mean are [`crate::design::tolerances`] (re-exported
//! here): a normal deviation truncated at ±[`TRUNCATION_SD`] sd, or a uniform one; a bare
//! part key perturbs the upper and the lower part *independently*, each with its own
//! draw: two parts of one die are not identical, and their difference is what closes the
//! return windows.
//!
//! **Determinism.** Sample `i` draws from its own stream, [`crate::random::stream`]`(seed,
//! i)` (xoshiro256++; the workspace's one convention), and the parameters are drawn in a
//! fixed order, so the result depends on the seed and the sample count only (not on
//! threads or timing), and sample `i` is the same device whatever the sample count.
//!
//! **Nothing is dropped.** A sample whose solver fails is kept, counted and reported.
//!
//! **Robust windows.** [`robust_windows`] intersects, per transition, the force windows of
//! every tristable sample: the constant forces that make that switch on all of them.

use super::map::{csv_fields, CellStatus, CSV_COLUMNS};
use super::par_map;
use crate::analysis::{analyse_on_grid, default_range_um, Analysis, State, COARSE_GRID_STEP_UM};
use crate::design::params::Param;
use crate::design::Design;
use crate::force_model::Model;
use crate::model::SolveError;
use crate::plot::{palette, Band, Figure, LegendPlace, Panel, Rule, Series};
use std::fmt::Write as _;
use std::io::{self, Write};

pub use crate::design::tolerances::{
    sample_design, Distribution, Rng, TolError, Tolerance, Tolerances, TRUNCATION_SD,
};

/// One sampled device.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Its index, 0-based.
    pub index: usize,
    /// The drawn values of [`Variation::targets`], in that order.
    pub values: Vec<f64>,
    /// The analysis, or the solver's failure (or an invalid device, as a failure).
    pub outcome: Result<Analysis, SolveError>,
}

/// How a Monte Carlo run is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VariationOptions {
    /// Number of devices.
    pub samples: usize,
    /// Seed of every stream.
    pub seed: u64,
    /// Root search grid, um.
    pub grid_step_um: f64,
}

impl Default for VariationOptions {
    fn default() -> Self {
        VariationOptions {
            samples: 1000,
            seed: 1,
            grid_step_um: COARSE_GRID_STEP_UM,
        }
    }
}

/// A Monte Carlo run.
#[derive(Debug, Clone, PartialEq)]
pub struct Variation {
    /// The nominal design.
    pub design: Design,
    /// The tolerances applied.
    pub tolerances: Tolerances,
    /// The parameters drawn, part by part, with their tolerance.
    pub targets: Vec<(Param, f64)>,
    /// How it was made.
    pub options: VariationOptions,
    /// The nominal device analysed the same way as the samples.
    pub nominal: Result<Analysis, SolveError>,
    /// Every sample, in index order.
    pub samples: Vec<Sample>,
}

fn analyse_design(d: &Design, grid_step_um: f64) -> Result<Analysis, SolveError> {
    if let Err((key, reason)) = d.validate() {
        return Err(SolveError {
            x_um: 0.0,
            part: crate::model::PartName::Upper,
            reason: format!("the sampled device is invalid: {key}: {reason}"),
        });
    }
    let device = Model::new(d); // the model the design names (`--model` sets it)
    analyse_on_grid(&device, default_range_um(&device), grid_step_um)
}

/// Runs the Monte Carlo. The tolerances are checked first (see [`Tolerances::check`]);
/// `progress` is called once per sample.
pub fn run(
    design: &Design,
    tolerances: &Tolerances,
    options: &VariationOptions,
    progress: &(dyn Fn() + Sync),
) -> Result<Variation, TolError> {
    tolerances.check(design)?;
    let targets = tolerances.targets();
    let indices: Vec<usize> = (0..options.samples).collect();
    let samples = par_map(
        &indices,
        |&i| {
            let (d, values) = sample_design(design, tolerances, &targets, options.seed, i);
            Sample {
                index: i,
                values,
                outcome: analyse_design(&d, options.grid_step_um),
            }
        },
        progress,
    );
    Ok(Variation {
        design: design.clone(),
        tolerances: tolerances.clone(),
        targets,
        options: *options,
        nominal: analyse_design(design, options.grid_step_um),
        samples,
    })
}

/// The forces that switch every device of a population, for one transition: the
/// largest lower bound and the smallest upper bound over the devices (dttm-core's
/// window, of `f64`); empty (`is_empty`) when no constant force makes the switch on
/// every device.
pub type RobustWindow = dttm_core::table::SwitchWindow<f64>;

/// The robust windows of a set of devices and what they cover.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustWindows {
    /// One per transition, in the order of [`crate::analysis::Tristable::transitions`];
    /// empty when no device is tristable.
    pub windows: Vec<RobustWindow>,
    /// Devices whose windows were intersected (the tristable ones).
    pub tristable: usize,
    /// Valid devices that are not tristable (no force switches them correctly).
    pub not_tristable: usize,
    /// Devices the solver failed on.
    pub failed: usize,
}

impl RobustWindows {
    /// Whether the windows hold for every device given (all tristable and solved); if
    /// not, they hold for the tristable ones only, and no force is known to switch the
    /// others.
    pub fn covers_every_device(&self) -> bool {
        self.tristable > 0 && self.not_tristable == 0 && self.failed == 0
    }

    /// The window of one transition.
    pub fn get(&self, from: State, to: State) -> Option<&RobustWindow> {
        self.windows.iter().find(|w| w.from == from && w.to == to)
    }
}

/// Per transition, the forces that switch every tristable device of `outcomes`: the
/// largest lower bound and the smallest upper bound of its windows.
pub fn robust_windows<'a, I>(outcomes: I) -> RobustWindows
where
    I: IntoIterator<Item = &'a Result<Analysis, SolveError>>,
{
    let mut r = RobustWindows {
        windows: Vec::new(),
        tristable: 0,
        not_tristable: 0,
        failed: 0,
    };
    for o in outcomes {
        let a = match o {
            Err(_) => {
                r.failed += 1;
                continue;
            }
            Ok(a) => a,
        };
        let Some(t) = a.tristable else {
            r.not_tristable += 1;
            continue;
        };
        let ts = t.transitions();
        if r.windows.is_empty() {
            r.windows = ts.iter().map(|t| t.window).collect();
        } else {
            for (w, t) in r.windows.iter_mut().zip(&ts) {
                w.force_min_un = match (w.force_min_un, t.force_min_un()) {
                    (Some(a), Some(b)) => Some(a.max(b)),
                    (a, b) => a.or(b),
                };
                w.force_max_un = match (w.force_max_un, t.force_max_un()) {
                    (Some(a), Some(b)) => Some(a.min(b)),
                    (a, b) => a.or(b),
                };
            }
        }
        r.tristable += 1;
    }
    r
}

/// Mean, spread and percentiles of a quantity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stats {
    /// Number of values.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for one value).
    pub sd: f64,
    /// Smallest.
    pub min: f64,
    /// 1st percentile.
    pub p1: f64,
    /// 5th percentile.
    pub p5: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Stats {
    /// The statistics of `values` (finite ones), `None` when there are none.
    pub fn of(values: &[f64]) -> Option<Stats> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let sd = if n > 1 {
            (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        // Linear interpolation between order statistics.
        let q = |p: f64| {
            let h = p * (n - 1) as f64;
            let (i, f) = (h.floor() as usize, h - h.floor());
            if i + 1 < n {
                v[i] + f * (v[i + 1] - v[i])
            } else {
                v[n - 1]
            }
        };
        Some(Stats {
            n,
            mean,
            sd,
            min: v[0],
            p1: q(0.01),
            p5: q(0.05),
            p50: q(0.5),
            p95: q(0.95),
            p99: q(0.99),
            max: v[n - 1],
        })
    }
}

/// A quantity reported over the tristable samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Up position U, um.
    UpUm,
    /// Down position D, um.
    DownUm,
    /// Unstable position u+, um.
    UnstableHighUm,
    /// Unstable position u-, um.
    UnstableLowUm,
    /// Center -> up threshold (max F on [C, u+]), uN.
    ThresholdCenterUp,
    /// Center -> down threshold (min F on [u-, C]), uN.
    ThresholdCenterDown,
    /// Up -> center window: lower bound, uN.
    UpCenterMin,
    /// Up -> center window: upper bound, uN.
    UpCenterMax,
    /// Up -> center window width, uN.
    UpCenterWidth,
    /// Down -> center window: lower bound, uN.
    DownCenterMin,
    /// Down -> center window: upper bound, uN.
    DownCenterMax,
    /// Down -> center window width, uN.
    DownCenterWidth,
}

impl Quantity {
    /// All, in report order.
    pub const ALL: [Quantity; 12] = [
        Quantity::UpUm,
        Quantity::DownUm,
        Quantity::UnstableHighUm,
        Quantity::UnstableLowUm,
        Quantity::ThresholdCenterUp,
        Quantity::ThresholdCenterDown,
        Quantity::UpCenterMin,
        Quantity::UpCenterMax,
        Quantity::UpCenterWidth,
        Quantity::DownCenterMin,
        Quantity::DownCenterMax,
        Quantity::DownCenterWidth,
    ];

    /// Name with unit.
    pub fn name(self) -> &'static str {
        match self {
            Quantity::UpUm => "up position U (um)",
            Quantity::DownUm => "down position D (um)",
            Quantity::UnstableHighUm => "unstable u+ (um)",
            Quantity::UnstableLowUm => "unstable u- (um)",
            Quantity::ThresholdCenterUp => "center->up threshold (uN)",
            Quantity::ThresholdCenterDown => "center->down threshold (uN)",
            Quantity::UpCenterMin => "up->center window min (uN)",
            Quantity::UpCenterMax => "up->center window max (uN)",
            Quantity::UpCenterWidth => "up->center window width (uN)",
            Quantity::DownCenterMin => "down->center window min (uN)",
            Quantity::DownCenterMax => "down->center window max (uN)",
            Quantity::DownCenterWidth => "down->center window width (uN)",
        }
    }

    /// Its value for a tristable analysis.
    pub fn of(self, a: &Analysis) -> Option<f64> {
        let t = a.tristable?;
        let ts = t.transitions();
        let (uc, dc) = (&ts[2], &ts[3]);
        Some(match self {
            Quantity::UpUm => t.up_um,
            Quantity::DownUm => t.down_um,
            Quantity::UnstableHighUm => t.unstable_high_um,
            Quantity::UnstableLowUm => t.unstable_low_um,
            Quantity::ThresholdCenterUp => t.max_center_high.force_un,
            Quantity::ThresholdCenterDown => t.min_low_center.force_un,
            Quantity::UpCenterMin => uc.force_min_un()?,
            Quantity::UpCenterMax => uc.force_max_un()?,
            Quantity::UpCenterWidth => uc.width_un(),
            Quantity::DownCenterMin => dc.force_min_un()?,
            Quantity::DownCenterMax => dc.force_max_un()?,
            Quantity::DownCenterWidth => dc.width_un(),
        })
    }
}

fn bound(v: Option<f64>) -> String {
    v.map(|v| format!("{v:+.3}"))
        .unwrap_or_else(|| "none".into())
}

impl Variation {
    /// The values of a quantity over the tristable samples.
    pub fn values(&self, q: Quantity) -> Vec<f64> {
        self.samples
            .iter()
            .filter_map(|s| s.outcome.as_ref().ok().and_then(|a| q.of(a)))
            .collect()
    }

    /// The robust windows of the samples.
    pub fn robust_windows(&self) -> RobustWindows {
        robust_windows(self.samples.iter().map(|s| &s.outcome))
    }

    /// Number of samples of each status, in [`CellStatus::ALL`] order.
    pub fn counts(&self) -> Vec<(CellStatus, usize)> {
        CellStatus::ALL
            .iter()
            .map(|&st| {
                (
                    st,
                    self.samples
                        .iter()
                        .filter(|s| CellStatus::of(&s.outcome) == st)
                        .count(),
                )
            })
            .collect()
    }

    /// The person's summary. Deterministic: the same design, tolerances, seed and count
    /// give the same text.
    pub fn summary(&self) -> String {
        let mut s = String::new();
        self.summary_tolerances(&mut s);
        let tri = self.summary_counts(&mut s);
        self.summary_stats(&mut s, tri);
        self.summary_robust_windows(&mut s);
        s
    }

    /// The summary's head: what was drawn, and how.
    fn summary_tolerances(&self, s: &mut String) {
        let n = self.samples.len();
        let _ = writeln!(
            s,
            "Monte Carlo of \"{}\": {n} devices, seed {}, root search grid {} um",
            self.design.name, self.options.seed, self.options.grid_step_um
        );
        let _ = writeln!(
            s,
            "Tolerances ({}; a bare part key perturbs each part independently):",
            self.tolerances.distribution.meaning()
        );
        for t in &self.tolerances.items {
            let _ = writeln!(
                s,
                "  {:<22} {} {}   (nominal {})",
                t.param.to_string(),
                t.amount,
                t.param.unit(),
                t.param.get(&self.design)
            );
        }
    }

    /// How many devices are tristable (returned), and what the others are.
    fn summary_counts(&self, s: &mut String) -> usize {
        let n = self.samples.len();
        let counts = self.counts();
        let tri: usize = counts
            .iter()
            .filter(|(st, _)| st.is_tristable())
            .map(|(_, k)| k)
            .sum();
        let _ = writeln!(
            s,
            "Tristable: {tri} of {n} ({:.2} %)",
            100.0 * tri as f64 / n.max(1) as f64
        );
        for (st, k) in counts.iter().skip(1) {
            if *k > 0 {
                let what = match st {
                    CellStatus::TristableSnaps => {
                        "of which a part snaps (the loading and return paths differ)"
                    }
                    st => st.label(),
                };
                let _ = writeln!(s, "  {what}: {k}");
            }
        }
        if let Some(first) = self.samples.iter().find(|s| s.outcome.is_err()) {
            if let Err(e) = &first.outcome {
                let _ = writeln!(s, "  first solver failure, sample {}: {e}", first.index);
            }
        }
        tri
    }

    /// The statistics of every quantity over the `tri` tristable devices.
    fn summary_stats(&self, s: &mut String, tri: usize) {
        let _ = writeln!(
            s,
            "\nOver the {tri} tristable devices (forces: whole device, uN, positive upwards):"
        );
        let _ = writeln!(
            s,
            "  {:<31} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
            "quantity", "nominal", "mean", "sd", "min", "p1", "p5", "p50", "p95", "max"
        );
        for q in Quantity::ALL {
            let nominal = self
                .nominal
                .as_ref()
                .ok()
                .and_then(|a| q.of(a))
                .map(|v| format!("{v:+.3}"))
                .unwrap_or_else(|| "-".into());
            match Stats::of(&self.values(q)) {
                Some(st) => {
                    let _ = writeln!(
                        s,
                        "  {:<31} {nominal:>9} {:>+9.3} {:>9.3} {:>+9.3} {:>+9.3} {:>+9.3} {:>+9.3} {:>+9.3} {:>+9.3}",
                        q.name(),
                        st.mean,
                        st.sd,
                        st.min,
                        st.p1,
                        st.p5,
                        st.p50,
                        st.p95,
                        st.max
                    );
                }
                None => {
                    let _ = writeln!(s, "  {:<31} {nominal:>9} (no tristable device)", q.name());
                }
            }
        }
    }

    /// The robust windows against the nominal ones.
    fn summary_robust_windows(&self, s: &mut String) {
        let rw = self.robust_windows();
        let nominal_ts = self
            .nominal
            .as_ref()
            .ok()
            .map(|a| a.transitions())
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "\nRobust windows: the constant forces that make each switch on every one of the {} tristable devices",
            rw.tristable
        );
        let _ = writeln!(
            s,
            "  {:<16} {:>21}   {:>21}   {:>9}",
            "transition", "robust (uN)", "nominal (uN)", "width"
        );
        for w in &rw.windows {
            let nom = nominal_ts
                .iter()
                .find(|t| t.from == w.from && t.to == w.to)
                .map(|t| format!("{} .. {}", bound(t.force_min_un()), bound(t.force_max_un())))
                .unwrap_or_else(|| "-".into());
            let width = if w.is_empty() {
                "EMPTY".to_string()
            } else if w.width_un().is_finite() {
                format!("{:.3}", w.width_un())
            } else {
                "open".to_string()
            };
            let _ = writeln!(
                s,
                "  {:<16} {:>21}   {:>21}   {:>9}",
                format!("{} -> {}", w.from, w.to),
                format!("{} .. {}", bound(w.force_min_un), bound(w.force_max_un)),
                nom,
                width
            );
        }
        for w in rw.windows.iter().filter(|w| w.is_empty()) {
            let _ = writeln!(
                s,
                "  {} -> {}: the robust window is EMPTY: no single constant force makes this switch on every device",
                w.from, w.to
            );
        }
        if rw.windows.is_empty() {
            let _ = writeln!(s, "  none: no sampled device is tristable");
        } else if !rw.covers_every_device() {
            let _ = writeln!(
                s,
                "  these hold for the tristable devices only: {} devices are not tristable and {} failed to solve, and no force is known to switch those",
                rw.not_tristable, rw.failed
            );
        }
    }

    /// Per-sample CSV: `index`, the drawn values (one column per drawn parameter), then
    /// the columns of [`CSV_COLUMNS`].
    pub fn write_csv(&self, w: &mut dyn Write) -> io::Result<()> {
        let names: Vec<String> = self.targets.iter().map(|(p, _)| p.to_string()).collect();
        writeln!(w, "index,{},{CSV_COLUMNS}", names.join(","))?;
        for s in &self.samples {
            let vals: Vec<String> = s.values.iter().map(|v| format!("{v:.9}")).collect();
            writeln!(
                w,
                "{},{},{}",
                s.index,
                vals.join(","),
                csv_fields(&s.outcome)
            )?;
        }
        Ok(())
    }

    /// Histograms of the stable positions, thresholds and windows, with the nominal
    /// values and the robust windows marked.
    pub fn figure(&self) -> Figure {
        let rw = self.robust_windows();
        let counts = self.counts();
        Figure::new(format!(
            "Process variation of \"{}\": {} devices",
            self.design.name,
            self.samples.len()
        ))
        .subtitle(format!(
            "{}; seed {}.\nTristable: {} of {}. Each panel: one histogram above the axis, the other below; dashed lines: the nominal device.",
            self.tolerances.distribution.meaning(),
            self.options.seed,
            counts
                .iter()
                .filter(|(st, _)| st.is_tristable())
                .map(|(_, k)| k)
                .sum::<usize>(),
            self.samples.len()
        ))
        .footer("dttm variation")
        .size(960.0, 200.0)
        .panel(self.histogram_panel(
            "stable position (\u{b5}m); down shown as \u{2212}D",
            &[
                (Quantity::UpUm, "up U", 1.0),
                (Quantity::DownUm, "down \u{2212}D", -1.0),
            ],
        ))
        .panel(self.histogram_panel(
            "switching threshold from center, whole-device force (\u{b5}N); down shown negated",
            &[
                (Quantity::ThresholdCenterUp, "center \u{2192} up", 1.0),
                (
                    Quantity::ThresholdCenterDown,
                    "center \u{2192} down, negated",
                    -1.0,
                ),
            ],
        ))
        .panel(self.window_panel(
            &rw,
            State::Up,
            State::Center,
            Quantity::UpCenterMin,
            Quantity::UpCenterMax,
        ))
        .panel(self.window_panel(
            &rw,
            State::Down,
            State::Center,
            Quantity::DownCenterMin,
            Quantity::DownCenterMax,
        ))
        .panel(self.histogram_panel(
            "return window width (\u{b5}N)",
            &[
                (Quantity::UpCenterWidth, "up \u{2192} center", 1.0),
                (Quantity::DownCenterWidth, "down \u{2192} center", 1.0),
            ],
        ))
    }

    /// A panel of histograms of one or two quantities (each value times its sign), the
    /// second mirrored below the axis, with the nominal device's values as rules.
    fn histogram_panel(&self, x_label: &str, qs: &[(Quantity, &str, f64)]) -> Panel {
        let sets: Vec<Vec<f64>> = qs
            .iter()
            .map(|(q, _, sign)| self.values(*q).iter().map(|v| v * sign).collect())
            .collect();
        let all: Vec<f64> = sets.iter().flatten().copied().collect();
        let mut p = Panel::new(x_label, "devices").legend(LegendPlace::Above);
        let (lo, hi) = all
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        if !(lo.is_finite() && hi.is_finite()) {
            return p;
        }
        let bins = 40usize;
        let width = if hi > lo {
            (hi - lo) / bins as f64
        } else {
            lo.abs().max(1.0) * 1e-3
        };
        // A mirrored histogram: the first quantity's bars up from zero, the second's
        // down, each in its own colour: two sets that coincide still read as two.
        let mut tallest = [0usize; 2];
        for (k, (((q, label, sign), set), colour)) in
            qs.iter().zip(&sets).zip(palette::CYCLE).enumerate()
        {
            let mut counts = vec![0usize; bins];
            for v in set {
                let i = (((v - lo) / width).floor() as usize).min(bins - 1);
                counts[i] += 1;
            }
            let down = k % 2 == 1;
            let t = &mut tallest[usize::from(down)];
            *t = (*t).max(counts.iter().copied().max().unwrap_or(0));
            let pts: Vec<(f64, f64)> = counts
                .iter()
                .enumerate()
                .filter(|(_, c)| **c > 0)
                .map(|(i, c)| {
                    let n = *c as f64;
                    (lo + (i as f64 + 0.5) * width, if down { -n } else { n })
                })
                .collect();
            let label = if qs.len() > 1 {
                format!("{label} ({})", if down { "below" } else { "above" })
            } else {
                label.to_string()
            };
            p = p.series(Series::bars(label, pts, width * 0.92, colour));
            if let Some(v) = self.nominal.as_ref().ok().and_then(|a| q.of(a)) {
                p = p.rule(Rule::vertical(v * sign, colour));
            }
        }
        let room = |n: usize| (n as f64 * 1.15).ceil().max(1.0);
        let lo_y = if qs.len() > 1 { -room(tallest[1]) } else { 0.0 };
        p.y_magnitude_labels()
            .y_whole_ticks()
            .y_range(lo_y, room(tallest[0]))
    }

    /// The histograms of a transition's window bounds, with its robust window.
    fn window_panel(
        &self,
        rw: &RobustWindows,
        from: State,
        to: State,
        qmin: Quantity,
        qmax: Quantity,
    ) -> Panel {
        let mut p = self.histogram_panel(
            &format!("{from} \u{2192} {to} window bounds, whole-device force (\u{b5}N)"),
            &[(qmin, "lower bound", 1.0), (qmax, "upper bound", 1.0)],
        );
        if let Some(w) = rw.get(from, to) {
            if let (Some(a), Some(b)) = (w.force_min_un, w.force_max_un) {
                if a < b {
                    p = p.band(Band::vertical(a, b, palette::GREEN).label("robust window"));
                } else {
                    p = p.rule(Rule::vertical(a, palette::RED).label("robust window EMPTY"));
                }
            }
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4).map(|_| Rng::for_sample(7, 3).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(
            Rng::for_sample(7, 3).next_u64(),
            Rng::for_sample(7, 4).next_u64()
        );
        let mut r = Rng::for_sample(1, 0);
        let z: Vec<f64> = (0..20000).map(|_| r.normal_truncated(4.0)).collect();
        let st = Stats::of(&z).unwrap();
        assert!(st.mean.abs() < 0.03 && (st.sd - 1.0).abs() < 0.03, "{st:?}");
        assert!(st.max <= 4.0 && st.min >= -4.0);
    }

    #[test]
    fn stats_percentiles() {
        let st = Stats::of(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert_eq!((st.min, st.p50, st.max, st.mean), (1.0, 3.0, 5.0, 3.0));
        assert!((st.p5 - 1.2).abs() < 1e-12);
        assert!(Stats::of(&[f64::NAN]).is_none());
    }
}
