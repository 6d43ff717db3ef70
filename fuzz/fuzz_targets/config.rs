//! `config::from_text`, the config loader (TOML parse, validation, plan), on any text (the bytes
//! read as UTF-8, invalid sequences replaced). Seeds: the shipped `config/*.toml`.
//!
//! Beyond "no panic" (`coop_teleop_fuzz::check_config`): an error names the file and points at
//! lines of the text; an accepted config plans only finite numbers and resolves every
//! cross-reference (what drives and localises each part).

#![no_main]

use coop_teleop_fuzz::check_config;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    check_config(&text, Path::new("config/fuzzed.toml"));
});
