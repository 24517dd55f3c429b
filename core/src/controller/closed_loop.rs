//! Closed loop (position sensor): locate, drive to the release point, release, brake,
//! come to rest, judge by the rest.
//!
//! - **Locating.** Every command starts from where the readings say the shuttle is, also
//!   after a fault or a [`super::Controller::reset`]: a fresh reading within
//!   `verify_tolerance_um` of a stable point the controller knows (and not moving) starts
//!   the leg at the next step (a command to where it already rests ends verified);
//!   otherwise the controller waits for the shuttle to come to rest and judges that rest
//!   first. A leg always starts at the step after the one that located or judged the
//!   shuttle (the `Starting` phase): the costliest steps do not add up.
//! - **Driving.** Each leg drives with the weakest usable force of its window (the
//!   threshold plus margin plus half the resolution), ramped over `ramp_us`, until the
//!   shuttle passes the leg's release point, or will pass it within the coming period at
//!   its speed (a snapping shuttle moves several um per period: one more period of drive
//!   would fling it into the far well). The release point is learned
//!   ([`super::learning`]): at first the table's point of no return (the return path's
//!   when leaving an outer state of a design whose parts snap) plus 5 % of the way on. A
//!   drive that reaches no release point within `timeout_us` releases and counts as no
//!   progress.
//! - **Braking.** From the release (once the shuttle is past the release point) until it
//!   first turns back, the controller brakes with `-gain * v`, on `v` the velocity foreseen
//!   over the coming period (the last one carried on by its change: a brake on the last
//!   period's speed lags the shuttle by a period), and not at all while the shuttle is
//!   turning (the last and the foreseen velocity disagree) or too slow to measure. With the
//!   table's dynamics known, not either when the table's force at the shuttle (and its
//!   mass) turns it within the coming period: by the readings alone the turn is seen a
//!   period late, and a brake held through it and the actuator's lag after it pushes the
//!   turned shuttle on (in the center well that sent a device less damped than its table
//!   back over a barrier); in the center well the brake stays on if the shuttle has the
//!   energy to cross the barrier ahead all the same (more than the least work the force
//!   does up to it). While the shuttle falls in towards the target, the brake stays below
//!   half the pull of the table's curve there, so that it cannot stop the shuttle just past
//!   its point of no return and make it fall back. It is capped at 80 % of the table's
//!   threshold that would pull the state of the basin the shuttle is in away, and by the
//!   actuator; with the table's moving mass, the gain is at most half the mass over the
//!   period (at most half the speed taken per period). A force against the velocity only
//!   takes energy out; the center well's later swings are not braked (sampled at a period
//!   of its own time scale the brake would lag and pump), an outer well's are, on the
//!   swings away from its stable point (soft and slow, the brake keeps up; that is where a
//!   shuttle that fell back would otherwise fly out of the well).
//! - **Still.** The shuttle is still when its readings stayed within
//!   `verify_tolerance_um` of each other for `settle_us / 5`; its rest position is the
//!   middle of the readings of the second half of that time (the ringing decayed most).
//!   A shuttle not yet still when `settle_us` ends, but ringing in the basin it should
//!   rest in (by the learned stable points), gets one more `settle_us` (a device less
//!   damped than its table rings down more slowly); only then is it not at rest.
//! - **Judging a rest.** The rest belongs to the state whose learned stable point is
//!   nearest (the device's own ordering D < C < U), and counts only within a band of the
//!   state's table position ([`super::REST_BAND_FRACTION`]); it teaches the controller
//!   that state's stable point. In the leg's target: verified, and the next leg starts
//!   (through center) or the switch ends. Back where the leg started after a release at
//!   the release point: the release fell back; it moves beyond the farthest point reached
//!   and the leg is tried again (not a failed try while the release can still move). Back
//!   after an early release (made because the point would be passed within the period):
//!   the next tries look half as far ahead. Back after passing the target's stable point
//!   (through its well and over the barrier it came from), or beyond the target: too much
//!   energy, a weaker force (at the weakest, a ramp twice as long) and a release moved
//!   back if fall-backs had moved it on. Anywhere else (off every band, not still within
//!   `settle_us` (twice that in the target's basin), no progress): a failed try, retried from where the shuttle rests, with
//!   the force stepped within the window by `1 / max_tries` of its usable range (stronger
//!   after no progress or falling short). After `max_tries` failed tries of a leg (or
//!   three times that many tries over the whole command) the switch ends in
//!   [`Fault::TriesExhausted`].
//! - **Readings.** A reading that is NaN, outside the table's range widened by 25 % of
//!   its span on each side (the outer wells are soft: a legitimate overshoot can leave
//!   the table's range), time-stamped in the future, or older than `stale_after_us` (or
//!   none at all for that long) is a fault at once ([`Fault::SensorNotFinite`],
//!   [`Fault::SensorOutOfRange`], [`Fault::SensorFromFuture`], [`Fault::SensorStale`]),
//!   never a position; the force is released at the same step. A caller's clock that goes
//!   back drops the readings kept.

use super::{
    math, Activity, After, ClosedPhase, Controller, Event, Fault, Job, Leg, Rest, State, DWELLING,
    TOTAL_TRIES_FACTOR,
};

/// What the service returns: the outcome, when the switch ended.
type Done = Option<Result<State, Fault>>;

/// A reading this close to a known stable point starts a leg at once only if the shuttle
/// moves less than `verify_tolerance_um` in this many us at its measured speed.
const SLOW_US: f32 = 10.0;

/// Early releases of one leg that may fall back in a command before they count as failed
/// tries: each halves how far ahead the next looks, so as many as the look-ahead may be
/// halved (after the fourth, a sixteenth of the period).
pub(super) const MAX_EARLY_FALL_BACKS: u8 = super::MAX_LOOK_AHEAD_HALVINGS;

/// Whether `x` lies beyond `mark` along the travel (upwards or downwards). For finite
/// numbers (as every reading and mark is) `x - mark` is 0 only where they are equal, so
/// its sign along the travel is the comparison: one multiply and one test instead of
/// two tests and a select on the Cortex-M4F.
#[inline(always)]
pub(super) fn beyond(upwards: bool, x: f32, mark: f32) -> bool {
    let along = if upwards { 1.0 } else { -1.0 };
    (x - mark) * along > 0.0
}

/// How a failed try changes the force of the next.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Force {
    Stronger,
    Weaker,
    Same,
}

/// The service's share of the closed loop (the interrupt's is in `interrupt.rs`): each
/// function takes a request the interrupt step left and returns the switch's outcome
/// when it ended.
impl Controller {
    /// The command's first fresh reading, at `x` (moving at `v`, when known): at rest
    /// on a known stable point, the leg starts at the next step (or the switch ends there
    /// already); else the controller waits for the shuttle to rest.
    pub(super) fn locate(&mut self, mut job: Job, x: f32, v: Option<f32>, now_us: u64) -> Done {
        let (s, _) = self.learned.rest_state(&self.table.equilibria, x);
        let tol = self.cfg.verify_tolerance_um;
        let near = math::abs(x - self.learned.equilibria.position_um(s)) <= tol;
        let slow = v.is_none_or(|v| math::abs(v) * SLOW_US <= tol);
        if near && slow {
            job.known = Some(s);
            if s == job.target {
                self.log(Event::Verified {
                    state: s,
                    x_um: x,
                    at_us: now_us,
                });
                return self.finish(s);
            }
            return self.start_next_step(job, now_us);
        }
        // Moving or off its stable points: let it come to rest first.
        self.settle_anew(job, now_us)
    }

    /// Waits for the shuttle to rest, with no leg to follow.
    fn settle_anew(&mut self, job: Job, now_us: u64) -> Done {
        self.activity = Activity::Closed {
            job,
            phase: ClosedPhase::Settling {
                after: After::Locating,
                since_us: now_us,
                wait: DWELLING,
            },
        };
        None
    }

    /// The next leg (from `job.known`) is planned now and starts at the next step: the
    /// step that judged a rest has done its share.
    fn start_next_step(&mut self, job: Job, now_us: u64) -> Done {
        self.retry_next_step(job, None, now_us)
    }

    /// [`Controller::start_next_step`], as a retry after `retry` (logged when the leg
    /// starts, with the force planned now).
    // Out of line (see "Code size" in the module docs): three callers.
    #[inline(never)]
    fn retry_next_step(&mut self, mut job: Job, retry: Option<Fault>, now_us: u64) -> Done {
        let Some(from) = job.known else {
            return self.settle_anew(job, now_us);
        };
        job.retry = retry;
        let leg = self.plan_leg(&mut job, from);
        self.activity = Activity::Closed {
            job,
            phase: ClosedPhase::Starting { leg },
        };
        None
    }

    /// A settle ended (`rest`) at `now_us` after `after`: judge it.
    pub(super) fn judge_rest(
        &mut self,
        mut job: Job,
        after: After,
        rest: Rest,
        now_us: u64,
    ) -> Done {
        match rest {
            Rest::Still { rest_um, .. } => self.judge(job, after, rest_um, now_us),
            Rest::NotStill { x_um } => {
                self.log(Event::Settled {
                    x_um,
                    at_us: now_us,
                });
                let (found, _) = self.learned.rest_state(&self.table.equilibria, x_um);
                job.known = None;
                self.failed(job, Fault::NotAtRest { x_um }, found, Force::Same, now_us)
            }
        }
    }

    /// The shuttle came to rest at `rest` after `after`: verified, next leg, moved
    /// release, retry or fault.
    fn judge(&mut self, mut job: Job, after: After, rest: f32, now_us: u64) -> Done {
        let (found, in_band) = self.learned.rest_state(&self.table.equilibria, rest);
        let verifies = in_band
            && match after {
                After::Released { leg, .. } | After::TimedOut { leg } => found == leg.to,
                After::Locating => found == job.target,
            };
        if !verifies {
            // A verified rest logs `Verified` only (it carries the rest position).
            self.log(Event::Settled {
                x_um: rest,
                at_us: now_us,
            });
        }
        if !in_band {
            job.known = None;
            let reason = Fault::NotAtStablePoint {
                state: found,
                x_um: rest,
            };
            return self.failed(job, reason, found, Force::Same, now_us);
        }
        job.known = Some(found);
        self.learned.record_rest(found, rest);
        let leg = match after {
            After::Released { leg, .. } | After::TimedOut { leg } => leg,
            After::Locating => {
                if found == job.target {
                    return self.verified(found, rest, now_us);
                }
                return self.start_next_step(job, now_us);
            }
        };
        if found == leg.to {
            job.failures = 0;
            let level = job.aim.map_or(0.0, |a| a.level);
            let steps = level * f32::from(self.cfg.max_tries) + 0.5;
            // `as` saturates; the level lies in 0 ..= 1.
            self.learned.verified_at(leg.from, leg.to, steps as u8);
            if found == job.target {
                return self.verified(found, rest, now_us);
            }
            self.log(Event::Verified {
                state: found,
                x_um: rest,
                at_us: now_us,
            });
            return self.start_next_step(job, now_us);
        }
        if found == leg.from {
            return self.back_where_it_started(job, after, leg, found, now_us);
        }
        // Beyond the target (an overshoot) or elsewhere.
        let e = &self.learned.equilibria;
        let overshot = if leg.upwards {
            e.position_um(found) > e.position_um(leg.to)
        } else {
            e.position_um(found) < e.position_um(leg.to)
        };
        let force = if overshot {
            if let After::Released { .. } = after {
                self.move_back(&leg, now_us);
            }
            Force::Weaker
        } else {
            Force::Stronger
        };
        let reason = Fault::WrongState {
            expected: leg.to,
            found,
        };
        self.failed(job, reason, found, force, now_us)
    }

    /// A try of `leg` came to rest where it started: no progress, a release that fell
    /// back (the release moves on), an early release that fell back (the next tries
    /// release on the point), or a shuttle that went past the target's stable point
    /// and came back (too much energy: a weaker force).
    fn back_where_it_started(
        &mut self,
        mut job: Job,
        after: After,
        leg: Leg,
        found: State,
        now_us: u64,
    ) -> Done {
        let (reach_um, early) = match after {
            After::Released {
                reach_um, early, ..
            } => (reach_um, early),
            _ => {
                let reason = Fault::NoProgress {
                    from: leg.from,
                    to: leg.to,
                };
                return self.failed(job, reason, found, Force::Stronger, now_us);
            }
        };
        let reason = Fault::WrongState {
            expected: leg.to,
            found,
        };
        let target_um = self.learned.equilibria.position_um(leg.to);
        if beyond(leg.upwards, reach_um, target_um) {
            // Through the target's well and back over the barrier it came from.
            job.early_fell_back = 0;
            self.move_back(&leg, now_us);
            return self.failed(job, reason, found, Force::Weaker, now_us);
        }
        // A shuttle that passed the release point and still came back (released early or
        // on the point) shows that the point of no return lies beyond its reach: that is
        // learned below. One released early that never reached the point says only that
        // the release was too early.
        let short = !beyond(leg.upwards, reach_um, leg.release_um);
        if early && short && job.early_fell_back < MAX_EARLY_FALL_BACKS {
            // The early release was too early: the next tries look half as far ahead.
            // Not a failed try (the leg changed how it releases), as a moved release.
            job.early_fell_back = job.early_fell_back.saturating_add(1);
            job.total = job.total.saturating_add(1);
            if job.total >= self.total_limit() {
                return self.exhausted(job, found, now_us);
            }
            return self.retry_next_step(job, Some(reason), now_us);
        }
        let moved = self
            .learned
            .fell_back(self.table, leg.from, leg.to, reach_um);
        let Some(release_um) = moved else {
            // The release cannot move on, or the shuttle came back from deeper than a
            // point of no return can lie: push harder.
            return self.failed(job, reason, found, Force::Stronger, now_us);
        };
        self.log(Event::ReleaseMoved {
            from: leg.from,
            to: leg.to,
            release_um,
            at_us: now_us,
        });
        job.total = job.total.saturating_add(1);
        if job.total >= self.total_limit() {
            return self.exhausted(job, found, now_us);
        }
        self.start_next_step(job, now_us)
    }

    /// Too much energy on `leg`: a release that fall-backs had moved on moves back a step.
    fn move_back(&mut self, leg: &Leg, now_us: u64) {
        if let Some(release_um) = self.learned.overshot(self.table, leg.from, leg.to) {
            self.log(Event::ReleaseMoved {
                from: leg.from,
                to: leg.to,
                release_um,
                at_us: now_us,
            });
        }
    }

    fn verified(&mut self, s: State, rest: f32, now_us: u64) -> Done {
        self.log(Event::Verified {
            state: s,
            x_um: rest,
            at_us: now_us,
        });
        self.finish(s)
    }

    fn total_limit(&self) -> u8 {
        self.cfg.max_tries.saturating_mul(TOTAL_TRIES_FACTOR)
    }

    // Out of line (see "Code size" in the module docs): three callers.
    #[inline(never)]
    fn exhausted(&mut self, job: Job, found: State, now_us: u64) -> Done {
        let fault = Fault::TriesExhausted {
            target: job.aim_state(),
            found,
            tries: job.failures,
        };
        self.fail(fault, now_us)
    }

    /// A failed try (`reason`), the shuttle resting in (or nearest) `found`: retried with
    /// the force stepped as `force` says, or the switch ends in a fault.
    fn failed(
        &mut self,
        mut job: Job,
        reason: Fault,
        found: State,
        force: Force,
        now_us: u64,
    ) -> Done {
        job.failures = job.failures.saturating_add(1);
        job.total = job.total.saturating_add(1);
        if job.failures >= self.cfg.max_tries || job.total >= self.total_limit() {
            return self.exhausted(job, found, now_us);
        }
        let step = 1.0 / f32::from(math::max_u8(self.cfg.max_tries, 1));
        if let Some(aim) = &mut job.aim {
            aim.level = match force {
                Force::Stronger => math::min(aim.level + step, 1.0),
                Force::Weaker => {
                    if aim.level <= 0.0 {
                        // Already the weakest force: a slower ramp brings less energy.
                        job.slower = job.slower.saturating_add(1).min(3);
                    }
                    math::max(aim.level - step, 0.0)
                }
                Force::Same => aim.level,
            };
        }
        match job.known {
            // The retry starts (and is logged, with its force) at the next step.
            Some(_) => self.retry_next_step(job, Some(reason), now_us),
            // Off every stable point: rest (or free) first.
            None => {
                self.log(Event::Retry {
                    try_no: job.failures.saturating_add(1),
                    force_un: 0.0,
                    after: reason,
                    at_us: now_us,
                });
                self.settle_anew(job, now_us)
            }
        }
    }
}
