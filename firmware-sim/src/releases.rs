//! What each of the closed loop's releases did, judged by the truth: did the shuttle go
//! on to the leg's target, or fall back to where it started?
//!
//! The closed loop drives each leg until the shuttle passes the leg's release point (at
//! first its table's point of no return plus 5 % of the way on; on a design whose parts
//! snap, leaving an outer state, the return path's), logs `Event::PointOfNoReturn` and
//! `Event::Released`, and lets the device finish the switch. Whether that worked the
//! controller learns only when the shuttle comes to rest; the simulator knows it then from
//! the device's true state. [`ReleaseWatch`] follows the events of one switch and the
//! shuttle's position every control period, and keeps one [`Release`] per release: where
//! the controller released, how far the shuttle got, and what the next rest the controller
//! judged was in truth ([`ReleaseOutcome`]). A release that falls back is one whose
//! shuttle came to rest where the leg started without having been beyond the target's
//! stable point (short of the device's point of no return); one that went through the
//! target's well and back over its barrier had too much energy instead.
//!
//! Promises: every `PointOfNoReturn` event of a switch gives exactly one [`Release`], in
//! order; an outcome is the truth at the controller's next judged rest (or
//! [`ReleaseOutcome::Unjudged`] when the switch ended first).

use dttm_core::controller::Event;
use dttm_core::table::State;

/// What became of one release.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReleaseOutcome {
    /// The shuttle came to rest in the leg's target.
    Reached,
    /// It came to rest where the leg started, never having passed the target's stable
    /// point: the release was before the device's point of no return.
    FellBack,
    /// It came to rest where the leg started after passing the target's stable point:
    /// too much energy, over the far barrier and back.
    ThroughAndBack,
    /// It came to rest in the third state.
    Beyond,
    /// The switch ended (a fault, the watchdog) before the controller judged a rest.
    Unjudged,
}

/// One release of the closed loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Release {
    /// The leg's start.
    pub from: State,
    /// The leg's target.
    pub to: State,
    /// The reading at which the controller released (its `PointOfNoReturn` event), um.
    pub x_um: f32,
    /// The true position then, um.
    pub true_x_um: f64,
    /// The true position one control period after the release, um (the controller
    /// releases when the shuttle is past its release point or will be within the period;
    /// NaN when the switch ended first).
    pub next_x_um: f64,
    /// The farthest true position along the leg's travel until the judged rest, um.
    pub reach_um: f64,
    /// What the rest was, in truth.
    pub outcome: ReleaseOutcome,
}

/// Follows one switch's events and positions ([`ReleaseWatch::event`] for each event as
/// the controller logs it, [`ReleaseWatch::period`] every control period).
#[derive(Debug, Clone)]
pub struct ReleaseWatch {
    /// The device's true stable points (down, center, up), um.
    stable_um: [f64; 3],
    leg: Option<(State, State)>,
    open: Option<Release>,
    /// The releases so far, in order.
    pub releases: Vec<Release>,
}

impl ReleaseWatch {
    /// A watch over a switch of the device whose true stable points are `stable_um`
    /// (down, center, up; um).
    pub fn new(stable_um: [f64; 3]) -> ReleaseWatch {
        ReleaseWatch {
            stable_um,
            leg: None,
            open: None,
            releases: Vec::new(),
        }
    }

    /// An event the controller logged, with the shuttle's true position and state now.
    pub fn event(&mut self, ev: &Event, true_x_um: f64, true_state: State) {
        match *ev {
            Event::SwitchStarted { from, to, .. } => self.leg = Some((from, to)),
            Event::PointOfNoReturn { x_um, .. } => {
                self.close(ReleaseOutcome::Unjudged);
                if let Some((from, to)) = self.leg {
                    self.open = Some(Release {
                        from,
                        to,
                        x_um,
                        true_x_um,
                        next_x_um: f64::NAN,
                        reach_um: true_x_um,
                        outcome: ReleaseOutcome::Unjudged,
                    });
                }
            }
            // A judged rest: `Settled` when it did not verify the try, `Verified` when it
            // did; a fault ends the switch.
            Event::Settled { .. } | Event::Verified { .. } => {
                if let Some(r) = self.open {
                    let outcome = if true_state == r.to {
                        ReleaseOutcome::Reached
                    } else if true_state == r.from {
                        if self.passed_target(&r) {
                            ReleaseOutcome::ThroughAndBack
                        } else {
                            ReleaseOutcome::FellBack
                        }
                    } else {
                        ReleaseOutcome::Beyond
                    };
                    self.close(outcome);
                }
            }
            Event::Fault { .. } => self.close(ReleaseOutcome::Unjudged),
            _ => {}
        }
    }

    /// The shuttle's true position at a control period.
    pub fn period(&mut self, true_x_um: f64) {
        if let Some(r) = &mut self.open {
            if r.next_x_um.is_nan() {
                r.next_x_um = true_x_um;
            }
            let up = upwards(r.from, r.to);
            if (up && true_x_um > r.reach_um) || (!up && true_x_um < r.reach_um) {
                r.reach_um = true_x_um;
            }
        }
    }

    /// Ends the switch: a release still open is unjudged.
    pub fn finish(mut self) -> Vec<Release> {
        self.close(ReleaseOutcome::Unjudged);
        self.releases
    }

    fn close(&mut self, outcome: ReleaseOutcome) {
        if let Some(mut r) = self.open.take() {
            r.outcome = outcome;
            self.releases.push(r);
        }
    }

    /// Whether the shuttle got beyond the target's true stable point along the leg.
    fn passed_target(&self, r: &Release) -> bool {
        let target = self.stable_um[rank(r.to)];
        if upwards(r.from, r.to) {
            r.reach_um > target
        } else {
            r.reach_um < target
        }
    }
}

fn rank(s: State) -> usize {
    match s {
        State::Down => 0,
        State::Center => 1,
        State::Up => 2,
    }
}

/// Whether a leg from `from` to `to` travels upwards (D < C < U).
fn upwards(from: State, to: State) -> bool {
    rank(to) > rank(from)
}

/// Totals over many switches' releases.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReleaseTotals {
    /// Releases.
    pub releases: usize,
    /// Of which reached the leg's target.
    pub reached: usize,
    /// Fell back (short of the device's point of no return).
    pub fell_back: usize,
    /// Went through the target's well and back.
    pub through_and_back: usize,
    /// Came to rest in the third state.
    pub beyond: usize,
    /// Not judged (the switch ended first).
    pub unjudged: usize,
}

impl ReleaseTotals {
    /// The totals of `releases`.
    pub fn of<'a>(releases: impl IntoIterator<Item = &'a Release>) -> ReleaseTotals {
        let mut t = ReleaseTotals::default();
        for r in releases {
            t.releases += 1;
            match r.outcome {
                ReleaseOutcome::Reached => t.reached += 1,
                ReleaseOutcome::FellBack => t.fell_back += 1,
                ReleaseOutcome::ThroughAndBack => t.through_and_back += 1,
                ReleaseOutcome::Beyond => t.beyond += 1,
                ReleaseOutcome::Unjudged => t.unjudged += 1,
            }
        }
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dttm_core::controller::Fault;

    fn started(from: State, to: State) -> Event {
        Event::SwitchStarted {
            from,
            to,
            force_un: 1.0,
            at_us: 0,
        }
    }

    #[test]
    fn each_release_is_judged_at_the_next_rest() {
        let mut w = ReleaseWatch::new([-21.0, 0.0, 21.0]);
        w.event(&started(State::Up, State::Center), 21.0, State::Up);
        w.event(
            &Event::PointOfNoReturn {
                x_um: 9.7,
                at_us: 10,
            },
            9.6,
            State::Up,
        );
        w.period(9.0);
        w.period(8.9);
        w.period(9.5); // back out: the reach stays the deepest point in
        w.event(
            &Event::Settled {
                x_um: 21.1,
                at_us: 400,
            },
            21.1,
            State::Up,
        );
        // The retry: released deeper, goes on to center.
        w.event(&started(State::Up, State::Center), 21.1, State::Up);
        w.event(
            &Event::PointOfNoReturn {
                x_um: 8.0,
                at_us: 500,
            },
            8.01,
            State::Up,
        );
        w.period(0.5);
        w.event(
            &Event::Verified {
                state: State::Center,
                x_um: 0.1,
                at_us: 900,
            },
            0.1,
            State::Center,
        );
        let r = w.finish();
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].outcome, ReleaseOutcome::FellBack);
        assert_eq!(r[0].reach_um, 8.9);
        assert_eq!(r[0].x_um, 9.7);
        assert_eq!(r[1].outcome, ReleaseOutcome::Reached);
        let t = ReleaseTotals::of(&r);
        assert_eq!((t.releases, t.reached, t.fell_back), (2, 1, 1));
    }

    #[test]
    fn through_the_center_and_back_is_not_a_fall_back_and_a_fault_leaves_it_unjudged() {
        let mut w = ReleaseWatch::new([-21.0, 0.0, 21.0]);
        w.event(&started(State::Up, State::Center), 21.0, State::Up);
        w.event(
            &Event::PointOfNoReturn {
                x_um: 8.0,
                at_us: 1,
            },
            8.0,
            State::Up,
        );
        w.period(-6.0);
        w.event(
            &Event::Settled {
                x_um: 21.0,
                at_us: 2,
            },
            21.0,
            State::Up,
        );
        w.event(&started(State::Center, State::Down), 0.0, State::Center);
        w.event(
            &Event::PointOfNoReturn {
                x_um: -9.0,
                at_us: 3,
            },
            -9.0,
            State::Center,
        );
        w.event(
            &Event::Fault {
                fault: Fault::SensorStale,
                at_us: 4,
            },
            -9.0,
            State::Center,
        );
        let r = w.finish();
        assert_eq!(r[0].outcome, ReleaseOutcome::ThroughAndBack);
        assert_eq!(r[0].reach_um, -6.0);
        assert_eq!(r[1].outcome, ReleaseOutcome::Unjudged);
    }
}
