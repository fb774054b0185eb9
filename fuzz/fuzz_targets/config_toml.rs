#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ltvkit_bench::config_file::fuzz(data));
