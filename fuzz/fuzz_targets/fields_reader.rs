#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    splat::fuzzing::quiet_hdf5();
    let dir = std::env::temp_dir().join(format!("splat-fuzz-fields-{}", std::process::id()));
    splat::fuzzing::fields_bytes(data, &dir);
});
