//! glTF 2.0 heads: how a lab brings a real character. The first mesh of the file is the head;
//! its morph targets, named in `mesh.extras.targetNames` (the Blender / three.js convention)
//! after ARKit blendshapes (any capitalisation), become the rig's blendshapes. Vertex colours
//! come from `COLOR_0`, else the material's base colour. The character file supplies the 68
//! landmark vertices, a scale to head units and the controllers.
//!
//! [`export_glb`] writes a head the same way, so a built-in character can be opened in a
//! modelling tool, edited and brought back.

use std::borrow::Cow;
use std::path::Path;

use protocols::diagnostic::Diagnostic;

use nalgebra::{Matrix4, Vector3};

use crate::arkit::SHAPE_NAMES;
use crate::character::GltfMesh;
use crate::mesh::{Alpha, Mesh, MorphTarget};

/// A glTF head as read: the rest mesh in head units, one morph target per rig blendshape
/// (indexed like [`SHAPE_NAMES`]; empty where the file has no such target) and the 68
/// landmark vertices. `rig::Rig::from_parts` makes it a rig.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportedHead {
    pub rest: Mesh,
    pub targets: Vec<MorphTarget>,
    pub landmarks: [u32; 68],
}

fn error(path: &Path, message: String, help: Option<String>) -> Diagnostic {
    Diagnostic {
        path: path.to_path_buf(),
        line: 1,
        column: 1,
        message,
        help,
    }
}

/// The most vertices a glTF head may have (all primitives of its mesh together) unless the
/// character file's `[gltf] max_vertices` raises it: a production head is 5–50 thousand,
/// a dense scan a few million; past this, the rig's morph targets would need gigabytes.
pub const MAX_VERTICES: u64 = 4_000_000;
/// How far `max_vertices` may raise it: the rig indexes vertices with `u32`.
pub const CEILING_VERTICES: u64 = u32::MAX as u64;

/// Refuses a mesh whose accessors claim more vertices or indices than the limit, from the
/// counts the file declares, before any of them is read (a few bytes of JSON can claim 10⁹).
fn check_counts(
    mesh: &gltf::Mesh<'_>,
    gltf: &GltfMesh,
    already: u64,
    path: &Path,
) -> Result<u64, Diagnostic> {
    let limit = gltf.max_vertices.unwrap_or(MAX_VERTICES);
    if limit > CEILING_VERTICES {
        return Err(error(
            path,
            format!(
                "[gltf] max_vertices = {limit} is above the most a rig can index, {CEILING_VERTICES}"
            ),
            None,
        ));
    }
    let raise = format!(
        "if the head really has that many, set `max_vertices = N` in the character file's [gltf] section (at most {CEILING_VERTICES}); otherwise decimate it in Blender (Decimate modifier) and export again"
    );
    let (mut vertices, mut indices) = (already, 0u64);
    for (p, primitive) in mesh.primitives().enumerate() {
        let Some(positions) = primitive.get(&gltf::Semantic::Positions) else {
            continue;
        };
        let count = positions.count() as u64;
        vertices += count;
        if vertices > limit {
            return Err(error(
                path,
                format!(
                    "mesh `{}` claims {vertices} vertices (primitive {p}'s POSITION accessor {} has {count}); a head has at most {limit}",
                    mesh.name().unwrap_or("0"),
                    positions.index()
                ),
                Some(raise),
            ));
        }
        indices += primitive.indices().map_or(0, |a| a.count() as u64);
        if indices > 8 * limit {
            return Err(error(
                path,
                format!(
                    "mesh `{}` claims {indices} indices (up to primitive {p}); a head of at most {limit} vertices has at most {}",
                    mesh.name().unwrap_or("0"),
                    8 * limit
                ),
                Some(raise),
            ));
        }
        // Every other attribute (colours, normals, UVs, …) has one value per vertex too.
        for (semantic, accessor) in primitive.attributes() {
            if accessor.count() as u64 != count {
                return Err(error(
                    path,
                    format!(
                        "primitive {p}'s {semantic:?} accessor {} has {} values for {count} vertices",
                        accessor.index(),
                        accessor.count()
                    ),
                    Some(
                        "export the mesh again; every vertex attribute has one value per vertex"
                            .into(),
                    ),
                ));
            }
        }
        for (k, target) in primitive.morph_targets().enumerate() {
            for accessor in [target.positions(), target.normals(), target.tangents()]
                .into_iter()
                .flatten()
            {
                if accessor.count() as u64 != count {
                    return Err(error(
                        path,
                        format!(
                            "morph target {k} of primitive {p} has {} values for {count} vertices (accessor {})",
                            accessor.count(),
                            accessor.index()
                        ),
                        Some(
                            "export the mesh again; every morph target has one value per vertex"
                                .into(),
                        ),
                    ));
                }
            }
        }
    }
    Ok(vertices)
}

/// A mesh as the scene places it: the node's world matrix, its skin, and every node's world
/// matrix (for the skin's joints).
struct MeshInstance<'a> {
    mesh: gltf::Mesh<'a>,
    world: Matrix4<f32>,
    skin: Option<gltf::Skin<'a>>,
    worlds: std::rc::Rc<Vec<Matrix4<f32>>>,
}

/// Every mesh node of the file's scene (its default scene, else the first, else every root),
/// in depth-first order, with world matrices from the node transforms (the rest pose).
fn mesh_instances(document: &gltf::Document) -> Vec<MeshInstance<'_>> {
    let roots: Vec<gltf::Node<'_>> = match document
        .default_scene()
        .or_else(|| document.scenes().next())
    {
        Some(scene) => scene.nodes().collect(),
        None => {
            let children: std::collections::BTreeSet<usize> = document
                .nodes()
                .flat_map(|n| n.children().map(|c| c.index()).collect::<Vec<_>>())
                .collect();
            document
                .nodes()
                .filter(|n| !children.contains(&n.index()))
                .collect()
        }
    };
    let mut worlds = vec![Matrix4::identity(); document.nodes().len()];
    let mut order = Vec::new();
    // (node, parent's world); a node met twice (a malformed cycle) is not walked again.
    let mut stack: Vec<(gltf::Node<'_>, Matrix4<f32>)> = roots
        .into_iter()
        .rev()
        .map(|n| (n, Matrix4::identity()))
        .collect();
    let mut seen = vec![false; worlds.len()];
    while let Some((node, parent)) = stack.pop() {
        if std::mem::replace(&mut seen[node.index()], true) {
            continue;
        }
        let world = parent * Matrix4::from(node.transform().matrix());
        worlds[node.index()] = world;
        order.push(node.clone());
        let children: Vec<_> = node.children().collect();
        for child in children.into_iter().rev() {
            stack.push((child, world));
        }
    }
    let worlds = std::rc::Rc::new(worlds);
    order
        .into_iter()
        .filter_map(|node| {
            Some(MeshInstance {
                mesh: node.mesh()?,
                world: worlds[node.index()],
                skin: node.skin(),
                worlds: worlds.clone(),
            })
        })
        .collect()
}

/// Extensions a file may require that this import reads (`KHR_materials_*` are only ever
/// used, not required, and are ignored).
const SUPPORTED_REQUIRED: &[&str] = &["KHR_texture_transform"];

/// A texture coordinate through `KHR_texture_transform`: scaled, then rotated, then offset
/// (the extension's `T · R · S`, with R = [[cos, sin], [−sin, cos]]).
fn transformed(uv: [f32; 2], offset: [f32; 2], rotation: f32, scale: [f32; 2]) -> [f32; 2] {
    let (u, v) = (uv[0] * scale[0], uv[1] * scale[1]);
    let (sin, cos) = rotation.sin_cos();
    [
        cos * u + sin * v + offset[0],
        -sin * u + cos * v + offset[1],
    ]
}

/// Refuses a file that requires an extension this import does not read, naming it and how to
/// export the file without it — read from the JSON alone, before the gltf crate's own
/// validation would refuse it less helpfully.
fn refuse_required_extensions(path: &Path) -> Result<(), Diagnostic> {
    let Ok(bytes) = std::fs::read(path) else {
        return Ok(()); // the import reports the unreadable file
    };
    let Ok(file) = gltf::Gltf::from_slice_without_validation(&bytes) else {
        return Ok(());
    };
    let Some(required) = file
        .document
        .extensions_required()
        .find(|e| !SUPPORTED_REQUIRED.contains(e))
    else {
        return Ok(());
    };
    let fix = match required {
        "KHR_mesh_quantization" => {
            "dequantize it: `gltf-transform dequantize in.glb out.glb` (glTF-Transform's CLI, npm @gltf-transform/cli)"
        }
        "EXT_meshopt_compression" => {
            "export it without meshopt compression (gltfpack without -c, or glTF-Transform without `meshopt`)"
        }
        "KHR_draco_mesh_compression" => {
            "export it without Draco compression (Blender's glTF exporter: untick Compression)"
        }
        "EXT_texture_webp" => "convert its textures: `gltf-transform png in.glb out.glb`",
        _ => "export the file without it",
    };
    Err(error(
        path,
        format!(
            "the glTF file requires the extension {required}, which this version does not read"
        ),
        Some(format!("{fix}; nothing was rendered")),
    ))
}

/// A decoded glTF image as RGBA8; `None` for formats a base colour does not use (16-bit,
/// float).
fn rgba_image(data: &gltf::image::Data) -> Option<image::RgbaImage> {
    use gltf::image::Format;
    let pixels: Vec<u8> = match data.format {
        Format::R8G8B8A8 => data.pixels.clone(),
        Format::R8G8B8 => data
            .pixels
            .chunks_exact(3)
            .flat_map(|p| [p[0], p[1], p[2], 255])
            .collect(),
        Format::R8 => data.pixels.iter().flat_map(|v| [*v, *v, *v, 255]).collect(),
        Format::R8G8 => data
            .pixels
            .chunks_exact(2)
            .flat_map(|p| [p[0], p[0], p[0], p[1]])
            .collect(),
        _ => return None,
    };
    image::RgbaImage::from_raw(data.width, data.height, pixels)
}

/// A mesh's morph target names (`extras.targetNames`, the Blender / three.js convention).
fn target_names(mesh: &gltf::Mesh<'_>) -> Vec<String> {
    mesh.extras()
        .as_ref()
        .and_then(|raw| serde_json::from_str::<serde_json::Value>(raw.get()).ok())
        .and_then(|v| {
            v.get("targetNames")?.as_array().map(|a| {
                a.iter()
                    .filter_map(|s| s.as_str().map(String::from))
                    .collect()
            })
        })
        .unwrap_or_default()
}

/// Reads the head of a character whose file has a `[gltf]` section. Morph targets whose names
/// are not blendshapes are returned by name so the caller can report them.
pub fn load_head(
    gltf: &GltfMesh,
    aliases: &std::collections::BTreeMap<String, String>,
    path: &Path,
) -> Result<(ImportedHead, Vec<String>), Diagnostic> {
    refuse_required_extensions(path)?;
    let (document, buffers, images) = gltf::import(path).map_err(|e| {
        error(
            path,
            format!("cannot read the glTF head: {e}"),
            Some("export a glTF 2.0 (.glb or .gltf) with morph targets".into()),
        )
    })?;
    let instances = mesh_instances(&document);
    if instances.is_empty() {
        return Err(error(
            path,
            "the glTF file's scene has no mesh".into(),
            Some("export the head's meshes in the file's scene".into()),
        ));
    }
    let mut claimed = 0u64;
    for instance in &instances {
        claimed = check_counts(&instance.mesh, gltf, claimed, path)?;
    }
    let mut rest = Mesh::default();
    let mut targets: Vec<MorphTarget> = SHAPE_NAMES
        .iter()
        .map(|_| MorphTarget {
            vertices: vec![],
            deltas: vec![],
        })
        .collect();
    let mut ignored = vec![];
    let scale = gltf.scale.unwrap_or(1.0);
    // glTF image index → texture layer (1-based; 0 is untextured).
    let mut texture_layers: std::collections::BTreeMap<usize, u32> = Default::default();
    let get = |b: gltf::Buffer<'_>| buffers.get(b.index()).map(|d| &d[..]);
    for instance in &instances {
        let names = target_names(&instance.mesh);
        // Per skinned vertex its joints' blended matrix; else the node's world matrix.
        let joint_matrices: Option<Vec<Matrix4<f32>>> = instance.skin.as_ref().map(|skin| {
            let inverse: Vec<Matrix4<f32>> = skin
                .reader(get)
                .read_inverse_bind_matrices()
                .map(|m| m.map(Matrix4::from).collect())
                .unwrap_or_default();
            skin.joints()
                .enumerate()
                .map(|(k, joint)| {
                    let world = instance
                        .worlds
                        .get(joint.index())
                        .copied()
                        .unwrap_or_else(Matrix4::identity);
                    world * inverse.get(k).copied().unwrap_or_else(Matrix4::identity)
                })
                .collect()
        });
        for primitive in instance.mesh.primitives() {
            let reader = primitive.reader(get);
            let base = rest.positions.len() as u32;
            let local: Vec<[f32; 3]> = reader
                .read_positions()
                .ok_or_else(|| error(path, "a primitive has no POSITION attribute".into(), None))?
                .collect();
            // The matrix that places each vertex: skinned at the rest pose (Σ wᵢ · joint
            // matrix ᵢ, glTF 2.0 §3.7.3.3), or the node's world transform.
            let placement: Vec<Matrix4<f32>> = match (
                &joint_matrices,
                reader.read_joints(0),
                reader.read_weights(0),
            ) {
                (Some(joints), Some(indices), Some(weights)) => indices
                    .into_u16()
                    .zip(weights.into_f32())
                    .map(|(j, w)| {
                        let mut m = Matrix4::zeros();
                        for k in 0..4 {
                            if let Some(joint) = joints.get(j[k] as usize) {
                                m += joint * w[k];
                            }
                        }
                        m
                    })
                    .collect(),
                _ => vec![instance.world; local.len()],
            };
            if placement.len() != local.len() {
                return Err(error(
                    path,
                    format!(
                        "mesh `{}`: {} joint weights for {} vertices",
                        instance.mesh.name().unwrap_or("?"),
                        placement.len(),
                        local.len()
                    ),
                    Some(
                        "export the skin again; every vertex has one JOINTS_0 and WEIGHTS_0 value"
                            .into(),
                    ),
                ));
            }
            let positions: Vec<[f32; 3]> = local
                .iter()
                .zip(&placement)
                .map(|(p, m)| {
                    let v = m.transform_point(&nalgebra::Point3::from(*p));
                    [v.x * scale, v.y * scale, v.z * scale]
                })
                .collect();
            let colour = primitive
                .material()
                .pbr_metallic_roughness()
                .base_color_factor();
            let colours: Vec<[f32; 4]> = match reader.read_colors(0) {
                Some(c) => c.into_rgb_f32().map(|c| [c[0], c[1], c[2], 0.15]).collect(),
                None => vec![[colour[0], colour[1], colour[2], 0.15]; positions.len()],
            };
            // The base-colour texture, if the material has one and the primitive its UVs.
            let texture = primitive
                .material()
                .pbr_metallic_roughness()
                .base_color_texture()
                .and_then(|info| {
                    let image = info.texture().source().index();
                    let layer = match texture_layers.get(&image) {
                        Some(layer) => *layer,
                        None => {
                            let rgba = rgba_image(images.get(image)?)?;
                            rest.textures.push(std::sync::Arc::new(rgba));
                            let layer = rest.textures.len() as u32;
                            texture_layers.insert(image, layer);
                            layer
                        }
                    };
                    let transform = info.texture_transform();
                    let set = transform
                        .as_ref()
                        .and_then(|t| t.tex_coord())
                        .unwrap_or(info.tex_coord());
                    let uvs: Vec<[f32; 2]> = reader
                        .read_tex_coords(set)
                        .map(|t| t.into_f32().collect())?;
                    let uvs = match transform {
                        Some(t) => uvs
                            .into_iter()
                            .map(|uv| transformed(uv, t.offset(), t.rotation(), t.scale()))
                            .collect(),
                        None => uvs,
                    };
                    Some((layer, uvs))
                });
            let (layer, uvs) = texture.unwrap_or_else(|| (0, vec![[0.0, 0.0]; positions.len()]));
            if uvs.len() != positions.len() {
                return Err(error(
                    path,
                    format!(
                        "mesh `{}`: {} texture coordinates for {} vertices",
                        instance.mesh.name().unwrap_or("?"),
                        uvs.len(),
                        positions.len()
                    ),
                    None,
                ));
            }
            let indices: Vec<u32> = match reader.read_indices() {
                Some(i) => i.into_u32().collect(),
                None => (0..positions.len() as u32).collect(),
            };
            if let Some(bad) = indices.iter().find(|i| **i as usize >= positions.len()) {
                return Err(error(
                    path,
                    format!(
                        "index {bad} is past the primitive's {} vertices",
                        positions.len()
                    ),
                    None,
                ));
            }
            for (k, (deltas, _, _)) in reader.read_morph_targets().enumerate() {
                let name = names
                    .get(k)
                    .cloned()
                    .unwrap_or_else(|| format!("target {k}"));
                let Some(shape) = crate::arkit::resolve(&name, aliases) else {
                    if !ignored.contains(&name) {
                        ignored.push(name);
                    }
                    continue;
                };
                // One weight drives every mesh that has the target: its deltas join the one
                // shape, placed as their vertices are.
                for (v, d) in deltas.into_iter().flatten().enumerate() {
                    let m = placement.get(v).copied().unwrap_or_else(Matrix4::identity);
                    let moved = m.transform_vector(&Vector3::from(d)) * scale;
                    if moved.iter().any(|x| x.abs() > 1e-7) {
                        targets[shape].vertices.push(base + v as u32);
                        targets[shape].deltas.push([moved.x, moved.y, moved.z]);
                    }
                }
            }
            rest.indices.extend(indices.iter().map(|i| i + base));
            let alpha = {
                let material = primitive.material();
                let opacity = colour[3];
                match material.alpha_mode() {
                    gltf::material::AlphaMode::Opaque => Alpha::Opaque,
                    gltf::material::AlphaMode::Mask => Alpha::Mask {
                        cutoff: material.alpha_cutoff().unwrap_or(0.5),
                        opacity,
                    },
                    gltf::material::AlphaMode::Blend => Alpha::Blend { opacity },
                }
            };
            rest.alpha_of
                .extend(std::iter::repeat_n(alpha, positions.len()));
            rest.texture_of
                .extend(std::iter::repeat_n(layer, positions.len()));
            rest.uvs.extend(uvs);
            rest.positions.extend(positions);
            rest.colors.extend(colours);
        }
    }
    let mut landmarks = [0u32; 68];
    for (k, v) in gltf.landmark_vertices.iter().enumerate().take(68) {
        if *v as usize >= rest.positions.len() {
            return Err(error(
                path,
                format!(
                    "landmark {k} is vertex {v}, but the mesh has {} vertices",
                    rest.positions.len()
                ),
                Some(
                    "landmark_vertices index the glTF mesh's vertices in file order, 0-based"
                        .into(),
                ),
            ));
        }
        landmarks[k] = *v;
    }
    if targets.iter().all(|t| t.vertices.is_empty()) {
        let found = if ignored.is_empty() {
            "it has no morph targets".to_owned()
        } else {
            format!(
                "none of its morph targets is a blendshape ({})",
                protocols::diagnostic::short_list(&ignored)
            )
        };
        return Err(error(
            path,
            format!("the glTF file has no face to animate: {found}"),
            Some("export the head's shape keys as morph targets named after the ARKit blendshapes (eyeBlinkLeft, jawOpen, …), or name them in the character file's [aliases]".into()),
        ));
    }
    Ok((
        ImportedHead {
            rest,
            targets,
            landmarks,
        },
        ignored,
    ))
}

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::character;
    use crate::rig::Rig;

    fn load_rig(
        spec: &crate::character::CharacterSpec,
        gltf: &GltfMesh,
        path: &Path,
    ) -> Result<(Rig, Vec<String>), Diagnostic> {
        load_head(gltf, &spec.aliases, path).map(|(head, ignored)| {
            (
                Rig::from_parts(spec, head.rest, head.targets, head.landmarks),
                ignored,
            )
        })
    }

    /// `glb` with its JSON chunk edited by `edit`.
    fn edited(glb: &[u8], edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
        let parsed = gltf::binary::Glb::from_slice(glb).unwrap();
        let mut json: serde_json::Value = serde_json::from_slice(&parsed.json).unwrap();
        edit(&mut json);
        gltf::binary::Glb {
            header: parsed.header,
            json: Cow::Owned(serde_json::to_vec(&json).unwrap()),
            bin: parsed.bin.clone(),
        }
        .to_vec()
        .unwrap()
    }

    /// An extension the import does not read, required by the file, is refused by name with
    /// how to export without it; a file whose morph targets are none of the blendshapes has no
    /// face to animate and is refused too.
    #[test]
    fn unread_required_extensions_and_faceless_files_are_refused() {
        let spec = character::built_in("juno").unwrap().spec;
        let rig = Rig::procedural(&spec);
        let glb = export_glb(&rig.name, &rig.rest, &rig.targets).unwrap();
        let meshopt = edited(&glb, |json| {
            json["extensionsUsed"] = serde_json::json!(["EXT_meshopt_compression"]);
            json["extensionsRequired"] = serde_json::json!(["EXT_meshopt_compression"]);
        });
        let (dir, path, gltf) = written("mien-gltf-required", &meshopt, &rig);
        let error = load_rig(&spec, &gltf, &path).unwrap_err();
        assert!(
            error
                .message
                .contains("requires the extension EXT_meshopt_compression"),
            "{error}"
        );
        assert!(error.help.unwrap().contains("without meshopt compression"));
        let visemes = edited(&glb, |json| {
            let names: Vec<String> = (0..SHAPE_NAMES.len())
                .map(|k| format!("viseme_{k}"))
                .collect();
            json["meshes"][0]["extras"]["targetNames"] = serde_json::json!(names);
        });
        std::fs::write(&path, &visemes).unwrap();
        let error = load_rig(&spec, &gltf, &path).unwrap_err();
        assert!(
            error.message.contains(
                "has no face to animate: none of its morph targets is a blendshape (viseme_0"
            ),
            "{error}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `glb` written into a fresh temporary folder, with a `[gltf]` section naming it.
    fn written(
        folder: &str,
        glb: &[u8],
        rig: &Rig,
    ) -> (std::path::PathBuf, std::path::PathBuf, GltfMesh) {
        let dir = std::env::temp_dir().join(format!("{folder}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("head.glb");
        std::fs::write(&path, glb).unwrap();
        let gltf = GltfMesh {
            file: path.clone(),
            landmark_vertices: rig.landmarks.to_vec(),
            scale: Some(1.0),
            max_vertices: None,
        };
        (dir, path, gltf)
    }

    #[test]
    fn a_rig_round_trips_through_glb() {
        let spec = character::built_in("juno").unwrap().spec;
        let rig = Rig::procedural(&spec);
        let glb = export_glb(&rig.name, &rig.rest, &rig.targets).unwrap();
        let (dir, path, gltf) = written("mien-gltf", &glb, &rig);
        let (back, ignored) = load_rig(&spec, &gltf, &path).unwrap();
        assert!(ignored.is_empty());
        assert_eq!(back.rest.indices, rig.rest.indices);
        let mut weights = vec![0.0; SHAPE_NAMES.len()];
        weights[crate::arkit::shape_index("jawOpen").unwrap()] = 0.7;
        weights[crate::arkit::shape_index("mouthSmileLeft").unwrap()] = 0.4;
        for (a, b) in rig.evaluate(&weights).iter().zip(back.evaluate(&weights)) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-6);
            }
        }
        let bad = GltfMesh {
            landmark_vertices: vec![u32::MAX; 68],
            ..gltf
        };
        let err = load_rig(&spec, &bad, &path).unwrap_err();
        assert!(err.message.contains("landmark 0 is vertex"), "{err}");
        std::fs::write(&path, b"not a glb").unwrap();
        assert!(
            load_rig(&spec, &bad, &path)
                .unwrap_err()
                .message
                .contains("cannot read the glTF head")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A head exported with another tool's names (Character Creator's `Eye_Blink_L`, a
    /// Maya namespace, Live Link's capitals, a viseme) reads back as the same rig, the viseme
    /// listed as not a blendshape; a name only the character's `[aliases]` explain is used too.
    #[test]
    fn exporters_names_and_the_characters_aliases_are_matched() {
        let spec = character::built_in("juno").unwrap().spec;
        let rig = Rig::procedural(&spec);
        let glb = export_glb(&rig.name, &rig.rest, &rig.targets).unwrap();
        let parsed = gltf::binary::Glb::from_slice(&glb).unwrap();
        let mut json: serde_json::Value = serde_json::from_slice(&parsed.json).unwrap();
        let renamed: Vec<String> = SHAPE_NAMES
            .iter()
            .map(|n| match *n {
                "eyeBlinkLeft" => "Eye_Blink_L".to_owned(),
                "jawOpen" => "blendShape1.JawOpen".to_owned(),
                "mouthSmileLeft" => "MouthSmileLeft".to_owned(),
                "mouthSmileRight" => "Smile_Big_R".to_owned(),
                "tongueOut" => "viseme_aa".to_owned(),
                other => other.to_owned(),
            })
            .collect();
        json["meshes"][0]["extras"]["targetNames"] = serde_json::json!(renamed);
        let json_bytes = serde_json::to_vec(&json).unwrap();
        let glb = gltf::binary::Glb {
            header: parsed.header,
            json: Cow::Owned(json_bytes),
            bin: parsed.bin.clone(),
        }
        .to_vec()
        .unwrap();
        let (dir, path, gltf) = written("mien-gltf-names", &glb, &rig);
        let mut with_alias = spec.clone();
        with_alias
            .aliases
            .insert("Smile_Big_R".into(), "mouthSmileRight".into());
        let (back, ignored) = load_rig(&with_alias, &gltf, &path).unwrap();
        assert_eq!(ignored, ["viseme_aa"]);
        for shape in [
            "eyeBlinkLeft",
            "jawOpen",
            "mouthSmileLeft",
            "mouthSmileRight",
        ] {
            let i = crate::arkit::shape_index(shape).unwrap();
            assert_eq!(back.targets[i], rig.targets[i], "{shape}");
        }
        let tongue = crate::arkit::shape_index("tongueOut").unwrap();
        assert!(
            back.targets[tongue].vertices.is_empty(),
            "a viseme is not tongueOut"
        );
        // Without the alias, `Smile_Big_R` is not a blendshape.
        let (_, ignored) = load_rig(&spec, &gltf, &path).unwrap();
        assert_eq!(ignored, ["Smile_Big_R", "viseme_aa"]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A scene of two meshes, as exporters write avatars: a static mesh under two node
    /// transforms (a translation and a scale), and a skinned one whose node transform is
    /// ignored and whose joint is moved and turned 90° about z — placed at the rest pose by its
    /// joint matrix. Each mesh's morph target joins its shape, turned and scaled with it.
    #[test]
    fn every_mesh_of_the_scene_is_placed_by_its_nodes_and_skin() {
        let mut bin: Vec<u8> = Vec::new();
        let mut views = Vec::new();
        let mut push = |bytes: &[u8]| {
            views.push(serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
            bin.extend_from_slice(bytes);
        };
        let triangle: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let delta: [[f32; 3]; 3] = [[0.0; 3], [0.0; 3], [0.0, 0.5, 0.0]];
        push(bytemuck::cast_slice(&triangle));
        push(bytemuck::cast_slice(&delta));
        push(bytemuck::cast_slice(&[[0u16; 4]; 3]));
        push(bytemuck::cast_slice(&[[1.0f32, 0.0, 0.0, 0.0]; 3]));
        let identity: [f32; 16] = [
            1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1.,
        ];
        push(bytemuck::cast_slice(&identity));
        let uvs: [[f32; 2]; 3] = [[0.25, 0.5], [0.75, 0.5], [0.25, 0.0]];
        push(bytemuck::cast_slice(&uvs));
        // A 2 × 1 base-colour texture, red then blue, as a PNG inside the GLB (last: a PNG's
        // length need not keep the accessors' 4-byte alignment).
        let mut png = Vec::new();
        image::RgbaImage::from_fn(2, 1, |x, _| {
            image::Rgba(if x == 0 {
                [255, 0, 0, 255]
            } else {
                [0, 0, 255, 255]
            })
        })
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
        push(&png);
        let half = std::f32::consts::FRAC_1_SQRT_2;
        let json = serde_json::json!({
            "asset": {"version": "2.0"},
            "scene": 0,
            "scenes": [{"nodes": [0]}],
            "nodes": [
                {"name": "root", "translation": [0.0, 0.0, -1.0], "children": [1, 2, 3]},
                {"name": "static", "mesh": 0, "translation": [2.0, 0.0, 0.0], "scale": [2.0, 2.0, 2.0]},
                {"name": "skinned", "mesh": 1, "skin": 0, "translation": [100.0, 100.0, 100.0]},
                {"name": "joint", "translation": [0.0, 0.0, 5.0], "rotation": [0.0, 0.0, half, half]}
            ],
            "skins": [{"joints": [3], "inverseBindMatrices": 4}],
            "images": [{"bufferView": 6, "mimeType": "image/png"}],
            "textures": [{"source": 0}],
            "extensionsUsed": ["KHR_texture_transform"],
            "extensionsRequired": ["KHR_texture_transform"],
            "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0,
                "extensions": {"KHR_texture_transform": {"offset": [0.5, 0.0], "scale": [0.5, 1.0]}}}}}],
            "meshes": [
                {"name": "face", "primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 5}, "material": 0, "targets": [{"POSITION": 1}]}],
                 "extras": {"targetNames": ["jawOpen"]}},
                {"name": "eyes", "primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 2, "WEIGHTS_0": 3}, "targets": [{"POSITION": 1}]}],
                 "extras": {"targetNames": ["Eye_Blink_L"]}}
            ],
            "buffers": [{"byteLength": bin.len()}],
            "bufferViews": views,
            "accessors": [
                {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]},
                {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0.0, 0.0, 0.0], "max": [0.0, 0.5, 0.0]},
                {"bufferView": 2, "componentType": 5123, "count": 3, "type": "VEC4"},
                {"bufferView": 3, "componentType": 5126, "count": 3, "type": "VEC4"},
                {"bufferView": 4, "componentType": 5126, "count": 1, "type": "MAT4"},
                {"bufferView": 5, "componentType": 5126, "count": 3, "type": "VEC2"}
            ]
        });
        let glb = gltf::binary::Glb {
            header: gltf::binary::Header {
                magic: *b"glTF",
                version: 2,
                length: 0,
            },
            json: Cow::Owned(serde_json::to_vec(&json).unwrap()),
            bin: Some(Cow::Owned(bin)),
        }
        .to_vec()
        .unwrap();
        let dir = std::env::temp_dir().join(format!("mien-gltf-scene-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("scene.glb");
        std::fs::write(&path, &glb).unwrap();
        let gltf = GltfMesh {
            file: path.clone(),
            landmark_vertices: vec![0; 68],
            scale: Some(1.0),
            max_vertices: None,
        };
        let (head, ignored) = load_head(&gltf, &Default::default(), &path).unwrap();
        assert!(ignored.is_empty());
        let close = |a: [f32; 3], b: [f32; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5);
        let expected = [
            // static: translated (0, 0, −1) + (2, 0, 0), scaled 2
            [2.0, 0.0, -1.0],
            [4.0, 0.0, -1.0],
            [2.0, 2.0, -1.0],
            // skinned: the joint's world, (0, 0, 4) and 90° about z; its node's (100, …) ignored
            [0.0, 0.0, 4.0],
            [0.0, 1.0, 4.0],
            [-1.0, 0.0, 4.0],
        ];
        assert_eq!(head.rest.positions.len(), 6);
        for (got, want) in head.rest.positions.iter().zip(expected) {
            assert!(close(*got, want), "{got:?} for {want:?}");
        }
        let jaw = &head.targets[crate::arkit::shape_index("jawOpen").unwrap()];
        assert_eq!(jaw.vertices, [2]);
        assert!(close(jaw.deltas[0], [0.0, 1.0, 0.0]), "{:?}", jaw.deltas);
        let blink = &head.targets[crate::arkit::shape_index("eyeBlinkLeft").unwrap()];
        assert_eq!(blink.vertices, [5]);
        assert!(
            close(blink.deltas[0], [-0.5, 0.0, 0.0]),
            "{:?}",
            blink.deltas
        );
        // The textured mesh samples layer 1, the other none; its UVs through the
        // KHR_texture_transform (×(0.5, 1), then +(0.5, 0)).
        assert_eq!(head.rest.texture_of, [1, 1, 1, 0, 0, 0]);
        let moved: Vec<[f32; 2]> = uvs.iter().map(|[u, v]| [u * 0.5 + 0.5, *v]).collect();
        for (got, want) in head.rest.uvs[..3].iter().zip(&moved) {
            assert!(
                (got[0] - want[0]).abs() < 1e-6 && (got[1] - want[1]).abs() < 1e-6,
                "{got:?}"
            );
        }
        // A quarter turn: (1, 0) → (0, −1).
        let turned = transformed(
            [1.0, 0.0],
            [0.0, 0.0],
            std::f32::consts::FRAC_PI_2,
            [1.0, 1.0],
        );
        assert!(
            turned[0].abs() < 1e-6 && (turned[1] + 1.0).abs() < 1e-6,
            "{turned:?}"
        );
        assert_eq!(head.rest.textures.len(), 1);
        assert_eq!(head.rest.textures[0].dimensions(), (2, 1));
        assert_eq!(head.rest.textures[0].get_pixel(1, 0).0, [0, 0, 255, 255]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A few hundred bytes of glTF claiming 10⁹ vertices (tests/data/make_vertex_bomb.py) are
    /// refused from the declared count, with the limit and how to raise it; raising it past
    /// what a rig can index is refused too.
    #[test]
    fn a_gltf_claiming_a_billion_vertices_is_refused_before_reading() {
        let spec = character::built_in("juno").unwrap().spec;
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/vertex-bomb.gltf");
        let gltf = GltfMesh {
            file: path.clone(),
            landmark_vertices: vec![0; 68],
            scale: Some(1.0),
            max_vertices: None,
        };
        let error = load_rig(&spec, &gltf, &path).unwrap_err();
        assert!(
            error
                .message
                .contains("mesh `head` claims 1000000000 vertices")
                && error.message.contains("a head has at most 4000000"),
            "{error}"
        );
        assert!(error.help.unwrap().contains("max_vertices = N"));
        let raised = GltfMesh {
            max_vertices: Some(1 << 40),
            ..gltf
        };
        let error = load_rig(&spec, &raised, &path).unwrap_err();
        assert!(
            error.message.contains("above the most a rig can index"),
            "{error}"
        );
    }
}
