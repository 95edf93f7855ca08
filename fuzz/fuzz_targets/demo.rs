//! Demonstration loader: any bytes give a demo or an error, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = viewteach::demo::Demo::from_bytes(data);
});
