//! (d) `cbefore-mavlink`: a tlog of arbitrary bytes through the walker, decoder and assembler.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    cbefore_fuzz::tlog_checks::tlog_decode(data);
});
