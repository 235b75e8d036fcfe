#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    splat::fuzzing::quiet_hdf5();
    let path = std::env::temp_dir().join(format!(
        "splat-fuzz-handshake-guarded-{}",
        std::process::id()
    ));
    splat::fuzzing::handshake_guarded(data, &path);
});
