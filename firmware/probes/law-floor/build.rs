//! Puts the image's memory map (firmware/memory.x: mps2-an386) where cortex-m-rt's
//! linker script looks for it.
fn main() {
    let out = std::env::var("OUT_DIR").expect("cargo sets OUT_DIR");
    std::fs::copy("../../memory.x", format!("{out}/memory.x")).expect("firmware/memory.x");
    println!("cargo:rustc-link-search={out}");
    println!("cargo:rerun-if-changed=../../memory.x");
}
