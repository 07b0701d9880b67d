//! Replays every input in `fuzz/regressions/<target>/` through the fuzz targets' own checks
//! (`fuzz/src/checks.rs`, included below), so crashes found by `scripts/fuzz.sh` stay fixed in
//! a plain stable `cargo test`. Also replays the seed corpora in `fuzz/corpus/<target>/`.
//!
//! Files named `open-*` are findings reported but not fixed yet: the default test replays them
//! with those findings' checks relaxed (they must still not panic otherwise); the ignored test
//! `open_findings_are_fixed` runs them with every check (`cargo test -- --ignored`), and passes
//! once the core is fixed (then drop the `open-` prefix).
#![allow(unsafe_code)] // only the counting allocator below; the library itself forbids unsafe code
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // a harness

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};

#[path = "../../../fuzz/src/checks.rs"]
mod checks;

use cbefore_core::Profile;
use checks::Strict;

struct Counting;

thread_local! {
    // Per thread, so tests running in parallel do not see each other's allocations. A const
    // Cell has no lazy initialisation and no destructor: safe to touch inside the allocator.
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: delegates every call to System unchanged; only counts them.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocs() -> usize {
    ALLOCS.with(Cell::get)
}

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz")
}

fn files(kind: &str, target: &str) -> Vec<PathBuf> {
    let dir = fuzz_dir().join(kind).join(target);
    let mut out: Vec<PathBuf> = match std::fs::read_dir(&dir) {
        Ok(rd) => rd
            .map(|e| e.unwrap().path())
            .filter(|p| p.is_file())
            .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.'))
            .collect(),
        Err(_) => Vec::new(),
    };
    out.sort();
    out
}

fn is_open(p: &Path) -> bool {
    p.file_name()
        .unwrap()
        .to_string_lossy()
        .starts_with("open-")
}

fn replay(p: &Path, target: &str, strict: Strict) {
    let data = std::fs::read(p).unwrap();
    eprintln!("replaying {} ({} bytes)", p.display(), data.len());
    match target {
        "stream_push" => {
            checks::stream_push(&data, allocs);
        }
        "profile_json" => {
            checks::profile_json(&data);
        }
        "restore_state" => {
            checks::restore_state(&data, allocs, strict);
        }
        _ => unreachable!(),
    }
}

const TARGETS: [&str; 3] = ["stream_push", "profile_json", "restore_state"];

#[test]
fn fuzz_regressions_and_seeds_pass() {
    let mut n = 0;
    for target in TARGETS {
        for p in files("regressions", target)
            .into_iter()
            .chain(files("corpus", target))
        {
            let strict = if is_open(&p) {
                Strict::KNOWN_OPEN_RELAXED
            } else {
                Strict::ALL
            };
            replay(&p, target, strict);
            n += 1;
        }
    }
    assert!(
        n > 0,
        "no regression or seed inputs found under {}",
        fuzz_dir().display()
    );
}

#[test]
fn open_findings_are_fixed() {
    for target in TARGETS {
        for p in files("regressions", target)
            .into_iter()
            .filter(|p| is_open(p))
        {
            replay(&p, target, Strict::ALL);
        }
    }
}

/// F3 (fixed by `MAX_WINDOW` / `MAX_DETECTOR_SAMPLES` in `MonitorConfig::validate`):
/// `Profile::from_json` accepted a 12 kB profile whose monitor needs about 33 GB (32
/// signals x 16 detector windows of ~1,000,000 samples, each with a ring, a sorted window and
/// two W1 tables): every field was within its own limit, their product was not bounded. The
/// profile fuzz target skips building such monitors (`checks::MAX_FOOTPRINT`). The document is
/// written as JSON directly (not through `Profile::new`), so the test states the property
/// whatever the limits are: an accepted profile must be buildable in bounded memory.
#[test]
fn profile_with_huge_total_window_storage_is_rejected() {
    use serde_json::{json, Value};
    let base = checks::base_profile(0);
    let mut v: Value = serde_json::from_str(&base.to_json().unwrap()).unwrap();
    let sig = json!({"signal": v["config"]["signals"][0]["signal"].clone(),
                     "detrend_window": 1_000_000, "ac1_window": 1_000_000});
    let label = format!(
        "{}/ma1000000/ac1000000",
        base.config.signals[0].signal.name()
    );
    let mut refs = v["references"][0].clone();
    refs["signal"] = json!(label);
    v["config"]["signals"] = Value::Array(vec![sig; 32]);
    v["config"]["detector_windows"] = json!((0..16).map(|i| 999_985 + i).collect::<Vec<u64>>());
    v["references"] = Value::Array(vec![refs; 32]);
    let text = serde_json::to_string_pretty(&v).unwrap();
    assert!(text.len() < 64 * 1024, "{} bytes", text.len());
    match Profile::from_json(&text) {
        Err(_) => {}
        Ok(p) => {
            let gb = checks::monitor_footprint(&p) as f64 * 8.0 / 1e9;
            assert!(
                checks::monitor_footprint(&p) <= 100_000_000,
                "accepted a {}-byte profile needing ~{gb:.0} GB",
                text.len()
            );
        }
    }
}
