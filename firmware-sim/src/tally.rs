//! The one tally of a run of switches, by their [`Outcome`]: successes (verified or
//! reached), faults by kind, refused commands apart, false claims, misses, timeouts,
//! plant failures, and the switches' durations. The simulator's summary and the host
//! tests' independent plants count with it.

use dttm_core::controller::{CommandError, Fault};
use dttm_core::drive::Outcome;
use dttm_core::table::{OpenLoopVerdict, State};
use std::collections::BTreeMap;
use std::fmt;

/// A short name of a fault's kind (with the states it names), for counts.
pub fn fault_kind(f: &Fault) -> String {
    match f {
        Fault::TriesExhausted { target, found, .. } => {
            format!("TriesExhausted(target {target}, found {found})")
        }
        Fault::WrongState { expected, found } => format!("WrongState({expected}, {found})"),
        Fault::NoProgress { from, to } => format!("NoProgress({from} -> {to})"),
        Fault::NotAtStablePoint { state, .. } => format!("NotAtStablePoint({state})"),
        Fault::NotAtRest { .. } => "NotAtRest".into(),
        other => format!("{other:?}"),
    }
}

/// One switch that did not succeed, for a message.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    /// Its number in the run.
    pub switch: usize,
    /// Where the shuttle truly was at the start (`None`: the plant could not say).
    pub from: Option<State>,
    /// The target.
    pub to: State,
    /// The outcome, as `{:?}` writes it.
    pub outcome: String,
}

/// Counts over a run of switches.
#[derive(Debug, Clone, PartialEq)]
pub struct Tally {
    /// Switches commanded.
    pub switches: usize,
    /// Verified (closed loop) or reached (open loop) and claimed.
    pub successes: usize,
    /// Of which verified by the controller's sensor.
    pub verified: usize,
    /// Faults reported, by kind ([`fault_kind`]).
    pub faults: BTreeMap<String, usize>,
    /// Commands refused before they started (open loop: a leg the table says it cannot
    /// make); neither successes nor false claims.
    pub refused: usize,
    /// The legs those refusals named, each once, in the order first refused: (from, to,
    /// why).
    pub refused_legs: Vec<(State, State, OpenLoopVerdict)>,
    /// Truthful reports of another state than the target.
    pub missed: usize,
    /// False claims: the controller reported a state the shuttle is not in.
    pub false_claims: usize,
    /// Switches that did not end within the loop's limit.
    pub timeouts: usize,
    /// Switches the plant could not go on with.
    pub plant_failures: usize,
    /// Switches whose target was where the shuttle already was at their start (after a
    /// switch that did not go where asked, e.g. a refused one): a success among them
    /// moved nothing.
    pub already_there: usize,
    /// Time of all switches, us.
    pub total_us: u64,
    /// Time of the successful switches, us.
    pub success_us: u64,
    /// The mean switch time, us (a running mean over every switch).
    pub mean_us: f64,
    /// The longest switch, us.
    pub longest_us: u64,
    /// The first failures, at most [`Tally::first_failures_kept`].
    pub first_failures: Vec<Failure>,
    /// How many failures [`Tally::first_failures`] keeps.
    pub first_failures_kept: usize,
}

impl Default for Tally {
    fn default() -> Tally {
        Tally::keeping(8)
    }
}

impl Tally {
    /// An empty tally that keeps the first `n` failures.
    pub fn keeping(n: usize) -> Tally {
        Tally {
            switches: 0,
            successes: 0,
            verified: 0,
            faults: BTreeMap::new(),
            refused: 0,
            refused_legs: Vec::new(),
            missed: 0,
            false_claims: 0,
            timeouts: 0,
            plant_failures: 0,
            already_there: 0,
            total_us: 0,
            success_us: 0,
            mean_us: 0.0,
            longest_us: 0,
            first_failures: Vec::new(),
            first_failures_kept: n,
        }
    }

    /// Counts switch number `no`, from `from` (the truth at its start) to `to`, which
    /// ended in `outcome` after `duration_us`.
    pub fn add<E: fmt::Debug>(
        &mut self,
        no: usize,
        from: Option<State>,
        to: State,
        outcome: &Outcome<E>,
        duration_us: u64,
    ) {
        self.switches += 1;
        match outcome {
            Outcome::Verified => self.verified += 1,
            Outcome::Reached => {}
            Outcome::Fault(f) => *self.faults.entry(fault_kind(f)).or_insert(0) += 1,
            Outcome::Refused(e) => {
                self.refused += 1;
                if let CommandError::OpenLoopCannot { from, to, why } = *e {
                    if !self.refused_legs.contains(&(from, to, why)) {
                        self.refused_legs.push((from, to, why));
                    }
                }
            }
            Outcome::Missed(_) => self.missed += 1,
            Outcome::FalseClaim { .. } => self.false_claims += 1,
            Outcome::Timeout => self.timeouts += 1,
            Outcome::PlantFailed(_) => self.plant_failures += 1,
        }
        if from == Some(to) {
            self.already_there += 1;
        }
        if outcome.is_success() {
            self.successes += 1;
            self.success_us += duration_us;
        }
        self.total_us += duration_us;
        let n = self.switches as f64;
        self.mean_us += (duration_us as f64 - self.mean_us) / n.max(1.0);
        self.longest_us = self.longest_us.max(duration_us);
        if !outcome.is_success() && self.first_failures.len() < self.first_failures_kept {
            self.first_failures.push(Failure {
                switch: no,
                from,
                to,
                outcome: format!("{outcome:?}"),
            });
        }
    }

    /// Every fault reported.
    pub fn fault_count(&self) -> usize {
        self.faults.values().sum()
    }

    /// Successes / switches (1 for no switch).
    pub fn success_rate(&self) -> f64 {
        if self.switches == 0 {
            1.0
        } else {
            self.successes as f64 / self.switches as f64
        }
    }

    /// Successes, % of the switches (0 for no switch).
    pub fn success_pct(&self) -> f64 {
        100.0 * self.successes as f64 / self.switches.max(1) as f64
    }

    /// Mean duration of the successful switches, us (0 for none).
    pub fn mean_success_us(&self) -> f64 {
        if self.successes > 0 {
            self.success_us as f64 / self.successes as f64
        } else {
            0.0
        }
    }

    /// The first failures, as ` [#N from -> to: outcome]` each (empty for none).
    pub fn first_failures_words(&self) -> String {
        let mut s = String::new();
        for f in &self.first_failures {
            s.push_str(&format!(
                " [#{} {:?} -> {}: {}]",
                f.switch, f.from, f.to, f.outcome
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_outcome_is_counted_once_and_refusals_apart() {
        let mut t = Tally::keeping(2);
        let refused = CommandError::OpenLoopCannot {
            from: State::Up,
            to: State::Center,
            why: OpenLoopVerdict::CarriedThrough,
        };
        t.add::<()>(0, Some(State::Center), State::Up, &Outcome::Verified, 100);
        t.add::<()>(
            1,
            Some(State::Up),
            State::Center,
            &Outcome::Refused(refused),
            0,
        );
        t.add::<()>(
            2,
            Some(State::Up),
            State::Center,
            &Outcome::Refused(refused),
            0,
        );
        t.add::<()>(3, Some(State::Up), State::Up, &Outcome::Reached, 300);
        t.add::<()>(
            4,
            Some(State::Up),
            State::Down,
            &Outcome::Fault(Fault::SensorStale),
            50,
        );
        t.add::<()>(
            5,
            Some(State::Up),
            State::Down,
            &Outcome::FalseClaim {
                claimed: State::Down,
                actual: Some(State::Center),
            },
            50,
        );
        t.add(6, None, State::Down, &Outcome::PlantFailed("stiff"), 10);
        assert_eq!(t.switches, 7);
        assert_eq!((t.successes, t.verified), (2, 1));
        assert_eq!(t.refused, 2);
        assert_eq!(
            t.refused_legs,
            vec![(State::Up, State::Center, OpenLoopVerdict::CarriedThrough)]
        );
        assert_eq!(t.fault_count(), 1);
        assert_eq!(t.faults.get("SensorStale"), Some(&1));
        assert_eq!((t.false_claims, t.plant_failures), (1, 1));
        assert_eq!(t.already_there, 1);
        assert_eq!(t.mean_success_us(), 200.0);
        assert_eq!(t.longest_us, 300);
        assert_eq!(t.total_us, 510);
        assert_eq!(t.first_failures.len(), 2);
        assert_eq!(t.first_failures[0].switch, 1);
        assert!((t.success_rate() - 2.0 / 7.0).abs() < 1e-12);
    }
}
