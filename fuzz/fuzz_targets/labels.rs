//! A labels sidecar on a fixed clip: parse, add, per-frame bits, build preparation.
//! The path itself is [`paths::labels`], shared with `tests/it/fuzz_corpus.rs`.

#![no_main]

#[path = "../paths.rs"]
#[allow(dead_code)]
mod paths;

libfuzzer_sys::fuzz_target!(|data: &[u8]| paths::labels(data));
