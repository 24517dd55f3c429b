//! The footprint probe's skeleton without dttm-core (built, never run): the baseline
//! that `footprint.rs` is measured against.
#![no_std]
#![no_main]

use cortex_m_rt::entry;

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    extern "C" {
        fn dttm_firmware_panic_path_is_reachable() -> !;
    }
    // SAFETY: never linked; see main.rs.
    unsafe { dttm_firmware_panic_path_is_reachable() }
}

const IN: *const u32 = 0x2000_F000 as *const u32;
const OUT: *mut u32 = 0x2000_F100 as *mut u32;

#[entry]
fn main() -> ! {
    loop {
        // SAFETY: reads and writes of addresses in RAM (stand-ins for registers).
        unsafe {
            let now = IN.read_volatile();
            let x = IN.add(1).read_volatile();
            OUT.write_volatile(now ^ x);
            OUT.add(1).write_volatile(x);
            OUT.add(2).write_volatile(now);
        }
    }
}
