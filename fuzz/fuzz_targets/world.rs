//! A world: JSON, or a ROS map's YAML and image; checks, id, and maps in it.
//! The path itself is [`paths::world`], shared with `tests/it/fuzz_corpus.rs`.

#![no_main]

#[path = "../paths.rs"]
#[allow(dead_code)]
mod paths;

libfuzzer_sys::fuzz_target!(|data: &[u8]| paths::world(data));
