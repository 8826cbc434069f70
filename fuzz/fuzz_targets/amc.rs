//! An AMC clip over the CMU (or, after `#tiny`, a tiny) skeleton: parse, FK, resample.
//! The path itself is [`paths::amc`], shared with `tests/it/fuzz_corpus.rs`.

#![no_main]

#[path = "../paths.rs"]
#[allow(dead_code)]
mod paths;

libfuzzer_sys::fuzz_target!(|data: &[u8]| paths::amc(data));
