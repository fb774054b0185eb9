#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ltvkit_cli::fuzzing::config_toml(data));
