//! (b) `Profile::from_json` on arbitrary text and on mutations of valid profiles.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    cbefore_fuzz::checks::profile_json(data);
});
