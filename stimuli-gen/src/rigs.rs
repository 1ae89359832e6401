//! A character file's rig: sculpted from its procedural head (`face`), or read from its glTF
//! head (`gltf_head`) — the I/O above the rig, so `rig` itself reads no file.

use protocols::Diagnostic;

use crate::character::CharacterFile;
use crate::rig::Rig;

/// The rig of a character file: its glTF head when it names one (relative to the file), else
/// the procedural head. Also returns glTF morph targets that are not blendshapes.
pub fn load(file: &CharacterFile) -> Result<(Rig, Vec<String>), Diagnostic> {
    match &file.spec.gltf {
        Some(gltf) => {
            let base = file.path.parent().unwrap_or(std::path::Path::new("."));
            let (head, ignored) =
                crate::gltf_head::load_head(gltf, &file.spec.aliases, &base.join(&gltf.file))?;
            let rig = Rig::from_parts(&file.spec, head.rest, head.targets, head.landmarks);
            Ok((rig, ignored))
        }
        None => Ok((Rig::procedural(&file.spec), vec![])),
    }
}
