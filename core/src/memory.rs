//! Mechanical ternary memory: N DTTM cells, each holding one trit with no power.
//!
//! A trit is a [`State`]: down = -1, center = 0, up = +1. Writing a cell switches it with
//! the [`Controller`] and then verifies it by sensing its position; reading senses each
//! cell and classifies the position into the basin that holds it, so after a power loss
//! a read tells which cell holds which trit.
//!
//! A write that power loss cuts short is never taken for done: before the memory senses
//! or drives a cell it records the write in a small non-volatile [`Journal`], and it
//! clears the entry only after the cell was verified. A word write keeps one entry open
//! from before its first cell is sensed until its last cell is verified: when a cell is
//! verified, the next cell's entry replaces its own (one journal write, atomic by the
//! journal's contract), so there is no instant between two cells at which the journal is
//! empty. [`TritMemory::start`] reports an entry still open as an [`InterruptedWrite`]:
//! the cells of the word before the one it names hold the new trits, those after it the
//! old ones (`core/tests/memory_power_loss.rs` cuts the power at 1 000 instants of a
//! word write and checks this).
//!
//! Writes can be queued from an interrupt: the queue is a lock-free single-producer,
//! single-consumer [`WriteQueue`]; the interrupt holds the producer and enqueues, the main
//! loop passes the consumer to [`TritMemory::service`], which drains it.
//!
//! ```
//! use dttm_core::memory::{WriteQueue, WriteRequest};
//! use dttm_core::table::State;
//! let mut queue: WriteQueue<4> = WriteQueue::new();
//! let (mut producer, mut consumer) = queue.split();
//! producer.enqueue(WriteRequest { cell: 2, target: State::Up }).unwrap(); // "interrupt"
//! assert_eq!(consumer.dequeue(), Some(WriteRequest { cell: 2, target: State::Up }));
//! ```

use core::fmt;

use embedded_hal::delay::DelayNs;

use crate::controller::{Controller, Fault};
use crate::hardware::{switch_to, ForceActuator, PositionSensor};
use crate::table::State;

impl State {
    /// The trit: down = -1, center = 0, up = +1.
    pub const fn trit(self) -> i8 {
        match self {
            State::Down => -1,
            State::Center => 0,
            State::Up => 1,
        }
    }

    /// The state of a trit; `None` unless -1, 0 or +1.
    pub const fn from_trit(t: i8) -> Option<State> {
        match t {
            -1 => Some(State::Down),
            0 => Some(State::Center),
            1 => Some(State::Up),
            _ => None,
        }
    }
}

/// The balanced-ternary word of `value`, least significant trit first; `None` when it
/// does not fit in N trits (|value| > (3^N - 1) / 2).
pub fn word_from_int<const N: usize>(value: i64) -> Option<[State; N]> {
    let mut word = [State::Center; N];
    let mut v = value;
    for t in word.iter_mut() {
        let r = v.rem_euclid(3);
        // r is 0, 1 or 2; 2 is the trit -1 with a carry.
        let (trit, carry) = match r {
            0 => (State::Center, 0),
            1 => (State::Up, 0),
            _ => (State::Down, 1),
        };
        *t = trit;
        v = v.div_euclid(3) + carry;
    }
    if v == 0 {
        Some(word)
    } else {
        None
    }
}

/// The value of a balanced-ternary word, least significant trit first; `None` on overflow.
pub fn word_to_int(word: &[State]) -> Option<i64> {
    let mut v: i64 = 0;
    for t in word.iter().rev() {
        v = v.checked_mul(3)?.checked_add(i64::from(t.trit()))?;
    }
    Some(v)
}

/// One pending write: set `cell` to `target`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct WriteRequest {
    /// Cell index, 0-based.
    pub cell: u16,
    /// The trit to write.
    pub target: State,
}

/// A write that was started and never verified (power loss, or a failure the caller did
/// not repair), reported by [`TritMemory::start`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct InterruptedWrite {
    /// Cell index.
    pub cell: u16,
    /// The trit that was being written.
    pub target: State,
}

/// A tiny non-volatile record of the write in progress (one entry: a cell and a trit).
///
/// Caller obligation: `record` must be durable when it returns (a later `load`, after a
/// power loss too, returns what was recorded last).
pub trait Journal {
    /// Why the journal could not be read or written.
    type Error: fmt::Debug;
    /// Record the write in progress (`Some`) or that none is (`None`).
    fn record(&mut self, entry: Option<WriteRequest>) -> Result<(), Self::Error>;
    /// The entry recorded last.
    fn load(&self) -> Result<Option<WriteRequest>, Self::Error>;
}

/// Access to each cell's actuator and sensor.
pub trait CellBank {
    /// The force actuator of one cell.
    type Actuator: ForceActuator;
    /// The position sensor of one cell.
    type Sensor: PositionSensor;
    /// Cell `index`'s actuator and sensor; `None` if there is no such cell.
    fn cell(&mut self, index: usize) -> Option<(&mut Self::Actuator, &mut Self::Sensor)>;
}

/// The queue of pending writes: an interrupt enqueues through the producer half of
/// `split()`, the main loop drains the consumer half with [`TritMemory::service`].
/// Holds `Q - 1` requests.
pub type WriteQueue<const Q: usize> = heapless::spsc::Queue<WriteRequest, Q>;

/// The consumer half of a [`WriteQueue`].
pub type WriteConsumer<'a> = heapless::spsc::Consumer<'a, WriteRequest>;

/// The producer half of a [`WriteQueue`].
pub type WriteProducer<'a> = heapless::spsc::Producer<'a, WriteRequest>;

/// Why a memory operation failed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum MemoryError {
    /// The cell index is beyond N or the bank has no such cell.
    #[error("no cell {cell}")]
    NoSuchCell {
        /// The index asked for (`u16::MAX` for a cell of a word beyond index 65 535).
        cell: u16,
    },
    /// The journal failed.
    #[error("journal failed")]
    Journal,
    /// A cell's sensor failed or gave a reading that is not a number.
    #[error("sensor of cell {cell} failed")]
    Sensor {
        /// The index of the cell whose sensor failed.
        cell: u16,
    },
    /// The switch of a cell failed; its journal entry stays open.
    #[error("writing {target} to cell {cell} failed: {fault}")]
    Switch {
        /// The index of the cell being written.
        cell: u16,
        /// The trit being written.
        target: State,
        /// The fault the switch ended in.
        fault: Fault,
    },
    /// The switch ended but the cell reads another trit; its journal entry stays open.
    #[error("cell {cell} reads {found} after writing {target}")]
    Verify {
        /// The index of the cell being written.
        cell: u16,
        /// The trit being written.
        target: State,
        /// The trit read back.
        found: State,
    },
}

/// N cells of ternary memory with a write journal.
#[derive(Debug)]
pub struct TritMemory<const N: usize, J: Journal> {
    ctrl: Controller,
    journal: J,
    interrupted: Option<InterruptedWrite>,
}

impl<const N: usize, J: Journal> TritMemory<N, J> {
    /// Start the memory (after power-up): `ctrl` switches every cell (its tables serve
    /// all cells), `journal` is the non-volatile journal. Returns the memory and the
    /// write that a power loss cut short, if the journal holds one; that entry stays
    /// open until the cell is written again or [`forget_interrupted`] is called.
    ///
    /// [`forget_interrupted`]: TritMemory::forget_interrupted
    pub fn start(
        ctrl: Controller,
        journal: J,
    ) -> Result<(Self, Option<InterruptedWrite>), MemoryError> {
        let open = journal.load().map_err(|_| MemoryError::Journal)?;
        let interrupted = open.map(|w| InterruptedWrite {
            cell: w.cell,
            target: w.target,
        });
        Ok((
            TritMemory {
                ctrl,
                journal,
                interrupted,
            },
            interrupted,
        ))
    }

    /// The interrupted write reported at start, while its entry is open.
    pub fn interrupted(&self) -> Option<InterruptedWrite> {
        self.interrupted
    }

    /// Close the interrupted write's journal entry without rewriting the cell.
    pub fn forget_interrupted(&mut self) -> Result<(), MemoryError> {
        self.journal
            .record(None)
            .map_err(|_| MemoryError::Journal)?;
        self.interrupted = None;
        Ok(())
    }

    /// The controller (its event log tells how the last write went).
    pub fn controller(&mut self) -> &mut Controller {
        &mut self.ctrl
    }

    /// The journal.
    pub fn journal(&self) -> &J {
        &self.journal
    }

    /// Sense cell `cell` and classify its position.
    pub fn read_cell<B: CellBank>(
        &mut self,
        bank: &mut B,
        cell: u16,
    ) -> Result<State, MemoryError> {
        if usize::from(cell) >= N {
            return Err(MemoryError::NoSuchCell { cell });
        }
        let (_, sensor) = bank
            .cell(usize::from(cell))
            .ok_or(MemoryError::NoSuchCell { cell })?;
        let x = sensor.read_um().map_err(|_| MemoryError::Sensor { cell })?;
        self.ctrl
            .table()
            .classify(x)
            .map_err(|_| MemoryError::Sensor { cell })
    }

    /// Sense every cell: the word the memory holds, cell 0 first.
    pub fn read_word<B: CellBank>(&mut self, bank: &mut B) -> Result<[State; N], MemoryError> {
        let mut word = [State::Center; N];
        for (i, t) in word.iter_mut().enumerate() {
            let cell = u16::try_from(i).map_err(|_| MemoryError::NoSuchCell { cell: u16::MAX })?;
            *t = self.read_cell(bank, cell)?;
        }
        Ok(word)
    }

    /// Write `target` into `cell` and verify it: journal the write, sense the cell's
    /// start state, switch, sense again, close the journal entry. On any failure the
    /// entry stays open (the write is not done) and the error says why.
    pub fn write_cell<B, D, C>(
        &mut self,
        bank: &mut B,
        cell: u16,
        target: State,
        delay: &mut D,
        clock: &mut C,
    ) -> Result<(), MemoryError>
    where
        B: CellBank,
        D: DelayNs + ?Sized,
        C: FnMut() -> u64,
    {
        self.write_journaled(bank, cell, target, delay, clock, true)
    }

    /// [`write_cell`](Self::write_cell), closing the journal entry only when `close`
    /// (the last cell of a word): otherwise the next cell's entry replaces it.
    fn write_journaled<B, D, C>(
        &mut self,
        bank: &mut B,
        cell: u16,
        target: State,
        delay: &mut D,
        clock: &mut C,
        close: bool,
    ) -> Result<(), MemoryError>
    where
        B: CellBank,
        D: DelayNs + ?Sized,
        C: FnMut() -> u64,
    {
        if usize::from(cell) >= N || bank.cell(usize::from(cell)).is_none() {
            return Err(MemoryError::NoSuchCell { cell });
        }
        // Journal before sensing: sensing takes time, and a power loss while the start
        // state is sensed must find the write open (the previous cell's entry of a word
        // is replaced here, not closed before).
        self.journal
            .record(Some(WriteRequest { cell, target }))
            .map_err(|_| MemoryError::Journal)?;
        let start = self.read_cell(bank, cell)?;
        self.ctrl.reset(start);
        let (act, sensor) = bank
            .cell(usize::from(cell))
            .ok_or(MemoryError::NoSuchCell { cell })?;
        switch_to(
            &mut self.ctrl,
            act,
            Some(sensor),
            delay,
            &mut *clock,
            target,
        )
        .map_err(|fault| MemoryError::Switch {
            cell,
            target,
            fault,
        })?;
        let found = self.read_cell(bank, cell)?;
        if found != target {
            return Err(MemoryError::Verify {
                cell,
                target,
                found,
            });
        }
        if close {
            self.journal
                .record(None)
                .map_err(|_| MemoryError::Journal)?;
        }
        if self.interrupted.is_some() {
            // The one open entry now names this write (or is closed), whichever cell the
            // interrupted one named.
            self.interrupted = None;
        }
        Ok(())
    }

    /// Write a whole word, cell 0 first; stops at the first failure. The journal holds
    /// an open entry from before the first cell is sensed until the last is verified
    /// (see the module docs), naming the cell being written.
    pub fn write_word<B, D, C>(
        &mut self,
        bank: &mut B,
        word: &[State; N],
        delay: &mut D,
        clock: &mut C,
    ) -> Result<(), MemoryError>
    where
        B: CellBank,
        D: DelayNs + ?Sized,
        C: FnMut() -> u64,
    {
        for (i, t) in word.iter().enumerate() {
            let cell = u16::try_from(i).map_err(|_| MemoryError::NoSuchCell { cell: u16::MAX })?;
            self.write_journaled(bank, cell, *t, delay, clock, i + 1 == N)?;
        }
        Ok(())
    }

    /// Drain the queue of pending writes, oldest first. Returns how many were done; on
    /// the first failure returns it (the failed request is consumed; the rest wait).
    pub fn service<B, D, C>(
        &mut self,
        queue: &mut WriteConsumer<'_>,
        bank: &mut B,
        delay: &mut D,
        clock: &mut C,
    ) -> Result<usize, MemoryError>
    where
        B: CellBank,
        D: DelayNs + ?Sized,
        C: FnMut() -> u64,
    {
        let mut done = 0usize;
        while let Some(w) = queue.dequeue() {
            self.write_cell(bank, w.cell, w.target, delay, clock)?;
            done = done.saturating_add(1);
        }
        Ok(done)
    }
}
