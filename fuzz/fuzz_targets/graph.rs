//! A graph file: load, planning graph per behavior, unroll, grassfire, exact, Monte Carlo.
//! The path itself is [`paths::graph`], shared with `tests/it/fuzz_corpus.rs`.

#![no_main]

#[path = "../paths.rs"]
#[allow(dead_code)]
mod paths;

libfuzzer_sys::fuzz_target!(|data: &[u8]| paths::graph(data));
