//! The TOML files users write: dataset recipes and rig configurations (with the sensors they
//! describe built, so that values pass validation and not just parsing).
#![no_main]
use libfuzzer_sys::fuzz_target;
use unicalib_sim::dataset::Recipe;
use unicalib_sim::rig_file::RigFile;
use unicalib_sim::scene::{load_gltf, Scene};

/// The bundled scene, loaded once: rigs are built against its trajectory.
fn scene() -> &'static Scene {
    static SCENE: std::sync::OnceLock<Scene> = std::sync::OnceLock::new();
    SCENE.get_or_init(|| load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap())
}

fuzz_target!(|data: &[u8]| {
    let Some((which, rest)) = unicalib_fuzz::selector(data) else {
        return;
    };
    if which % 2 == 0 {
        let p = unicalib_fuzz::as_file("recipe.toml", rest);
        let _ = Recipe::load(&p);
    } else {
        let p = unicalib_fuzz::as_file("rig.toml", rest);
        if let Ok(rig) = RigFile::load(&p) {
            let _ = rig.camera_and_extrinsic();
            let _ = rig.build_rig(scene());
        }
    }
});
