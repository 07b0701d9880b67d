//! Replays every input in `fuzz/regressions/tlog_decode/` and the seed corpus
//! `fuzz/corpus/tlog_decode/` through the fuzz target's own checks (`fuzz/src/tlog_checks.rs`,
//! included below), so what `scripts/fuzz.sh` found stays fixed in a plain `cargo test`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // a harness

use std::path::{Path, PathBuf};

#[path = "../../../fuzz/src/tlog_checks.rs"]
mod tlog_checks;

fn inputs(kind: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz")
        .join(kind)
        .join("tlog_decode");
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

#[test]
fn fuzz_regressions_and_seeds_pass() {
    let seeds = inputs("corpus");
    assert!(
        !seeds.is_empty(),
        "no seed corpus in fuzz/corpus/tlog_decode"
    );
    let mut decoded = 0;
    for p in inputs("regressions").into_iter().chain(seeds) {
        let data = std::fs::read(&p).unwrap();
        eprintln!("replaying {} ({} bytes)", p.display(), data.len());
        decoded += tlog_checks::tlog_decode(&data);
    }
    assert!(decoded > 0, "the seeds decode no message");
}
