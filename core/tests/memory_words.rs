//! `TritMemory`: verified writes and reads of ternary words over damped plants, writes
//! queued from an "interrupt" (the producer half, used inside the delay), and a write cut
//! by power loss reported at the next start, never as done.
mod common;

use std::cell::{Cell, RefCell};
use std::rc::Rc;

use common::*;
use dttm_core::controller::{Controller, ControllerConfig, Fault, Mode};
use dttm_core::devices::PAPER_2009;
use dttm_core::hardware::{ForceActuator, PositionSensor};
use dttm_core::memory::{
    word_from_int, word_to_int, CellBank, InterruptedWrite, Journal, MemoryError, TritMemory,
    WriteProducer, WriteQueue, WriteRequest,
};
use dttm_core::table::State;
use embedded_hal::delay::DelayNs;

const N: usize = 4;

/// N plants, their applied forces and a virtual clock.
struct World {
    plants: Vec<Plant>,
    forces: Vec<f32>,
    clock_ns: u64,
}

type Shared = Rc<RefCell<World>>;

struct Act {
    world: Shared,
    i: usize,
    /// Power is lost after this many more commands (the command is not applied).
    power_for: Option<usize>,
}

impl ForceActuator for Act {
    type Error = &'static str;
    fn set_force_un(&mut self, f: f32) -> Result<(), Self::Error> {
        check_force(f, &limits());
        if let Some(n) = self.power_for.as_mut() {
            if *n == 0 {
                self.world.borrow_mut().forces[self.i] = 0.0;
                return Err("power lost");
            }
            *n -= 1;
        }
        self.world.borrow_mut().forces[self.i] = f;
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
        Ok(self.world.borrow().plants[self.i].x_um)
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

/// Advances the world; at `fire_at_us` (once) the "interrupt" enqueues `request`.
struct Delay<'q> {
    world: Shared,
    irq: Option<(u64, WriteRequest, WriteProducer<'q>)>,
}

impl DelayNs for Delay<'_> {
    fn delay_ns(&mut self, ns: u32) {
        let mut w = self.world.borrow_mut();
        w.clock_ns += u64::from(ns);
        let World { plants, forces, .. } = &mut *w;
        for (p, f) in plants.iter_mut().zip(forces.iter()) {
            p.advance(*f, ns as f32 / 1000.0);
        }
        let now_us = w.clock_ns / 1000;
        if self.irq.as_ref().is_some_and(|(t, _, _)| now_us >= *t) {
            let (_, req, mut producer) = self.irq.take().unwrap();
            producer.enqueue(req).unwrap();
        }
    }
}

/// Non-volatile: the storage outlives the memory; `history` records every write.
#[derive(Clone, Default)]
struct NvJournal {
    entry: Rc<Cell<Option<WriteRequest>>>,
    history: Rc<RefCell<Vec<Option<WriteRequest>>>>,
}

impl Journal for NvJournal {
    type Error = ();
    fn record(&mut self, entry: Option<WriteRequest>) -> Result<(), ()> {
        self.entry.set(entry);
        self.history.borrow_mut().push(entry);
        Ok(())
    }
    fn load(&self) -> Result<Option<WriteRequest>, ()> {
        Ok(self.entry.get())
    }
}

fn world() -> Shared {
    Rc::new(RefCell::new(World {
        plants: (0..N).map(|_| Plant::at(State::Center)).collect(),
        forces: vec![0.0; N],
        clock_ns: 0,
    }))
}

fn bank(w: &Shared) -> Bank {
    Bank {
        cells: (0..N)
            .map(|i| {
                (
                    Act {
                        world: w.clone(),
                        i,
                        power_for: None,
                    },
                    Sens {
                        world: w.clone(),
                        i,
                    },
                )
            })
            .collect(),
    }
}

fn controller() -> Controller {
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    Controller::new(&PAPER_2009, cfg, State::Center).unwrap()
}

fn clock(w: &Shared) -> impl FnMut() -> u64 {
    let w = w.clone();
    move || w.borrow().clock_ns / 1000
}

#[test]
fn trits_and_balanced_ternary_words() {
    assert_eq!(State::Down.trit(), -1);
    assert_eq!(State::Center.trit(), 0);
    assert_eq!(State::Up.trit(), 1);
    for s in State::ALL {
        assert_eq!(State::from_trit(s.trit()), Some(s));
    }
    assert_eq!(State::from_trit(2), None);
    for v in -40..=40 {
        let w: [State; 4] = word_from_int(v).unwrap();
        assert_eq!(word_to_int(&w), Some(v));
    }
    assert!(word_from_int::<4>(41).is_none());
    assert!(word_from_int::<4>(-41).is_none());
    assert_eq!(word_from_int::<2>(-4), Some([State::Down, State::Down]));
}

#[test]
fn a_word_is_written_verified_and_read_back() {
    let w = world();
    let mut bank = bank(&w);
    let journal = NvJournal::default();
    let (mut mem, interrupted) = TritMemory::<N, _>::start(controller(), journal.clone()).unwrap();
    assert_eq!(interrupted, None);
    let mut delay = Delay {
        world: w.clone(),
        irq: None,
    };
    let mut clk = clock(&w);
    for value in [25, -13, 0, 40] {
        let word: [State; N] = word_from_int(value).unwrap();
        mem.write_word(&mut bank, &word, &mut delay, &mut clk)
            .unwrap();
        assert_eq!(mem.read_word(&mut bank).unwrap(), word);
        assert_eq!(word_to_int(&mem.read_word(&mut bank).unwrap()), Some(value));
        assert_eq!(journal.load(), Ok(None));
        for (i, t) in word.iter().enumerate() {
            assert_eq!(w.borrow().plants[i].state(), *t);
        }
    }
    // Every word write opened an entry for each cell in turn before sensing it, and
    // closed the last only after verifying it: no journal write in between is empty.
    let h = journal.history.borrow();
    assert_eq!(h.len(), 4 * (N + 1));
    for word in h.chunks(N + 1) {
        for (i, e) in word[..N].iter().enumerate() {
            assert_eq!(e.map(|w| w.cell), Some(i as u16), "{word:?}");
        }
        assert!(word[N].is_none(), "{word:?}");
    }
    assert_eq!(
        mem.read_cell(&mut bank, N as u16),
        Err(MemoryError::NoSuchCell { cell: N as u16 })
    );
}

#[test]
fn writes_queued_from_an_interrupt_are_drained_by_the_main_loop() {
    let w = world();
    let mut bank = bank(&w);
    let (mut mem, _) = TritMemory::<N, _>::start(controller(), NvJournal::default()).unwrap();
    let mut queue: WriteQueue<8> = WriteQueue::new();
    let (mut main_producer, mut consumer) = queue.split();
    // A second producer handle is not possible with an SPSC queue: the "interrupt" is the
    // one producer, so the main loop's own requests go in before it takes the handle.
    main_producer
        .enqueue(WriteRequest {
            cell: 0,
            target: State::Up,
        })
        .unwrap();
    main_producer
        .enqueue(WriteRequest {
            cell: 3,
            target: State::Down,
        })
        .unwrap();
    let mut delay = Delay {
        world: w.clone(),
        // Fires while cell 0 is being written.
        irq: Some((
            20,
            WriteRequest {
                cell: 1,
                target: State::Down,
            },
            main_producer,
        )),
    };
    let mut clk = clock(&w);
    let done = mem
        .service(&mut consumer, &mut bank, &mut delay, &mut clk)
        .unwrap();
    assert_eq!(done, 3);
    assert!(delay.irq.is_none(), "the interrupt fired");
    assert_eq!(
        mem.read_word(&mut bank).unwrap(),
        [State::Up, State::Down, State::Center, State::Down]
    );
    assert!(consumer.dequeue().is_none());
}

#[test]
fn power_loss_mid_write_is_reported_at_restart_and_the_word_survives() {
    let w = world();
    let mut bank = bank(&w);
    let journal = NvJournal::default();
    let mut clk = clock(&w);
    let word = [State::Up, State::Down, State::Center, State::Up];
    {
        let (mut mem, _) = TritMemory::<N, _>::start(controller(), journal.clone()).unwrap();
        let mut delay = Delay {
            world: w.clone(),
            irq: None,
        };
        mem.write_word(&mut bank, &word, &mut delay, &mut clk)
            .unwrap();
        // Power fails three commands into writing down into cell 2 (mid-drive).
        bank.cells[2].0.power_for = Some(3);
        let r = mem.write_cell(&mut bank, 2, State::Down, &mut delay, &mut clk);
        assert_eq!(
            r,
            Err(MemoryError::Switch {
                cell: 2,
                target: State::Down,
                fault: Fault::ActuatorFailed
            })
        );
        assert_eq!(
            journal.load(),
            Ok(Some(WriteRequest {
                cell: 2,
                target: State::Down
            }))
        );
        // The memory and its RAM are gone.
    }
    // No power: every cell rests where the mechanism takes it.
    {
        let mut world = w.borrow_mut();
        world.forces.iter_mut().for_each(|f| *f = 0.0);
        world.clock_ns += 5_000_000;
        world
            .plants
            .iter_mut()
            .for_each(|p| p.advance(0.0, 5_000.0));
    }
    bank.cells[2].0.power_for = None;
    let (mut mem, interrupted) = TritMemory::<N, _>::start(controller(), journal.clone()).unwrap();
    assert_eq!(
        interrupted,
        Some(InterruptedWrite {
            cell: 2,
            target: State::Down
        })
    );
    assert_eq!(mem.interrupted(), interrupted);
    let read = mem.read_word(&mut bank).unwrap();
    // The cells that were not being written hold their trits; cell 2 holds whatever
    // state its shuttle came to rest in, and the read says which.
    assert_eq!([read[0], read[1], read[3]], [word[0], word[1], word[3]]);
    assert_eq!(read[2], w.borrow().plants[2].state());
    // Rewriting the cell closes the entry.
    let mut delay = Delay {
        world: w.clone(),
        irq: None,
    };
    mem.write_cell(&mut bank, 2, State::Down, &mut delay, &mut clk)
        .unwrap();
    assert_eq!(mem.interrupted(), None);
    assert_eq!(journal.load(), Ok(None));
    let (_, again) = TritMemory::<N, _>::start(controller(), journal).unwrap();
    assert_eq!(again, None);
}
