#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ltvkit_cli::fuzzing::npz_dataset(data));
