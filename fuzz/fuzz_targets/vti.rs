//! Fuzz target `vti`: the body is `nif_tests::fuzz::dataset("vti", data)` (see `tests/src/fuzz.rs`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    nif_tests::fuzz::let_caught_panics_pass();
    nif_tests::fuzz::dataset("vti", data);
});
