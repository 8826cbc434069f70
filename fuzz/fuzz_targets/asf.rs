//! An ASF skeleton: parse, synthetic AMC frames through FK and resample, write round trip.
//! The path itself is [`paths::asf`], shared with `tests/it/fuzz_corpus.rs`.

#![no_main]

#[path = "../paths.rs"]
#[allow(dead_code)]
mod paths;

libfuzzer_sys::fuzz_target!(|data: &[u8]| paths::asf(data));
