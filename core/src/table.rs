//! Force-deflection tables and what the device knows about itself.
//!
//! A [`ForceTable`] holds the whole-device force F(x) on a uniform grid as one cubic
//! polynomial per interval, in Horner form in the local coordinate `t` in [0, 1]:
//! `F = c0 + t (c1 + t (c2 + t c3))`. Each cubic passes through the full solver's force
//! at both nodes of its interval (the force is continuous across nodes) and fits the
//! solver's force between them by least squares; `dttm-tables` computes the coefficients
//! at build time, so a lookup costs one multiply-add chain. Stiffness is the polynomial's
//! derivative (it may step a little at a node) and energy its integral (plus the energy
//! at the interval's start), so the three are consistent by construction.
//!
//! Promises: no lookup panics, allocates or loops. Every input has a defined answer:
//! NaN is [`TableError::NotFinite`]; a position outside `[x_min_um, x_max_um]` is
//! [`TableError::BelowRange`] or [`TableError::AboveRange`] (the table never
//! extrapolates: beyond its range it knows nothing of the device).

use core::fmt;

/// Why a table could not answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum TableError {
    /// The position was NaN.
    #[error("position is not a number")]
    NotFinite,
    /// The position lies below the table's range (or is -infinity).
    #[error("position lies below the table's range")]
    BelowRange,
    /// The position lies above the table's range (or is +infinity).
    #[error("position lies above the table's range")]
    AboveRange,
}

/// Result of a table lookup.
pub type Result<T> = core::result::Result<T, TableError>;

/// Whole-device force against shuttle displacement, as per-interval cubics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceTable {
    /// Position of the first node, um.
    pub x_min_um: f32,
    /// Node spacing, um.
    pub step_um: f32,
    /// 1 / `step_um`, per um.
    pub inv_step: f32,
    /// Per interval: Horner coefficients c0..c3 of the force in uN, in t = (x - x_i) / step.
    pub coeffs: &'static [[f32; 4]],
    /// Whole-device energy at each node, pJ (`coeffs.len() + 1` values).
    pub energy_pj: &'static [f32],
}

impl ForceTable {
    /// The last node's position, um.
    pub fn x_max_um(&self) -> f32 {
        self.x_min_um + self.step_um * self.coeffs.len() as f32
    }

    /// The interval holding `x_um` and the local coordinate t in [0, 1].
    #[inline]
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(u >= 0)` is meant: true for NaN
    fn locate(&self, x_um: f32) -> Result<(&[f32; 4], f32, usize)> {
        let u = (x_um - self.x_min_um) * self.inv_step;
        // One compare for both: NaN and below the range fail `u >= 0`.
        if !(u >= 0.0) {
            return Err(if u.is_nan() {
                TableError::NotFinite
            } else {
                TableError::BelowRange
            });
        }
        // `as` saturates: +infinity becomes usize::MAX and is refused below.
        let i = u as usize;
        match self.coeffs.get(i) {
            Some(c) => Ok((c, u - i as f32, i)),
            None => self.locate_last(u),
        }
    }

    /// Whether `u` (in intervals from the first node) lies above the range: beyond the
    /// last node by more than a thousandth of an interval, the slack that absorbs the
    /// rounding of `x_max_um()` (NaN too).
    #[inline(always)]
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(u <= ..)` is meant: true for NaN
    fn above_range(&self, u: f32) -> bool {
        !(u <= self.coeffs.len() as f32 + 1e-3)
    }

    /// `u` (in intervals from the first node) at or past the last node: the last node
    /// belongs to the last interval, within [`ForceTable::above_range`]'s slack; beyond
    /// that, above the range. Out of line: the hot path is the one above.
    #[cold]
    #[inline(never)]
    fn locate_last(&self, u: f32) -> Result<(&[f32; 4], f32, usize)> {
        let n = self.coeffs.len();
        if n > 0 && !self.above_range(u) {
            let i = n - 1;
            if let Some(c) = self.coeffs.get(i) {
                return Ok((c, u - i as f32, i));
            }
        }
        Err(TableError::AboveRange)
    }

    /// Whole-device force needed to hold the shuttle at `x_um`, uN (positive upwards).
    ///
    /// The hot path inside the range is written out here rather than through `locate`:
    /// the last node's case and the errors go to `ForceTable::force_at_last`, out of
    /// line, which returns the force itself in registers, so that a caller keeps no stack
    /// slot for the interval (one force lookup: 23 instructions on a Cortex-M4F, see
    /// docs/firmware.md). The same interval, the same `t` and the same arithmetic as
    /// `locate`: the same answers, bit for bit.
    #[inline]
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(u >= 0)` is meant: true for NaN
    pub fn force_un(&self, x_um: f32) -> Result<f32> {
        let u = (x_um - self.x_min_um) * self.inv_step;
        if !(u >= 0.0) {
            return Err(if u.is_nan() {
                TableError::NotFinite
            } else {
                TableError::BelowRange
            });
        }
        // `as` saturates: +infinity becomes usize::MAX and is refused below.
        let i = u as usize;
        match self.coeffs.get(i) {
            Some(c) => Ok(horner(c, u - i as f32)),
            // Above the range (a shuttle past the table: not rare while it rings in an
            // outer well) answered here; only the last node's case goes out of line.
            None if self.above_range(u) => Err(TableError::AboveRange),
            None => self.force_at_last(u),
        }
    }

    /// [`ForceTable::force_un`] at or past the last node (`u` in intervals from the first
    /// node): through [`ForceTable::locate_last`]. Out of line: the hot path is the one
    /// in `force_un`.
    #[cold]
    #[inline(never)]
    fn force_at_last(&self, u: f32) -> Result<f32> {
        let (c, t, _) = self.locate_last(u)?;
        Ok(horner(c, t))
    }

    /// Whole-device stiffness dF/dx at `x_um`, uN/um.
    #[inline]
    pub fn stiffness_un_per_um(&self, x_um: f32) -> Result<f32> {
        let (c, t, _) = self.locate(x_um)?;
        Ok((c[1] + t * (2.0 * c[2] + t * 3.0 * c[3])) * self.inv_step)
    }

    /// Whole-device energy at `x_um`, pJ: the node's energy plus the integral of the
    /// interval's force polynomial.
    pub fn energy_pj(&self, x_um: f32) -> Result<f32> {
        let (c, t, i) = self.locate(x_um)?;
        let e0 = match self.energy_pj.get(i) {
            Some(e) => *e,
            None => return Err(TableError::AboveRange),
        };
        let integral = t * (c[0] + t * (c[1] / 2.0 + t * (c[2] / 3.0 + t * c[3] / 4.0)));
        Ok(e0 + self.step_um * integral)
    }

    /// Bytes of table data (coefficients and energies).
    pub const fn size_bytes(&self) -> usize {
        core::mem::size_of_val(self.coeffs) + core::mem::size_of_val(self.energy_pj)
    }
}

/// The force of an interval's cubic at its local coordinate `t`, uN (Horner).
#[inline(always)]
fn horner(c: &[f32; 4], t: f32) -> f32 {
    c[0] + t * (c[1] + t * (c[2] + t * c[3]))
}

/// The three stable states of a tristable device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum State {
    /// The stable position below the center.
    Down,
    /// The as-fabricated position.
    Center,
    /// The stable position above the center.
    Up,
}

impl State {
    /// All three, in order of position.
    pub const ALL: [State; 3] = [State::Down, State::Center, State::Up];

    /// The state's place in [`State::ALL`] (down 0, center 1, up 2): the index of every
    /// per-state array.
    pub const fn index(self) -> usize {
        match self {
            State::Down => 0,
            State::Center => 1,
            State::Up => 2,
        }
    }

    /// `"down"`, `"center"` or `"up"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            State::Down => "down",
            State::Center => "center",
            State::Up => "up",
        }
    }

    /// Parses `down`, `center` or `up`.
    pub fn parse(s: &str) -> Option<State> {
        match s {
            "down" => Some(State::Down),
            "center" => Some(State::Center),
            "up" => Some(State::Up),
            _ => None,
        }
    }
}

/// The six transitions in the order of a table's windows and of every per-transition
/// array: center -> up, center -> down, up -> center, down -> center (the legs through
/// center), then up -> down and down -> up (the direct pushes).
pub const TRANSITIONS: [(State, State); 6] = [
    (State::Center, State::Up),
    (State::Center, State::Down),
    (State::Up, State::Center),
    (State::Down, State::Center),
    (State::Up, State::Down),
    (State::Down, State::Up),
];

/// The place of `from -> to` in [`TRANSITIONS`]; `None` for `from == to`.
pub const fn transition_index(from: State, to: State) -> Option<usize> {
    use State::*;
    match (from, to) {
        (Center, Up) => Some(0),
        (Center, Down) => Some(1),
        (Up, Center) => Some(2),
        (Down, Center) => Some(3),
        (Up, Down) => Some(4),
        (Down, Up) => Some(5),
        _ => None,
    }
}

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The five equilibria of a tristable device, um: D < u- < C < u+ < U.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Equilibria {
    /// Stable down position D.
    pub down_um: f32,
    /// Unstable position u- between D and C: the edge of the down basin.
    pub unstable_low_um: f32,
    /// Stable center position C.
    pub center_um: f32,
    /// Unstable position u+ between C and U: the edge of the up basin.
    pub unstable_high_um: f32,
    /// Stable up position U.
    pub up_um: f32,
}

impl Equilibria {
    /// The stable position of a state, um.
    pub const fn position_um(&self, s: State) -> f32 {
        match s {
            State::Down => self.down_um,
            State::Center => self.center_um,
            State::Up => self.up_um,
        }
    }

    /// Whether all five are finite and in the order D < u- < C < u+ < U, each more than
    /// `min_gap_um` above the one below it (0: strictly increasing). The one ordering
    /// rule of the crate: the controller's configuration check (the table's equilibria
    /// and its return path's points of no return), a calibration's equilibria and the
    /// controller's acceptance of them (with its `verify_tolerance_um` as the gap) all
    /// apply it. `min_gap_um` is meant to be >= 0; with a NaN gap nothing is ordered.
    pub fn is_ordered(&self, min_gap_um: f32) -> bool {
        let xs = [
            self.down_um,
            self.unstable_low_um,
            self.center_um,
            self.unstable_high_um,
            self.up_um,
        ];
        let mut ok = xs.iter().all(|x| x.is_finite());
        for pair in xs.windows(2) {
            if let [a, b] = pair {
                ok &= *b - *a > min_gap_um;
            }
        }
        ok
    }

    /// The state whose basin holds `x_um`: below u- is down, above u+ is up, between them
    /// (edges included) is center. NaN is an error; infinities classify as down and up.
    #[inline]
    pub fn classify(&self, x_um: f32) -> Result<State> {
        if x_um < self.unstable_low_um {
            Ok(State::Down)
        } else if x_um > self.unstable_high_um {
            Ok(State::Up)
        } else if x_um <= self.unstable_high_um {
            Ok(State::Center)
        } else {
            Err(TableError::NotFinite)
        }
    }
}

/// A force in uN, as a window holds it: `f32` in a table, `f64` in the generator's
/// analysis (`dttm-tables`), which rounds to `f32` only when it writes the table.
pub trait Force:
    Copy + PartialOrd + core::ops::Sub<Output = Self> + fmt::Display + sealed::Sealed
{
    /// Zero.
    const ZERO: Self;
    /// +infinity.
    const INFINITY: Self;
    /// Whether it is NaN.
    fn is_nan(self) -> bool;
}

impl Force for f32 {
    const ZERO: f32 = 0.0;
    const INFINITY: f32 = f32::INFINITY;
    fn is_nan(self) -> bool {
        f32::is_nan(self)
    }
}

impl Force for f64 {
    const ZERO: f64 = 0.0;
    const INFINITY: f64 = f64::INFINITY;
    fn is_nan(self) -> bool {
        f64::is_nan(self)
    }
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// The constant forces that move the shuttle from `from` to `to` (docs/switching.md):
/// those strictly between `force_min_un` and `force_max_un`; `None` is unbounded.
///
/// A table holds `SwitchWindow` (of `f32`); the generator's analysis works with
/// `SwitchWindow<f64>` (a device's windows, and the robust windows of a population).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SwitchWindow<F = f32> {
    /// Starting state.
    pub from: State,
    /// Target state.
    pub to: State,
    /// Lower bound, uN (whole device, positive upwards).
    pub force_min_un: Option<F>,
    /// Upper bound, uN.
    pub force_max_un: Option<F>,
}

impl<F: Force> SwitchWindow<F> {
    /// Whether a constant force `f_un` makes this switch (quasi-statically).
    pub fn admits(&self, f_un: F) -> bool {
        let above = match self.force_min_un {
            Some(lo) => f_un > lo,
            None => true,
        };
        let below = match self.force_max_un {
            Some(hi) => f_un < hi,
            None => true,
        };
        above && below && !f_un.is_nan()
    }

    /// Width of a bounded window, uN (zero or negative when empty); +infinity when
    /// unbounded on a side.
    pub fn width_un(&self) -> F {
        match (self.force_min_un, self.force_max_un) {
            (Some(lo), Some(hi)) => hi - lo,
            _ => F::INFINITY,
        }
    }

    /// Whether no constant force makes the switch (`width_un() <= 0`).
    pub fn is_empty(&self) -> bool {
        self.width_un() <= F::ZERO
    }

    /// The same window with each bound passed through `f` (for the generator: its `f64`
    /// analysis rounded to a table's `f32`).
    pub fn map<G>(self, f: impl Fn(F) -> G) -> SwitchWindow<G> {
        SwitchWindow {
            from: self.from,
            to: self.to,
            force_min_un: self.force_min_un.map(&f),
            force_max_un: self.force_max_un.map(&f),
        }
    }
}

/// `up -> center: -34.053 .. -25.916 uN`, with `none` for an unbounded side and
/// ` (EMPTY)` after an empty window.
impl<F: Force> fmt::Display for SwitchWindow<F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} -> {}: ", self.from, self.to)?;
        let bound = |f: &mut fmt::Formatter<'_>, v: Option<F>| match v {
            Some(v) => write!(f, "{v:+.3}"),
            None => f.write_str("none"),
        };
        bound(f, self.force_min_un)?;
        f.write_str(" .. ")?;
        bound(f, self.force_max_un)?;
        f.write_str(" uN")?;
        if self.is_empty() {
            f.write_str(" (EMPTY)")?;
        }
        Ok(())
    }
}

/// Which model computed a device's tables (`[model] kind` in a design file).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ModelKind {
    /// The pseudo-rigid-body model of the paper, the default.
    #[default]
    Prbm,
    /// A geometrically nonlinear (co-rotational) beam model.
    Beam,
}

impl ModelKind {
    /// Both, the paper's first.
    pub const ALL: [ModelKind; 2] = [ModelKind::Prbm, ModelKind::Beam];

    /// `"prbm"` or `"beam"`, as in design files and on the command line.
    pub const fn as_str(self) -> &'static str {
        match self {
            ModelKind::Prbm => "prbm",
            ModelKind::Beam => "beam",
        }
    }

    /// Parses `prbm` or `beam`.
    pub fn parse(s: &str) -> Option<ModelKind> {
        match s {
            "prbm" => Some(ModelKind::Prbm),
            "beam" => Some(ModelKind::Beam),
            _ => None,
        }
    }

    /// A person's name for it.
    pub const fn describe(self) -> &'static str {
        match self {
            ModelKind::Prbm => "pseudo-rigid-body model (the paper's)",
            ModelKind::Beam => "co-rotational beam model",
        }
    }
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Whether open loop (a constant force held, then released, no sensor) can make one
/// transition, as the table generator worked it out from the design's dynamics
/// ([`Dynamics::open_loop`]); [`OpenLoopVerdict::can_work`] says whether open loop
/// tries it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum OpenLoopVerdict {
    /// Not worked out: open loop is unverified there (and tried). A table without
    /// dynamics has no verdict at all ([`DeviceTable::open_loop_verdict`] is this for
    /// every transition); with dynamics, the direct up <-> down push, which the analysis
    /// does not simulate.
    Unknown,
    /// It can work. To center: some of the forces the analysis held across the window
    /// (less the controller's margin at each edge) and released ends at rest in center.
    /// Away from center: any force beyond the threshold carries the shuttle over its
    /// barrier into the outer state, which holds it (not simulated).
    Works,
    /// It cannot: the held forces the analysis tried carry the underdamped shuttle
    /// through the target into the state beyond it (to center: through center into the
    /// opposite outer state).
    CarriedThrough,
    /// It cannot: the window is empty, or narrower than twice the margin the controller
    /// keeps from its edges; no constant force makes the switch.
    EmptyWindow,
    /// It cannot: none of the held forces the analysis tried ends at rest in the target
    /// (they leave the shuttle where it started, still moving, or out of the model's
    /// range).
    NoRest,
    /// It can, with the table's shaped profile ([`Dynamics::shaped_to_center`]), not
    /// with a constant force (which would carry the shuttle through center): a push and
    /// then a brake, timed from the dynamics in whole control periods, that the generator
    /// found to end at rest in center on the design's nominal device and on every corner
    /// of its tolerance box, at 0.9 to 1.1 times the commanded force.
    Shaped,
}

/// An open-loop profile from an outer state to center ([`OpenLoopVerdict::Shaped`]):
/// `push_un` for `push_us`, then `brake_un` (the other way) for `brake_us`, then
/// release. The durations are whole periods of the control period the generator timed
/// it for (the longest whole period the dynamics allow); a controller plays it only at
/// a period that divides both, and within its actuator's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ShapedPulses {
    /// The push, uN (towards center).
    pub push_un: f32,
    /// How long the push is held, us.
    pub push_us: u32,
    /// The brake, uN (away from center).
    pub brake_un: f32,
    /// How long the brake is held, us.
    pub brake_us: u32,
}

/// The control period a controller runs a device at by default, us: the longest whole
/// period its dynamics allow (`max_period_us`, [`Dynamics::max_period_us`]), at least
/// 1 us (a NaN or a period under 1 us gives 1). The table generator times a shaped
/// open-loop profile in it, so that the default controller can play it.
pub fn whole_period_us(max_period_us: f32) -> u32 {
    // `as` saturates (NaN -> 0, +infinity -> u32::MAX). The table module imports
    // nothing of the crate (core/tests/module_dependencies.rs): no `math::max_u32` here.
    match max_period_us as u32 {
        0 => 1,
        p => p,
    }
}

impl OpenLoopVerdict {
    /// Whether open loop tries the transition: it works, or nobody knows.
    pub const fn can_work(self) -> bool {
        matches!(
            self,
            OpenLoopVerdict::Works | OpenLoopVerdict::Unknown | OpenLoopVerdict::Shaped
        )
    }

    /// The verdict in a few words, for messages.
    pub const fn as_str(self) -> &'static str {
        match self {
            OpenLoopVerdict::Unknown => "not worked out (open loop is unverified)",
            OpenLoopVerdict::Works => "open loop can make it",
            OpenLoopVerdict::CarriedThrough => {
                "a held force carries the underdamped shuttle through the target into the state beyond"
            }
            OpenLoopVerdict::EmptyWindow => "no constant force fits its window",
            OpenLoopVerdict::NoRest => "no held force leaves the shuttle at rest in the target",
            OpenLoopVerdict::Shaped => {
                "a push and a brake timed from the dynamics make it (a held force would not)"
            }
        }
    }
}

impl fmt::Display for OpenLoopVerdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The moving structure's dynamics (the design file's `[dynamics]`) and what follows from
/// them for a controller, worked out by the table generator (`dttm-tables`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Dynamics {
    /// Moving mass, ng.
    pub mass_ng: f32,
    /// Viscous damping coefficient, uN us/um (uN per um/us).
    pub damping_un_us_per_um: f32,
    /// The time a shuttle released at rest just past a point of no return takes to cross
    /// the center well (the shorter of the two sides), us: the fastest thing a closed
    /// loop has to follow.
    pub center_crossing_us: f32,
    /// The longest control period at which the closed loop can switch this device, us;
    /// `Controller::new` refuses a longer one.
    pub max_period_us: f32,
    /// Whether open loop can make each transition, in the order of
    /// [`DeviceTable::windows`] (C->U, C->D, U->C, D->C, U->D, D->U): the switches to
    /// center from the generator's open-loop analysis (`dttm report`'s "open loop to
    /// center"), the switches away from center [`OpenLoopVerdict::Works`], the direct
    /// up <-> down push [`OpenLoopVerdict::Unknown`]. In open loop `Controller::command`
    /// refuses a command whose route has a leg that cannot work.
    pub open_loop: [OpenLoopVerdict; 6],
    /// The shaped profiles to center, from up and from down (in that order), where
    /// [`Dynamics::open_loop`] says [`OpenLoopVerdict::Shaped`]; `None` elsewhere.
    pub shaped_to_center: [Option<ShapedPulses>; 2],
}

/// For a design whose parts snap (docs/model.md): the return path, the curve a
/// shuttle follows in from an outer stable state with its parts on the branches they
/// have there, and its points of no return. `None` in a table whose loading and return
/// paths are one curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReturnPath {
    /// Whole-device force on the return path: above center, in from up; below center, in
    /// from down.
    pub force: ForceTable,
    /// The point of no return on the way from down to center, um (the return path's
    /// unstable zero, or the snap where its force changes sign through a jump).
    pub unstable_low_um: f32,
    /// The point of no return on the way from up to center, um.
    pub unstable_high_um: f32,
}

/// Everything the firmware knows about one device, generated at build time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceTable {
    /// The design's name.
    pub name: &'static str,
    /// Fingerprint of every model parameter of the design (FNV-1a 64 of their bits).
    pub fingerprint: u64,
    /// The model the tables came from.
    pub model: ModelKind,
    /// Whole-device force, stiffness and energy.
    pub force: ForceTable,
    /// The five equilibria.
    pub equilibria: Equilibria,
    /// The six transitions, in the order of [`TRANSITIONS`] (C->U, C->D, U->C, D->C, U->D, D->U).
    pub windows: [SwitchWindow; 6],
    /// Largest |force| on the curve between D and U, uN.
    pub peak_force_un: f32,
    /// Worst |table - solver| force found by the generator on a dense check, uN.
    pub max_table_error_un: f32,
    /// The robust windows, in the order of `windows`: per transition, the constant forces
    /// that made that switch on every device of a sampled population (a Monte Carlo over
    /// process tolerances, `dttm table --robust`; the generated file's header names the
    /// tolerances, the sample count and the seed). `None` for a table of the nominal
    /// device only. An empty robust window (`width_un() <= 0`) means no single constant
    /// force switches the whole population: open loop refuses that transition.
    pub robust_windows: Option<[SwitchWindow; 6]>,
    /// The shuttle's dynamics, when the design file gives them (`None`: unknown; the
    /// controller then refuses no period for its length, and open loop is unverified:
    /// it tries every switch, [`OpenLoopVerdict::Unknown`]).
    pub dynamics: Option<Dynamics>,
    /// The return path, for a design whose parts snap; `None` when it is the loading
    /// path (`force`).
    pub return_path: Option<ReturnPath>,
}

impl DeviceTable {
    /// The window of the transition from `from` to `to`; `None` when `from == to`.
    pub fn window(&self, from: State, to: State) -> Option<&SwitchWindow> {
        self.windows.iter().find(|w| w.from == from && w.to == to)
    }

    /// The robust window of the transition from `from` to `to`, when the table has
    /// robust windows; `None` otherwise or when `from == to`.
    pub fn robust_window(&self, from: State, to: State) -> Option<&SwitchWindow> {
        self.robust_windows
            .as_ref()?
            .iter()
            .find(|w| w.from == from && w.to == to)
    }

    /// The windows an open-loop controller switches with: the robust ones when the table
    /// has them, else the nominal device's.
    pub fn open_loop_windows(&self) -> &[SwitchWindow; 6] {
        match &self.robust_windows {
            Some(r) => r,
            None => &self.windows,
        }
    }

    /// The point of no return of the leg `from -> to`, um: leaving center, the loading
    /// path's unstable zero; leaving an outer state, the return path's (the loading
    /// path's when the two are one). `None` for `from == to`. A direct up <-> down push
    /// ends at the loading path's far unstable zero.
    pub fn point_of_no_return_um(&self, from: State, to: State) -> Option<f32> {
        let e = &self.equilibria;
        let r = self.return_path.as_ref();
        match (from, to) {
            (State::Center, State::Up) => Some(e.unstable_high_um),
            (State::Center, State::Down) | (State::Up, State::Down) => Some(e.unstable_low_um),
            (State::Up, State::Center) => {
                Some(r.map_or(e.unstable_high_um, |r| r.unstable_high_um))
            }
            (State::Down, State::Center) => {
                Some(r.map_or(e.unstable_low_um, |r| r.unstable_low_um))
            }
            (State::Down, State::Up) => Some(e.unstable_high_um),
            _ => None,
        }
    }

    /// Whether open loop can make the transition `from -> to` ([`Dynamics::open_loop`]);
    /// [`OpenLoopVerdict::Unknown`] for a table without dynamics, and for `from == to`.
    pub fn open_loop_verdict(&self, from: State, to: State) -> OpenLoopVerdict {
        let i = self
            .windows
            .iter()
            .position(|w| w.from == from && w.to == to);
        match (&self.dynamics, i) {
            (Some(d), Some(i)) => d
                .open_loop
                .get(i)
                .copied()
                .unwrap_or(OpenLoopVerdict::Unknown),
            _ => OpenLoopVerdict::Unknown,
        }
    }

    /// The shaped open-loop profile from `from` (up or down) to center
    /// ([`Dynamics::shaped_to_center`]); `None` for center, or a table without one.
    pub fn shaped_to_center(&self, from: State) -> Option<ShapedPulses> {
        let d = self.dynamics.as_ref()?;
        match from {
            State::Up => d.shaped_to_center[0],
            State::Down => d.shaped_to_center[1],
            State::Center => None,
        }
    }

    /// The state whose basin holds `x_um`.
    #[inline]
    pub fn classify(&self, x_um: f32) -> Result<State> {
        self.equilibria.classify(x_um)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_period_is_the_longest_whole_one_and_at_least_1_us() {
        assert_eq!(whole_period_us(2.1513443), 2);
        assert_eq!(whole_period_us(3.0), 3);
        assert_eq!(whole_period_us(0.6), 1);
        assert_eq!(whole_period_us(f32::NAN), 1);
        assert_eq!(whole_period_us(-2.0), 1);
        assert_eq!(whole_period_us(f32::INFINITY), u32::MAX);
    }

    #[test]
    fn a_window_of_f64_reads_as_one_of_f32() {
        let w = SwitchWindow {
            from: State::Up,
            to: State::Center,
            force_min_un: Some(-34.0532_f64),
            force_max_un: Some(-25.9161),
        };
        assert!(w.admits(-30.0) && !w.admits(-20.0) && !w.admits(f64::NAN));
        assert!(!w.is_empty());
        assert_eq!(w.to_string(), "up -> center: -34.053 .. -25.916 uN");
        let t: SwitchWindow = w.map(|v| v as f32);
        assert_eq!(t.force_min_un, Some(-34.0532_f32));
        assert!(t.admits(-30.0) && !t.admits(f32::NAN));
        let empty = SwitchWindow {
            force_max_un: Some(-35.0),
            ..w
        };
        assert!(empty.is_empty());
        assert_eq!(
            empty.to_string(),
            "up -> center: -34.053 .. -35.000 uN (EMPTY)"
        );
        let open = SwitchWindow::<f32> {
            from: State::Center,
            to: State::Up,
            force_min_un: Some(35.07),
            force_max_un: None,
        };
        assert_eq!(open.width_un(), f32::INFINITY);
        assert_eq!(open.to_string(), "center -> up: +35.070 .. none uN");
    }

    #[test]
    fn names_parse_back() {
        for s in State::ALL {
            assert_eq!(State::parse(s.as_str()), Some(s));
        }
        for k in ModelKind::ALL {
            assert_eq!(ModelKind::parse(&k.to_string()), Some(k));
        }
        assert_eq!(State::parse("middle"), None);
        assert_eq!(ModelKind::default(), ModelKind::Prbm);
    }
}
