//! Parse + compile any input, then evaluate every compiled path once: no input may
//! panic, overflow the stack or hang.
#![no_main]

use formation_core::Path;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(source) = std::str::from_utf8(data) else { return };
    match formation_dsl::compile("fuzz.formation", source) {
        Ok(c) => {
            for r in &c.scenario().formation().robots {
                let _ = r.path.derivatives(r.s_start, 3);
            }
            let _ = c.scenario().formation().sync.omega0.value(0.0);
        }
        Err(d) => {
            let _ = d.render_plain();
        }
    }
});
