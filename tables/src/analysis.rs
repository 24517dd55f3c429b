//! Equilibria, tristability and the switching thresholds of DESIGN.md section 4.
//!
//! The force curve is sampled on a grid over the analysis range, every sign change of
//! the force is refined to 1e-6 um (safeguarded Newton with the exact stiffness), and
//! every extreme of the force between two equilibria is refined to where the stiffness
//! vanishes. All forces are whole-device forces in uN, positive upwards.
//!
//! Every function runs on either model through [`ForceModel`] (`analyse(&Device)` for the
//! paper's PRBM, `analyse(&BeamDevice)` or `analyse(&Model)` likewise).

use crate::force_model::{CurvePoint, ForceModel};
use crate::model::{SolveError, MAX_STEP_UM};
use std::fmt;

/// Grid spacing used to find sign changes of the force and its extremes, um.
pub const GRID_STEP_UM: f64 = 0.05;
/// Equilibria are located to this accuracy, um.
pub const ROOT_TOL_UM: f64 = 1e-6;

/// Stable or unstable, from the sign of dF/dx.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stability {
    /// dF/dx > 0: a restoring force on both sides.
    Stable,
    /// dF/dx < 0.
    Unstable,
}

impl Stability {
    /// `"stable"` or `"unstable"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Stability::Stable => "stable",
            Stability::Unstable => "unstable",
        }
    }
}

/// A zero of the force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibrium {
    /// Position, um.
    pub x_um: f64,
    /// Whether it is a minimum of the energy along x.
    pub kind: Stability,
    /// dF/dx there, uN/um.
    pub stiffness_un_per_um: f64,
    /// Energy there, pJ.
    pub energy_pj: f64,
    /// Residual force there, uN.
    pub force_un: f64,
}

/// The three stable states of a tristable device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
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

    /// `"down"`, `"center"` or `"up"`.
    pub fn as_str(self) -> &'static str {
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

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An extreme of the force on an interval between equilibria.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extreme {
    /// Where it occurs, um.
    pub x_um: f64,
    /// Its value, uN.
    pub force_un: f64,
}

/// The constant forces that move the shuttle from one stable state to another: those
/// strictly between `force_min_un` and `force_max_un` (`None`: unbounded on that side).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// Starting state.
    pub from: State,
    /// Target state.
    pub to: State,
    /// Lower bound, uN, and where on the curve it comes from.
    pub force_min: Option<Extreme>,
    /// Upper bound, uN, and where on the curve it comes from.
    pub force_max: Option<Extreme>,
}

impl Transition {
    /// The lower bound, uN.
    pub fn force_min_un(&self) -> Option<f64> {
        self.force_min.map(|e| e.force_un)
    }
    /// The upper bound, uN.
    pub fn force_max_un(&self) -> Option<f64> {
        self.force_max.map(|e| e.force_un)
    }
    /// Width of a bounded window, uN (negative when it is empty); infinite when unbounded.
    pub fn width_un(&self) -> f64 {
        match (self.force_min_un(), self.force_max_un()) {
            (Some(a), Some(b)) => b - a,
            _ => f64::INFINITY,
        }
    }
    /// Whether some constant force makes this switch.
    pub fn is_possible(&self) -> bool {
        self.width_un() > 0.0
    }
}

/// The positions and force extremes of a tristable device (D < u- < C < u+ < U).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tristable {
    /// Stable down position D, um.
    pub down_um: f64,
    /// Unstable position between D and C, um.
    pub unstable_low_um: f64,
    /// Stable center position C, um.
    pub center_um: f64,
    /// Unstable position between C and U, um.
    pub unstable_high_um: f64,
    /// Stable up position U, um.
    pub up_um: f64,
    /// Max F on [D, u-] (positive).
    pub max_down_low: Extreme,
    /// Min F on [u-, C] (negative): the center -> down threshold.
    pub min_low_center: Extreme,
    /// Max F on [C, u+] (positive): the center -> up threshold.
    pub max_center_high: Extreme,
    /// Min F on [u+, U] (negative).
    pub min_high_up: Extreme,
}

impl Tristable {
    /// Stable position of a state, um.
    pub fn position_um(&self, s: State) -> f64 {
        match s {
            State::Down => self.down_um,
            State::Center => self.center_um,
            State::Up => self.up_um,
        }
    }

    /// The six transitions of DESIGN.md section 4.
    pub fn transitions(&self) -> Vec<Transition> {
        let t = |from, to, lo: Option<Extreme>, hi: Option<Extreme>| Transition {
            from,
            to,
            force_min: lo,
            force_max: hi,
        };
        let lower_of = |a: Extreme, b: Extreme| if a.force_un <= b.force_un { a } else { b };
        let upper_of = |a: Extreme, b: Extreme| if a.force_un >= b.force_un { a } else { b };
        vec![
            t(State::Center, State::Up, Some(self.max_center_high), None),
            t(State::Center, State::Down, None, Some(self.min_low_center)),
            t(
                State::Up,
                State::Center,
                Some(self.min_low_center),
                Some(self.min_high_up),
            ),
            t(
                State::Down,
                State::Center,
                Some(self.max_down_low),
                Some(self.max_center_high),
            ),
            t(
                State::Up,
                State::Down,
                None,
                Some(lower_of(self.min_high_up, self.min_low_center)),
            ),
            t(
                State::Down,
                State::Up,
                Some(upper_of(self.max_down_low, self.max_center_high)),
                None,
            ),
        ]
    }

    /// The state whose basin holds position `x_um` (the unstable positions are the edges;
    /// an edge itself belongs to the center).
    pub fn classify(&self, x_um: f64) -> State {
        if x_um < self.unstable_low_um {
            State::Down
        } else if x_um > self.unstable_high_um {
            State::Up
        } else {
            State::Center
        }
    }
}

/// Everything the tools report about one device.
#[derive(Debug, Clone, PartialEq)]
pub struct Analysis {
    /// The displacement range searched, um.
    pub range_um: (f64, f64),
    /// Every zero of the force in the range, in increasing x.
    pub equilibria: Vec<Equilibrium>,
    /// Present when the device is tristable.
    pub tristable: Option<Tristable>,
    /// Present when it is not: a plain statement why.
    pub not_tristable_because: Option<String>,
    /// Largest |force| on the curve over the range, uN, and where.
    pub peak_force: Extreme,
}

impl Analysis {
    /// The six transitions, empty when the device is not tristable.
    pub fn transitions(&self) -> Vec<Transition> {
        self.tristable.map(|t| t.transitions()).unwrap_or_default()
    }
}

/// The default displacement range searched for equilibria: two and a half times the
/// height of the as-fabricated tips above their anchors, at least 10 um.
pub fn default_range_um<M: ForceModel + ?Sized>(device: &M) -> (f64, f64) {
    let h = |g: &crate::design::PartGeometry| {
        g.lc_um * g.theta1o_deg.to_radians().sin().abs()
            + g.ls_um * g.theta2o_deg.to_radians().sin().abs()
    };
    let design = device.design();
    let span = (2.5 * h(&design.upper).max(h(&design.lower))).max(10.0);
    (-span, span)
}

/// Analyses a device over its default range.
pub fn analyse<M: ForceModel + ?Sized>(device: &M) -> Result<Analysis, SolveError> {
    analyse_range(device, default_range_um(device))
}

/// Analyses a device over `[lo, hi]` (which must contain 0).
pub fn analyse_range<M: ForceModel + ?Sized>(
    device: &M,
    range: (f64, f64),
) -> Result<Analysis, SolveError> {
    analyse_on_grid(device, range, GRID_STEP_UM)
}

/// Grid spacing of the cheaper analysis used by design exploration (maps, Monte Carlo),
/// um: five times [`GRID_STEP_UM`], with the same refinement of every root and extreme.
pub const COARSE_GRID_STEP_UM: f64 = 0.25;

/// [`analyse_range`] with the sign changes of the force searched on a grid of `step_um`
/// (at most [`MAX_STEP_UM`]); roots and extremes are refined exactly as there, so a
/// coarser grid changes no reported number, only the cost. On a grid coarser than
/// [`GRID_STEP_UM`], an interval whose cubic (Hermite, from the force and stiffness at its
/// ends) comes near zero is searched again at [`GRID_STEP_UM`], so that a close pair of
/// equilibria is not stepped over.
pub fn analyse_on_grid<M: ForceModel + ?Sized>(
    device: &M,
    (lo, hi): (f64, f64),
    step_um: f64,
) -> Result<Analysis, SolveError> {
    let step_um = if step_um.is_finite() && step_um > 0.0 {
        step_um.min(MAX_STEP_UM)
    } else {
        GRID_STEP_UM
    };
    let n_hi = (hi / step_um).ceil().max(1.0) as usize;
    let n_lo = (-lo / step_um).ceil().max(1.0) as usize;
    let mut xs = Vec::with_capacity(n_hi + n_lo + 1);
    for i in (1..=n_lo).rev() {
        xs.push(lo * i as f64 / n_lo as f64);
    }
    xs.push(0.0);
    for i in 1..=n_hi {
        xs.push(hi * i as f64 / n_hi as f64);
    }
    let mut pts = device.solve(&xs)?;
    if step_um > GRID_STEP_UM * 1.5 {
        pts = densify_near_zeros(device, pts)?;
    }
    let i0 = pts
        .iter()
        .position(|p| p.x_um() == 0.0)
        .expect("the grid holds x = 0");

    let mut equilibria = Vec::new();
    for w in pts.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if a.x_um() == 0.0 {
            continue; // zero handled on its own below
        }
        if b.x_um() == 0.0 {
            continue;
        }
        if a.force_un() == 0.0 || (a.force_un() > 0.0) != (b.force_un() > 0.0) {
            equilibria.push(refine_root(device, a, b)?);
        }
    }
    let c = &pts[i0];
    equilibria.push(Equilibrium {
        x_um: 0.0,
        kind: if c.stiffness_un_per_um() > 0.0 {
            Stability::Stable
        } else {
            Stability::Unstable
        },
        stiffness_un_per_um: c.stiffness_un_per_um(),
        energy_pj: c.energy_pj(),
        force_un: c.force_un(),
    });
    equilibria.sort_by(|p, q| p.x_um.total_cmp(&q.x_um));

    let peak = pts
        .iter()
        .max_by(|p, q| p.force_un().abs().total_cmp(&q.force_un().abs()))
        .expect("grid is not empty");
    let peak_force = Extreme {
        x_um: peak.x_um(),
        force_un: peak.force_un(),
    };

    let (tristable, why) = match classify(&equilibria) {
        Ok([d, um, cc, up, u]) => {
            let ext = |a: f64, b: f64, max: bool| extreme(device, &pts, a, b, max);
            let t = Tristable {
                down_um: d,
                unstable_low_um: um,
                center_um: cc,
                unstable_high_um: up,
                up_um: u,
                max_down_low: ext(d, um, true)?,
                min_low_center: ext(um, cc, false)?,
                max_center_high: ext(cc, up, true)?,
                min_high_up: ext(up, u, false)?,
            };
            (Some(t), None)
        }
        Err(why) => (None, Some(why)),
    };
    Ok(Analysis {
        range_um: (lo, hi),
        equilibria,
        tristable,
        not_tristable_because: why,
        peak_force,
    })
}

/// Inserts points at [`GRID_STEP_UM`] into every interval of a coarse grid whose Hermite
/// cubic comes within a tenth of the smaller end force of zero (or crosses it), where a
/// close pair of zeros could hide.
fn densify_near_zeros<M: ForceModel + ?Sized>(
    device: &M,
    pts: Vec<M::Point>,
) -> Result<Vec<M::Point>, SolveError> {
    let mut out = Vec::with_capacity(pts.len());
    for (i, a) in pts.iter().enumerate() {
        out.push(a.clone());
        let Some(b) = pts.get(i + 1) else { break };
        let h = b.x_um() - a.x_um();
        let suspicious = (a.force_un() > 0.0) == (b.force_un() > 0.0) && {
            let (fa, fb) = (a.force_un(), b.force_un());
            let (sa, sb) = (a.stiffness_un_per_um() * h, b.stiffness_un_per_um() * h);
            let floor = 0.1 * fa.abs().min(fb.abs());
            (1..16).any(|k| {
                let t = k as f64 / 16.0;
                let (t2, t3) = (t * t, t * t * t);
                let f = (2.0 * t3 - 3.0 * t2 + 1.0) * fa
                    + (t3 - 2.0 * t2 + t) * sa
                    + (-2.0 * t3 + 3.0 * t2) * fb
                    + (t3 - t2) * sb;
                (f > 0.0) != (fa > 0.0) || f.abs() < floor
            })
        };
        if suspicious {
            let n = (h.abs() / GRID_STEP_UM).ceil() as usize;
            let mut cur = a.clone();
            for k in 1..n {
                let x = a.x_um() + h * k as f64 / n as f64;
                if x == 0.0 {
                    continue;
                }
                cur = device.solve_from(&cur, x)?;
                out.push(cur.clone());
            }
        }
    }
    Ok(out)
}

/// The five positions D, u-, C, u+, U, or a plain statement why the zeros are not those
/// of a tristable device.
fn classify(eq: &[Equilibrium]) -> Result<[f64; 5], String> {
    let stable: Vec<f64> = eq
        .iter()
        .filter(|e| e.kind == Stability::Stable)
        .map(|e| e.x_um)
        .collect();
    let pattern: String = eq
        .iter()
        .map(|e| {
            if e.kind == Stability::Stable {
                'S'
            } else {
                'U'
            }
        })
        .collect();
    if pattern == "SUSUS" {
        let x: Vec<f64> = eq.iter().map(|e| e.x_um).collect();
        return Ok([x[0], x[1], x[2], x[3], x[4]]);
    }
    let list = stable
        .iter()
        .map(|x| format!("{x:+.3} um"))
        .collect::<Vec<_>>()
        .join(", ");
    Err(match stable.len() {
        0 => "no stable position was found".to_string(),
        1 => format!("monostable: the only stable position is at {list}"),
        2 => format!("bistable: the only stable positions are at {list}"),
        3 => format!("the stable positions ({list}) are not separated by unstable ones"),
        n => format!("{n} stable positions ({list}), not three"),
    })
}

/// Safeguarded Newton on F between two points of one branch whose forces differ in sign.
///
/// Both ends come from a continuation that refuses any step whose angles do not follow
/// the branch's tangents, and every trial point is continued from a bracket end, so the
/// parts stay on one branch throughout: a force that changes sign here does so through
/// zero, and the zero is refined like any other, to [`ROOT_TOL_UM`]. (A part that
/// snaps is a jump of its angles between branches, which the continuation reports as a
/// snap; it is never judged by the size of a force residual, which at a steep unstable
/// zero is rounding.)
fn refine_root<M: ForceModel + ?Sized>(
    device: &M,
    a: &M::Point,
    b: &M::Point,
) -> Result<Equilibrium, SolveError> {
    let (mut lo, mut hi) = if a.force_un() <= 0.0 {
        (a.clone(), b.clone())
    } else {
        (b.clone(), a.clone())
    };
    // lo has F <= 0, hi has F > 0 (positions in either order).
    let mut cur = if a.force_un().abs() < b.force_un().abs() {
        a.clone()
    } else {
        b.clone()
    };
    for _ in 0..200 {
        if cur.force_un() == 0.0 || (hi.x_um() - lo.x_um()).abs() < ROOT_TOL_UM * 0.01 {
            break;
        }
        let newton = cur.x_um() - cur.force_un() / cur.stiffness_un_per_um();
        let (l, h) = (lo.x_um().min(hi.x_um()), lo.x_um().max(hi.x_um()));
        let next = if newton.is_finite() && newton > l && newton < h {
            newton
        } else {
            0.5 * (l + h)
        };
        let converged = (next - cur.x_um()).abs() < ROOT_TOL_UM * 0.01;
        let p = near(device, &cur, next)?;
        if p.force_un() <= 0.0 {
            lo = p.clone();
        } else {
            hi = p.clone();
        }
        cur = p;
        if converged {
            break;
        }
    }
    // The bracket end or Newton iterate nearest to zero force.
    let best = [lo, hi, cur]
        .into_iter()
        .min_by(|p, q| p.force_un().abs().total_cmp(&q.force_un().abs()))
        .expect("non-empty");
    Ok(Equilibrium {
        x_um: best.x_um(),
        kind: if best.stiffness_un_per_um() > 0.0 {
            Stability::Stable
        } else {
            Stability::Unstable
        },
        stiffness_un_per_um: best.stiffness_un_per_um(),
        energy_pj: best.energy_pj(),
        force_un: best.force_un(),
    })
}

/// The device at `x`, continued from a nearby converged point.
fn near<M: ForceModel + ?Sized>(
    device: &M,
    from: &M::Point,
    x: f64,
) -> Result<M::Point, SolveError> {
    debug_assert!((x - from.x_um()).abs() <= 2.0 * MAX_STEP_UM + 1.0);
    device.solve_from(from, x)
}

/// The extreme (max when `max`, else min) of F on [a, b], refined where dF/dx = 0.
fn extreme<M: ForceModel + ?Sized>(
    device: &M,
    pts: &[M::Point],
    a: f64,
    b: f64,
    max: bool,
) -> Result<Extreme, SolveError> {
    let sign = if max { 1.0 } else { -1.0 };
    let inside = pts
        .iter()
        .enumerate()
        .filter(|(_, p)| p.x_um() > a && p.x_um() < b);
    let best =
        inside.max_by(|(_, p), (_, q)| (sign * p.force_un()).total_cmp(&(sign * q.force_un())));
    let Some((i, _)) = best else {
        // No grid point inside: the interval is narrower than the grid; take its middle.
        let mid = device.at(0.5 * (a + b))?;
        return Ok(Extreme {
            x_um: mid.x_um(),
            force_un: mid.force_un(),
        });
    };
    // Bracket the zero of the stiffness between the neighbours of the grid extreme.
    let l = if i > 0 { &pts[i - 1] } else { &pts[i] };
    let r = if i + 1 < pts.len() {
        &pts[i + 1]
    } else {
        &pts[i]
    };
    let (mut lo, mut hi) = (l.clone(), r.clone());
    if (lo.stiffness_un_per_um() > 0.0) == (hi.stiffness_un_per_um() > 0.0) {
        let p = &pts[i];
        return Ok(Extreme {
            x_um: p.x_um(),
            force_un: p.force_un(),
        });
    }
    let mut cur = pts[i].clone();
    for _ in 0..80 {
        if (hi.x_um() - lo.x_um()).abs() < 1e-9 {
            break;
        }
        let mid = 0.5 * (lo.x_um() + hi.x_um());
        let p = device.solve_from(&cur, mid)?;
        if (p.stiffness_un_per_um() > 0.0) == (lo.stiffness_un_per_um() > 0.0) {
            lo = p.clone();
        } else {
            hi = p.clone();
        }
        cur = p;
    }
    let best = [lo, hi, cur, pts[i].clone()]
        .into_iter()
        .max_by(|p, q| (sign * p.force_un()).total_cmp(&(sign * q.force_un())))
        .expect("non-empty");
    Ok(Extreme {
        x_um: best.x_um(),
        force_un: best.force_un(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beam::BeamDevice;
    use crate::design::Design;
    use crate::model::Device;

    #[test]
    fn paper_device_is_tristable_near_the_paper_positions() {
        let d = Device::new(&Design::paper_2009());
        let a = analyse(&d).unwrap();
        let t = a.tristable.expect("tristable");
        assert!((t.up_um - 21.1).abs() < 0.2, "{t:?}");
        assert!((t.down_um + 21.1).abs() < 0.2, "{t:?}");
        assert!(t.center_um.abs() < 1e-9);
        for e in &a.equilibria {
            assert!(e.force_un.abs() < 1e-6, "{e:?}");
        }
    }

    #[test]
    fn the_beam_model_runs_through_the_same_analysis() {
        let a = analyse(&BeamDevice::new(&Design::paper_2009())).unwrap();
        let t = a.tristable.expect("tristable under the beam model too");
        assert!(
            (t.up_um - 18.08).abs() < 0.05 && (t.down_um + 18.08).abs() < 0.05,
            "{t:?}"
        );
        assert!((t.max_center_high.force_un - 32.5).abs() < 0.2, "{t:?}");
        for e in &a.equilibria {
            assert!(e.force_un.abs() < 1e-6, "{e:?}");
        }
    }

    #[test]
    fn soft_frame_is_monostable() {
        let mut design = Design::paper_2009();
        design.upper.a_um = 20.0;
        design.lower.a_um = 20.0;
        let a = analyse(&Device::new(&design)).unwrap();
        assert!(a.tristable.is_none());
        assert!(a.not_tristable_because.unwrap().contains("monostable"));
    }
}
