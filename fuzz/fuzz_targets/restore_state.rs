//! (c) `Monitor::restore_state` on mutated snapshots and raw bytes.
#![no_main]
cbefore_fuzz::counting_allocator!();

static STRICT: std::sync::OnceLock<cbefore_fuzz::checks::Strict> = std::sync::OnceLock::new();

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let strict = *STRICT.get_or_init(cbefore_fuzz::checks::Strict::from_env);
    cbefore_fuzz::checks::restore_state(data, allocs, strict);
});
