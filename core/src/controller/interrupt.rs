//! The interrupt path: what the controller does every sample ([`Controller::isr_step`]).
//!
//! It takes the reading and checks it, follows the ramp, compares with the release
//! point, brakes and counts the dwell, from what [`Controller::service`] worked out when
//! it planned the leg; nothing here loops (over the table, the events or anything else)
//! or logs: what it sees that the log must say it leaves as a note, and what needs
//! planning, learning or judging it leaves as a request (`ClosedPhase::Locate`,
//! `Wait::Judge`, `OpenPhase::Arrived`), holding the force released until the
//! service has taken it.
//!
//! A late service (several samples before the main loop runs) is safe: while a request
//! waits, the force stays 0 and every reading is still checked (a bad or stale one ends
//! the switch in a fault at once). A rest waiting to be judged is judged only while it
//! lasts: a reading that leaves its spread sends the settle back to waiting for a rest.
//! A first reading waiting to be located is replaced by each newer one. The notes a leg
//! can leave before it must wait for the service (its start, its release) fit the
//! controller's room for them, so none is lost; a sensor fault ends the switch at once
//! and is logged then (after the notes before it: a bounded few events, once a switch).

use super::closed_loop::beyond;
use super::{
    driving, math, max_num, min_num, waiting, Activity, After, Brake, ClosedPhase, Controller,
    Dwell, Fault, Inputs, Leg, Motion, Note, OpenPhase, Outputs, Reading, Rest, Spread, State,
    Velocity, Wait, DWELLING, IDLE_OUTPUTS,
};

/// While the shuttle falls in towards its target, the brake stays below this fraction of
/// the pull of the device's curve there.
const BRAKE_PULL_FRACTION: f32 = 0.5;

impl Controller {
    /// The interrupt step: one sample at `now_us` with the newest reading (if any): the
    /// force to command now and, when this sample ended the switch (a sensor fault, or a
    /// rest the service had judged), its outcome. Bounded and short: no loop, no
    /// planning, no log but a fault's (see docs/firmware.md for its cost on a Cortex-M4F). What it leaves for
    /// the main loop, [`Controller::service`] completes ([`Controller::needs_service`]
    /// says whether there is any); [`Controller::step`] is both in one call.
    pub fn isr_step(&mut self, now_us: u64, inputs: Inputs) -> Outputs {
        // A motion from before the caller's clock went back is forgotten at every sample:
        // `accept` starts afresh from an accepted reading, and each path that accepts
        // none calls `forget_if_clock_back` (here, in `sample_closed` and `isr_fail`).
        // Tested once per sample at its entry instead, it cost 10 instructions more.
        match self.activity {
            Activity::Idle(_) | Activity::Faulted(_) => {
                match inputs.position {
                    Some(r) if self.check_reading(r, now_us).is_ok() => self.accept(r, now_us),
                    _ => self.forget_if_clock_back(now_us),
                }
                IDLE_OUTPUTS
            }
            Activity::Open { .. } => {
                self.forget_if_clock_back(now_us);
                self.sample_open(now_us)
            }
            Activity::Closed { .. } => self.sample_closed(now_us, inputs),
        }
    }

    /// Forgets the motion when the caller's clock went back (restarted without a new
    /// controller): the readings kept are from its old time and say nothing now.
    #[inline(always)]
    fn forget_if_clock_back(&mut self, now_us: u64) {
        if self.motion.is_some_and(|m| m.last.at_us > now_us) {
            self.motion = None;
        }
    }

    /// Leaves `n` for the service to log (counted as dropped if there were no room,
    /// which the phases leave no way to).
    // Out of line (see "Code size" in the module docs): five callers, each a sample or
    // two a leg, which a call costs less than a copy of the push costs flash.
    #[inline(never)]
    fn note(&mut self, n: Note) {
        if self.notes.push_back(n).is_err() {
            self.log.dropped = self.log.dropped.saturating_add(1);
        }
    }

    /// Ends the switch in `fault` from the interrupt: the notes before it and the fault
    /// are logged now (at most three events, once a switch: the switch is over).
    #[cold]
    #[inline(never)]
    fn isr_fail(&mut self, fault: Fault, now_us: u64) -> Outputs {
        self.forget_if_clock_back(now_us);
        self.log_notes();
        let _ = self.fail(fault, now_us);
        Outputs {
            force_un: 0.0,
            done: Some(Err(fault)),
            next_step_at_us: u64::MAX,
        }
    }

    fn next(&self, now_us: u64) -> u64 {
        now_us.saturating_add(u64::from(self.cfg.period_us))
    }

    // ---- open loop ----

    fn sample_open(&mut self, now_us: u64) -> Outputs {
        let hold = u64::from(self.cfg.hold_us);
        let settle = u64::from(self.cfg.settle_us);
        let next = self.next(now_us);
        let table = self.table;
        let Activity::Open { phase, .. } = &mut self.activity else {
            return IDLE_OUTPUTS; // only called while an open-loop switch runs
        };
        match *phase {
            OpenPhase::Holding { leg, since_us } => {
                if now_us.saturating_sub(since_us) < hold {
                    let f = leg.force_un;
                    return driving(self.clamp(f), since_us.saturating_add(hold));
                }
                *phase = OpenPhase::Waiting {
                    leg: Some(leg),
                    since_us: now_us,
                };
                self.note(Note::HoldEnded { at_us: now_us });
                waiting(now_us.saturating_add(settle))
            }
            OpenPhase::Shaped { leg, since_us } => {
                let t = now_us.saturating_sub(since_us);
                if let Some(p) = table.shaped_to_center(leg.from) {
                    let (push, brake) = (u64::from(p.push_us), u64::from(p.brake_us));
                    if t < push {
                        return driving(self.clamp(p.push_un), since_us.saturating_add(push));
                    }
                    if t < push.saturating_add(brake) {
                        let end = since_us.saturating_add(push).saturating_add(brake);
                        return driving(self.clamp(p.brake_un), end);
                    }
                }
                *phase = OpenPhase::Waiting {
                    leg: Some(leg),
                    since_us: now_us,
                };
                self.note(Note::HoldEnded { at_us: now_us });
                waiting(now_us.saturating_add(settle))
            }
            OpenPhase::Waiting { leg, since_us } => {
                if leg.is_some() && now_us.saturating_sub(since_us) < settle {
                    return waiting(since_us.saturating_add(settle));
                }
                *phase = OpenPhase::Arrived { leg, at_us: now_us };
                waiting(next)
            }
            OpenPhase::Arrived { .. } => waiting(next),
        }
    }

    // ---- closed loop ----

    /// One closed-loop sample. The phase's data is changed in place: a sample copies
    /// nothing of the switch.
    fn sample_closed(&mut self, now_us: u64, inputs: Inputs) -> Outputs {
        let Activity::Closed { job, .. } = &self.activity else {
            return IDLE_OUTPUTS; // only called while a closed-loop switch runs
        };
        let started_us = job.started_us;
        let next = self.next(now_us);
        if let Some(r) = inputs.position {
            if let Err(f) = self.check_reading(r, now_us) {
                return self.isr_fail(f, now_us);
            }
            // Accepted, the newest reading is at least as new as `r`: fresh, not stale.
            self.accept(r, now_us);
        } else {
            self.forget_if_clock_back(now_us);
            let fresh = self
                .motion
                .filter(|m| m.last.at_us >= started_us || self.age_ok(m.last.at_us, now_us));
            let since = fresh.map_or(started_us, |m| m.last.at_us);
            if now_us.saturating_sub(since) > u64::from(self.cfg.stale_after_us) {
                return self.isr_fail(Fault::SensorStale, now_us);
            }
            if fresh.is_none() {
                // No reading yet since the command: wait (released).
                return waiting(next);
            }
        }
        let Some(motion) = self.motion else {
            return waiting(next); // accepted above: there is one
        };
        let x = motion.last.x_um;
        let tol = self.cfg.verify_tolerance_um;
        let Activity::Closed { job, phase } = &mut self.activity else {
            return IDLE_OUTPUTS;
        };
        match phase {
            ClosedPhase::Locating | ClosedPhase::Locate { .. } => {
                // The newest reading waits for the service to locate the shuttle.
                *phase = ClosedPhase::Locate {
                    x_um: x,
                    v_um_per_us: motion.velocity.map(|v| v.last_um_per_us),
                    at_us: now_us,
                };
                waiting(next)
            }
            ClosedPhase::Starting { leg: Some(leg) } => {
                let leg = *leg;
                *phase = ClosedPhase::Driving {
                    leg,
                    since_us: now_us,
                };
                self.note(Note::Began {
                    from: leg.from,
                    to: leg.to,
                    force_un: leg.force_un,
                    at_us: now_us,
                });
                driving(self.clamp(self.ramped(&leg, 0)), next)
            }
            ClosedPhase::Starting { leg: None } => {
                // At rest in the target already (a try that came to rest there).
                let Some(s) = job.known else {
                    *phase = ClosedPhase::Settling {
                        after: After::Locating,
                        since_us: now_us,
                        wait: DWELLING,
                    };
                    return waiting(next);
                };
                self.activity = Activity::Idle(s);
                Outputs {
                    force_un: 0.0,
                    done: Some(Ok(s)),
                    next_step_at_us: u64::MAX,
                }
            }
            ClosedPhase::Driving { leg, since_us } => {
                let (leg, since_us) = (*leg, *since_us);
                let f = self.drive(leg, since_us, motion, now_us);
                driving(self.clamp(f), next)
            }
            ClosedPhase::Settling {
                since_us,
                wait: wait @ Wait::Judge { .. },
                ..
            } => {
                // A rest waits for its judgement only while it lasts.
                if let Wait::Judge {
                    rest: Rest::Still { dwell, .. },
                    ..
                } = wait
                {
                    let moved = max_num(dwell.max_um, x) - min_num(dwell.min_um, x) > tol;
                    if moved {
                        *since_us = now_us;
                        *wait = DWELLING;
                    }
                }
                waiting(next)
            }
            ClosedPhase::Settling { .. } => {
                let f = self.settle(motion, now_us);
                driving(self.clamp(f), next)
            }
        }
    }

    /// The force of a drive sample.
    #[inline(always)]
    fn drive(&mut self, leg: Leg, since_us: u64, motion: Motion, now_us: u64) -> f32 {
        let x = motion.last.x_um;
        let v = motion.velocity;
        // Released when past the release point, or when it will be past it before the
        // next step at its speed (a snapping shuttle moves several um per period: the
        // drive of one more period would fling it into the far well); after early
        // releases that fell back, when it will be past it sooner than that.
        let ahead = x + v.map_or(0.0, |v| v.ahead_um_per_us) * leg.horizon_us;
        let past = beyond(leg.upwards, x, leg.release_um);
        let early = beyond(leg.upwards, ahead, leg.release_um);
        if past || early {
            self.note(Note::PointOfNoReturn {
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
                wait: DWELLING,
            });
            return force;
        }
        let driven_us = now_us.saturating_sub(since_us);
        if driven_us >= u64::from(self.cfg.timeout_us) {
            self.note(Note::Released {
                x_um: x,
                at_us: now_us,
            });
            self.enter(ClosedPhase::Settling {
                after: After::TimedOut { leg },
                since_us: now_us,
                wait: DWELLING,
            });
            return 0.0;
        }
        self.ramped(&leg, driven_us)
    }

    /// The running job's phase becomes `phase`.
    fn enter(&mut self, phase: ClosedPhase) {
        if let Activity::Closed { phase: p, .. } = &mut self.activity {
            *p = phase;
        }
    }

    /// The force of a settle sample (0 at the sample that leaves a rest to judge).
    #[inline(always)]
    fn settle(&mut self, motion: Motion, now_us: u64) -> f32 {
        if let Some(rest) = self.dwell(motion.last, now_us) {
            // The service judges it (force released meanwhile). Only the wait changes:
            // what the settle follows stays in place.
            if let Activity::Closed {
                phase: ClosedPhase::Settling { wait, .. },
                ..
            } = &mut self.activity
            {
                *wait = Wait::Judge {
                    rest,
                    at_us: now_us,
                };
            }
            return 0.0;
        }
        self.settle_brake(motion)
    }

    /// The dwell's bookkeeping of a settle sample: the readings' spread since the
    /// shuttle was last found moving, and whether the settle ends at this sample (still
    /// for the dwell, or out of time): then how it rested.
    #[inline(always)]
    fn dwell(&mut self, reading: Reading, now_us: u64) -> Option<Rest> {
        let x = reading.x_um;
        let tol = self.cfg.verify_tolerance_um;
        let dwell_us = u64::from(self.dwell_us);
        let half_dwell_us = u64::from(self.dwell_us / 2);
        let settle_us = u64::from(self.cfg.settle_us);
        let equilibria = &self.learned.equilibria;
        // Updated in place: the dwell, and the settle's time when it is extended.
        let Activity::Closed {
            phase:
                ClosedPhase::Settling {
                    after,
                    since_us,
                    wait: Wait::Dwelling { dwell, extended },
                },
            ..
        } = &mut self.activity
        else {
            return None; // only called while dwelling
        };
        // The readings' time since the dwell began (0 when it begins at this one), and the
        // dwell.
        let (elapsed_us, d) = match dwell {
            Some(d) => {
                let all = Spread {
                    min_um: min_num(d.all.min_um, x),
                    max_um: max_num(d.all.max_um, x),
                };
                if all.max_um - all.min_um > tol {
                    *d = Dwell {
                        since_us: reading.at_us,
                        all: Spread::at(x),
                        late: None,
                    };
                    (0, &*d)
                } else {
                    d.all = all;
                    let elapsed_us = reading.at_us.saturating_sub(d.since_us);
                    if elapsed_us >= half_dwell_us {
                        d.late = Some(match d.late {
                            Some(l) => Spread {
                                min_um: min_num(l.min_um, x),
                                max_um: max_num(l.max_um, x),
                            },
                            None => Spread::at(x),
                        });
                    }
                    (elapsed_us, &*d)
                }
            }
            None => (
                0,
                &*dwell.insert(Dwell {
                    since_us: reading.at_us,
                    all: Spread::at(x),
                    late: None,
                }),
            ),
        };
        let still = (elapsed_us >= dwell_us).then(|| (d.rest_um(), d.all));
        let mut timed_out = now_us.saturating_sub(*since_us) >= settle_us;
        if timed_out && still.is_none() && !*extended {
            // Still ringing at the limit, but in the basin it should rest in (by what
            // the controller knows of the device; any basin when it only locates the
            // shuttle): a device less damped than its table rings down more slowly.
            // One more `settle_us` before it counts as not at rest (a failed try).
            let in_aim = match after {
                After::Released { leg, .. } | After::TimedOut { leg } => {
                    equilibria.classify(x) == Ok(leg.to)
                }
                After::Locating => true,
            };
            if in_aim {
                *extended = true;
                *since_us = now_us;
                timed_out = false;
            }
        }
        if let Some((rest_um, dwell)) = still {
            Some(Rest::Still { rest_um, dwell })
        } else if timed_out {
            Some(Rest::NotStill { x_um: x })
        } else {
            None
        }
    }

    /// The brake of a settle sample that goes on: on the first swing after a release,
    /// then ringing the shuttle down in an outer well (the release's reach and brake
    /// state updated in place).
    #[inline(always)]
    fn settle_brake(&mut self, motion: Motion) -> f32 {
        let x = motion.last.x_um;
        let v = motion.velocity;
        let Activity::Closed {
            phase: ClosedPhase::Settling { after, .. },
            ..
        } = &mut self.activity
        else {
            return 0.0; // only called while settling
        };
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
                } else if v.is_some_and(|v| {
                    let v = v.ahead_um_per_us;
                    if leg.upwards {
                        v < 0.0
                    } else {
                        v > 0.0
                    }
                }) {
                    // Fell back before the release point: the outer well's ring-down
                    // brake catches it (it would fly out of the soft well).
                    *brake = Brake::Off;
                }
            }
            if let (Brake::On, Some(v)) = (*brake, v) {
                // Brake on the first swing after the release (see the module docs).
                let v = v.ahead_um_per_us;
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
            return 0.0;
        };
        match first_swing {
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
        }
    }

    /// The drive force `driven_us` into a leg, ramped linearly up to `force_un` over
    /// `ramp_us` so that the shuttle follows its curve up to the threshold instead of
    /// being flung at the point of no return by a step.
    #[inline]
    fn ramped(&self, leg: &Leg, driven_us: u64) -> f32 {
        let (force_un, ramp) = (leg.force_un, leg.ramp_us);
        if ramp == 0 || driven_us >= u64::from(ramp) {
            return force_un;
        }
        // driven_us < ramp_us <= u32::MAX here.
        let t = driven_us as u32 as f32 + self.period;
        force_un * math::min(1.0, t / ramp as f32)
    }

    /// The curve the shuttle follows towards `aim`: the return path's on the way in from
    /// an outer state of a design whose parts snap, else the loading path's.
    fn curve(&self, aim: State) -> &crate::table::ForceTable {
        match (&self.table.return_path, aim) {
            (Some(r), State::Center) => &r.force,
            _ => &self.table.force,
        }
    }

    /// Braking on the first swing after a leg's release (see the closed loop's docs); 0
    /// when not needed: too slow to measure, or turning. Acts in whichever basin the
    /// shuttle is in, capped by what would pull that basin's state away. `vel` is the
    /// velocity from the readings (the brake opposes the foreseen one); `falling_in`:
    /// also while the shuttle moves towards `aim`'s stable point (else only while it
    /// moves away).
    fn brake_force(&self, aim: State, vel: Velocity, x: f32, falling_in: bool) -> f32 {
        let b = &self.brake;
        let v = vel.ahead_um_per_us;
        // Too slow to measure, or turning within the coming period (the last period's
        // velocity and the foreseen one disagree): no brake, which would push the turned
        // shuttle on.
        let last = vel.last_um_per_us;
        if !(last * v > 0.0 && math::abs(last) > b.v_min_um_per_us) {
            return 0.0;
        }
        let e = &self.learned.equilibria;
        let aim_um = e.position_um(aim);
        let d = x - aim_um;
        // Coming back in towards `aim`'s stable point, ringing down, from the barrier's
        // side: no brake (the pull-capped case is the falling-in one, below). Decided
        // before anything is looked up.
        let outside = d * (aim_um - e.center_um) > 0.0;
        if d * v < 0.0 && !falling_in && !outside {
            return 0.0;
        }
        // The table's force at `x` on the curve the shuttle follows towards `aim` (the
        // return path's on the way in from an outer state of a design whose parts
        // snap); looked up once, for the turn and for the pull below.
        // A point the table does not cover counts as no force.
        let f = self.curve(aim).force_un(x).unwrap_or(0.0);
        // The most brake that cannot turn the shuttle within the coming period (with the
        // device's own force), when the mass is known.
        let mut no_turn = f32::INFINITY;
        if let Some(turn) = &self.turn {
            // No brake when the device's own force turns the shuttle within the coming
            // period: a brake held through the turn (and the actuator's lag after it)
            // pushes the turned shuttle on. Sampled at a period of the center well's own
            // time scale, the readings' velocity tells a turn a period late (the
            // restoring force grows from 0 to its peak within a period). By the table's
            // force `f` at `x` and its mass: the velocity now (the last is the mean over
            // the period before) and at the end of the coming period.
            let v_now = last - 0.5 * f * turn.per_mass;
            let v_end = v_now - f * turn.per_mass;
            // In the center well, whether the shuttle has the energy to cross the
            // barrier ahead: more kinetic energy than the least work the force does from
            // here to the barrier (the triangle under a curve that bulges above it
            // between its peak and its zero). Near the barrier the force falls as the
            // shuttle climbs, and turns it later than the force here tells, or not at
            // all.
            // (Only inside the center well: the work and the energy are worked out
            // only there.)
            let inside = x > e.unstable_low_um && x < e.unstable_high_um;
            let may_cross = inside && {
                let barrier = if last < 0.0 {
                    e.unstable_low_um
                } else {
                    e.unstable_high_um
                };
                let work = 0.5 * math::abs(f * (barrier - x));
                let kinetic = 0.5 * turn.mass_ng * v_now * v_now;
                kinetic >= work
            };
            if v_end * last <= 0.0 {
                // Turning within the period, unless it may cross the barrier all the
                // same: no brake.
                if !may_cross {
                    return 0.0;
                }
            } else if !may_cross {
                // Braked, the shuttle must still not turn within the period: the velocity
                // foreseen (`ahead`) carries on the acceleration of the period before,
                // which overstates it where the device's force changes sign (a shuttle
                // flung across the center well decelerates as it climbs the far side),
                // and a brake of half that velocity, held through the actuator's lag,
                // would stop the shuttle and throw it back over the barrier it came
                // from. `per_mass` is period / mass: this is the force that brings
                // `v_end` to 0 over the period. Not when the shuttle may cross the
                // barrier ahead: the force here overstates the slowing there (it falls
                // to 0 at the barrier), and the brake is what keeps the shuttle in.
                no_turn = math::abs(v_end) / turn.per_mass;
            }
        }
        // Oppose the velocity: the brake only ever takes energy out. `want` and the caps
        // are finite (a finite gain, a finite speed, limits checked by `new`).
        let mut want = min_num(self.brake_gain * math::abs(v), no_turn);
        if d * v < 0.0 {
            if !falling_in {
                // Ringing down: coming back in from beyond the stable point (from the
                // side away from center, where a travel stop can send it back fast),
                // the brake pushes away from center and cannot make it fall back (from
                // the barrier's side there is none: above).
                return self.capped_brake(want, v, x);
            }
            // Falling in towards `aim`: never more than a part of the pull of the
            // device there (as the table knows it), so that the brake cannot stop the
            // shuttle just past its point of no return and make it fall back.
            let pull = math::abs(f);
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

    // ---- readings ----

    pub(super) fn check_reading(&self, r: Reading, now_us: u64) -> Result<(), Fault> {
        // One test for both: NaN fails the range too, and is told apart only then.
        if !(r.x_um >= self.plausible_lo_um && r.x_um <= self.plausible_hi_um) {
            return Err(if r.x_um.is_nan() {
                Fault::SensorNotFinite
            } else {
                Fault::SensorOutOfRange
            });
        }
        if r.at_us > now_us {
            return Err(Fault::SensorFromFuture);
        }
        // `r.at_us <= now_us` here: the age needs no saturation.
        if now_us - r.at_us > u64::from(self.cfg.stale_after_us) {
            return Err(Fault::SensorStale);
        }
        Ok(())
    }

    fn age_ok(&self, at_us: u64, now_us: u64) -> bool {
        now_us.saturating_sub(at_us) <= u64::from(self.cfg.stale_after_us)
    }

    /// Takes an accepted reading (`r.at_us <= now_us`) into the motion: the velocity
    /// from it and the one before, and the velocity foreseen over the coming period.
    fn accept(&mut self, r: Reading, now_us: u64) {
        let period_us = self.cfg.period_us;
        let Some(m) = &mut self.motion else {
            self.motion = Some(Motion {
                last: r,
                velocity: None,
            });
            return;
        };
        if r.at_us <= m.last.at_us {
            if m.last.at_us > now_us {
                // The caller's clock went back: the motion starts afresh from `r`.
                *m = Motion {
                    last: r,
                    velocity: None,
                };
                return;
            }
            // Out of order: dropped; a second reading of the same instant replaces the
            // first (the velocity from the pair before stays).
            if r.at_us == m.last.at_us {
                m.last = r;
            }
            return;
        }
        let dt = r.at_us - m.last.at_us;
        // The same rounding as `dt as f32`, without the software u64 conversion (tens of
        // instructions on a 32-bit MCU) for the gaps that fit in 32 bits; and whether the
        // gap is one period, compared in 32 bits.
        let (dt_us, one_period) = match u32::try_from(dt) {
            Ok(dt) => (dt as f32, dt == period_us),
            Err(_) => (super::wide_to_f32(dt), false),
        };
        // Both positions are finite and plausible, `dt_us >= 1`: a finite velocity.
        let v = (r.x_um - m.last.x_um) / dt_us;
        let ahead = match m.velocity {
            Some(prev) if one_period => v + (v - prev.last_um_per_us),
            _ => v,
        };
        m.velocity = Some(Velocity {
            last_um_per_us: v,
            ahead_um_per_us: ahead,
        });
        m.last = r;
    }
}
