//! Open loop (no sensor): each leg holds one force inside its window for `hold_us`, then
//! waits `settle_us` and *assumes* it arrived ([`super::Event::Unverified`]). The hold
//! and the wait are timed by the interrupt step; the service plans each leg and logs. A command
//! whose route has a leg the table's dynamics say open loop cannot make is refused
//! before it starts ([`CommandError::OpenLoopCannot`]).

use super::{Activity, CommandError, Controller, Event, Fault, Job, Leg, OpenPhase, State};
use crate::table::{OpenLoopVerdict, ShapedPulses};

impl Controller {
    /// Refuses a command from `from` to `target` whose route has a leg the table says
    /// open loop cannot make (the legs [`Controller::plan_leg`] would plan: one, or two
    /// through center for up <-> down unless the route is direct).
    pub(super) fn open_route_possible(
        &self,
        from: State,
        target: State,
    ) -> Result<(), CommandError> {
        let via_center =
            from != target && from != State::Center && target != State::Center && !self.direct;
        let legs = if via_center {
            [(from, State::Center), (State::Center, target)]
        } else {
            [(from, target), (target, target)]
        };
        for (a, b) in legs {
            if a == b {
                continue;
            }
            let why = self.table.open_loop_verdict(a, b);
            if !why.can_work() {
                return Err(CommandError::OpenLoopCannot {
                    from: a,
                    to: b,
                    why,
                });
            }
            if why == OpenLoopVerdict::Shaped {
                self.playable(a, b)?;
            }
        }
        Ok(())
    }

    /// The shaped profile of `from -> center`, if this controller can play it: the forces
    /// within the actuator's limits, the durations whole control periods (and not zero).
    /// A `Shaped` verdict without a profile is refused as [`OpenLoopVerdict::Unknown`]
    /// would not be: the table promised one.
    pub(super) fn playable(&self, from: State, to: State) -> Result<ShapedPulses, CommandError> {
        let Some(p) = self.table.shaped_to_center(from) else {
            return Err(CommandError::OpenLoopCannot {
                from,
                to,
                why: OpenLoopVerdict::CarriedThrough,
            });
        };
        let period = self.cfg.period_us.max(1);
        let whole = |t: u32| t > 0 && t % period == 0;
        let l = &self.cfg.limits;
        let within = |f: f32| f <= l.max_up_un && f >= -l.max_down_un;
        if whole(p.push_us) && whole(p.brake_us) && within(p.push_un) && within(p.brake_un) {
            Ok(p)
        } else {
            Err(CommandError::ShapedNotPlayable { from, to })
        }
    }

    /// Starts an open-loop job from `from` (where the shuttle is assumed to rest).
    pub(super) fn start_open(&mut self, mut job: Job, from: State, now_us: u64) {
        let phase = match self.plan_leg(&mut job, from) {
            Some(leg) => {
                self.log_leg_start(&leg, now_us);
                self.open_phase(leg, now_us)
            }
            // Already there: the next step reports it.
            None => OpenPhase::Waiting {
                leg: None,
                since_us: now_us,
            },
        };
        self.activity = Activity::Open { job, phase };
    }

    /// How an open-loop leg starts at `now_us`: with the table's shaped profile where its
    /// verdict is [`OpenLoopVerdict::Shaped`] and this controller can play it (the
    /// command checked it), else holding the leg's force.
    fn open_phase(&self, leg: Leg, now_us: u64) -> OpenPhase {
        let shaped = self.table.open_loop_verdict(leg.from, leg.to) == OpenLoopVerdict::Shaped
            && self.playable(leg.from, leg.to).is_ok();
        if shaped {
            OpenPhase::Shaped {
                leg,
                since_us: now_us,
            }
        } else {
            OpenPhase::Holding {
                leg,
                since_us: now_us,
            }
        }
    }

    pub(super) fn log_leg_start(&mut self, leg: &Leg, now_us: u64) {
        self.log(Event::SwitchStarted {
            from: leg.from,
            to: leg.to,
            force_un: leg.force_un,
            at_us: now_us,
        });
    }

    /// The service's share of an open-loop leg that ended at `at_us`: the state reached
    /// is assumed (and logged so), and the next leg planned, holding from `now_us`.
    pub(super) fn arrived_open(
        &mut self,
        mut job: Job,
        leg: Option<Leg>,
        at_us: u64,
        now_us: u64,
    ) -> Option<Result<State, Fault>> {
        let reached = leg.map_or(job.target, |l| l.to);
        self.log(Event::Unverified {
            state: reached,
            at_us,
        });
        job.known = Some(reached);
        match self.plan_leg(&mut job, reached) {
            Some(next) => {
                self.log_leg_start(&next, now_us);
                let phase = self.open_phase(next, now_us);
                self.activity = Activity::Open { job, phase };
                None
            }
            None => self.finish(reached),
        }
    }
}
