//! Scene, transfer-function and importance TOML on arbitrary text: parse errors only, no panics.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = bonvol::scene::Scene::parse(text, "fuzz");
        if let Ok(spec) = toml::from_str::<bonvol::scene::TransferSpec>(text) {
            let _ = bonvol::transfer::TransferFunction::new(&spec.points);
        }
    }
});
