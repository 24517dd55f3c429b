//! Pre-shaped open loop to center ([`ShapedProfile`], [`shaped_to_center`]): a push and
//! a brake, timed from the dynamics, judged on every corner of a tolerance box.
//!
//! A constant force held and released cannot switch an underdamped shuttle from an
//! outer state to center ([`super::OpenLoopToCenter`]): the swing it starts carries the
//! shuttle through center into the opposite state. A shaped open-loop profile (in the
//! spirit of the pre-shaped open loop of Borovic et al., J. Micromech. Microeng. 15
//! (2005) 1917) spends the energy differently: a push (force `F1` for `t1`) that carries
//! the shuttle past the near point of no return, a brake (the opposite force `F2` for
//! `t2`) that takes back the kinetic energy the push gave, then release. The shuttle
//! then has to be trapped in the center basin (its mechanical energy below the basin's
//! barriers, [`super`]'s criterion), where it rings down to rest.
//!
//! **The search** ([`shaped_to_center`]) is a bounded grid on the nominal device,
//! every candidate simulated with the same curves and integration as
//! [`super::compute`]: three push forces (1.2, 1.6 and 2 times the force that gets the
//! shuttle out of its outer state, the window's bound on that side), each held until the
//! shuttle reaches one of five positions from the near point of no return to the center
//! (timed on the nominal device), then a brake of 1/4, 1/2 or all of the push's magnitude
//! in the other direction for one of six fractions of the center's natural period: at
//! most [`CANDIDATES`] profiles. Every duration is a whole number of control periods
//! (the `tick_us` passed in: a firmware changes its force once a period, so a profile it
//! can play is one of whole periods; the push's and the brake's times are rounded to
//! the nearest tick, at least one, and repeats dropped). A profile that ends at rest in
//! center on the nominal device is run, unchanged, on every corner of the tolerance box,
//! each with the actuator's force at [`GAIN_CORNERS`] times the commanded one; it is
//! **robust** only if it ends at rest in center on every one of them. Of the robust ones
//! the one whose worst release energy lies lowest is kept.
//!
//! **The corners.** Each parameter of [`Tolerances::targets`] at its extreme
//! (`Distribution::extreme` tolerances from nominal) on either side: all `2^n`
//! combinations for up to [`MAX_BOX_PARAMS`] parameters, beyond that each parameter
//! alone at both extremes. Each corner is solved with its design's model and analysed
//! the way `dttm variation` and the report analyse a design, its curves built the way
//! [`super::compute`] builds them. A design file's own `[tolerances]` can be passed;
//! [`default_box`] is the box used where none is given.
//!
//! **When no profile works**, the damping search (`ShapedProfile::damping_needed`) bisects on the damping coefficient
//! over the existing constant-force analysis ([`super::compute_on_sides`]): the least
//! damping with which, on the nominal device and on every corner, some constant force
//! of that device's window ends at rest in center. It assumes that more damping never
//! hurts (a larger `c` only takes energy away sooner).

use super::{
    budgeted_integration, inward_curves, open_loop::open_loop_to_center, open_loop_margin_un,
    shuttle, state_dynamics, Curve, DynamicsError, Ending, Integration, Motion, Shuttle,
    StateDynamics, CURVE_STEP_UM, MAX_FORCE_STEPS, MAX_SETTLE_US,
};
use crate::analysis::{analyse, Analysis, State, Tristable};
use crate::design::params::Param;
use crate::design::tolerances::{Distribution, Tolerances};
use crate::design::{Damping, Design, DynamicsSpec};
use crate::force_model::{ForceModel, Model};

/// Push forces tried, in multiples of the force that gets the shuttle out of its state.
pub const PUSH_FACTORS: [f64; 3] = [1.2, 1.6, 2.0];

/// Where the push ends: the time the shuttle (under the push alone, nominal device)
/// reaches this fraction of the way from the near point of no return to the center.
pub const PUSH_ENDS_AT: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];

/// Brake forces tried, as fractions of the push's magnitude, in the other direction.
pub const BRAKE_FACTORS: [f64; 3] = [0.25, 0.5, 1.0];

/// Brake durations tried, in periods of the center's natural frequency.
pub const BRAKE_PERIODS: [f64; 6] = [0.025, 0.05, 0.1, 0.15, 0.2, 0.3];

/// Candidates of the grid, per outer state.
pub const CANDIDATES: usize =
    PUSH_FACTORS.len() * PUSH_ENDS_AT.len() * BRAKE_FACTORS.len() * BRAKE_PERIODS.len();

/// The actuator's gain (force given over force commanded) a robust profile must
/// tolerate on every device: nominal, 10 % weaker, 10 % stronger.
pub const GAIN_CORNERS: [f64; 3] = [1.0, 0.9, 1.1];

/// The full box of corners is used for up to this many parameters (16 corners); beyond,
/// each parameter alone at both extremes.
pub const MAX_BOX_PARAMS: usize = 4;

/// Doublings of the damping tried before the bisection gives up (64 times the design's).
pub const DAMPING_DOUBLINGS: usize = 6;

/// Bisection steps on the damping (on its logarithm: to 1 % of a factor of 64).
pub const DAMPING_BISECTIONS: usize = 10;

/// One pulse of a profile: a force held for a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pulse {
    /// Whole-device force, uN, positive upwards.
    pub force_un: f64,
    /// How long it is held, us.
    pub duration_us: f64,
}

/// What the shaped analysis found for one outer state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShapedVerdict {
    /// A constant force already works (some force of each device's own window ends at
    /// rest in center, on every device checked): no shaping is needed.
    ConstantForceWorks,
    /// [`ShapedProfile::pulses`] ends at rest in center on every device checked.
    Robust,
    /// No candidate of the grid does.
    NoProfile,
}

/// The damping that would let the constant-force open loop reach center.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DampingNeeded {
    /// Damping coefficient, uN us/um.
    pub damping_un_us_per_um: f64,
    /// The Q of the outer state (nominal device) with that damping.
    pub quality_factor: f64,
    /// The Q of the outer state with the design's damping.
    pub design_quality_factor: f64,
}

/// The shaped open-loop analysis of one switch from an outer state to center.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapedProfile {
    /// Up or down.
    pub from: State,
    /// Push then brake (then release): the robust profile, else the one that worked on
    /// the most devices (`None` when none works on the nominal device, or no search was
    /// needed).
    pub pulses: Option<[Pulse; 2]>,
    /// The devices checked: "nominal", then each corner by its deviations.
    pub devices: Vec<String>,
    /// How many profiles were simulated on the nominal device.
    pub candidates: usize,
    /// The verdict.
    pub verdict: ShapedVerdict,
    /// With [`ShapedVerdict::NoProfile`]: the damping that would let the constant-force
    /// open loop reach center on every device (`None`: not found within
    /// [`DAMPING_DOUBLINGS`] doublings, or not computed).
    pub damping_needed: Option<DampingNeeded>,
    /// The verdict in words.
    pub why: String,
}

/// The tolerance box used where a design gives none: Young's modulus +/- 6 GPa and
/// over-etch +/- 0.03 um, uniform half-widths (so the corners are these deviations):
/// the box `dttm-sim --vary` draws those two quantities from by default (the measured
/// moduli of polysilicon span 155-170 GPa, see designs/paper-2009.toml; 0.03 um is
/// under a third of the paper's over-etch).
pub fn default_box() -> Tolerances {
    let mut t = Tolerances {
        distribution: Distribution::Uniform,
        items: Vec::new(),
    };
    // Both keys exist and the amounts are finite and positive.
    let _ = t.add("youngs_modulus_gpa", 6.0);
    let _ = t.add("over_etch_um", 0.03);
    t
}

/// The tick a firmware plays a profile in for dynamics whose longest control period is
/// `max_period_us`: the period dttm-core's default controller runs at
/// ([`dttm_core::table::whole_period_us`] of the table's `f32` value).
pub fn default_tick_us(max_period_us: f64) -> f64 {
    f64::from(dttm_core::table::whole_period_us(max_period_us as f32))
}

/// `t_us` rounded to the nearest whole number of ticks, at least one tick.
fn in_ticks(t_us: f64, tick_us: f64) -> f64 {
    (t_us / tick_us).round().max(1.0) * tick_us
}

/// `pulses` with their forces scaled by `gain` (what an actuator of that gain gives).
fn scaled(pulses: &[Pulse; 2], gain: f64) -> [Pulse; 2] {
    pulses.map(|p| Pulse {
        force_un: p.force_un * gain,
        ..p
    })
}

/// The corners of the tolerance box around `design`, each named by its deviations
/// (see the module docs).
pub fn corners(design: &Design, tolerances: &Tolerances) -> Vec<(String, Design)> {
    let k = tolerances.distribution.extreme();
    let targets: Vec<(Param, f64)> = tolerances
        .targets()
        .into_iter()
        .filter(|(_, t)| *t > 0.0)
        .collect();
    let n = targets.len();
    let signs: Vec<Vec<f64>> = if n <= MAX_BOX_PARAMS {
        (0..1usize << n)
            .map(|bits| {
                (0..n)
                    .map(|i| if bits >> i & 1 == 1 { 1.0 } else { -1.0 })
                    .collect()
            })
            .collect()
    } else {
        (0..2 * n)
            .map(|j| {
                (0..n)
                    .map(|i| match (i == j / 2, j % 2) {
                        (false, _) => 0.0,
                        (true, 0) => -1.0,
                        (true, _) => 1.0,
                    })
                    .collect()
            })
            .collect()
    };
    signs
        .iter()
        .map(|sg| {
            let mut d = design.clone();
            let mut name = Vec::new();
            for ((p, t), s) in targets.iter().zip(sg) {
                if *s == 0.0 {
                    continue;
                }
                p.set(&mut d, p.get(design) + s * k * t);
                name.push(format!("{p} {}{}", if *s < 0.0 { "-" } else { "+" }, k * t));
            }
            (name.join(", "), d)
        })
        .collect()
}

/// One device as the dynamics see it: its analysis and the curves in from each side.
struct Plant {
    name: String,
    analysis: Analysis,
    tri: Tristable,
    from_down: Curve,
    from_up: Curve,
}

impl Plant {
    fn new(name: String, design: &Design) -> Result<Plant, String> {
        design
            .validate()
            .map_err(|(k, r)| format!("{name}: not a valid design ({k}: {r})"))?;
        let model = Model::new(design);
        Plant::of_model(name, &model)
    }

    fn of_model<M: ForceModel + ?Sized>(name: String, model: &M) -> Result<Plant, String> {
        let analysis = analyse(model).map_err(|e| format!("{name}: {e}"))?;
        let Some(tri) = analysis.tristable else {
            return Err(format!("{name}: not tristable"));
        };
        let nodes = shuttle::model_nodes(model, analysis.range_um, CURVE_STEP_UM)
            .map_err(|e| format!("{name}: {e}"))?;
        let (from_down, from_up) = if analysis.has_return_path() {
            inward_curves(model, &nodes, &tri).map_err(|e| format!("{name}: {e}"))?
        } else {
            let c = Curve::from_nodes(&nodes.0, &nodes.1, &nodes.2);
            (c.clone(), c)
        };
        Ok(Plant {
            name,
            analysis,
            tri,
            from_down,
            from_up,
        })
    }

    /// The mass, damping, integration and state dynamics under `spec`.
    fn motion(&self, spec: &DynamicsSpec) -> Result<Setup, DynamicsError> {
        let (states, m, c) = state_dynamics(&self.tri, &self.analysis, spec)?;
        let (integration, _) = budgeted_integration(&self.from_down, &self.from_up, m, c, &states);
        Ok(Setup {
            states,
            mass_ng: m,
            damping: c,
            integration,
        })
    }

    /// The shuttle and its points of no return coming in from `from`.
    fn side(&self, from: State, setup: &Setup) -> (Shuttle<'_>, Tristable) {
        let curve = if from == State::Up {
            &self.from_up
        } else {
            &self.from_down
        };
        let tri = if from == State::Up {
            Tristable {
                unstable_high_um: self.tri.return_unstable_high_um,
                ..self.tri
            }
        } else {
            Tristable {
                unstable_low_um: self.tri.return_unstable_low_um,
                ..self.tri
            }
        };
        (
            Shuttle {
                curve,
                mass_ng: setup.mass_ng,
                damping_un_us_per_um: setup.damping,
            },
            tri,
        )
    }

    /// Whether the existing constant-force analysis ([`super::compute_on_sides`]'s
    /// sweep, on this side only) says open loop from `from` reaches center with damping
    /// `c`.
    fn constant_force_works(
        &self,
        from: State,
        mass_ng: f64,
        c: f64,
    ) -> Result<bool, DynamicsError> {
        let spec = DynamicsSpec {
            mass_ng,
            damping: Damping::Coefficient(c),
        };
        let (states, m, c) = state_dynamics(&self.tri, &self.analysis, &spec)?;
        let (integration, hold_us) =
            budgeted_integration(&self.from_down, &self.from_up, m, c, &states);
        let setup = Setup {
            states,
            mass_ng: m,
            damping: c,
            integration,
        };
        let (sh, tri) = self.side(from, &setup);
        let transitions = self.tri.transitions();
        let margin = open_loop_margin_un(&transitions);
        let Some(t) = transitions
            .iter()
            .find(|t| t.from == from && t.to == State::Center)
        else {
            return Ok(false);
        };
        Ok(open_loop_to_center(&sh, &tri, t, margin, hold_us, integration, &states).works)
    }
}

struct Setup {
    states: [StateDynamics; 3],
    mass_ng: f64,
    damping: f64,
    integration: Integration,
}

/// Where a profile leaves the shuttle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileRun {
    /// Where it ends.
    pub ending: Ending,
    /// Position and velocity at the release.
    pub released: Motion,
    /// Mechanical energy at the release less the center basin's lower barrier, pJ
    /// (negative: trapped in center at the release, if it is in the center basin).
    pub release_over_barrier_pj: f64,
}

/// From rest at `from`'s stable point: `pulses` one after the other, then release, and
/// where the shuttle ends (trapped as in [`Shuttle::hold_and_release`]).
pub fn run_profile(
    shuttle: &Shuttle<'_>,
    tri: &Tristable,
    from: State,
    pulses: &[Pulse],
    integration: Integration,
) -> ProfileRun {
    let mut s = Motion {
        x_um: tri.position_um(from),
        v_um_per_us: 0.0,
    };
    let mut steps = 0usize;
    for p in pulses {
        for dt in integration.steps(p.duration_us) {
            steps += 1;
            match shuttle.advance(&integration, s, p.force_un, dt) {
                Some(next) => s = next,
                None => {
                    return ProfileRun {
                        ending: Ending::LeftRange {
                            x_um: s.x_um,
                            while_held: true,
                        },
                        released: s,
                        release_over_barrier_pj: f64::INFINITY,
                    }
                }
            }
        }
    }
    let barrier = |u: f64| shuttle.curve.energy_pj(u).unwrap_or(f64::INFINITY);
    let (e_low, e_high) = (barrier(tri.unstable_low_um), barrier(tri.unstable_high_um));
    let released = s;
    let over = shuttle.energy_pj(s).unwrap_or(f64::INFINITY) - e_low.min(e_high);
    let mut out = ProfileRun {
        ending: Ending::StillMoving,
        released,
        release_over_barrier_pj: over,
    };
    for dt in integration
        .steps(MAX_SETTLE_US)
        .take(MAX_FORCE_STEPS.saturating_sub(steps))
    {
        if let Some(basin) = shuttle.trapped_in(tri, s, (e_low, e_high)) {
            out.ending = Ending::Rests(basin);
            return out;
        }
        match shuttle.advance(&integration, s, 0.0, dt) {
            Some(next) => s = next,
            None => {
                out.ending = Ending::LeftRange {
                    x_um: s.x_um,
                    while_held: false,
                };
                return out;
            }
        }
    }
    out
}

/// The times at which the shuttle, from rest at `from` under `force_un` held, first
/// reaches each of `targets_um` (moving towards center); `None` for one it never reaches
/// within the step budget.
fn times_to_reach(
    shuttle: &Shuttle<'_>,
    tri: &Tristable,
    from: State,
    force_un: f64,
    targets_um: &[f64],
    integration: Integration,
) -> Vec<Option<f64>> {
    let away = if from == State::Up { -1.0 } else { 1.0 };
    let mut out = vec![None; targets_um.len()];
    let mut s = Motion {
        x_um: tri.position_um(from),
        v_um_per_us: 0.0,
    };
    let mut t = 0.0;
    for dt in integration.steps(MAX_SETTLE_US).take(MAX_FORCE_STEPS) {
        let Some(next) = shuttle.advance(&integration, s, force_un, dt) else {
            break;
        };
        t += dt;
        for (o, &x) in out.iter_mut().zip(targets_um) {
            if o.is_none() && (next.x_um - x) * away >= 0.0 {
                *o = Some(t);
            }
        }
        s = next;
        if out.iter().all(Option::is_some) {
            break;
        }
    }
    out
}

/// The shaped open-loop analysis of both switches to center (up, then down) of
/// `design` (which must have `[dynamics]`), on the nominal device and every corner of
/// `tolerances` (see the module docs).
pub fn shaped_to_center(
    design: &Design,
    tolerances: &Tolerances,
    tick_us: f64,
) -> Result<[ShapedProfile; 2], DynamicsError> {
    if !(tick_us.is_finite() && tick_us > 0.0) {
        return Err(DynamicsError::Motion(format!(
            "the control period a profile is played in ({tick_us} us) must be positive"
        )));
    }
    let spec = design.dynamics.ok_or_else(|| {
        DynamicsError::Motion("the design has no [dynamics]: nothing to shape".into())
    })?;
    let nominal = Plant::new("nominal".into(), design).map_err(DynamicsError::Motion)?;
    let mut plants = vec![nominal];
    let mut broken = Vec::new();
    for (name, d) in corners(design, tolerances) {
        if name.is_empty() {
            continue;
        }
        match Plant::new(name, &d) {
            Ok(p) => plants.push(p),
            Err(why) => broken.push(why),
        }
    }
    let setups = plants
        .iter()
        .map(|p| p.motion(&spec))
        .collect::<Result<Vec<_>, _>>()?;
    let one = |from| shaped_side(from, &plants, &setups, &broken, spec.mass_ng, tick_us);
    Ok([one(State::Up)?, one(State::Down)?])
}

fn shaped_side(
    from: State,
    plants: &[Plant],
    setups: &[Setup],
    broken: &[String],
    mass_ng: f64,
    tick_us: f64,
) -> Result<ShapedProfile, DynamicsError> {
    let mut devices: Vec<String> = plants.iter().map(|p| p.name.clone()).collect();
    devices.extend(broken.iter().cloned());
    let n_dev = devices.len();
    let mut out = ShapedProfile {
        from,
        pulses: None,
        devices,
        candidates: 0,
        verdict: ShapedVerdict::NoProfile,
        damping_needed: None,
        why: String::new(),
    };
    let constant = plants
        .iter()
        .zip(setups)
        .map(|(p, s)| p.constant_force_works(from, s.mass_ng, s.damping))
        .collect::<Result<Vec<_>, _>>()?;
    if broken.is_empty() && constant.iter().all(|w| *w) {
        out.verdict = ShapedVerdict::ConstantForceWorks;
        out.why = format!(
            "a constant force held and released already ends at rest in center on all {n_dev} \
             devices: no shaping needed"
        );
        return Ok(out);
    }
    let (nominal, setup) = (&plants[0], &setups[0]);
    let (_, tri) = nominal.side(from, setup);
    let toward = if from == State::Up { -1.0 } else { 1.0 };
    let window = nominal
        .tri
        .transitions()
        .into_iter()
        .find(|t| t.from == from && t.to == State::Center);
    // The force that gets the shuttle out of `from`: the window's bound on its side.
    let exit = window.and_then(|t| {
        if from == State::Up {
            t.force_max_un()
        } else {
            t.force_min_un()
        }
    });
    let Some(exit) = exit.filter(|f| f * toward > 0.0) else {
        out.why = format!("the {from} -> center window has no bound that leaves {from}");
        return Ok(out);
    };
    let near = if from == State::Up {
        tri.unstable_high_um
    } else {
        tri.unstable_low_um
    };
    let c = tri.center_um;
    let targets: Vec<f64> = PUSH_ENDS_AT.iter().map(|f| near + f * (c - near)).collect();
    let period_us = 1000.0 / setup.states[1].natural_frequency_khz;
    let grid = search_grid(
        from, exit, &targets, period_us, tick_us, plants, setups, broken,
    );
    out.candidates = grid.candidates;
    let (on_nominal, best_robust, best_partial) = (grid.on_nominal, grid.robust, grid.partial);
    let words = |p: &[Pulse; 2]| {
        format!(
            "push {:+.2} uN for {:.2} us, brake {:+.2} uN for {:.2} us, release",
            p[0].force_un, p[0].duration_us, p[1].force_un, p[1].duration_us
        )
    };
    if let Some((pulses, worst)) = best_robust {
        out.verdict = ShapedVerdict::Robust;
        out.pulses = Some(pulses);
        out.why = format!(
            "{} ends at rest in center on all {n_dev} devices, each at actuator gains 0.9, 1 \
             and 1.1 (worst energy at release {:.1} pJ {} the center basin's barrier; \
             {on_nominal} of {} candidates in whole {tick_us} us periods work on the nominal \
             device)",
            words(&pulses),
            worst.abs(),
            if worst < 0.0 { "below" } else { "above" },
            out.candidates
        );
        return Ok(out);
    }
    let search = match &best_partial {
        Some((pulses, works, missed)) => format!(
            "{on_nominal} of {} push-and-brake profiles end at rest in center on the nominal \
             device, none on all {n_dev} devices (the best, {}, on {works}; it misses {})",
            out.candidates,
            words(pulses),
            missed.join("; ")
        ),
        None => format!(
            "none of {} push-and-brake profiles ends at rest in center even on the nominal device",
            out.candidates
        ),
    };
    out.pulses = best_partial.map(|(p, _, _)| p);
    out.damping_needed = damping_needed(from, plants, setups, mass_ng, &constant)?;
    let q_design = setup.states[state_index(from)].quality_factor;
    out.why = match out.damping_needed {
        Some(d) => format!(
            "{search}; open loop reaches center from {from} with Q <= {:.2} (damping >= {:.3} uN \
             us/um); this design has Q {:.1}",
            d.quality_factor, d.damping_un_us_per_um, q_design
        ),
        None => format!(
            "{search}; even {}x the design's damping does not let a constant force reach center \
             from {from} on every device",
            1usize << DAMPING_DOUBLINGS
        ),
    };
    Ok(out)
}

/// `pulses`, which ended at rest in center on the nominal device at gain 1 (releasing
/// `nominal_over_pj` over the barrier), run on every device of `plants` at every gain of
/// [`GAIN_CORNERS`]: the worst release energy over the barrier among the runs that rest
/// in center, and the devices (with the gains) where it does not.
fn on_every_device(
    from: State,
    pulses: &[Pulse; 2],
    nominal_over_pj: f64,
    plants: &[Plant],
    setups: &[Setup],
) -> (f64, Vec<String>) {
    let mut worst = nominal_over_pj;
    let mut missed = Vec::new();
    for (i, (p, s)) in plants.iter().zip(setups).enumerate() {
        let (csh, ctri) = p.side(from, s);
        let mut failed = Vec::new();
        for g in GAIN_CORNERS {
            if i == 0 && g == 1.0 {
                continue;
            }
            let cr = run_profile(&csh, &ctri, from, &scaled(pulses, g), s.integration);
            if cr.ending == Ending::Rests(State::Center) {
                worst = worst.max(cr.release_over_barrier_pj);
            } else {
                failed.push(format!("{g}"));
            }
        }
        if !failed.is_empty() {
            missed.push(format!("{} (actuator gain {})", p.name, failed.join(", ")));
        }
    }
    (worst, missed)
}

/// What the grid search found on one side: how many candidates it ran, how many ended
/// at rest in center on the nominal device, the robust profile with the lowest worst
/// release energy, and else the one that worked on the most devices (with those it missed).
#[derive(Default)]
struct Grid {
    candidates: usize,
    on_nominal: usize,
    robust: Option<([Pulse; 2], f64)>,
    partial: Option<([Pulse; 2], usize, Vec<String>)>,
}

/// The grid of push-and-brake profiles from `from` (see the module docs), each that
/// rests in center on the nominal device checked on every device ([`on_every_device`]).
#[allow(clippy::too_many_arguments)]
fn search_grid(
    from: State,
    exit: f64,
    targets: &[f64],
    period_us: f64,
    tick_us: f64,
    plants: &[Plant],
    setups: &[Setup],
    broken: &[String],
) -> Grid {
    let n_dev = plants.len() + broken.len();
    let (sh, tri) = plants[0].side(from, &setups[0]);
    let setup = &setups[0];
    let mut g = Grid::default();
    let mut brakes: Vec<f64> = BRAKE_PERIODS
        .iter()
        .map(|bp| in_ticks(bp * period_us, tick_us))
        .collect();
    brakes.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    for pf in PUSH_FACTORS {
        let f1 = exit * pf;
        let mut pushes: Vec<f64> = times_to_reach(&sh, &tri, from, f1, targets, setup.integration)
            .into_iter()
            .flatten()
            .map(|t| in_ticks(t, tick_us))
            .collect();
        pushes.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
        for &t1 in &pushes {
            for bf in BRAKE_FACTORS {
                for &t2 in &brakes {
                    let pulses = [
                        Pulse {
                            force_un: f1,
                            duration_us: t1,
                        },
                        Pulse {
                            force_un: -bf * f1,
                            duration_us: t2,
                        },
                    ];
                    g.candidates += 1;
                    let r = run_profile(&sh, &tri, from, &pulses, setup.integration);
                    if r.ending != Ending::Rests(State::Center) {
                        continue;
                    }
                    g.on_nominal += 1;
                    let (worst, mut missed) =
                        on_every_device(from, &pulses, r.release_over_barrier_pj, plants, setups);
                    missed.extend(broken.iter().cloned());
                    if missed.is_empty() {
                        if g.robust.as_ref().is_none_or(|(_, w)| worst < *w) {
                            g.robust = Some((pulses, worst));
                        }
                    } else {
                        let works = n_dev - missed.len();
                        if g.partial.as_ref().is_none_or(|(_, w, _)| works > *w) {
                            g.partial = Some((pulses, works, missed));
                        }
                    }
                }
            }
        }
    }
    g
}

fn state_index(s: State) -> usize {
    match s {
        State::Down => 0,
        State::Center => 1,
        State::Up => 2,
    }
}

/// The least damping (bisected on its logarithm) with which the constant-force open
/// loop from `from` reaches center on every one of `plants`; `None` when even
/// 2^[`DAMPING_DOUBLINGS`] times the design's does not. `constant` holds the verdicts
/// at the design's damping.
fn damping_needed(
    from: State,
    plants: &[Plant],
    setups: &[Setup],
    mass_ng: f64,
    constant: &[bool],
) -> Result<Option<DampingNeeded>, DynamicsError> {
    let c0 = setups[0].damping;
    let all = |c: f64| -> Result<bool, DynamicsError> {
        for p in plants {
            if !p.constant_force_works(from, mass_ng, c)? {
                return Ok(false);
            }
        }
        Ok(true)
    };
    let q_at = |c: f64| setups[0].states[state_index(from)].quality_factor * c0 / c;
    let needed = |c: f64| DampingNeeded {
        damping_un_us_per_um: c,
        quality_factor: q_at(c),
        design_quality_factor: q_at(c0),
    };
    if constant.iter().all(|w| *w) {
        return Ok(Some(needed(c0)));
    }
    let (mut lo, mut hi) = (c0, None);
    for k in 1..=DAMPING_DOUBLINGS {
        let c = c0 * (1u64 << k) as f64;
        if all(c)? {
            hi = Some(c);
            break;
        }
        lo = c;
    }
    let Some(mut hi) = hi else {
        return Ok(None);
    };
    for _ in 0..DAMPING_BISECTIONS {
        let mid = (lo * hi).sqrt();
        if all(mid)? {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(Some(needed(hi)))
}

/// The shaped analysis as a block of text for `dttm report` (on [`default_box`], the
/// profile in whole periods of `tick_us`).
pub fn shaped_summary(design: &Design, tick_us: f64) -> String {
    let tol = default_box();
    let mut s = String::new();
    match shaped_to_center(design, &tol, tick_us) {
        Err(e) => s.push_str(&format!(
            "Shaped open loop to center: not worked out: {e}\n"
        )),
        Ok(sides) => {
            s.push_str(&format!(
                "Shaped open loop to center (push, brake, release, in whole {tick_us} us periods; \
                 {} devices: nominal and the corners of Young's modulus +/-6 GPa and over-etch \
                 +/-0.03 um):\n",
                sides[0].devices.len()
            ));
            for p in &sides {
                let verdict = match p.verdict {
                    ShapedVerdict::ConstantForceWorks => "CONSTANT FORCE WORKS",
                    ShapedVerdict::Robust => "SHAPED PROFILE WORKS",
                    ShapedVerdict::NoProfile => "NO PROFILE WORKS",
                };
                s.push_str(&format!("  {} -> center: {verdict}: {}.\n", p.from, p.why));
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's device's control period: its dynamics allow 2.15 us.
    const TICK_US: f64 = 2.0;

    fn damped(q_center: f64) -> Design {
        let mut d = Design::paper_2009();
        let spec = d.dynamics.unwrap();
        d.dynamics = Some(DynamicsSpec {
            mass_ng: spec.mass_ng,
            damping: Damping::QualityFactor(q_center),
        });
        d
    }

    /// The paper's nominal device from up under `pulses`, then released and followed for
    /// 3 ms with RK4 at a fixed 0.005 us (a fifth of the analysis's step, no trapping
    /// criterion): where it is and how fast it moves at the end.
    fn follow(pulses: &[Pulse]) -> Option<Motion> {
        let d = Design::paper_2009();
        let spec = d.dynamics.unwrap();
        let plant = Plant::new("nominal".into(), &d).unwrap();
        let setup = plant.motion(&spec).unwrap();
        let (sh, tri) = plant.side(State::Up, &setup);
        let mut s = Motion {
            x_um: tri.up_um,
            v_um_per_us: 0.0,
        };
        let dt = 0.005;
        let free = Pulse {
            force_un: 0.0,
            duration_us: 3000.0,
        };
        for p in pulses.iter().chain([&free]) {
            for _ in 0..(p.duration_us / dt).round() as usize {
                s = sh.step(s, p.force_un, dt)?;
            }
        }
        Some(s)
    }

    fn at_rest_in_center(m: Option<Motion>) -> bool {
        m.is_some_and(|m| m.x_um.abs() < 0.01 && m.v_um_per_us.abs() < 1e-3)
    }

    #[test]
    fn a_heavily_damped_device_needs_no_shaping() {
        // Q 0.3 at center (0.16 in up and down): a constant force works on every corner.
        let r = shaped_to_center(&damped(0.3), &default_box(), TICK_US).unwrap();
        for p in &r {
            assert_eq!(p.verdict, ShapedVerdict::ConstantForceWorks, "{}", p.why);
            assert_eq!(p.devices.len(), 5, "{:?}", p.devices);
            assert!(p.pulses.is_none());
        }
    }

    #[test]
    fn the_paper_device_switches_to_center_with_a_push_and_a_brake() {
        let d = Design::paper_2009();
        let r = shaped_to_center(&d, &default_box(), TICK_US).unwrap();
        for p in &r {
            assert_eq!(p.verdict, ShapedVerdict::Robust, "{}", p.why);
            assert_eq!(p.devices.len(), 5);
            assert!(
                p.candidates <= CANDIDATES
                    && p.candidates >= PUSH_FACTORS.len() * BRAKE_FACTORS.len(),
                "{}",
                p.candidates
            );
            let [push, brake] = p.pulses.unwrap();
            let toward = if p.from == State::Up { -1.0 } else { 1.0 };
            assert!(
                push.force_un * toward > 0.0 && brake.force_un * toward < 0.0,
                "{p:?}"
            );
            assert!(p.why.contains("on all 5 devices"), "{}", p.why);
        }
        // Symmetric device: the same profile mirrored.
        let (u, w) = (r[0].pulses.unwrap(), r[1].pulses.unwrap());
        assert!((u[0].force_un + w[0].force_un).abs() < 1e-9);
        assert!((u[1].duration_us - w[1].duration_us).abs() < 1e-9);

        // Physically: followed by a finer integration with no trapping criterion, the
        // shuttle ends at rest in center.
        let pulses = r[0].pulses.unwrap();
        let end = follow(&pulses);
        assert!(at_rest_in_center(end), "{end:?}");
        // Without the brake it runs on past center (into down, or beyond); with a brake
        // three times as long it does not stay in center either.
        let mut no_brake = pulses;
        no_brake[1].force_un = 0.0;
        let end = follow(&no_brake);
        assert!(end.is_none_or(|m| m.x_um < -15.0), "{end:?}");
        let mut long_brake = pulses;
        long_brake[1].duration_us *= 3.0;
        let end = follow(&long_brake);
        assert!(!at_rest_in_center(end), "{end:?}");
    }

    #[test]
    fn the_damping_a_constant_force_needs_is_bisected() {
        let d = Design::paper_2009();
        let spec = d.dynamics.unwrap();
        let plant = Plant::new("nominal".into(), &d).unwrap();
        let setup = plant.motion(&spec).unwrap();
        let plants = [plant];
        let needed = damping_needed(State::Up, &plants, &[setup], spec.mass_ng, &[false])
            .unwrap()
            .unwrap();
        assert!(
            (needed.design_quality_factor - 8.5).abs() < 0.05,
            "{needed:?}"
        );
        assert!(needed.quality_factor < needed.design_quality_factor);
        // At the damping found the existing analysis says a constant force works; at 2 %
        // less it does not.
        let at = |c: f64| {
            let spec = DynamicsSpec {
                mass_ng: spec.mass_ng,
                damping: Damping::Coefficient(c),
            };
            let a = analyse(&crate::model::Device::new(&d)).unwrap();
            super::super::compute(&crate::model::Device::new(&d), &a, &spec)
                .unwrap()
                .open_loop_to_center[0]
                .works
        };
        assert!(at(needed.damping_un_us_per_um));
        assert!(!at(needed.damping_un_us_per_um / 1.02));
    }

    #[test]
    fn shaping_works_where_a_constant_force_fails_on_some_corners() {
        // Q 0.7 at center: a constant force reaches center on the nominal device but not
        // on the corners of larger over-etch; the push and brake reach it on all five.
        let d = damped(0.7);
        let r = shaped_to_center(&d, &default_box(), TICK_US).unwrap();
        let plant = Plant::new("nominal".into(), &d).unwrap();
        let setup = plant.motion(&d.dynamics.unwrap()).unwrap();
        assert!(plant
            .constant_force_works(State::Up, setup.mass_ng, setup.damping)
            .unwrap());
        assert_eq!(r[0].verdict, ShapedVerdict::Robust, "{}", r[0].why);
    }
}
