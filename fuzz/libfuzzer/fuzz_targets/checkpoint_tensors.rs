#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    unload_fuzz::checkpoint_tensors(data);
});
