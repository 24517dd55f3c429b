//! `TritMemory` under power loss at any instant of a word write (issue 9 item 5): the
//! power is cut at 1 000 instants spread evenly over one whole word write; after each
//! restart the interrupted write is reported (the write is never reported done), the
//! word reads back (the cells before the interrupted one hold the new trits, those after
//! it the old ones), and writing the word again succeeds and reads back.
//!
//! The power cut stops everything at once: from the cut instant the actuators lose their
//! drive (force 0), every actuator command, sensor read and journal write fails (nothing
//! is recorded), and the mechanism keeps moving on its own. A sensor readout takes
//! [`READ_NS`] (a capacitive front end's conversion), so a cut can also fall between two
//! journal writes of a word, while a cell's start state is sensed.
mod common;

use std::cell::{Cell, RefCell};
use std::rc::Rc;

use common::*;
use dttm_core::controller::{Controller, ControllerConfig, Mode};
use dttm_core::devices::PAPER_2009;
use dttm_core::hardware::{ForceActuator, PositionSensor};
use dttm_core::memory::{
    CellBank, InterruptedWrite, Journal, MemoryError, TritMemory, WriteRequest,
};
use dttm_core::table::State;
use embedded_hal::delay::DelayNs;

const N: usize = 3;
/// Power cuts per sweep.
const CUTS: u64 = 1_000;
/// Time one sensor readout takes, ns.
const READ_NS: u64 = 2_000;
/// The word before the write and the word written: every cell changes, and together
/// they take the legs center -> up, up -> down (through center) and down -> center.
const OLD: [State; N] = [State::Center, State::Up, State::Down];
const NEW: [State; N] = [State::Up, State::Down, State::Center];

/// The cells' plants, their drive, the virtual clock and the instant the power fails.
struct World {
    plants: Vec<Plant>,
    forces: Vec<f32>,
    clock_ns: u64,
    cut_at_ns: Option<u64>,
}

impl World {
    fn powered(&self) -> bool {
        self.cut_at_ns.is_none_or(|cut| self.clock_ns < cut)
    }

    /// Lets `ns` pass: the drive holds until the cut, then the shuttles move freely.
    fn pass(&mut self, ns: u64) {
        let end = self.clock_ns + ns;
        if let Some(cut) = self.cut_at_ns.filter(|&c| c > self.clock_ns && c < end) {
            self.move_plants(cut - self.clock_ns);
            self.clock_ns = cut;
        }
        if !self.powered() {
            self.forces.iter_mut().for_each(|f| *f = 0.0);
        }
        self.move_plants(end - self.clock_ns);
        self.clock_ns = end;
    }

    fn move_plants(&mut self, ns: u64) {
        for (p, f) in self.plants.iter_mut().zip(&self.forces) {
            // A shuttle at rest in a state with no drive stays there: skip its integration.
            if *f != 0.0 || p.v_um_per_us != 0.0 {
                advance(p, *f, ns as f32 / 1000.0);
            }
        }
    }
}

/// [`Plant::advance`] with a 0.1 us step instead of 0.02 us (the sweep makes 2 000 word
/// writes): semi-implicit Euler stays accurate at omega dt = 0.08 on the stiffest part
/// of the curve, and this test asks where a shuttle ends, not its exact path.
fn advance(p: &mut Plant, force_un: f32, dt_us: f32) {
    let n = (dt_us / 0.1).ceil().max(1.0) as usize;
    let h = dt_us / n as f32;
    for _ in 0..n {
        let a = (force_un - p.spring_un(p.x_um) - p.c * p.v_um_per_us) / p.m_ng;
        p.v_um_per_us += a * h;
        p.x_um += p.v_um_per_us * h;
    }
}

type Shared = Rc<RefCell<World>>;

struct Act {
    world: Shared,
    i: usize,
}

impl ForceActuator for Act {
    type Error = &'static str;
    fn set_force_un(&mut self, f: f32) -> Result<(), Self::Error> {
        check_force(f, &limits());
        let mut w = self.world.borrow_mut();
        if !w.powered() {
            w.forces[self.i] = 0.0;
            return Err("no power");
        }
        w.forces[self.i] = f;
        Ok(())
    }
}

struct Sens {
    world: Shared,
    i: usize,
}

impl PositionSensor for Sens {
    type Error = &'static str;
    fn read_um(&mut self) -> Result<f32, Self::Error> {
        let mut w = self.world.borrow_mut();
        w.pass(READ_NS);
        if !w.powered() {
            return Err("no power");
        }
        Ok(w.plants[self.i].x_um)
    }
}

struct Bank {
    cells: Vec<(Act, Sens)>,
}

impl CellBank for Bank {
    type Actuator = Act;
    type Sensor = Sens;
    fn cell(&mut self, index: usize) -> Option<(&mut Act, &mut Sens)> {
        self.cells.get_mut(index).map(|(a, s)| (a, s))
    }
}

struct Delay {
    world: Shared,
}

impl DelayNs for Delay {
    fn delay_ns(&mut self, ns: u32) {
        self.world.borrow_mut().pass(u64::from(ns));
    }
}

/// Non-volatile and atomic: a record either happens whole (power on) or not at all.
#[derive(Clone)]
struct NvJournal {
    world: Shared,
    entry: Rc<Cell<Option<WriteRequest>>>,
}

impl Journal for NvJournal {
    type Error = &'static str;
    fn record(&mut self, entry: Option<WriteRequest>) -> Result<(), Self::Error> {
        if !self.world.borrow().powered() {
            return Err("no power");
        }
        self.entry.set(entry);
        Ok(())
    }
    fn load(&self) -> Result<Option<WriteRequest>, Self::Error> {
        Ok(self.entry.get())
    }
}

/// Cells at rest in `word`, power on, an empty journal.
fn setup(word: [State; N]) -> (Shared, Bank, NvJournal) {
    let world = Rc::new(RefCell::new(World {
        plants: word.iter().map(|s| Plant::at(*s)).collect(),
        forces: vec![0.0; N],
        clock_ns: 0,
        cut_at_ns: None,
    }));
    let bank = Bank {
        cells: (0..N)
            .map(|i| {
                (
                    Act {
                        world: world.clone(),
                        i,
                    },
                    Sens {
                        world: world.clone(),
                        i,
                    },
                )
            })
            .collect(),
    };
    let journal = NvJournal {
        world: world.clone(),
        entry: Rc::new(Cell::new(None)),
    };
    (world, bank, journal)
}

fn controller() -> Controller {
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    Controller::new(&PAPER_2009, cfg, State::Center).unwrap()
}

fn clock(w: &Shared) -> impl FnMut() -> u64 {
    let w = w.clone();
    move || w.borrow().clock_ns / 1000
}

/// Writes NEW over OLD with power throughout: the time the whole word write takes, ns.
fn uninterrupted_write_ns() -> u64 {
    let (world, mut bank, journal) = setup(OLD);
    let (mut mem, open) = TritMemory::<N, _>::start(controller(), journal.clone()).unwrap();
    assert_eq!(open, None);
    let mut delay = Delay {
        world: world.clone(),
    };
    mem.write_word(&mut bank, &NEW, &mut delay, &mut clock(&world))
        .unwrap();
    let t = world.borrow().clock_ns;
    assert_eq!(mem.read_word(&mut bank).unwrap(), NEW);
    assert_eq!(journal.load(), Ok(None));
    t
}

#[test]
fn power_lost_at_any_instant_of_a_word_write_is_reported_and_the_word_rewritten() {
    let total_ns = uninterrupted_write_ns();
    assert!(
        total_ns > 100_000,
        "a word write of {total_ns} ns is implausibly short"
    );
    let mut reported_cells = [0u32; N];
    for k in 0..CUTS {
        // Midpoints of CUTS equal slices of the write: every cut lies inside it.
        let cut_ns = total_ns * (2 * k + 1) / (2 * CUTS);
        let at = format!("power cut at {cut_ns} ns of {total_ns} ns (cut {k})");
        let (world, mut bank, journal) = setup(OLD);
        world.borrow_mut().cut_at_ns = Some(cut_ns);
        let mut delay = Delay {
            world: world.clone(),
        };
        {
            let (mut mem, open) = TritMemory::<N, _>::start(controller(), journal.clone()).unwrap();
            assert_eq!(open, None, "{at}");
            let r = mem.write_word(&mut bank, &NEW, &mut delay, &mut clock(&world));
            assert!(r.is_err(), "{at}: the write was reported done");
            // The memory and its RAM are gone.
        }
        // Unpowered, the shuttle being switched comes to rest where the mechanism takes
        // it (300 us: more than five ring-down times of the test plant).
        {
            let mut w = world.borrow_mut();
            w.cut_at_ns = None;
            w.forces.iter_mut().for_each(|f| *f = 0.0);
            w.pass(300_000);
        }
        let (mut mem, open) = TritMemory::<N, _>::start(controller(), journal.clone()).unwrap();
        let Some(InterruptedWrite { cell, target }) = open else {
            panic!("{at}: no interrupted write reported at restart");
        };
        let c = usize::from(cell);
        assert!(c < N, "{at}: cell {cell}");
        assert_eq!(target, NEW[c], "{at}: reported {target} for cell {cell}");
        reported_cells[c] += 1;
        let read = mem
            .read_word(&mut bank)
            .unwrap_or_else(|e| panic!("{at}: the word cannot be read: {e}"));
        for i in 0..N {
            let expected = if i < c {
                NEW[i]
            } else if i > c {
                OLD[i]
            } else {
                world.borrow().plants[i].state()
            };
            assert_eq!(
                read[i], expected,
                "{at}: cell {i} of {read:?} (interrupted {cell})"
            );
        }
        mem.write_word(&mut bank, &NEW, &mut delay, &mut clock(&world))
            .unwrap_or_else(|e: MemoryError| panic!("{at}: rewriting the word failed: {e}"));
        assert_eq!(mem.read_word(&mut bank).unwrap(), NEW, "{at}");
        assert_eq!(mem.interrupted(), None, "{at}");
        assert_eq!(journal.load(), Ok(None), "{at}");
        let (_, again) = TritMemory::<N, _>::start(controller(), journal).unwrap();
        assert_eq!(again, None, "{at}: reported again after the rewrite");
    }
    // The cuts fell in every cell's write.
    assert!(reported_cells.iter().all(|&n| n > 0), "{reported_cells:?}");
}
