//! The safetensors layout check (`ksgn_plumbing::check_safetensors`), run before every
//! safetensors read: any bytes give Ok or a layout error, never a panic or an unbounded
//! allocation; and what it accepts, the `safetensors` reader reads, so a user never sees that
//! reader's bare error after the check passed.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if ksgn_plumbing::check_safetensors(Path::new("fuzz.safetensors"), data).is_ok() {
        if let Err(e) = safetensors::SafeTensors::deserialize(data) {
            panic!("the check accepted a file the safetensors reader refuses: {e:?}");
        }
    }
});
