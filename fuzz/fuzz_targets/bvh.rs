//! A BVH clip: parse, FK, resample, write round trip, small graph builds.
//! The path itself is [`paths::bvh`], shared with `tests/it/fuzz_corpus.rs`.

#![no_main]

#[path = "../paths.rs"]
#[allow(dead_code)]
mod paths;

libfuzzer_sys::fuzz_target!(|data: &[u8]| paths::bvh(data));
