#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ltvkit_io::fuzzing::csv_dataset(data));
