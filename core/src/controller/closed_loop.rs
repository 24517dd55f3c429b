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
    driving, math, max_num, min_num, waiting, Activity, After, Brake, ClosedPhase, Controller,
    Dwell, Event, Fault, Inputs, Job, Leg, Outputs, Reading, State, NO_DWELL, TOTAL_TRIES_FACTOR,
};

/// A reading this close to a known stable point starts a leg at once only if the shuttle
/// moves less than `verify_tolerance_um` in this many us at its measured speed.
const SLOW_US: f32 = 10.0;

/// The velocity over the coming period from the last (`v`) and the one before (`prev_v`,
/// NaN: unknown; `even`: the readings lay one period apart), um/us; NaN when `v` is.
#[inline(always)]
fn foresee(v: f32, prev_v: f32, even: bool) -> f32 {
    if prev_v.is_nan() || !even {
        v
    } else {
        v + (v - prev_v)
    }
}

/// Early releases of one leg that may fall back before they count as failed tries (each
/// halves how far ahead the next looks: after three, a sixteenth of the period).
const MAX_EARLY_FALL_BACKS: u8 = 4;

/// Whether `x` lies beyond `mark` along the travel (upwards or downwards).
#[inline(always)]
fn beyond(upwards: bool, x: f32, mark: f32) -> bool {
    if upwards {
        x > mark
    } else {
        x < mark
    }
}

/// While the shuttle falls in towards its target, the brake stays below this fraction of
/// the pull of the device's curve there.
const BRAKE_PULL_FRACTION: f32 = 0.5;

/// How a failed try changes the force of the next.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Force {
    Stronger,
    Weaker,
    Same,
}

impl Controller {
    /// One closed-loop step. The phase's data is changed in place (a step that stays in
    /// its phase copies nothing of the switch); only a step that ends a phase copies what
    /// it needs.
    pub(super) fn step_closed(&mut self, now_us: u64, inputs: Inputs) -> Outputs {
        let Activity::Closed { job, .. } = &self.activity else {
            return waiting(u64::MAX); // only called while a closed-loop switch runs
        };
        let started_us = job.started_us;
        if let Some(r) = inputs.position {
            if let Err(f) = self.check_reading(r, now_us) {
                return self.fail(f, now_us);
            }
            // Accepted, the newest reading is at least as new as `r`: fresh, not stale.
            self.accept(r);
        } else {
            let reading = self.last;
            let fresh = self.have_reading
                && (reading.at_us >= started_us || self.age_ok(reading.at_us, now_us));
            let since = if fresh { reading.at_us } else { started_us };
            if now_us.saturating_sub(since) > u64::from(self.cfg.stale_after_us) {
                return self.fail(Fault::SensorStale, now_us);
            }
            if !fresh {
                // No reading yet since the command: wait (released).
                return waiting(self.next(now_us));
            }
        }
        let reading = self.last;
        match self.activity {
            Activity::Closed {
                job,
                phase: ClosedPhase::Locating,
            } => self.locate(job, reading.x_um, now_us),
            Activity::Closed {
                phase: ClosedPhase::Driving { leg, since_us },
                ..
            } => self.drive(leg, since_us, reading.x_um, now_us),
            Activity::Closed {
                mut job,
                phase: ClosedPhase::Starting { retry },
            } => match job.known {
                Some(from) => match self.plan_leg(&mut job, from) {
                    Some(leg) => {
                        if let Some(after) = retry {
                            self.log(Event::Retry {
                                try_no: job.failures.saturating_add(1),
                                force_un: leg.force_un,
                                after,
                                at_us: now_us,
                            });
                        }
                        self.begin(job, leg, now_us)
                    }
                    None => self.finish(from),
                },
                None => self.settle_anew(job, now_us),
            },
            _ => self.settle(reading, now_us),
        }
    }

    /// The running job's phase becomes `phase`.
    fn enter(&mut self, phase: ClosedPhase) {
        if let Activity::Closed { phase: p, .. } = &mut self.activity {
            *p = phase;
        }
    }

    fn next(&self, now_us: u64) -> u64 {
        now_us.saturating_add(u64::from(self.cfg.period_us))
    }

    /// The command's first fresh reading, at `x`.
    fn locate(&mut self, mut job: Job, x: f32, now_us: u64) -> Outputs {
        let (s, _) = self.learned.rest_state(&self.table.equilibria, x);
        let tol = self.cfg.verify_tolerance_um;
        let near = math::abs(x - self.learned.equilibria.position_um(s)) <= tol;
        let slow = self
            .velocity()
            .is_none_or(|v| math::abs(v) * SLOW_US <= tol);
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
    fn settle_anew(&mut self, job: Job, now_us: u64) -> Outputs {
        self.activity = Activity::Closed {
            job,
            phase: ClosedPhase::Settling {
                after: After::Locating,
                since_us: now_us,
                dwell: NO_DWELL,
                extended: false,
            },
        };
        waiting(self.next(now_us))
    }

    /// The next leg (from `job.known`) starts at the next step: the step that judged a
    /// rest has done its share (the worst step is what an interrupt budget must hold).
    fn start_next_step(&mut self, job: Job, now_us: u64) -> Outputs {
        self.retry_next_step(job, None, now_us)
    }

    /// [`Controller::start_next_step`], as a retry after `retry` (logged then, with the
    /// force it plans).
    fn retry_next_step(&mut self, job: Job, retry: Option<Fault>, now_us: u64) -> Outputs {
        self.activity = Activity::Closed {
            job,
            phase: ClosedPhase::Starting { retry },
        };
        waiting(self.next(now_us))
    }

    /// Starts driving `leg` at `now_us`.
    fn begin(&mut self, job: Job, leg: Leg, now_us: u64) -> Outputs {
        self.log_leg_start(&leg, now_us);
        self.activity = Activity::Closed {
            job,
            phase: ClosedPhase::Driving {
                leg,
                since_us: now_us,
            },
        };
        driving(self.ramped(&leg, 0), self.next(now_us))
    }

    fn drive(&mut self, leg: Leg, since_us: u64, x: f32, now_us: u64) -> Outputs {
        let next = self.next(now_us);
        let halvings = match &self.activity {
            Activity::Closed { job, .. } => job.early_fell_back,
            _ => 0,
        };
        let v = self.velocity_ahead();
        // Released when past the release point, or when it will be past it before the
        // next step at its speed (a snapping shuttle moves several um per period: the
        // drive of one more period would fling it into the far well); after early
        // releases that fell back, when it will be past it sooner than that.
        let horizon = self.cfg.period_us as f32 / f32::from(1u8 << halvings.min(4));
        let ahead = x + v.unwrap_or(0.0) * horizon;
        let past = beyond(leg.upwards, x, leg.release_um);
        let early = beyond(leg.upwards, ahead, leg.release_um);
        if past || early {
            self.log(Event::PointOfNoReturn {
                x_um: x,
                at_us: now_us,
            });
            let (brake, force) = match (past, v) {
                (true, Some(v)) => (Brake::On, self.brake_force(leg.to, v, x, true)),
                (true, None) => (Brake::On, 0.0),
                (false, _) => (Brake::Pending, 0.0),
            };
            self.enter(ClosedPhase::Settling {
                after: After::Released {
                    leg,
                    early: !past,
                    reach_um: x,
                    brake,
                },
                since_us: now_us,
                dwell: NO_DWELL,
                extended: false,
            });
            return driving(force, next);
        }
        let driven_us = now_us.saturating_sub(since_us);
        if driven_us >= u64::from(self.cfg.timeout_us) {
            self.log(Event::Released {
                x_um: Some(x),
                at_us: now_us,
            });
            self.enter(ClosedPhase::Settling {
                after: After::TimedOut { leg },
                since_us: now_us,
                dwell: NO_DWELL,
                extended: false,
            });
            return waiting(next);
        }
        driving(self.ramped(&leg, driven_us), next)
    }

    fn settle(&mut self, reading: Reading, now_us: u64) -> Outputs {
        let x = reading.x_um;
        let tol = self.cfg.verify_tolerance_um;
        let dwell_us = u64::from(self.dwell_us);
        let settle_us = u64::from(self.cfg.settle_us);
        // Updated in place: the dwell, the reach, the first swing's brake.
        let Activity::Closed {
            phase:
                ClosedPhase::Settling {
                    after,
                    since_us,
                    dwell,
                    extended,
                },
            ..
        } = &mut self.activity
        else {
            return waiting(u64::MAX); // only called while settling
        };
        // `x` is never NaN here, so a NaN minimum means no dwell is open.
        let lo = min_num(dwell.min_um, x);
        let hi = max_num(dwell.max_um, x);
        if dwell.min_um.is_nan() || hi - lo > tol {
            *dwell = Dwell {
                since_us: reading.at_us,
                min_um: x,
                max_um: x,
                late_min_um: f32::NAN,
                late_max_um: f32::NAN,
            };
        } else {
            dwell.min_um = lo;
            dwell.max_um = hi;
            if reading.at_us.saturating_sub(dwell.since_us) >= dwell_us / 2 {
                if dwell.late_min_um.is_nan() {
                    dwell.late_min_um = x;
                    dwell.late_max_um = x;
                } else {
                    dwell.late_min_um = min_num(dwell.late_min_um, x);
                    dwell.late_max_um = max_num(dwell.late_max_um, x);
                }
            }
        }
        let still = reading.at_us.saturating_sub(dwell.since_us) >= dwell_us;
        let mut timed_out = now_us.saturating_sub(*since_us) >= settle_us;
        if timed_out && !still && !*extended {
            // Still ringing at the limit, but in the basin it should rest in (by what
            // the controller knows of the device; any basin when it only locates the
            // shuttle): a device less damped than its table rings down more slowly.
            // One more `settle_us` before it counts as not at rest (a failed try).
            let in_aim = match after {
                After::Released { leg, .. } | After::TimedOut { leg } => {
                    self.learned.equilibria.classify(x) == Ok(leg.to)
                }
                After::Locating => true,
            };
            if in_aim {
                *extended = true;
                *since_us = now_us;
                timed_out = false;
            }
        }
        if still || timed_out {
            return self.settled(still, x, now_us);
        }
        // Not `velocity_ahead()`: the activity is borrowed (the fields are disjoint).
        let v = foresee(self.v_um_per_us, self.prev_v, self.even);
        let v = if v.is_nan() { None } else { Some(v) };
        // Whom the brake of the first swing aims at, if it acts.
        let mut first_swing = None;
        let mut ring_down = true;
        if let After::Released {
            leg,
            reach_um,
            brake,
            ..
        } = after
        {
            if beyond(leg.upwards, x, *reach_um) {
                *reach_um = x;
            }
            if *brake == Brake::Pending {
                if beyond(leg.upwards, x, leg.release_um) {
                    *brake = Brake::On;
                } else if v.is_some_and(|v| if leg.upwards { v < 0.0 } else { v > 0.0 }) {
                    // Fell back before the release point: the outer well's ring-down
                    // brake catches it (it would fly out of the soft well).
                    *brake = Brake::Off;
                }
            }
            if let (Brake::On, Some(v)) = (*brake, v) {
                // Brake on the first swing after the release (see the module docs).
                let back = if leg.upwards { v < 0.0 } else { v > 0.0 };
                if back {
                    *brake = Brake::Off;
                } else {
                    first_swing = Some(leg.to);
                }
            }
            ring_down = *brake == Brake::Off;
        }
        let Some(v) = v else {
            return waiting(self.next(now_us));
        };
        let force = match first_swing {
            Some(aim) => self.brake_force(aim, v, x, true),
            // After the first swing: in an outer well (soft, slow: the sampled brake
            // leads its swing by far less than a quarter period) the brake rings the
            // shuttle down, on the swings away from the stable point (that is where a
            // shuttle that fell back would otherwise fly out of the soft well).
            None if ring_down => match self.learned.equilibria.classify(x) {
                Ok(here) if here != State::Center => self.brake_force(here, v, x, false),
                _ => 0.0,
            },
            None => 0.0,
        };
        driving(force, self.next(now_us))
    }

    /// The shuttle came to rest (`still`), or `settle_us` passed without: judge it.
    fn settled(&mut self, still: bool, x: f32, now_us: u64) -> Outputs {
        let (mut job, after, dwell) = match &self.activity {
            Activity::Closed {
                job,
                phase: ClosedPhase::Settling { after, dwell, .. },
            } => (*job, *after, *dwell),
            _ => return waiting(u64::MAX),
        };
        let rest = if dwell.late_min_um.is_nan() {
            0.5 * (dwell.min_um + dwell.max_um)
        } else {
            0.5 * (dwell.late_min_um + dwell.late_max_um)
        };
        if !still {
            self.log(Event::Settled {
                x_um: x,
                at_us: now_us,
            });
            let (found, _) = self.learned.rest_state(&self.table.equilibria, x);
            job.known = None;
            return self.failed(
                job,
                Fault::NotAtRest { x_um: x },
                found,
                Force::Same,
                now_us,
            );
        }
        self.judge(job, after, rest, now_us)
    }

    /// The shuttle came to rest at `rest` after `after`: verified, next leg, moved
    /// release, retry or fault.
    fn judge(&mut self, mut job: Job, after: After, rest: f32, now_us: u64) -> Outputs {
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
            let steps = job.level * f32::from(self.cfg.max_tries) + 0.5;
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
    ) -> Outputs {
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

    fn verified(&mut self, s: State, rest: f32, now_us: u64) -> Outputs {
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

    fn exhausted(&mut self, job: Job, found: State, now_us: u64) -> Outputs {
        let fault = Fault::TriesExhausted {
            target: job.aim,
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
    ) -> Outputs {
        job.failures = job.failures.saturating_add(1);
        job.total = job.total.saturating_add(1);
        if job.failures >= self.cfg.max_tries || job.total >= self.total_limit() {
            return self.exhausted(job, found, now_us);
        }
        let step = 1.0 / f32::from(math::max_u8(self.cfg.max_tries, 1));
        job.level = match force {
            Force::Stronger => math::min(job.level + step, 1.0),
            Force::Weaker => {
                if job.level <= 0.0 {
                    // Already the weakest force: a slower ramp brings less energy.
                    job.slower = job.slower.saturating_add(1).min(3);
                }
                math::max(job.level - step, 0.0)
            }
            Force::Same => job.level,
        };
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

    /// The drive force `driven_us` into a leg, ramped linearly up to `force_un` over
    /// `ramp_us` so that the shuttle follows its curve up to the threshold instead of
    /// being flung at the point of no return by a step.
    fn ramped(&self, leg: &Leg, driven_us: u64) -> f32 {
        let (force_un, ramp) = (leg.force_un, leg.ramp_us);
        if ramp == 0 || driven_us >= u64::from(ramp) {
            return force_un;
        }
        // driven_us < ramp_us <= u32::MAX here.
        let t = driven_us as u32 as f32 + self.cfg.period_us as f32;
        force_un * math::min(1.0, t / ramp as f32)
    }

    /// The shuttle's speed from the last two readings, um/us (worked out when the newer
    /// was accepted).
    #[inline]
    pub(super) fn velocity(&self) -> Option<f32> {
        if self.v_um_per_us.is_nan() {
            None
        } else {
            Some(self.v_um_per_us)
        }
    }

    /// The curve the shuttle follows towards `aim`: the return path's on the way in from
    /// an outer state of a design whose parts snap, else the loading path's.
    fn curve(&self, aim: State) -> &crate::table::ForceTable {
        match (&self.table.return_path, aim) {
            (Some(r), State::Center) => &r.force,
            _ => &self.table.force,
        }
    }

    /// The shuttle's mean velocity over the coming period, um/us: the last two readings'
    /// velocity (the mean over the last period) carried on by the change since the pair
    /// before (when the readings are evenly spaced; else the last velocity). (Foreseeing
    /// it with the table's curve and mass was tried: on a device unlike its table the
    /// curve's force makes a phantom speed that the brake then pumps. The curve and mass
    /// only ever take a brake away, when they foretell a turn: see `brake_force`.)
    fn velocity_ahead(&self) -> Option<f32> {
        let v = foresee(self.v_um_per_us, self.prev_v, self.even);
        if v.is_nan() {
            None
        } else {
            Some(v)
        }
    }

    /// Braking on the first swing after `leg`'s release (see the module docs); 0 when
    /// not needed: within the tolerance of the target's stable point, or too slow to
    /// measure. Acts in whichever basin the shuttle is in, capped by what would pull that
    /// basin's state away. `v` is the foreseen velocity, um/us; `falling_in`: also while
    /// the shuttle moves towards `aim`'s stable point (else only while it moves away).
    fn brake_force(&self, aim: State, v: f32, x: f32, falling_in: bool) -> f32 {
        let b = &self.brake;
        // Too slow to measure, or turning within the coming period (the last period's
        // velocity and the foreseen one disagree): no brake, which would push the turned
        // shuttle on. (Written so that a NaN velocity brakes nothing.)
        let last = self.v_um_per_us;
        if !(last * v > 0.0 && math::abs(last) > b.v_min_um_per_us) {
            return 0.0;
        }
        let e = &self.learned.equilibria;
        // The table's force at `x` on the curve the shuttle follows towards `aim` (the
        // return path's on the way in from an outer state of a design whose parts
        // snap); looked up once, for the turn and for the pull below.
        let f = self.curve(aim).force_un(x);
        if let Some(dy) = &self.table.dynamics {
            // No brake when the device's own force turns the shuttle within the coming
            // period: a brake held through the turn (and the actuator's lag after it)
            // pushes the turned shuttle on. Sampled at a period of the center well's own
            // time scale, the readings' velocity tells a turn a period late (the
            // restoring force grows from 0 to its peak within a period). By the table's
            // force `f` at `x` and its mass: the velocity now (the last is the mean over
            // the period before) and at the end of the coming period.
            let f = f.unwrap_or(0.0);
            let per_mass = self.cfg.period_us as f32 / dy.mass_ng;
            let v_now = last - 0.5 * f * per_mass;
            let v_end = v_now - f * per_mass;
            if v_end * last <= 0.0 {
                // In the center well, unless the shuttle has the energy to cross the
                // barrier ahead all the same: more kinetic energy than the least work the
                // force does from here to the barrier (the triangle under a curve that
                // bulges above it between its peak and its zero). Near the barrier the
                // force falls as the shuttle climbs, and turns it later than the force
                // here tells, or not at all.
                let inside = x > e.unstable_low_um && x < e.unstable_high_um;
                let barrier = if last < 0.0 {
                    e.unstable_low_um
                } else {
                    e.unstable_high_um
                };
                let work = 0.5 * math::abs(f * (barrier - x));
                let kinetic = 0.5 * dy.mass_ng * v_now * v_now;
                if !inside || kinetic < work {
                    return 0.0;
                }
            }
        }
        let d = x - e.position_um(aim);
        // Oppose the velocity: the brake only ever takes energy out. `want` and the caps
        // are finite (a finite gain, a finite speed, limits checked by `new`).
        let mut want = self.brake_gain * math::abs(v);
        if d * v < 0.0 {
            if !falling_in {
                // Ringing down: coming back in from beyond the stable point (from the
                // side away from center, where a travel stop can send it back fast),
                // the brake pushes away from center and cannot make it fall back; from
                // the barrier's side it is the pull-capped case, not taken here.
                let outside = d * (e.position_um(aim) - e.center_um) > 0.0;
                return if outside {
                    self.capped_brake(want, v, x)
                } else {
                    0.0
                };
            }
            // Falling in towards `aim`: never more than a part of the pull of the
            // device there (as the table knows it), so that the brake cannot stop the
            // shuttle just past its point of no return and make it fall back.
            let pull = f.map_or(0.0, math::abs);
            want = min_num(want, BRAKE_PULL_FRACTION * pull);
        }
        self.capped_brake(want, v, x)
    }

    /// A brake of magnitude `want` against `v` at `x`, capped by the basin's limit.
    fn capped_brake(&self, want: f32, v: f32, x: f32) -> f32 {
        let b = &self.brake;
        let e = &self.learned.equilibria;
        // The basin the shuttle is in (`x` is finite here: checked on entry).
        let here = if x < e.unstable_low_um {
            0
        } else if x > e.unstable_high_um {
            2
        } else {
            1
        };
        if v > 0.0 {
            -min_num(want, b.down_un.get(here).copied().unwrap_or(0.0))
        } else {
            min_num(want, b.up_un.get(here).copied().unwrap_or(0.0))
        }
    }
}
