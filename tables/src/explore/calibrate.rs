//! The parameters the paper leaves unknown, fitted to a real device (`dttm calibrate`).
//!
//! From measured stable positions (and optionally the center -> up and center -> down
//! thresholds) the fit moves one to three parameters of the design — by default the frame
//! arm `a_um` (the frame stiffness K5 of eq. (11)), and Young's modulus too when a force
//! is measured — to minimise the weighted squared residuals
//! `sum ((model - measured) / sigma)^2`, with `sigma` the measurement's standard
//! deviation (0.1 um for positions, 1 uN for forces unless told).
//!
//! The optimiser is Levenberg-Marquardt with a central finite-difference Jacobian in
//! scaled variables, steps clamped to each parameter's bounds (within its plausible range),
//! a trial point that is not tristable rejected like one that raises the cost. It spends
//! at most [`FitOptions::max_analyses`] device analyses (400 by default), which bounds
//! its time; a fit stopped there says it did not converge.
//!
//! It is hand-written rather than the `levenberg-marquardt` crate's (MINPACK on nalgebra)
//! for two things that crate does not do: bounds, and a trial point with no answer. The
//! crate's problem is unconstrained, and a residual it cannot have ends its minimisation
//! (`TerminationReason::User`); here a trial design outside its plausible range, or not
//! tristable, is a step refused and retried shorter. The fit of `--up-um 19.6e-6
//! --down-um=-19.7e-6` (metres given for um) needs that: it ends, after 20 iterations,
//! at the frame arm (14.86 um) beyond which the design is no longer tristable.
//!
//! **A commissioning record** ([`calibrate_record`], `dttm calibrate --record FILE`):
//! dttm-core's commissioning measures more than the two positions: the stable points,
//! the stiffness at each, the static threshold and the point of no return of each of
//! the four legs to and from center. The fit takes them all: positions relative to the
//! record's center (the sensor's offset is no property of the design), each leg's point
//! of no return against the model's unstable point on the leg's path (loading path from
//! center, return path into it), each threshold's magnitude against the model's extreme,
//! and each stiffness against the same secant on the model's curve (the span between the
//! rests under the commissioning's stiffness step either way). By default it fits the
//! over-etch and Young's modulus, the process's figures (the drawn geometry is the
//! design file's); `--fit` can add the frame arm `a_um`, whose effect on the positions
//! is close to the over-etch's, which then comes out far less certain. Positions alone do not depend on
//! Young's modulus; every force scales with it, and equally with the film thickness and
//! with the actuator's calibration (the record's forces are what the actuator was
//! commanded): the fitted modulus stands for all three.
//!
//! **Identifiability.** Before fitting, the Jacobian at the nominal design is examined
//! column by column, in the order the parameters were asked for: a parameter the
//! measurements do not depend on (Young's modulus from positions alone), or whose effect
//! is parallel to that of parameters already kept (`a_um` and `over_etch_um` from the two
//! positions of a symmetric design: both only scale |U| = |D|), or beyond the number of
//! measurements, is *fixed* at its nominal value, and the fit says so and why.

use super::params::{Param, Scalar};
use crate::analysis::{analyse_on_grid, default_range_um, Analysis, COARSE_GRID_STEP_UM};
use crate::design::Design;
use crate::force_model::{ForceModel, Model};
use crate::solver::CurvePoint;
use dttm_core::commissioning::Record;
use dttm_core::table::State;
use std::fmt::Write as _;

/// What was measured on the device. Positions in um (up positive, down negative);
/// thresholds as magnitudes in uN (whole device).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurements {
    /// The up stable position U, um (> 0).
    pub up_um: Option<f64>,
    /// The down stable position D, um (< 0).
    pub down_um: Option<f64>,
    /// The force that switches center -> up (max F on [C, u+]), uN.
    pub threshold_up_un: Option<f64>,
    /// The magnitude of the force that switches center -> down, uN.
    pub threshold_down_un: Option<f64>,
}

/// One kind of observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Observable {
    /// Up position, um.
    UpUm,
    /// Down position, um.
    DownUm,
    /// Center -> up threshold, uN.
    ThresholdUpUn,
    /// Center -> down threshold magnitude, uN.
    ThresholdDownUn,
    /// Up -> center threshold magnitude (min F on [u+, U], the return path), uN.
    ThresholdUpCenterUn,
    /// Down -> center threshold (max F on [D, u-], the return path), uN.
    ThresholdDownCenterUn,
    /// The point of no return of a leg, um: the unstable point on the leg's path.
    NoReturnUm(Leg),
    /// The stiffness at a stable point, uN/um: the secant between the rests under the
    /// stiffness step either way ([`FitOptions::stiffness_step_un`]).
    StiffnessUnPerUm(State),
}

/// A leg to or from center, as a commissioning measures it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Leg {
    /// Center -> up: the loading path's u+.
    CenterUp,
    /// Center -> down: the loading path's u-.
    CenterDown,
    /// Up -> center: the return path's u+.
    UpCenter,
    /// Down -> center: the return path's u-.
    DownCenter,
}

impl Observable {
    /// Name with unit.
    pub fn name(self) -> &'static str {
        match self {
            Observable::UpUm => "up position (um)",
            Observable::DownUm => "down position (um)",
            Observable::ThresholdUpUn => "center->up threshold (uN)",
            Observable::ThresholdDownUn => "center->down threshold, magnitude (uN)",
            Observable::ThresholdUpCenterUn => "up->center threshold, magnitude (uN)",
            Observable::ThresholdDownCenterUn => "down->center threshold (uN)",
            Observable::NoReturnUm(Leg::CenterUp) => "point of no return center->up (um)",
            Observable::NoReturnUm(Leg::CenterDown) => "point of no return center->down (um)",
            Observable::NoReturnUm(Leg::UpCenter) => "point of no return up->center (um)",
            Observable::NoReturnUm(Leg::DownCenter) => "point of no return down->center (um)",
            Observable::StiffnessUnPerUm(State::Down) => "stiffness at down (uN/um)",
            Observable::StiffnessUnPerUm(State::Center) => "stiffness at center (uN/um)",
            Observable::StiffnessUnPerUm(State::Up) => "stiffness at up (uN/um)",
        }
    }

    /// Its model value for a tristable analysis; `None` for a stiffness (it needs the
    /// model's curve, [`Evaluated`]).
    pub fn of(self, a: &Analysis) -> Option<f64> {
        let t = a.tristable?;
        Some(match self {
            Observable::UpUm => t.up_um,
            Observable::DownUm => t.down_um,
            Observable::ThresholdUpUn => t.max_center_high.force_un,
            Observable::ThresholdDownUn => -t.min_low_center.force_un,
            Observable::ThresholdUpCenterUn => -t.min_high_up.force_un,
            Observable::ThresholdDownCenterUn => t.max_down_low.force_un,
            Observable::NoReturnUm(Leg::CenterUp) => t.unstable_high_um,
            Observable::NoReturnUm(Leg::CenterDown) => t.unstable_low_um,
            Observable::NoReturnUm(Leg::UpCenter) => t.return_unstable_high_um,
            Observable::NoReturnUm(Leg::DownCenter) => t.return_unstable_low_um,
            Observable::StiffnessUnPerUm(_) => return None,
        })
    }

    /// Its model value for an evaluated design.
    fn value(self, e: &Evaluated) -> Option<f64> {
        match self {
            Observable::StiffnessUnPerUm(s) => e.secant_un_per_um.and_then(|k| {
                let v = match s {
                    State::Down => k[0],
                    State::Center => k[1],
                    State::Up => k[2],
                };
                v.is_finite().then_some(v)
            }),
            o => o.of(&e.analysis),
        }
    }

    fn is_force(self) -> bool {
        matches!(
            self,
            Observable::ThresholdUpUn
                | Observable::ThresholdDownUn
                | Observable::ThresholdUpCenterUn
                | Observable::ThresholdDownCenterUn
        )
    }

    fn unit(self) -> &'static str {
        match self {
            Observable::StiffnessUnPerUm(_) => "uN/um",
            o if o.is_force() => "uN",
            _ => "um",
        }
    }
}

/// A design's analysis and, when the fit needs them, the secant stiffnesses at its
/// stable points (down, center, up), uN/um.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluated {
    /// The analysis.
    pub analysis: Analysis,
    /// The secants ([`Observable::StiffnessUnPerUm`]); `None` when not asked for.
    pub secant_un_per_um: Option<[f64; 3]>,
}

/// The secant stiffness of `model` at its stable point `x0`: twice `step` over the span
/// between the rests under `+step` and `-step` (Newton from the tangent), uN/um; NaN
/// when a rest is not found.
fn secant_un_per_um(model: &Model, x0: f64, step: f64) -> f64 {
    let k0 = match model.at(x0) {
        Ok(p) => p.stiffness_un_per_um(),
        Err(_) => return f64::NAN,
    };
    if !(k0 > 0.0 && k0.is_finite()) {
        return f64::NAN;
    }
    let rest = |f: f64| -> Option<f64> {
        let mut x = x0 + f / k0;
        for _ in 0..40 {
            let p = model.at(x).ok()?;
            let k = p.stiffness_un_per_um();
            if !(k > 0.0 && k.is_finite()) {
                return None;
            }
            let dx = (p.force_un() - f) / k;
            x -= dx;
            if dx.abs() < 1e-10 {
                return Some(x);
            }
        }
        None
    };
    match (rest(step), rest(-step)) {
        (Some(hi), Some(lo)) if hi > lo => 2.0 * step / (hi - lo),
        _ => f64::NAN,
    }
}

impl Measurements {
    /// The observations given, with their values.
    pub fn observations(&self) -> Vec<(Observable, f64)> {
        [
            (Observable::UpUm, self.up_um),
            (Observable::DownUm, self.down_um),
            (Observable::ThresholdUpUn, self.threshold_up_un),
            (Observable::ThresholdDownUn, self.threshold_down_un),
        ]
        .into_iter()
        .filter_map(|(o, v)| v.map(|v| (o, v)))
        .collect()
    }

    /// Whether any force was measured.
    pub fn has_force(&self) -> bool {
        self.threshold_up_un.is_some() || self.threshold_down_un.is_some()
    }
}

/// How the fit is made.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// The parameters to fit, in order of priority; empty: `a_um`, plus
    /// `youngs_modulus_gpa` when a force is measured.
    pub params: Vec<Param>,
    /// Standard deviation of a position measurement, um.
    pub position_sd_um: f64,
    /// Standard deviation of a force measurement, uN.
    pub force_sd_un: f64,
    /// Standard deviation of a leg's point of no return, um (a one-sided bound: the leg
    /// from center turns short of the saddle, the one into center beyond it).
    pub no_return_sd_um: f64,
    /// Standard deviation of a stiffness, as a fraction of it.
    pub stiffness_sd_fraction: f64,
    /// The force of the commissioning's stiffness steps, uN; `None`: dttm-core's default,
    /// 5 % of the design's weakest threshold.
    pub stiffness_step_un: Option<f64>,
    /// Root search grid, um.
    pub grid_step_um: f64,
    /// Most Levenberg-Marquardt iterations.
    pub max_iterations: usize,
    /// Most device analyses (each one solves a whole force curve) the fit may spend,
    /// the nominal one and every Jacobian column included; when they are spent the fit
    /// stops where it is and says it did not converge. This bounds its time.
    pub max_analyses: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            params: Vec::new(),
            position_sd_um: 0.1,
            force_sd_un: 1.0,
            no_return_sd_um: 0.5,
            stiffness_sd_fraction: 0.02,
            stiffness_step_un: None,
            grid_step_um: COARSE_GRID_STEP_UM,
            max_iterations: 100,
            max_analyses: 400,
        }
    }
}

/// A fitted parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FittedParam {
    /// Which.
    pub param: Param,
    /// The design's value.
    pub nominal: f64,
    /// The fitted value.
    pub value: f64,
    /// Its standard deviation from the measurement standard deviations (linearised).
    pub sd: Option<f64>,
    /// The bounds it was kept within.
    pub bounds: (f64, f64),
}

impl FittedParam {
    /// Whether it ended on a bound (the data would move it further).
    pub fn at_bound(&self) -> bool {
        let span = self.bounds.1 - self.bounds.0;
        (self.value - self.bounds.0).abs() < 1e-9 * span
            || (self.value - self.bounds.1).abs() < 1e-9 * span
    }
}

/// A parameter asked for but held at its nominal value.
#[derive(Debug, Clone, PartialEq)]
pub struct FixedParam {
    /// Which.
    pub param: Param,
    /// The value it is held at.
    pub value: f64,
    /// Why it could not be fitted.
    pub why: String,
}

/// One measurement against the fitted model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Residual {
    /// What.
    pub observable: Observable,
    /// Measured value.
    pub measured: f64,
    /// The fitted model's value.
    pub model: f64,
    /// The nominal design's value.
    pub nominal: f64,
    /// Its standard deviation.
    pub sigma: f64,
}

impl Residual {
    /// Model minus measured.
    pub fn residual(&self) -> f64 {
        self.model - self.measured
    }
}

/// The outcome of a calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// The fitted design (named `<name>-calibrated`).
    pub design: Design,
    /// The parameters fitted.
    pub fitted: Vec<FittedParam>,
    /// The parameters held, and why.
    pub fixed: Vec<FixedParam>,
    /// Every measurement against the fitted model.
    pub residuals: Vec<Residual>,
    /// Weighted sum of squared residuals.
    pub cost: f64,
    /// Levenberg-Marquardt iterations used.
    pub iterations: usize,
    /// Whether the optimiser met its stopping test (not the iteration limit).
    pub converged: bool,
    /// The fitted design's analysis.
    pub analysis: Analysis,
    /// What the summary must say about how the measurements were taken (a record's
    /// positions relative to its center, the stiffness step).
    pub notes: Vec<String>,
}

/// Why a calibration could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrateError {
    /// Bad input: no measurement, a position of the wrong sign, a parameter that does
    /// not apply.
    #[error("{0}")]
    Input(String),
    /// The starting design is not tristable or does not solve.
    #[error("{0}")]
    Start(String),
    /// Nothing can be fitted (every parameter was fixed).
    #[error("no parameter can be fitted from these measurements: {}", fixed_list(.0))]
    NotIdentifiable(Vec<FixedParam>),
    /// The best fit leaves a residual the measurement uncertainty cannot explain
    /// ([`MAX_RESIDUAL_SD`]): why (with the likely cause when the numbers look like
    /// another unit), and the fit.
    #[error("{why}")]
    Unexplained {
        /// Why, in words.
        why: String,
        /// The fit that was refused.
        fit: Box<Fit>,
    },
}

/// The fixed parameters and why: `a_um (why); ...`.
fn fixed_list(fixed: &[FixedParam]) -> String {
    let parts: Vec<String> = fixed
        .iter()
        .map(|x| format!("{} ({})", x.param, x.why))
        .collect();
    parts.join("; ")
}

/// The bounds a parameter is fitted within: lengths from a tenth to ten times nominal,
/// angles within ±44 deg, the over-etch from 0 to just under half the narrowest width,
/// E from 50 to 400 GPa, gamma in (0.5, 0.95), K_Theta in (0.5, 5).
pub fn default_bounds(p: &Param, design: &Design) -> (f64, f64) {
    let v = p.get(design);
    match p {
        Param::Scalar(Scalar::YoungsModulusGpa) => (50.0, 400.0),
        Param::Scalar(Scalar::OverEtchUm) => {
            let narrowest = [&design.upper, &design.lower]
                .iter()
                .flat_map(|g| [g.wc_um, g.ws_um, g.wf_um])
                .fold(f64::INFINITY, f64::min);
            (0.0, 0.45 * narrowest)
        }
        Param::Scalar(Scalar::Gamma) => (0.5, 0.95),
        Param::Scalar(Scalar::KTheta) => (0.5, 5.0),
        Param::Scalar(Scalar::FilmThicknessUm) => (v / 10.0, v * 10.0),
        Param::Part { key, .. } if key.ends_with("_deg") => (-44.0, 44.0),
        Param::Part { key, .. } if *key == "ln_um" => {
            (v - 10.0 * v.abs().max(1.0), v + 10.0 * v.abs().max(1.0))
        }
        Param::Part { .. } => (v / 10.0, v * 10.0),
    }
}

/// [`default_bounds`] within the key's plausible range ([`crate::design::KEY_RANGES`]), so
/// that every trial design is one the design file could hold.
fn bounds_in_range(p: &Param, design: &Design) -> (f64, f64) {
    let (lo, hi) = default_bounds(p, design);
    match crate::design::key_range(&p.dotted()) {
        Some(r) if lo.max(r.min) <= hi.min(r.max) => (lo.max(r.min), hi.min(r.max)),
        _ => (lo, hi),
    }
}

/// Evaluates the observables of a design, `Err` when it is not tristable or fails.
struct Problem<'a> {
    design: &'a Design,
    params: Vec<Param>,
    bounds: Vec<(f64, f64)>,
    scale: Vec<f64>,
    obs: Vec<(Observable, f64, f64)>, // observable, measured, sigma
    grid_step_um: f64,
    /// The stiffness step, uN, when a stiffness is observed.
    stiffness_step_un: Option<f64>,
    /// Analyses made so far (shared by every problem of one fit) and how many may be.
    spent: &'a std::cell::Cell<usize>,
    budget: usize,
}

impl Problem<'_> {
    /// Whether the fit's analyses are spent.
    fn exhausted(&self) -> bool {
        self.spent.get() >= self.budget
    }

    fn design_at(&self, p: &[f64]) -> Result<Design, String> {
        let mut d = self.design.clone();
        for (param, v) in self.params.iter().zip(p) {
            param.set(&mut d, *v);
        }
        d.validate().map_err(|(k, r)| format!("{k}: {r}"))?;
        Ok(d)
    }

    /// The analysis of the design at `p`, counted against the budget.
    fn analyse(&self, p: &[f64]) -> Result<(Design, Evaluated), String> {
        if self.exhausted() {
            return Err(format!(
                "the fit's {} device analyses are spent",
                self.budget
            ));
        }
        self.spent.set(self.spent.get() + 1);
        self.evaluate(p)
    }

    /// The analysis of the design at `p`, not counted (the fitted design's own).
    fn evaluate(&self, p: &[f64]) -> Result<(Design, Evaluated), String> {
        let d = self.design_at(p)?;
        let device = Model::new(&d); // the model the design names
        let a = analyse_on_grid(&device, default_range_um(&device), self.grid_step_um)
            .map_err(|e| e.to_string())?;
        let Some(t) = a.tristable else {
            return Err(format!(
                "not tristable: {}",
                a.not_tristable_because.as_deref().unwrap_or("")
            ));
        };
        let secant_un_per_um = self.stiffness_step_un.map(|step| {
            [t.down_um, t.center_um, t.up_um].map(|x| secant_un_per_um(&device, x, step))
        });
        let e = Evaluated {
            analysis: a,
            secant_un_per_um,
        };
        if let Some((o, _, _)) = self.obs.iter().find(|(o, _, _)| o.value(&e).is_none()) {
            return Err(format!("the model has no {}", o.name()));
        }
        Ok((d, e))
    }

    /// Weighted residuals.
    fn residuals(&self, p: &[f64]) -> Result<Vec<f64>, String> {
        let (_, e) = self.analyse(p)?;
        Ok(self
            .obs
            .iter()
            .map(|(o, m, s)| (o.value(&e).unwrap_or(f64::NAN) - m) / s)
            .collect())
    }

    /// Jacobian of the weighted residuals in scaled variables (per unit of `scale`).
    fn jacobian(&self, p: &[f64]) -> Result<Vec<Vec<f64>>, String> {
        let mut cols = Vec::with_capacity(p.len());
        for i in 0..p.len() {
            let h = 1e-3 * self.scale[i];
            let (lo, hi) = self.bounds[i];
            let (a, b) = ((p[i] - h).max(lo), (p[i] + h).min(hi));
            let at = |v: f64| {
                let mut q = p.to_vec();
                q[i] = v;
                self.residuals(&q)
            };
            let col = match (at(a), at(b)) {
                (Ok(ra), Ok(rb)) => diff(&ra, &rb, (b - a) / self.scale[i]),
                (Err(_), Ok(rb)) => diff(&self.residuals(p)?, &rb, (b - p[i]) / self.scale[i]),
                (Ok(ra), Err(_)) => diff(&ra, &self.residuals(p)?, (p[i] - a) / self.scale[i]),
                (Err(e), Err(_)) => return Err(e),
            };
            cols.push(col);
        }
        Ok(cols)
    }
}

fn diff(a: &[f64], b: &[f64], h: f64) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| (y - x) / h).collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Solves the small dense system `a x = b` (Gaussian elimination, partial pivoting).
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for c in 0..n {
        let piv = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[piv][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, piv);
        b.swap(c, piv);
        let (top, rest) = a.split_at_mut(c + 1);
        let pivot_row = &top[c];
        for (r, row) in rest.iter_mut().enumerate() {
            let f = row[c] / pivot_row[c];
            for (x, p) in row[c..].iter_mut().zip(&pivot_row[c..]) {
                *x -= f * p;
            }
            b[c + 1 + r] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Fits the design's unknown parameters to the measurements (see the module docs).
pub fn calibrate(
    design: &Design,
    m: &Measurements,
    opts: &FitOptions,
) -> Result<Fit, CalibrateError> {
    let given = checked_observations(m, opts)?;
    let params = chosen_params(design, default_params(m.has_force()), opts)?;
    let obs: Vec<(Observable, f64, f64)> = given
        .iter()
        .map(|&(o, v)| {
            let s = if o.is_force() {
                opts.force_sd_un
            } else {
                opts.position_sd_um
            };
            (o, v, s)
        })
        .collect();
    fit(design, params, obs, None, Vec::new(), opts)
}

/// The fit of `params` to the observations `obs` (observable, measured, sigma), with the
/// stiffness step when a stiffness is observed; `notes` go into the summary.
fn fit(
    design: &Design,
    params: Vec<Param>,
    obs: Vec<(Observable, f64, f64)>,
    stiffness_step_un: Option<f64>,
    notes: Vec<String>,
    opts: &FitOptions,
) -> Result<Fit, CalibrateError> {
    let bounds: Vec<(f64, f64)> = params.iter().map(|p| bounds_in_range(p, design)).collect();
    let start: Vec<f64> = params
        .iter()
        .zip(&bounds)
        .map(|(p, (lo, hi))| p.get(design).clamp(*lo, *hi))
        .collect();
    let scale: Vec<f64> = params
        .iter()
        .zip(&bounds)
        .zip(&start)
        .map(|((_, (lo, hi)), v)| (0.1 * v.abs()).max(0.01 * (hi - lo)))
        .collect();
    let spent = std::cell::Cell::new(0);
    let all = Problem {
        design,
        params: params.clone(),
        bounds: bounds.clone(),
        scale: scale.clone(),
        obs: obs.clone(),
        grid_step_um: opts.grid_step_um,
        stiffness_step_un,
        spent: &spent,
        budget: opts.max_analyses,
    };
    let (_, nominal_analysis) = all.analyse(&start).map_err(|e| {
        CalibrateError::Start(format!(
            "the starting design \"{}\" cannot be fitted from: {e}",
            design.name
        ))
    })?;

    // Identifiability: keep a parameter only when its column adds a direction.
    let cols = all.jacobian(&start).map_err(CalibrateError::Start)?;
    let (kept, fixed) = identifiable(&cols, &params, &start, obs.len());
    if kept.is_empty() {
        return Err(CalibrateError::NotIdentifiable(fixed));
    }
    // The design with the fixed parameters at their (clamped) start values.
    let mut base = design.clone();
    for f in &fixed {
        f.param.set(&mut base, f.value);
    }
    let prob = Problem {
        design: &base,
        params: kept.iter().map(|&i| params[i]).collect(),
        bounds: kept.iter().map(|&i| bounds[i]).collect(),
        scale: kept.iter().map(|&i| scale[i]).collect(),
        obs: obs.clone(),
        grid_step_um: opts.grid_step_um,
        stiffness_step_un,
        spent: &spent,
        budget: opts.max_analyses,
    };
    let p0: Vec<f64> = kept.iter().map(|&i| start[i]).collect();
    let Descent {
        p,
        cost,
        jac,
        iterations,
        converged,
    } = levenberg_marquardt(&prob, p0, opts.max_iterations)?;
    let n = p.len();
    let (mut fitted_design, evaluated) = prob.evaluate(&p).map_err(CalibrateError::Start)?;
    fitted_design.name = format!("{}-calibrated", design.name);
    let sds = linearised_sds(&jac, &prob.scale);
    let fitted = (0..n)
        .map(|i| FittedParam {
            param: prob.params[i],
            nominal: prob.params[i].get(design),
            value: p[i],
            sd: sds[i],
            bounds: prob.bounds[i],
        })
        .collect();
    let residuals = obs
        .iter()
        .map(|&(o, measured, sigma)| Residual {
            observable: o,
            measured,
            model: o.value(&evaluated).unwrap_or(f64::NAN),
            nominal: o.value(&nominal_analysis).unwrap_or(f64::NAN),
            sigma,
        })
        .collect();
    let fit = Fit {
        design: fitted_design,
        fitted,
        fixed,
        residuals,
        cost,
        iterations,
        converged,
        analysis: evaluated.analysis,
        notes,
    };
    match fit.unexplained() {
        Some(why) => Err(CalibrateError::Unexplained {
            why,
            fit: Box::new(fit),
        }),
        None => Ok(fit),
    }
}

/// Fits the design to a commissioning record (see the module docs): the design's
/// over-etch and Young's modulus unless [`FitOptions::params`] names others. Refused ([`CalibrateError::Input`]) for a record that is not a tristable
/// device's, one measured against the tables of another design (its
/// `table_fingerprint` is not the design's [`Design::fingerprint`]), or a standard
/// deviation that is not positive.
pub fn calibrate_record(
    design: &Design,
    record: &Record,
    opts: &FitOptions,
) -> Result<Fit, CalibrateError> {
    if !record.is_valid() {
        return Err(CalibrateError::Input(
            "the record's figures are not a tristable device's (not finite, out of the order D < u- < C < u+ < U, a stiffness not positive or a threshold of the wrong sign)".into(),
        ));
    }
    if record.table_fingerprint != design.fingerprint() {
        return Err(CalibrateError::Input(format!(
            "the record was measured against tables of fingerprint {:016x}, not those of \"{}\" ({:016x}): give the design its tables were made from (--design)",
            record.table_fingerprint,
            design.name,
            design.fingerprint()
        )));
    }
    for (what, v) in [
        ("--position-sd-um", opts.position_sd_um),
        ("--force-sd-un", opts.force_sd_un),
        ("--no-return-sd-um", opts.no_return_sd_um),
        ("--stiffness-sd-pct", opts.stiffness_sd_fraction),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(CalibrateError::Input(format!(
                "{what}: a measurement standard deviation must be positive, found {v}"
            )));
        }
    }
    let step = match opts.stiffness_step_un {
        Some(f) if f.is_finite() && f > 0.0 => f,
        Some(f) => {
            return Err(CalibrateError::Input(format!(
                "--stiffness-step-un: the stiffness step must be a positive force, found {f}"
            )))
        }
        None => default_stiffness_step_un(design, opts.grid_step_um)?,
    };
    let c = f64::from(record.stable_um.center);
    let pos = |x: f32| f64::from(x) - c;
    let mag = |f: f32| f64::from(f).abs();
    let (ps, fs, ns) = (opts.position_sd_um, opts.force_sd_un, opts.no_return_sd_um);
    let t = &record.threshold_un;
    let p = &record.point_of_no_return_um;
    let k = &record.stiffness_un_per_um;
    let ks = |v: f32| (f64::from(v), opts.stiffness_sd_fraction * f64::from(v));
    let mut obs = vec![
        (Observable::UpUm, pos(record.stable_um.up), ps),
        (Observable::DownUm, pos(record.stable_um.down), ps),
        (Observable::ThresholdUpUn, mag(t.center_up), fs),
        (Observable::ThresholdDownUn, mag(t.center_down), fs),
        (Observable::ThresholdUpCenterUn, mag(t.up_center), fs),
        (Observable::ThresholdDownCenterUn, mag(t.down_center), fs),
        (Observable::NoReturnUm(Leg::CenterUp), pos(p.center_up), ns),
        (
            Observable::NoReturnUm(Leg::CenterDown),
            pos(p.center_down),
            ns,
        ),
        (Observable::NoReturnUm(Leg::UpCenter), pos(p.up_center), ns),
        (
            Observable::NoReturnUm(Leg::DownCenter),
            pos(p.down_center),
            ns,
        ),
    ];
    for (st, v) in [
        (State::Down, k.down),
        (State::Center, k.center),
        (State::Up, k.up),
    ] {
        let (v, sd) = ks(v);
        obs.push((Observable::StiffnessUnPerUm(st), v, sd));
    }
    let defaults = vec![
        Param::Scalar(Scalar::OverEtchUm),
        Param::Scalar(Scalar::YoungsModulusGpa),
    ];
    let params = chosen_params(design, defaults, opts)?;
    let notes = vec![
        format!(
            "positions relative to the record's center, {c:+.4} um in the sensor's frame (an offset is no property of the design)"
        ),
        format!(
            "stiffness: the secant between the rests under +/-{step:.4} uN (the commissioning's stiffness step), on the model's curve as on the device"
        ),
        "forces as the actuator was commanded: a fitted Young's modulus also stands for the film thickness and the actuator's calibration, which scale every force alike".into(),
    ];
    fit(design, params, obs, Some(step), notes, opts)
}

/// dttm-core's default stiffness step for the design's tables
/// (`CommissionConfig::default_for`): 5 % of the weakest of the design's four thresholds.
fn default_stiffness_step_un(design: &Design, grid_step_um: f64) -> Result<f64, CalibrateError> {
    let device = Model::new(design);
    let a = analyse_on_grid(&device, default_range_um(&device), grid_step_um)
        .map_err(|e| CalibrateError::Start(e.to_string()))?;
    let t = a.tristable.ok_or_else(|| {
        CalibrateError::Start(format!(
            "the starting design \"{}\" is not tristable: {}",
            design.name,
            a.not_tristable_because.as_deref().unwrap_or("")
        ))
    })?;
    let weakest = [
        t.max_down_low.force_un,
        t.min_low_center.force_un,
        t.max_center_high.force_un,
        t.min_high_up.force_un,
    ]
    .into_iter()
    .map(f64::abs)
    .filter(|f| f.is_finite() && *f > 0.0)
    .fold(f64::INFINITY, f64::min);
    if weakest.is_finite() {
        Ok(0.05 * weakest)
    } else {
        Err(CalibrateError::Start(
            "the starting design has no finite threshold for the stiffness step".into(),
        ))
    }
}

/// The measurements given, each finite and of the right sign, with positive standard
/// deviations.
fn checked_observations(
    m: &Measurements,
    opts: &FitOptions,
) -> Result<Vec<(Observable, f64)>, CalibrateError> {
    let given = m.observations();
    if given.is_empty() {
        return Err(CalibrateError::Input(
            "no measurement given: at least one of the up or down position".into(),
        ));
    }
    for (o, v) in &given {
        if !v.is_finite() {
            return Err(CalibrateError::Input(format!(
                "the measured {} is not a finite number",
                o.name()
            )));
        }
    }
    if m.up_um.is_some_and(|v| v <= 0.0) {
        return Err(CalibrateError::Input(
            "the up position must be positive (um above the center)".into(),
        ));
    }
    if m.down_um.is_some_and(|v| v >= 0.0) {
        return Err(CalibrateError::Input(
            "the down position must be negative (um below the center)".into(),
        ));
    }
    for s in [opts.position_sd_um, opts.force_sd_un] {
        if !(s.is_finite() && s > 0.0) {
            return Err(CalibrateError::Input(format!(
                "a measurement standard deviation must be positive, found {s}"
            )));
        }
    }
    Ok(given)
}

/// The default parameters of positions and thresholds: `a_um`, and `youngs_modulus_gpa`
/// when a force is measured.
fn default_params(has_force: bool) -> Vec<Param> {
    let mut params = vec![Param::parse("a_um").expect("known")];
    if has_force {
        params.push(Param::Scalar(Scalar::YoungsModulusGpa));
    }
    params
}

/// The parameters to fit: those asked for (at most 3, each once, each applying to the
/// design), or by default `defaults`.
fn chosen_params(
    design: &Design,
    defaults: Vec<Param>,
    opts: &FitOptions,
) -> Result<Vec<Param>, CalibrateError> {
    let mut params = opts.params.clone();
    if params.is_empty() {
        params = defaults;
    }
    if params.len() > 3 {
        return Err(CalibrateError::Input(format!(
            "at most 3 parameters can be fitted, {} were asked for",
            params.len()
        )));
    }
    for (i, p) in params.iter().enumerate() {
        p.applies_to(design).map_err(CalibrateError::Input)?;
        if params[..i].contains(p) {
            return Err(CalibrateError::Input(format!("{p} is asked for twice")));
        }
    }
    Ok(params)
}

/// Which parameters the measurements identify: a parameter is kept when its Jacobian
/// column (`cols`, in scaled variables) adds a direction to those of the ones kept before
/// it; the others are fixed at their start values, with the reason.
fn identifiable(
    cols: &[Vec<f64>],
    params: &[Param],
    start: &[f64],
    n_obs: usize,
) -> (Vec<usize>, Vec<FixedParam>) {
    let biggest = cols.iter().map(|c| dot(c, c).sqrt()).fold(0.0f64, f64::max);
    let mut basis: Vec<Vec<f64>> = Vec::new();
    let mut kept: Vec<usize> = Vec::new();
    let mut fixed = Vec::new();
    for (i, c) in cols.iter().enumerate() {
        let norm = dot(c, c).sqrt();
        // A change of the parameter by its scale (a tenth of its value) that moves the
        // measurements by less than a thousandth of their sigma carries no information.
        let why = if norm <= 1e-6 * biggest || norm < 1e-3 {
            Some(format!(
                "the measurements do not depend on it{}",
                if matches!(params[i], Param::Scalar(Scalar::YoungsModulusGpa)) {
                    " (positions do not depend on E: measure a force)"
                } else {
                    ""
                }
            ))
        } else if kept.len() >= n_obs {
            Some(format!(
                "more parameters than measurements ({} measured)",
                n_obs
            ))
        } else {
            let mut r = c.clone();
            for b in &basis {
                let k = dot(&r, b);
                for (x, y) in r.iter_mut().zip(b) {
                    *x -= k * y;
                }
            }
            let left = dot(&r, &r).sqrt();
            if left < 0.02 * norm {
                let names: Vec<String> = kept.iter().map(|&k| params[k].to_string()).collect();
                Some(format!(
                    "its effect on these measurements is that of {} (they move together): not identifiable",
                    names.join(" and ")
                ))
            } else {
                basis.push(r.iter().map(|x| x / left).collect());
                kept.push(i);
                None
            }
        };
        if let Some(why) = why {
            fixed.push(FixedParam {
                param: params[i],
                value: start[i],
                why,
            });
        }
    }
    (kept, fixed)
}

/// Where a Levenberg-Marquardt descent ended.
struct Descent {
    /// The parameters.
    p: Vec<f64>,
    /// The weighted sum of squares there.
    cost: f64,
    /// The Jacobian (columns, scaled variables) at the last accepted point.
    jac: Vec<Vec<f64>>,
    /// Iterations made.
    iterations: usize,
    /// Whether it converged (rather than ran out of iterations or analyses).
    converged: bool,
}

/// Levenberg-Marquardt on the problem's weighted residuals from `p`, within the bounds
/// (a parameter on a bound that the descent pushes outward is held for that step).
fn levenberg_marquardt(
    prob: &Problem,
    mut p: Vec<f64>,
    max_iterations: usize,
) -> Result<Descent, CalibrateError> {
    let mut r = prob.residuals(&p).map_err(CalibrateError::Start)?;
    let mut cost = dot(&r, &r);
    let mut lambda = 1e-3;
    let mut converged = false;
    let mut iterations = 0;
    let n = p.len();
    let mut jac = prob.jacobian(&p).map_err(CalibrateError::Start)?;
    while iterations < max_iterations && !prob.exhausted() {
        iterations += 1;
        // Normal equations in scaled variables.
        let a: Vec<Vec<f64>> = (0..n)
            .map(|i| (0..n).map(|j| dot(&jac[i], &jac[j])).collect())
            .collect();
        let g: Vec<f64> = (0..n).map(|i| dot(&jac[i], &r)).collect();
        if cost < 1e-20 || g.iter().all(|x| x.abs() < 1e-12) {
            converged = true;
            break;
        }
        // Active set: a parameter on a bound that the descent direction pushes outward is
        // held for this step; the others move.
        let free: Vec<usize> = (0..n)
            .filter(|&i| {
                let (lo, hi) = prob.bounds[i];
                !((p[i] <= lo && g[i] > 0.0) || (p[i] >= hi && g[i] < 0.0))
            })
            .collect();
        if free.is_empty() {
            converged = true;
            break;
        }
        let mut accepted = false;
        let mut small_step = false;
        while lambda < 1e12 && !prob.exhausted() {
            let damped: Vec<Vec<f64>> = free
                .iter()
                .map(|&i| {
                    free.iter()
                        .map(|&j| {
                            if i == j {
                                a[i][j] * (1.0 + lambda) + 1e-12
                            } else {
                                a[i][j]
                            }
                        })
                        .collect()
                })
                .collect();
            let Some(sub) = solve(damped, free.iter().map(|&i| -g[i]).collect()) else {
                lambda *= 10.0;
                continue;
            };
            let mut step = vec![0.0; n];
            for (k, &i) in free.iter().enumerate() {
                step[i] = sub[k];
            }
            let trial: Vec<f64> = (0..n)
                .map(|i| (p[i] + step[i] * prob.scale[i]).clamp(prob.bounds[i].0, prob.bounds[i].1))
                .collect();
            let moved = (0..n)
                .map(|i| ((trial[i] - p[i]) / prob.scale[i]).abs())
                .fold(0.0f64, f64::max);
            if moved < 1e-9 {
                small_step = true;
                break;
            }
            match prob.residuals(&trial) {
                Ok(rt) if dot(&rt, &rt) < cost => {
                    let new_cost = dot(&rt, &rt);
                    let gain = cost - new_cost;
                    p = trial;
                    r = rt;
                    cost = new_cost;
                    lambda = (lambda / 3.0).max(1e-9);
                    accepted = true;
                    small_step = moved < 1e-7 || gain < 1e-14 * cost.max(1e-300);
                    break;
                }
                _ => lambda *= 4.0,
            }
        }
        if prob.exhausted() {
            break; // not converged: the budget of analyses is spent
        }
        if small_step || !accepted {
            converged = true;
            break;
        }
        jac = match prob.jacobian(&p) {
            Ok(j) => j,
            Err(_) if prob.exhausted() => break,
            Err(e) => return Err(CalibrateError::Start(e)),
        };
    }
    Ok(Descent {
        p,
        cost,
        jac,
        iterations,
        converged,
    })
}

/// Linearised standard deviations of the parameters, from (J^T J)^-1 in scaled
/// variables; `None` where it is not positive.
fn linearised_sds(jac: &[Vec<f64>], scale: &[f64]) -> Vec<Option<f64>> {
    let n = jac.len();
    let a: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| dot(&jac[i], &jac[j])).collect())
        .collect();
    (0..n)
        .map(|i| {
            let mut e = vec![0.0; n];
            e[i] = 1.0;
            solve(a.clone(), e)
                .map(|col| col[i])
                .filter(|v| *v > 0.0)
                .map(|v| v.sqrt() * scale[i])
        })
        .collect()
}

/// Largest residual, in measurement standard deviations, that a calibration accepts: a
/// fit that leaves more does not explain the measurements (with normal errors a residual
/// beyond 5 sd has odds of about 1 in 1.7 million).
pub const MAX_RESIDUAL_SD: f64 = 5.0;

/// The unit a value was likely given in, when it is about `10^p` times the design's value
/// in the unit asked for (um or uN), `p` at least 2 away from 0; and `p`.
fn likely_unit(observable: Observable, measured: f64, model: f64) -> Option<(&'static str, i32)> {
    let ratio = (measured / model).abs();
    if !(ratio.is_finite() && ratio > 0.0) {
        return None;
    }
    let p = ratio.log10().round() as i32;
    let unit = match (observable.is_force(), p) {
        (false, -7..=-5) => "metres",
        (false, -4..=-2) => "millimetres",
        (false, 2..=3) => "nanometres",
        (false, 4..=5) => "angstroms",
        (false, 6..=7) => "picometres",
        (true, -7..=-5) => "newtons",
        (true, -4..=-2) => "millinewtons",
        (true, 2..=4) => "nanonewtons",
        (true, 5..=7) => "piconewtons",
        _ => return None,
    };
    Some((unit, p))
}

/// A number as a person reads it in a message: `1.96e-5`, not `0.0000196`.
fn readable(v: f64) -> String {
    if v != 0.0 && !(1e-3..1e5).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

impl Fit {
    /// Why the fit does not explain the measurements (a residual beyond
    /// [`MAX_RESIDUAL_SD`] standard deviations), naming the unit the numbers look like
    /// they were given in when they are powers of ten off the design's; `None` when it
    /// explains them.
    pub fn unexplained(&self) -> Option<String> {
        let worst: Vec<&Residual> = self
            .residuals
            .iter()
            .filter(|r| {
                let sds = (r.residual() / r.sigma).abs();
                sds.is_nan() || sds > MAX_RESIDUAL_SD
            })
            .collect();
        if worst.is_empty() {
            return None;
        }
        let unit = |r: &Residual| r.observable.unit();
        let each: Vec<String> = worst
            .iter()
            .map(|r| {
                format!(
                    "{} measured {}, fitted {:+.4}: {:.0} standard deviations of {} {} off",
                    r.observable.name(),
                    readable(r.measured),
                    r.model,
                    (r.residual() / r.sigma).abs(),
                    r.sigma,
                    unit(r)
                )
            })
            .collect();
        let mut s = format!(
            "the best fit leaves residuals the stated measurement uncertainty cannot explain \
             (at most {MAX_RESIDUAL_SD} standard deviations are accepted): {}",
            each.join("; ")
        );
        let hints: Vec<String> = worst
            .iter()
            .filter_map(|r| {
                likely_unit(r.observable, r.measured, r.nominal).map(|(u, p)| {
                    format!(
                        "{} {} is about 1e{p} times the design's {:+.4}: it looks like {u} \
                         given for {}",
                        r.observable.name(),
                        readable(r.measured),
                        r.nominal,
                        unit(r)
                    )
                })
            })
            .collect();
        if hints.is_empty() {
            s.push_str(
                ". The parameters fitted cannot reach these values: check the measurements \
                 and their units, fit other parameters (--fit), or give the real \
                 uncertainty (--position-sd-um, --force-sd-un)",
            );
        } else {
            s.push_str(&format!(". Likely cause: {}", hints.join("; ")));
        }
        Some(s)
    }
}

impl Fit {
    /// The person's summary.
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "Calibration of \"{}\": {} parameter(s) fitted to {} measurement(s), {} ({} iterations)",
            self.design.name.trim_end_matches("-calibrated"),
            self.fitted.len(),
            self.residuals.len(),
            if self.converged {
                "converged"
            } else {
                "NOT converged (iteration or analysis limit)"
            },
            self.iterations
        );
        let _ = writeln!(s, "Fitted:");
        for f in &self.fitted {
            let _ = writeln!(
                s,
                "  {:<20} {:>11.5} {:<4} (nominal {}, \u{b1}{} 1 sd from the measurement sds; bounds {} .. {}){}",
                f.param.to_string(),
                f.value,
                f.param.unit(),
                f.nominal,
                f.sd.map(|v| format!("{v:.3}")).unwrap_or_else(|| "?".into()),
                f.bounds.0,
                f.bounds.1,
                if f.at_bound() {
                    "  AT A BOUND: the data would move it further"
                } else {
                    ""
                }
            );
        }
        if !self.fixed.is_empty() {
            let _ = writeln!(s, "Fixed (not fitted):");
            for f in &self.fixed {
                let _ = writeln!(
                    s,
                    "  {:<20} {:>11.5} {:<4} {}",
                    f.param.to_string(),
                    f.value,
                    f.param.unit(),
                    f.why
                );
            }
        }
        for n in &self.notes {
            let _ = writeln!(s, "Note: {n}");
        }
        let _ = writeln!(s, "Residuals (model - measured):");
        let _ = writeln!(
            s,
            "  {:<40} {:>10} {:>10} {:>10} {:>10} {:>8}",
            "measurement", "measured", "nominal", "fitted", "residual", "/sigma"
        );
        for r in &self.residuals {
            let _ = writeln!(
                s,
                "  {:<40} {:>+10.4} {:>+10.4} {:>+10.4} {:>+10.4} {:>+8.3}",
                r.observable.name(),
                r.measured,
                r.nominal,
                r.model,
                r.residual(),
                r.residual() / r.sigma
            );
        }
        let rms = (self
            .residuals
            .iter()
            .map(|r| r.residual().powi(2))
            .sum::<f64>()
            / self.residuals.len().max(1) as f64)
            .sqrt();
        let _ = writeln!(
            s,
            "  weighted sum of squares {:.4e}; rms residual {rms:.4}",
            self.cost
        );
        if let Some(t) = self.analysis.tristable {
            let _ = writeln!(
                s,
                "Fitted device: stable at {:+.3} / 0 / {:+.3} um, unstable at {:+.3} / {:+.3} um, center->up threshold {:+.3} uN",
                t.down_um, t.up_um, t.unstable_low_um, t.unstable_high_um, t.max_center_high.force_un
            );
        }
        s
    }

    /// The fitted design as a design file, with a header saying how it was made.
    pub fn design_file(&self) -> String {
        let mut s = String::from("# Calibrated by `dttm calibrate`.\n");
        for r in &self.residuals {
            let _ = writeln!(
                s,
                "# measured {} = {} (fitted model {:.4})",
                r.observable.name(),
                r.measured,
                r.model
            );
        }
        for f in &self.fitted {
            let _ = writeln!(s, "# fitted {} = {} (was {})", f.param, f.value, f.nominal);
        }
        for f in &self.fixed {
            let _ = writeln!(s, "# held {} = {}: {}", f.param, f.value, f.why);
        }
        s.push_str(&self.design.to_toml());
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_systems_solve() {
        let x = solve(vec![vec![2.0, 1.0], vec![1.0, 3.0]], vec![3.0, 5.0]).unwrap();
        assert!((x[0] - 0.8).abs() < 1e-12 && (x[1] - 1.4).abs() < 1e-12);
        assert!(solve(vec![vec![0.0, 0.0], vec![0.0, 0.0]], vec![1.0, 1.0]).is_none());
    }

    /// A perfect record of `truth` (its own analysis and secants), every position read
    /// `offset_um` off, as measured against the tables of `against`.
    fn record_of(truth: &Design, against: &Design, offset_um: f64) -> Record {
        use dttm_core::commissioning::{PerLeg, PerState, RECORD_VERSION};
        let step = default_stiffness_step_un(against, COARSE_GRID_STEP_UM).unwrap();
        let device = Model::new(truth);
        let a = analyse_on_grid(&device, default_range_um(&device), COARSE_GRID_STEP_UM).unwrap();
        let t = a.tristable.unwrap();
        let x = |v: f64| (v + offset_um) as f32;
        let k = |v: f64| secant_un_per_um(&device, v, step) as f32;
        let f = |v: f64| v as f32;
        Record {
            version: RECORD_VERSION,
            table_fingerprint: against.fingerprint(),
            stable_um: PerState {
                down: x(t.down_um),
                center: x(t.center_um),
                up: x(t.up_um),
            },
            stiffness_un_per_um: PerState {
                down: k(t.down_um),
                center: k(t.center_um),
                up: k(t.up_um),
            },
            threshold_un: PerLeg {
                center_up: f(t.max_center_high.force_un),
                center_down: f(t.min_low_center.force_un),
                up_center: f(t.min_high_up.force_un),
                down_center: f(t.max_down_low.force_un),
            },
            point_of_no_return_um: PerLeg {
                center_up: x(t.unstable_high_um),
                center_down: x(t.unstable_low_um),
                up_center: x(t.return_unstable_high_um),
                down_center: x(t.return_unstable_low_um),
            },
            duration_us: 60_000,
            pulses: 64,
        }
    }

    #[test]
    fn a_perfect_record_gives_back_its_over_etch_and_modulus() {
        let nominal = Design::paper_2009();
        let mut truth = nominal.clone();
        truth.over_etch_um = 0.12;
        truth.youngs_modulus_gpa = 158.0;
        let r = record_of(&truth, &nominal, -0.05);
        let fit = calibrate_record(&nominal, &r, &FitOptions::default()).unwrap();
        assert!(fit.converged && fit.fixed.is_empty(), "{}", fit.summary());
        assert_eq!(fit.residuals.len(), 13);
        let (oe, e) = (fit.fitted[0].value, fit.fitted[1].value);
        assert!((oe - 0.12).abs() < 1e-3, "{}", fit.summary());
        assert!((e - 158.0).abs() < 0.1, "{}", fit.summary());
        assert!(fit.fitted.iter().all(|p| p.sd.is_some_and(|sd| sd > 0.0)));
        for res in &fit.residuals {
            // f32 rounding of the record's figures, and the secants' Newton.
            assert!((res.residual() / res.sigma).abs() < 0.05, "{res:?}");
        }
        let text = fit.summary();
        assert!(
            text.contains("positions relative to the record's center, -0.0500 um"),
            "{text}"
        );
        assert!(text.contains("stiffness at center (uN/um)"), "{text}");
    }

    #[test]
    fn a_record_of_other_tables_or_not_tristable_is_refused() {
        let nominal = Design::paper_2009();
        let mut other = nominal.clone();
        other.youngs_modulus_gpa = 150.0;
        let r = record_of(&nominal, &other, 0.0);
        let e = calibrate_record(&nominal, &r, &FitOptions::default()).unwrap_err();
        assert!(
            matches!(&e, CalibrateError::Input(m) if m.contains("fingerprint")),
            "{e}"
        );
        let mut bad = record_of(&nominal, &nominal, 0.0);
        bad.stable_um.up = f32::NAN;
        let e = calibrate_record(&nominal, &bad, &FitOptions::default()).unwrap_err();
        assert!(
            matches!(&e, CalibrateError::Input(m) if m.contains("tristable")),
            "{e}"
        );
        let opts = FitOptions {
            no_return_sd_um: 0.0,
            ..FitOptions::default()
        };
        let good = record_of(&nominal, &nominal, 0.0);
        let e = calibrate_record(&nominal, &good, &opts).unwrap_err();
        assert!(e.to_string().contains("--no-return-sd-um"), "{e}");
    }

    #[test]
    fn bad_measurements_are_refused() {
        let d = Design::paper_2009();
        let o = FitOptions::default();
        let m = Measurements::default();
        assert!(matches!(
            calibrate(&d, &m, &o),
            Err(CalibrateError::Input(_))
        ));
        let m = Measurements {
            up_um: Some(-3.0),
            ..Measurements::default()
        };
        assert!(calibrate(&d, &m, &o)
            .unwrap_err()
            .to_string()
            .contains("positive"));
    }
}
