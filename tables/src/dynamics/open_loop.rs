//! Whether open-loop switching to center can work ([`OpenLoopToCenter`]): constant
//! forces across each window to center, each held and released, and where the shuttle
//! ends ([`HeldForce`], [`Ending`]).

use super::{
    Integration, Motion, Shuttle, StateDynamics, MARGIN_FRACTION, MAX_FORCE_STEPS, MAX_SETTLE_US,
    OPEN_LOOP_FORCES,
};
use crate::analysis::{State, Transition, Tristable};

/// Where a shuttle ends after a held force and its release.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ending {
    /// Trapped in a basin with no applied force: it comes to rest there.
    Rests(State),
    /// It left the model's range (it was flung far beyond an outer state).
    LeftRange {
        /// The last position inside, um.
        x_um: f64,
        /// Whether the force was still held.
        while_held: bool,
    },
    /// Still above a barrier when the simulation gave up.
    StillMoving,
}

/// One constant force of the open-loop sweep and its outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldForce {
    /// The force held, uN.
    pub force_un: f64,
    /// Where the shuttle ended.
    pub ending: Ending,
    /// Kinetic energy when the shuttle first crossed the far barrier (the unstable point
    /// beyond the center), pJ; `None` if it never did.
    pub far_barrier_spare_pj: Option<f64>,
    /// Integration steps taken.
    pub steps: usize,
}

/// Whether open-loop switching from an outer state to center can work.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenLoopToCenter {
    /// Up or down.
    pub from: State,
    /// The forces tried, evenly spread across the window less the margin at each edge
    /// (empty when the window is empty or narrower than twice the margin).
    pub forces: Vec<HeldForce>,
    /// The margin kept at each edge, uN.
    pub margin_un: f64,
    /// How long each force was held, us.
    pub hold_us: f64,
    /// Some force ends at rest in the center basin.
    pub works: bool,
    /// The verdict in words (why not, when it cannot work).
    pub why: String,
}

impl OpenLoopToCenter {
    /// The forces that end at rest in center, as (weakest, strongest) by magnitude.
    pub fn working_range_un(&self) -> Option<(f64, f64)> {
        let ok: Vec<f64> = self
            .forces
            .iter()
            .filter(|f| f.ending == Ending::Rests(State::Center))
            .map(|f| f.force_un)
            .collect();
        let first = *ok.first()?;
        let last = *ok.last()?;
        Some(if first.abs() <= last.abs() {
            (first, last)
        } else {
            (last, first)
        })
    }

    /// How many of the forces tried end at rest in center.
    pub fn working_forces(&self) -> usize {
        self.forces
            .iter()
            .filter(|f| f.ending == Ending::Rests(State::Center))
            .count()
    }
}

impl Shuttle<'_> {
    /// The basin the shuttle at `s` is trapped in, if it is: its mechanical energy below
    /// the barrier(s) of the basin it is in (`barriers_pj`: the energies at the lower and
    /// the upper point of no return; center is bounded by the lower of the two).
    pub(super) fn trapped_in(
        &self,
        tri: &Tristable,
        s: Motion,
        (e_low, e_high): (f64, f64),
    ) -> Option<State> {
        let e = self.energy_pj(s).unwrap_or(f64::INFINITY);
        let basin = tri.classify(s.x_um);
        let edge = match basin {
            State::Down => e_low,
            State::Center => e_low.min(e_high),
            State::Up => e_high,
        };
        (e < edge).then_some(basin)
    }

    /// From rest at `from`'s stable point, `force_un` held for `hold_us`, then released:
    /// where the shuttle ends (see [`HeldForce`]). `far_um` is the far barrier (the
    /// unstable point beyond the center, seen from `from`).
    pub fn hold_and_release(
        &self,
        tri: &Tristable,
        from: State,
        force_un: f64,
        hold_us: f64,
        integration: Integration,
    ) -> HeldForce {
        let far_um = match from {
            State::Up => tri.unstable_low_um,
            _ => tri.unstable_high_um,
        };
        let away = if from == State::Up { -1.0 } else { 1.0 };
        let mut s = Motion {
            x_um: tri.position_um(from),
            v_um_per_us: 0.0,
        };
        let mut out = HeldForce {
            force_un,
            ending: Ending::StillMoving,
            far_barrier_spare_pj: None,
            steps: 0,
        };
        let hold_steps = integration.steps(hold_us).count();
        let held = integration.steps(hold_us).map(|dt| (true, dt));
        let released = integration
            .steps(MAX_SETTLE_US)
            .take(MAX_FORCE_STEPS.saturating_sub(hold_steps))
            .map(|dt| (false, dt));
        let barrier = |u: f64| self.curve.energy_pj(u).unwrap_or(f64::INFINITY);
        let (e_low, e_high) = (barrier(tri.unstable_low_um), barrier(tri.unstable_high_um));
        for (held, dt_us) in held.chain(released) {
            if !held {
                if let Some(basin) = self.trapped_in(tri, s, (e_low, e_high)) {
                    out.ending = Ending::Rests(basin);
                    return out;
                }
            }
            let f = if held { force_un } else { 0.0 };
            out.steps += 1;
            let Some(next) = self.advance(&integration, s, f, dt_us) else {
                out.ending = Ending::LeftRange {
                    x_um: s.x_um,
                    while_held: held,
                };
                return out;
            };
            if out.far_barrier_spare_pj.is_none()
                && (s.x_um - far_um) * away < 0.0
                && (next.x_um - far_um) * away >= 0.0
            {
                let frac = (far_um - s.x_um) / (next.x_um - s.x_um);
                let v = s.v_um_per_us + frac * (next.v_um_per_us - s.v_um_per_us);
                out.far_barrier_spare_pj = Some(0.5 * self.mass_ng * v * v);
            }
            s = next;
        }
        out
    }
}

/// The margin open loop keeps at each edge of a window, uN: [`MARGIN_FRACTION`] of the
/// narrowest non-empty bounded window (1 uN when there is none, as the controller).
pub fn open_loop_margin_un(transitions: &[Transition]) -> f64 {
    let narrowest = transitions
        .iter()
        .map(|t| t.width_un())
        .filter(|w| w.is_finite() && *w > 0.0)
        .fold(f64::INFINITY, f64::min);
    if narrowest.is_finite() {
        MARGIN_FRACTION * narrowest
    } else {
        1.0
    }
}

fn fmt_q(q: f64) -> String {
    if q >= 10.0 {
        format!("{q:.0}")
    } else {
        format!("{q:.1}")
    }
}

/// The sweep of constant forces across the window of `t` (an outer state to center).
pub(super) fn open_loop_to_center(
    shuttle: &Shuttle<'_>,
    tri: &Tristable,
    t: &Transition,
    margin_un: f64,
    hold_us: f64,
    integration: Integration,
    states: &[StateDynamics; 3],
) -> OpenLoopToCenter {
    let from = t.from;
    let far = if from == State::Up {
        State::Down
    } else {
        State::Up
    };
    let mut result = OpenLoopToCenter {
        from,
        forces: Vec::new(),
        margin_un,
        hold_us,
        works: false,
        why: String::new(),
    };
    let (Some(lo), Some(hi)) = (t.force_min_un(), t.force_max_un()) else {
        result.why = format!("the {from} -> center window is unbounded: not a tristable window");
        return result;
    };
    if hi - lo <= 2.0 * margin_un {
        result.why = if hi <= lo {
            format!(
                "the {from} -> center window is empty (its bounds cross by {:.3} uN): no \
                 constant force makes this switch",
                lo - hi
            )
        } else {
            format!(
                "the {from} -> center window ({:.3} uN) is narrower than twice the margin \
                 open loop keeps from its edges ({margin_un:.3} uN)",
                hi - lo
            )
        };
        return result;
    }
    let (a, b) = (lo + margin_un, hi - margin_un);
    for i in 0..OPEN_LOOP_FORCES {
        let f = a + (b - a) * i as f64 / (OPEN_LOOP_FORCES - 1) as f64;
        result
            .forces
            .push(shuttle.hold_and_release(tri, from, f, hold_us, integration));
    }
    let n = result.forces.len();
    let ok = result.working_forces();
    let sweep_words = format!(
        "{n} constant forces from {a:+.3} to {b:+.3} uN ({margin_un:.3} uN kept from each edge), \
         each held {hold_us:.0} us then released,"
    );
    if ok > 0 {
        let (w, s) = result.working_range_un().unwrap_or((a, b));
        result.works = true;
        result.why = format!("{ok} of {sweep_words} end at rest in center ({w:+.3} .. {s:+.3} uN)");
        return result;
    }
    result.why = why_none_works(&result, shuttle, tri, far, &sweep_words, states);
    result
}

/// Why none of the sweep's forces (`result.forces`, described by `sweep_words`) ends at
/// rest in center, in words: how many carry the shuttle through center into `far`, how
/// many leave it where it was, how many leave it moving.
fn why_none_works(
    result: &OpenLoopToCenter,
    shuttle: &Shuttle<'_>,
    tri: &Tristable,
    far: State,
    sweep_words: &str,
    states: &[StateDynamics; 3],
) -> String {
    let from = result.from;
    let n = result.forces.len();
    let q = |s: State| {
        fmt_q(states[State::ALL.iter().position(|x| *x == s).unwrap_or(1)].quality_factor)
    };
    let damped = |s: State| {
        if states[State::ALL.iter().position(|x| *x == s).unwrap_or(1)].quality_factor > 0.5 {
            "underdamped"
        } else {
            "overdamped"
        }
    };
    let through: Vec<&HeldForce> = result
        .forces
        .iter()
        .filter(|f| {
            matches!(f.ending, Ending::Rests(s) if s == far)
                || matches!(f.ending, Ending::LeftRange { x_um, .. } if tri.classify(x_um) == far)
        })
        .collect();
    let spare = through
        .iter()
        .filter_map(|f| f.far_barrier_spare_pj)
        .fold(f64::INFINITY, f64::min);
    let stayed = result
        .forces
        .iter()
        .filter(|f| matches!(f.ending, Ending::Rests(s) if s == from))
        .count();
    let moving = n - through.len() - stayed;
    let through_words = {
        let mut s = format!(
            "carries the {} shuttle (Q {} in {from}, {} at center) through center into {far}",
            damped(from),
            q(from),
            q(State::Center)
        );
        if spare.is_finite() {
            s.push_str(&format!(
                ": {} at the far barrier ({:+.3} um) with {spare:.1} pJ of kinetic energy to spare",
                if through.len() == 1 {
                    "it arrives"
                } else {
                    "even the closest call arrives"
                },
                if far == State::Down {
                    tri.unstable_low_um
                } else {
                    tri.unstable_high_um
                }
            ));
        }
        let flung = through
            .iter()
            .filter_map(|f| match f.ending {
                Ending::LeftRange {
                    x_um,
                    while_held: true,
                } => Some(x_um),
                _ => None,
            })
            .count();
        if flung == through.len() && flung > 0 {
            let (lo, hi) = shuttle.curve.range_um();
            s.push_str(&format!(
                "; the held force then pulls it on beyond {far}, out of the model's range \
                 ({:+.1} um)",
                if far == State::Down { lo } else { hi }
            ));
        }
        s
    };
    if through.len() == n {
        format!("every one of {sweep_words} {through_words}")
    } else {
        let mut parts = Vec::new();
        if !through.is_empty() {
            parts.push(format!("{} {through_words}", through.len()));
        }
        if stayed > 0 {
            parts.push(format!("{stayed} leave it in {from}"));
        }
        if moving > 0 {
            parts.push(format!(
                "{moving} leave it still moving or out of the model's range"
            ));
        }
        format!(
            "none of {sweep_words} ends at rest in center: {}",
            parts.join("; ")
        )
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::paper;
    use super::super::*;
    use crate::design::{Damping, DynamicsSpec};

    #[test]
    fn a_heavily_damped_shuttle_can_switch_to_center_open_loop() {
        let (design, device, a) = paper();
        let spec = DynamicsSpec {
            mass_ng: design.dynamics.unwrap().mass_ng,
            damping: Damping::QualityFactor(0.7),
        };
        let d = compute(&device, &a, &spec).unwrap();
        for ol in &d.open_loop_to_center {
            assert!(ol.works, "{}", ol.why);
            let (w, s) = ol.working_range_un().unwrap();
            assert!(w.abs() <= s.abs());
        }
        // Slower than the paper's Q 16, and it still crosses (Q 0.7 > 1/2 at center).
        assert!(d.crossing_from_up.passed_center);
    }
}
