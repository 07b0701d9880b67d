//! (a) `StreamMonitor::push` / `tick` on arbitrary timestamps and rotor speeds.
#![no_main]
cbefore_fuzz::counting_allocator!();

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    cbefore_fuzz::checks::stream_push(data, allocs);
});
