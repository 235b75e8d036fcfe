#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| splat::fuzzing::case_bytes(data));
