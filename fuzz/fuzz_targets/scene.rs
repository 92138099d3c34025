//! Fuzzes the scene front end: the input is split at the first NUL byte into a TOML scene and an OBJ file (with an
//! MTL beside it made of the same OBJ bytes). Every call must return a scene or an error, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let (toml, obj) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    if let Ok(text) = std::str::from_utf8(toml) {
        let _ = raystream::scene::Scene::from_toml_str(text, Path::new("fuzz.toml"));
    }
    let dir = std::env::temp_dir().join(format!("raystream-fuzz-{}", std::process::id()));
    if std::fs::create_dir_all(&dir).is_ok() {
        let (o, m) = (dir.join("f.obj"), dir.join("m.mtl"));
        if std::fs::write(&o, obj).is_ok() && std::fs::write(&m, obj).is_ok() {
            let _ = raystream::scene::load_scene(&o);
            let _ = raystream::scene::Scene::from_toml_str("[[mesh]]\npath = \"f.obj\"\n", &dir.join("s.toml"));
        }
    }
});
