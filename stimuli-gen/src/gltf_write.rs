//! A head written as binary glTF (GLB), the way `gltf_head` reads one: so a built-in
//! character can be opened in a modelling tool, edited and brought back.

use std::borrow::Cow;

use crate::arkit::SHAPE_NAMES;
use crate::mesh::{Mesh, MorphTarget};

/// Writes a head as a binary glTF (GLB): one mesh named `name` with `COLOR_0` and one morph
/// target per blendshape (`targets` indexed like [`SHAPE_NAMES`]), named in
/// `extras.targetNames`.
pub fn export_glb(name: &str, rest: &Mesh, targets: &[MorphTarget]) -> Result<Vec<u8>, String> {
    let n = rest.positions.len();
    let mut bin: Vec<u8> = vec![];
    let mut views = vec![];
    let mut accessors = vec![];
    let mut push = |bin: &mut Vec<u8>, bytes: &[u8], accessor: serde_json::Value| {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        views.push(
            serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}),
        );
        bin.extend_from_slice(bytes);
        let mut a = accessor;
        a["bufferView"] = serde_json::json!(views.len() - 1);
        accessors.push(a);
        accessors.len() - 1
    };
    let bounds = |points: &[[f32; 3]]| {
        let mut min = [f32::INFINITY; 3];
        let mut max = [f32::NEG_INFINITY; 3];
        for p in points {
            for k in 0..3 {
                min[k] = min[k].min(p[k]);
                max[k] = max[k].max(p[k]);
            }
        }
        if points.is_empty() {
            ([0.0; 3], [0.0; 3])
        } else {
            (min, max)
        }
    };
    let (min, max) = bounds(&rest.positions);
    let position = push(
        &mut bin,
        bytemuck::cast_slice(&rest.positions),
        serde_json::json!({"componentType": 5126, "count": n, "type": "VEC3", "min": min, "max": max}),
    );
    let colours: Vec<[f32; 3]> = rest.colors.iter().map(|c| [c[0], c[1], c[2]]).collect();
    let colour = push(
        &mut bin,
        bytemuck::cast_slice(&colours),
        serde_json::json!({"componentType": 5126, "count": n, "type": "VEC3"}),
    );
    let indices = push(
        &mut bin,
        bytemuck::cast_slice(&rest.indices),
        serde_json::json!({"componentType": 5125, "count": rest.indices.len(), "type": "SCALAR"}),
    );
    let mut target_accessors = vec![];
    for target in targets {
        let mut dense = vec![[0.0f32; 3]; n];
        for (v, d) in target.vertices.iter().zip(&target.deltas) {
            dense[*v as usize] = *d;
        }
        let (min, max) = bounds(&dense);
        let a = push(
            &mut bin,
            bytemuck::cast_slice(&dense),
            serde_json::json!({"componentType": 5126, "count": n, "type": "VEC3", "min": min, "max": max}),
        );
        target_accessors.push(serde_json::json!({"POSITION": a}));
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let json = serde_json::json!({
        "asset": {"version": "2.0", "generator": "Mien stimuli-gen"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [{
            "name": name,
            "primitives": [{"attributes": {"POSITION": position, "COLOR_0": colour}, "indices": indices, "targets": target_accessors}],
            "weights": vec![0.0; targets.len()],
            "extras": {"targetNames": SHAPE_NAMES.to_vec()},
        }],
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": views,
        "accessors": accessors,
    });
    let json_bytes = serde_json::to_vec(&json).map_err(|e| e.to_string())?;
    gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0,
        },
        json: Cow::Owned(json_bytes),
        bin: Some(Cow::Owned(bin)),
    }
    .to_vec()
    .map_err(|e| e.to_string())
}
