#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    unload_fuzz::zenoh_actor(data);
});
