//! `dttm_firmware_sim::sim::firmware_table_for` keeps one table per design for the rest
//! of the process. It must tell two designs apart whenever their tables differ.
//!
//! FAILS (opt-in, a separate process on purpose): the cache is keyed by
//! `Design::fingerprint`, which leaves out `[dynamics]` (and the name), so the paper's
//! design with `mass_ng = 200` asked after the paper's own gets the 20 ng table, with the
//! 20 ng period limit.
use dttm_firmware_sim::sim::firmware_table_for;
use dttm_tables::design::{Damping, Design, DynamicsSpec};

#[test]
#[ignore = "fails: firmware_table_for's cache ignores [dynamics] (see the module docs)"]
fn a_heavier_shuttle_gets_its_own_tables() {
    let paper = Design::paper_2009();
    let mut heavy = paper.clone();
    heavy.dynamics = Some(DynamicsSpec {
        mass_ng: 200.0,
        damping: Damping::Coefficient(0.45),
    });
    let t20 = firmware_table_for(&paper).unwrap();
    let t200 = firmware_table_for(&heavy).unwrap();
    let m20 = t20.dynamics.map(|d| d.mass_ng);
    let m200 = t200.dynamics.map(|d| d.mass_ng);
    assert_eq!(m20, Some(20.0));
    assert_eq!(
        m200,
        Some(200.0),
        "the 200 ng design got the 20 ng design's tables"
    );
}
