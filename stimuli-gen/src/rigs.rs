//! A character file's rig: sculpted from its procedural head (`face`), or read from its glTF
//! head (`gltf_head`) — the I/O above the rig, so `rig` itself reads no file.

use protocols::Diagnostic;

use std::sync::OnceLock;

use crate::character::CharacterFile;
use crate::mesh::{Mesh, MorphTarget};
use crate::rig::Rig;

/// The rig of a character file: its glTF head when it names one (relative to the file), else
/// the procedural head. Also returns what the glTF import noted about the file's morph targets.
pub fn load(file: &CharacterFile) -> Result<(Rig, crate::gltf_head::ImportNotes), Diagnostic> {
    match &file.spec.gltf {
        Some(gltf) => {
            let base = file.path.parent().unwrap_or(std::path::Path::new("."));
            let (mut head, notes) =
                crate::gltf_head::load_head(gltf, &file.spec.aliases, &base.join(&gltf.file))?;
            if gltf.scale.is_none() {
                let pivot = head.head.as_mut().map(|h| &mut h.pivot);
                frame_like_the_performer(&mut head.rest, &mut head.targets, pivot);
            }
            let mut rig = Rig::from_parts(&file.spec, head.rest, head.targets, head.landmarks);
            rig.head_bone = head.head;
            Ok((rig, notes))
        }
        None => Ok((Rig::procedural(&file.spec), Default::default())),
    }
}

/// The face box of a rig: the bounds (min, max) of every vertex a blendshape moves by at
/// least a tenth of that blendshape's largest movement. The tenth leaves out the skin a shape
/// only drags along (the scalp under `browInnerUp`, the neck under `jawOpen`), which would
/// frame an avatar's face smaller than a built-in's.
fn face_box(rest: &Mesh, targets: &[MorphTarget]) -> Option<([f32; 3], [f32; 3])> {
    let mut bounds: Option<([f32; 3], [f32; 3])> = None;
    let length = |d: &[f32; 3]| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    for target in targets {
        let largest = target.deltas.iter().map(length).fold(0.0f32, f32::max);
        for (v, d) in target.vertices.iter().zip(&target.deltas) {
            if length(d) < 0.1 * largest {
                continue;
            }
            let p = rest.positions.get(*v as usize)?;
            let (lo, hi) = bounds.get_or_insert((*p, *p));
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    bounds
}

/// The built-in performer's face box, which every automatically framed head is fitted to.
fn performer_face_box() -> Option<([f32; 3], [f32; 3])> {
    static BOX: OnceLock<Option<([f32; 3], [f32; 3])>> = OnceLock::new();
    *BOX.get_or_init(|| {
        let performer = crate::character::built_in("performer")?;
        let rig = Rig::procedural(&performer.spec);
        face_box(&rig.rest, &rig.targets)
    })
}

/// Scales and moves a head so its face box has the performer's height and centre: one
/// framing rule for every imported character, whatever units and placement its file uses
/// (a full-body avatar in metres stands with its face at 1.6 m).
pub fn frame_like_the_performer(
    rest: &mut Mesh,
    targets: &mut [MorphTarget],
    pivot: Option<&mut [f32; 3]>,
) {
    let (Some((lo, hi)), Some((ref_lo, ref_hi))) = (face_box(rest, targets), performer_face_box())
    else {
        return;
    };
    let height = hi[1] - lo[1];
    if height <= f32::EPSILON {
        return;
    }
    let k = (ref_hi[1] - ref_lo[1]) / height;
    let centre = |a: [f32; 3], b: [f32; 3]| {
        [
            (a[0] + b[0]) / 2.0,
            (a[1] + b[1]) / 2.0,
            (a[2] + b[2]) / 2.0,
        ]
    };
    let (c, ref_c) = (centre(lo, hi), centre(ref_lo, ref_hi));
    for p in rest.positions.iter_mut().chain(pivot) {
        for i in 0..3 {
            p[i] = ref_c[i] + k * (p[i] - c[i]);
        }
    }
    for d in targets.iter_mut().flat_map(|t| t.deltas.iter_mut()) {
        for x in d.iter_mut() {
            *x *= k;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A head in another unit and place (here juno's, ×0.01 and 1.6 up, as a full-body avatar
    /// in metres has it) is framed onto the performer's face box.
    #[test]
    fn an_imported_head_is_framed_like_the_performer() {
        let juno = Rig::procedural(&crate::character::built_in("juno").unwrap().spec);
        let mut rest = juno.rest.clone();
        let mut targets = juno.targets.clone();
        for p in &mut rest.positions {
            *p = [p[0] * 0.01, p[1] * 0.01 + 1.6, p[2] * 0.01];
        }
        for d in targets.iter_mut().flat_map(|t| t.deltas.iter_mut()) {
            *d = d.map(|x| x * 0.01);
        }
        frame_like_the_performer(&mut rest, &mut targets, None);
        let (lo, hi) = face_box(&rest, &targets).unwrap();
        let (want_lo, want_hi) = performer_face_box().unwrap();
        assert!(
            (hi[1] - lo[1] - (want_hi[1] - want_lo[1])).abs() < 1e-4,
            "height"
        );
        for k in 0..3 {
            let (c, want) = ((lo[k] + hi[k]) / 2.0, (want_lo[k] + want_hi[k]) / 2.0);
            assert!((c - want).abs() < 1e-4, "centre {k}: {c} for {want}");
        }
        // The deltas scaled with the mesh: by the framed face's height over juno's own.
        let (juno_lo, juno_hi) = face_box(&juno.rest, &juno.targets).unwrap();
        let factor = (hi[1] - lo[1]) / (juno_hi[1] - juno_lo[1]);
        let jaw = crate::arkit::shape_index("jawOpen").unwrap();
        let ratio = targets[jaw].deltas[0][1] / juno.targets[jaw].deltas[0][1];
        assert!(
            (ratio - factor).abs() < 1e-4 * factor,
            "{ratio} for {factor}"
        );
    }
}
