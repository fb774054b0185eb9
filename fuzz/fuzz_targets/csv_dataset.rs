#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ltvkit_cli::fuzzing::csv_dataset(data));
