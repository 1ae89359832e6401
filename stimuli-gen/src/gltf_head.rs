//! glTF 2.0 heads: how a lab brings a real character. Every mesh node of the file's scene is
//! placed by its world transform (skinned meshes at the rest pose); morph targets, named in
//! `mesh.extras.targetNames` (the Blender / three.js convention) after ARKit blendshapes or an
//! exporter's convention (`arkit::resolve`), become the rig's blendshapes, one weight driving
//! every mesh that has the target. Colours come from the base-colour texture (through
//! `KHR_texture_transform`) times `COLOR_0` or the material's base colour. Buffers, quantized
//! and sparse accessors, meshopt compression and WebP textures are read by `gltf_read`. The
//! character file may add the 68 landmark vertices and a scale to head units.
//!
//! [`export_glb`] writes a head the same way, so a built-in character can be opened in a
//! modelling tool, edited and brought back.

use std::borrow::Cow;
use std::path::Path;

use protocols::diagnostic::Diagnostic;

use nalgebra::{Matrix4, Vector3};

use crate::arkit::SHAPE_NAMES;
use crate::character::GltfMesh;
use crate::gltf_read::GltfFile;
use crate::mesh::{Alpha, HeadBone, Mesh, MorphTarget};

/// A glTF head as read: the rest mesh in head units, one morph target per rig blendshape
/// (indexed like [`SHAPE_NAMES`]; empty where the file has no such target) and the 68
/// landmark vertices where the character file gives them. `rig::Rig::from_parts` makes it
/// a rig.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportedHead {
    pub rest: Mesh,
    pub targets: Vec<MorphTarget>,
    pub landmarks: Option<[u32; 68]>,
    /// The skeleton's head joint, where the file has one (a performance turns it).
    pub head: Option<HeadBone>,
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
    node: usize,
    mesh: gltf::Mesh<'a>,
    world: Matrix4<f32>,
    skin: Option<gltf::Skin<'a>>,
    worlds: std::rc::Rc<Vec<Matrix4<f32>>>,
}

/// The name a head joint goes by once a namespace or rig prefix is taken off
/// (`mixamorig:Head`, `Armature|Head`, `CC_Base_Head`, `J_Bip_C_Head` → `head`).
fn bare_joint_name(name: &str) -> String {
    let name = name.rsplit([':', '|']).next().unwrap_or(name);
    let name = name.rsplit('_').next().unwrap_or(name);
    name.to_ascii_lowercase()
}

/// The head joint: the node the character file names (`[gltf] head_joint`), else the first
/// skin joint whose bare name is `head`; with every node below it.
fn head_joint(
    document: &gltf::Document,
    declared: Option<&str>,
    path: &Path,
) -> Result<Option<(usize, String, std::collections::BTreeSet<usize>)>, Diagnostic> {
    let joints: Vec<gltf::Node<'_>> = document.skins().flat_map(|s| s.joints()).collect();
    let found = match declared {
        Some(name) => Some(
            document
                .nodes()
                .find(|n| n.name() == Some(name))
                .ok_or_else(|| {
                    let names: Vec<String> = joints
                        .iter()
                        .filter_map(|j| j.name().map(String::from))
                        .collect();
                    error(
                        path,
                        format!("[gltf] head_joint = \"{name}\" is no node of the file"),
                        Some(format!(
                            "its skin's joints are {}",
                            protocols::diagnostic::short_list(&names)
                        )),
                    )
                })?,
        ),
        None => joints
            .iter()
            .find(|j| j.name().is_some_and(|n| bare_joint_name(n) == "head"))
            .cloned(),
    };
    let Some(head) = found else {
        return Ok(None);
    };
    let mut below = std::collections::BTreeSet::new();
    let mut stack = vec![head.clone()];
    while let Some(node) = stack.pop() {
        if below.insert(node.index()) {
            stack.extend(node.children());
        }
    }
    Ok(Some((
        head.index(),
        head.name().unwrap_or("head").to_owned(),
        below,
    )))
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
                node: node.index(),
                mesh: node.mesh()?,
                world: worlds[node.index()],
                skin: node.skin(),
                worlds: worlds.clone(),
            })
        })
        .collect()
}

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
        .find(|e| !crate::gltf_read::is_supported(e))
    else {
        return Ok(());
    };
    let fix = match required {
        "KHR_draco_mesh_compression" => {
            "export it without Draco compression (Blender's glTF exporter: untick Compression), or recompress it with meshopt: `gltf-transform meshopt in.glb out.glb` (glTF-Transform's CLI, npm @gltf-transform/cli)"
        }
        "KHR_texture_basisu" => {
            "convert its KTX2 textures to PNG or WebP: `gltf-transform png in.glb out.glb`"
        }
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
    let file = GltfFile::open(path).map_err(|e| {
        error(
            path,
            format!("cannot read the glTF head: {e}"),
            Some("export a glTF 2.0 (.glb or .gltf) with morph targets".into()),
        )
    })?;
    let document = &file.document;
    let instances = mesh_instances(document);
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
    let head = head_joint(document, gltf.head_joint.as_deref(), path)?;
    let mut head_weights: Vec<f32> = vec![];
    let mut rest = Mesh::default();
    let mut targets: Vec<MorphTarget> =
        SHAPE_NAMES.iter().map(|_| MorphTarget::default()).collect();
    // The file's normals are used only if every primitive has them.
    let mut every_primitive_has_normals = true;
    let mut ignored = vec![];
    let scale = gltf.scale.unwrap_or(1.0);
    // glTF image index → texture layer (1-based; 0 is untextured).
    let mut texture_layers: std::collections::BTreeMap<usize, u32> = Default::default();
    let fail = |e: String| {
        error(
            path,
            e,
            Some("export the file again; if it still fails, report it with the file".into()),
        )
    };
    // `n`-component values of an accessor, read through quantization, sparse and meshopt.
    let vectors = |accessor: &gltf::Accessor<'_>, n: usize| -> Result<Vec<Vec<f32>>, Diagnostic> {
        let values = file.floats(accessor).map_err(fail)?;
        let m = accessor.dimensions().multiplicity();
        if m < n {
            return Err(fail(format!(
                "accessor {} has {m} components where {n} are needed",
                accessor.index()
            )));
        }
        Ok(values.chunks_exact(m).map(|c| c[..n].to_vec()).collect())
    };
    let vec3 = |a: &gltf::Accessor<'_>| -> Result<Vec<[f32; 3]>, Diagnostic> {
        Ok(vectors(a, 3)?
            .into_iter()
            .map(|v| [v[0], v[1], v[2]])
            .collect())
    };
    for instance in &instances {
        let names = target_names(&instance.mesh);
        // Per skinned vertex its joints' blended matrix; else the node's world matrix.
        let joint_matrices: Option<Vec<Matrix4<f32>>> = match instance.skin.as_ref() {
            None => None,
            Some(skin) => {
                let inverse: Vec<Matrix4<f32>> = match skin.inverse_bind_matrices() {
                    Some(a) => vectors(&a, 16)?
                        .iter()
                        .map(|m| Matrix4::from_column_slice(m))
                        .collect(),
                    None => vec![],
                };
                Some(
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
                        .collect(),
                )
            }
        };
        for primitive in instance.mesh.primitives() {
            let base = rest.positions.len() as u32;
            let local: Vec<[f32; 3]> =
                vec3(&primitive.get(&gltf::Semantic::Positions).ok_or_else(|| {
                    error(path, "a primitive has no POSITION attribute".into(), None)
                })?)?;
            // The matrix that places each vertex: skinned at the rest pose (Σ wᵢ · joint
            // matrix ᵢ, glTF 2.0 §3.7.3.3), or the node's world transform.
            let skinning = match (
                &joint_matrices,
                primitive.get(&gltf::Semantic::Joints(0)),
                primitive.get(&gltf::Semantic::Weights(0)),
            ) {
                (Some(joints), Some(indices), Some(weights)) => Some((
                    joints,
                    file.integers(&indices).map_err(fail)?,
                    vectors(&weights, 4)?,
                )),
                _ => None,
            };
            // How much of each vertex turns with the head: its weights on the head joint and
            // those below it, or all of it for a mesh hung under the head.
            let turning: Vec<f32> = match (&head, &skinning, instance.skin.as_ref()) {
                (Some((_, _, below)), Some((_, indices, weights)), Some(skin)) => {
                    let joint_nodes: Vec<usize> = skin.joints().map(|j| j.index()).collect();
                    indices
                        .chunks_exact(4)
                        .zip(weights)
                        .map(|(j, w)| {
                            (0..4)
                                .filter(|k| {
                                    joint_nodes
                                        .get(j[*k] as usize)
                                        .is_some_and(|n| below.contains(n))
                                })
                                .map(|k| w[k])
                                .sum::<f32>()
                                .clamp(0.0, 1.0)
                        })
                        .collect()
                }
                (Some((_, _, below)), _, _) if below.contains(&instance.node) => {
                    vec![1.0; local.len()]
                }
                _ => vec![0.0; local.len()],
            };
            let placement: Vec<Matrix4<f32>> = match skinning {
                Some((joints, indices, weights)) => indices
                    .chunks_exact(4)
                    .zip(weights)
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
                None => vec![instance.world; local.len()],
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
            // Normals are placed by the inverse transpose of each vertex's matrix.
            let normal_matrices: Vec<nalgebra::Matrix3<f32>> = placement
                .iter()
                .map(|m| {
                    let linear = m.fixed_view::<3, 3>(0, 0).into_owned();
                    linear
                        .try_inverse()
                        .map_or(linear, |inverse| inverse.transpose())
                })
                .collect();
            let normals: Option<Vec<[f32; 3]>> = match primitive.get(&gltf::Semantic::Normals) {
                Some(accessor) => Some(
                    vec3(&accessor)?
                        .iter()
                        .zip(&normal_matrices)
                        .map(|(n, m)| (m * Vector3::from(*n)).into())
                        .collect(),
                ),
                None => None,
            };
            every_primitive_has_normals &= normals.is_some();
            let colour = primitive
                .material()
                .pbr_metallic_roughness()
                .base_color_factor();
            let colours: Vec<[f32; 4]> = match primitive.get(&gltf::Semantic::Colors(0)) {
                Some(c) => vectors(&c, 3)?
                    .into_iter()
                    .map(|c| [c[0], c[1], c[2], 0.15])
                    .collect(),
                None => vec![[colour[0], colour[1], colour[2], 0.15]; positions.len()],
            };
            // The base-colour texture, if the material has one and the primitive its UVs.
            let texture = match primitive
                .material()
                .pbr_metallic_roughness()
                .base_color_texture()
            {
                None => None,
                Some(info) => {
                    let transform = info.texture_transform();
                    let set = transform
                        .as_ref()
                        .and_then(|t| t.tex_coord())
                        .unwrap_or(info.tex_coord());
                    match primitive.get(&gltf::Semantic::TexCoords(set)) {
                        None => None,
                        Some(accessor) => {
                            let image = file.image_of(&info.texture()).map_err(fail)?;
                            let layer = match texture_layers.get(&image) {
                                Some(layer) => *layer,
                                None => {
                                    let rgba = file.decode_image(image).map_err(|e| {
                                        let help = if e.contains("cannot read") {
                                            "put the texture file where the glTF's URI says, or export a .glb with the textures inside"
                                        } else {
                                            "re-export the texture as PNG, JPEG or WebP of at most 16384 pixels a side"
                                        };
                                        error(path, e, Some(help.into()))
                                    })?;
                                    rest.textures.push(std::sync::Arc::new(rgba));
                                    let layer = rest.textures.len() as u32;
                                    texture_layers.insert(image, layer);
                                    layer
                                }
                            };
                            let uvs = vectors(&accessor, 2)?.into_iter().map(|uv| [uv[0], uv[1]]);
                            let uvs: Vec<[f32; 2]> = match transform {
                                Some(t) => uvs
                                    .map(|uv| transformed(uv, t.offset(), t.rotation(), t.scale()))
                                    .collect(),
                                None => uvs.collect(),
                            };
                            Some((layer, uvs))
                        }
                    }
                }
            };
            let (layer, uvs) = texture.unwrap_or_else(|| (0, vec![[0.0, 0.0]; positions.len()]));
            if uvs.len() != positions.len() || colours.len() != positions.len() {
                return Err(error(
                    path,
                    format!(
                        "mesh `{}`: {} texture coordinates and {} colours for {} vertices",
                        instance.mesh.name().unwrap_or("?"),
                        uvs.len(),
                        colours.len(),
                        positions.len()
                    ),
                    None,
                ));
            }
            let indices: Vec<u32> = match primitive.indices() {
                Some(i) => file.integers(&i).map_err(fail)?,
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
            for (k, target) in primitive.morph_targets().enumerate() {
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
                let moves = match target.positions() {
                    Some(a) => vec3(&a)?,
                    None => vec![],
                };
                let turns = match (target.normals(), &normals) {
                    (Some(a), Some(_)) => vec3(&a)?,
                    _ => vec![],
                };
                // One weight drives every mesh that has the target: its deltas join the one
                // shape, placed as their vertices are.
                for v in 0..positions.len() {
                    let moved = moves.get(v).map_or_else(Vector3::zeros, |d| {
                        placement[v].transform_vector(&Vector3::from(*d)) * scale
                    });
                    let turned = turns
                        .get(v)
                        .map_or_else(Vector3::zeros, |d| normal_matrices[v] * Vector3::from(*d));
                    if moved.iter().chain(turned.iter()).any(|x| x.abs() > 1e-7) {
                        targets[shape].vertices.push(base + v as u32);
                        targets[shape].deltas.push(moved.into());
                        targets[shape].normal_deltas.push(turned.into());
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
            head_weights.extend(turning);
            rest.uvs.extend(uvs);
            rest.normals
                .extend(normals.unwrap_or_else(|| vec![[0.0; 3]; positions.len()]));
            rest.positions.extend(positions);
            rest.colors.extend(colours);
        }
    }
    // Two of a primitive's targets may resolve to one shape (`Fcl_EYE_Close_L` and
    // `eyeBlinkLeft`): each shape's vertices are sorted (the rig binary-searches them) and a
    // vertex listed twice gets the sum of its deltas.
    for target in &mut targets {
        let has_normals = target.normal_deltas.len() == target.vertices.len();
        let mut entries: Vec<(u32, [f32; 3], [f32; 3])> = (0..target.vertices.len())
            .map(|k| {
                let normal = if has_normals {
                    target.normal_deltas[k]
                } else {
                    [0.0; 3]
                };
                (target.vertices[k], target.deltas[k], normal)
            })
            .collect();
        entries.sort_by_key(|e| e.0);
        let mut merged: Vec<(u32, [f32; 3], [f32; 3])> = Vec::with_capacity(entries.len());
        for (v, d, n) in entries {
            match merged.last_mut() {
                Some(last) if last.0 == v => {
                    for k in 0..3 {
                        last.1[k] += d[k];
                        last.2[k] += n[k];
                    }
                }
                _ => merged.push((v, d, n)),
            }
        }
        target.vertices = merged.iter().map(|e| e.0).collect();
        target.deltas = merged.iter().map(|e| e.1).collect();
        target.normal_deltas = if has_normals {
            merged.iter().map(|e| e.2).collect()
        } else {
            vec![]
        };
    }
    if !every_primitive_has_normals {
        rest.normals.clear();
        for target in &mut targets {
            target.normal_deltas.clear();
        }
    }
    let mut landmarks = [0u32; 68];
    let given = gltf.landmark_vertices.as_deref().unwrap_or_default();
    for (k, v) in given.iter().enumerate().take(68) {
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
            // A head joint nothing is weighted to would stop the head turning at all.
            head: head
                .filter(|_| head_weights.iter().any(|w| *w > 0.0))
                .map(|(node, joint, _)| {
                    let p = instances[0]
                        .worlds
                        .get(node)
                        .map_or_else(nalgebra::Point3::origin, |m| {
                            m.transform_point(&nalgebra::Point3::origin())
                        });
                    HeadBone {
                        joint,
                        pivot: [p.x * scale, p.y * scale, p.z * scale],
                        weights: head_weights,
                    }
                }),
            rest,
            targets,
            landmarks: gltf.landmark_vertices.is_some().then_some(landmarks),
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

    /// juno's spec, its procedural rig and that rig exported as GLB.
    fn juno_glb() -> (crate::character::CharacterSpec, Rig, Vec<u8>) {
        let spec = character::built_in("juno").unwrap().spec;
        let rig = Rig::procedural(&spec);
        let glb = export_glb(&rig.name, &rig.rest, &rig.targets).unwrap();
        (spec, rig, glb)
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
        let (spec, rig, glb) = juno_glb();
        let draco = edited(&glb, |json| {
            json["extensionsUsed"] = serde_json::json!(["KHR_draco_mesh_compression"]);
            json["extensionsRequired"] = serde_json::json!(["KHR_draco_mesh_compression"]);
        });
        let (dir, path, gltf) = written("mien-gltf-required", &draco, &rig);
        let error = load_rig(&spec, &gltf, &path).unwrap_err();
        assert!(
            error
                .message
                .contains("requires the extension KHR_draco_mesh_compression"),
            "{error}"
        );
        assert!(error.help.unwrap().contains("without Draco compression"));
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
            landmark_vertices: rig.landmarks.as_ref().ok().map(|l| l.to_vec()),
            scale: Some(1.0),
            max_vertices: None,
            head_joint: None,
        };
        (dir, path, gltf)
    }

    #[test]
    fn a_rig_round_trips_through_glb() {
        let (spec, rig, glb) = juno_glb();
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
            landmark_vertices: Some(vec![u32::MAX; 68]),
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
        let (spec, rig, glb) = juno_glb();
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

    /// Two targets of one mesh that resolve to the same shape (a VRoid file's
    /// `Fcl_EYE_Close_L` beside its `eyeBlinkLeft`) make one shape: its vertices sorted and
    /// listed once, each with the sum of both deltas.
    #[test]
    fn two_targets_of_one_shape_are_merged_in_vertex_order() {
        let (spec, rig, glb) = juno_glb();
        let twice = edited(&glb, |json| {
            let names = json["meshes"][0]["extras"]["targetNames"]
                .as_array_mut()
                .unwrap();
            for name in names.iter_mut() {
                if name == "eyeLookDownLeft" {
                    *name = "Fcl_EYE_Close_L".into();
                }
            }
        });
        let (dir, path, gltf) = written("mien-gltf-twice", &twice, &rig);
        let (back, _) = load_rig(&spec, &gltf, &path).unwrap();
        let blink = &back.targets[crate::arkit::shape_index("eyeBlinkLeft").unwrap()];
        assert!(
            blink.vertices.windows(2).all(|w| w[0] < w[1]),
            "sorted, once each"
        );
        let dense = |t: &MorphTarget| -> std::collections::BTreeMap<u32, [f32; 3]> {
            t.vertices
                .iter()
                .copied()
                .zip(t.deltas.iter().copied())
                .collect()
        };
        let (a, b) = (
            dense(&rig.targets[crate::arkit::shape_index("eyeBlinkLeft").unwrap()]),
            dense(&rig.targets[crate::arkit::shape_index("eyeLookDownLeft").unwrap()]),
        );
        for (v, d) in blink.vertices.iter().zip(&blink.deltas) {
            let want: Vec<f32> = (0..3)
                .map(|k| a.get(v).map_or(0.0, |x| x[k]) + b.get(v).map_or(0.0, |x| x[k]))
                .collect();
            assert!(
                (0..3).all(|k| (d[k] - want[k]).abs() < 1e-5),
                "{v}: {d:?} for {want:?}"
            );
        }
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
        // Views 6 and 7: normals along x, and a target turning the third towards y.
        push(bytemuck::cast_slice(&[[1.0f32, 0.0, 0.0]; 3]));
        push(bytemuck::cast_slice(&[
            [0.0f32; 3],
            [0.0; 3],
            [-1.0, 1.0, 0.0],
        ]));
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
                {"name": "mixamorig:Head", "translation": [0.0, 0.0, 5.0], "rotation": [0.0, 0.0, half, half]}
            ],
            "skins": [{"joints": [3], "inverseBindMatrices": 4}],
            "images": [{"bufferView": 8, "mimeType": "image/png"}],
            "textures": [{"source": 0}],
            "extensionsUsed": ["KHR_texture_transform"],
            "extensionsRequired": ["KHR_texture_transform"],
            "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0,
                "extensions": {"KHR_texture_transform": {"offset": [0.5, 0.0], "scale": [0.5, 1.0]}}}},
                "alphaMode": "BLEND"},
                {"pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 0.8]}, "alphaMode": "MASK", "alphaCutoff": 0.3}],
            "meshes": [
                {"name": "face", "primitives": [{"attributes": {"POSITION": 0, "NORMAL": 6, "TEXCOORD_0": 5}, "material": 0, "targets": [{"POSITION": 1, "NORMAL": 7}]}],
                 "extras": {"targetNames": ["jawOpen"]}},
                {"name": "eyes", "primitives": [{"attributes": {"POSITION": 0, "NORMAL": 6, "JOINTS_0": 2, "WEIGHTS_0": 3}, "material": 1, "targets": [{"POSITION": 1}]}],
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
                {"bufferView": 5, "componentType": 5126, "count": 3, "type": "VEC2"},
                {"bufferView": 6, "componentType": 5126, "count": 3, "type": "VEC3"},
                {"bufferView": 7, "componentType": 5126, "count": 3, "type": "VEC3"}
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
            landmark_vertices: None,
            scale: Some(1.0),
            max_vertices: None,
            head_joint: None,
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
        // Normals placed by the inverse transpose: the static mesh's scaled ×2 → ×½ (length
        // only), the skinned mesh's turned 90° about z; the target turns vertex 2 to y.
        for (k, want) in [[0.5, 0.0, 0.0], [0.0, 1.0, 0.0]].iter().enumerate() {
            for v in 0..3 {
                assert!(
                    close(head.rest.normals[3 * k + v], *want),
                    "{:?}",
                    head.rest.normals
                );
            }
        }
        assert_eq!(jaw.normal_deltas.len(), 1);
        let spec = character::built_in("juno").unwrap().spec;
        let rig = Rig::from_parts(&spec, head.rest.clone(), head.targets.clone(), None);
        let mut weights = vec![0.0; SHAPE_NAMES.len()];
        weights[crate::arkit::shape_index("jawOpen").unwrap()] = 1.0;
        let normals = rig.morphed_normals(&weights).unwrap();
        assert!(
            close(normals[0], [1.0, 0.0, 0.0]) && close(normals[2], [0.0, 1.0, 0.0]),
            "{normals:?}"
        );
        // The skin's joint is the head (its bare name): the skinned mesh turns with it about
        // the joint, (0, 0, 4); the static mesh, not under it, stays.
        let bone = head.head.as_ref().unwrap();
        assert_eq!(bone.joint, "mixamorig:Head");
        assert!(close(bone.pivot, [0.0, 0.0, 4.0]), "{:?}", bone.pivot);
        assert_eq!(bone.weights, [0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
        let mut turning = rig.clone();
        turning.head_bone = head.head.clone();
        let crate::rig::Posed {
            positions: posed,
            model,
            ..
        } = turning.posed(
            &vec![0.0; SHAPE_NAMES.len()],
            [std::f32::consts::FRAC_PI_2, 0.0, 0.0],
        );
        assert_eq!(model, Matrix4::identity());
        for (got, want) in posed.iter().zip([
            [2.0, 0.0, -1.0],
            [4.0, 0.0, -1.0],
            [2.0, 2.0, -1.0],
            [0.0, 0.0, 4.0],
            [0.0, 1.0, 4.0],
            [0.0, 0.0, 5.0],
        ]) {
            assert!(close(*got, want), "{posed:?}");
        }
        // Each material's alpha mode, per vertex: the face blended, the eyes cut out.
        assert_eq!(head.rest.alpha_of[..3], [Alpha::Blend { opacity: 1.0 }; 3]);
        assert_eq!(
            head.rest.alpha_of[3..],
            [Alpha::Mask {
                cutoff: 0.3,
                opacity: 0.8
            }; 3]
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
            landmark_vertices: None,
            scale: Some(1.0),
            max_vertices: None,
            head_joint: None,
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

    /// The JSON chunk of a GLB file.
    fn glb_json(path: &Path) -> serde_json::Value {
        let bytes = std::fs::read(path).unwrap();
        let glb = gltf::binary::Glb::from_slice(&bytes).unwrap();
        serde_json::from_slice(&glb.json).unwrap()
    }

    /// Reads a committed fixture of `tests/data/web-avatar` at scale 1.
    fn web_avatar(name: &str) -> (ImportedHead, Vec<String>, serde_json::Value) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/web-avatar")
            .join(name);
        let gltf = GltfMesh {
            file: path.clone(),
            landmark_vertices: None,
            scale: Some(1.0),
            max_vertices: None,
            head_joint: None,
        };
        let (head, ignored) =
            load_head(&gltf, &Default::default(), &path).unwrap_or_else(|e| panic!("{e}"));
        (head, ignored, glb_json(&path))
    }

    /// The web-avatar fixtures (`tests/data/web-avatar/make.sh`: juno exported, textured
    /// and renamed by a glTF-Transform script, its morph targets made sparse accessors, then
    /// given a lossless WebP texture and meshopt-compressed — which quantizes — by
    /// glTF-Transform's CLI): the compressed one reads as its source does, every vertex where
    /// it was (the compressor reorders them), with its texture coordinate, colour and every
    /// shape's delta, to the quantization's precision, and the same texture pixels.
    #[test]
    fn quantized_sparse_meshopt_and_webp_files_read_as_their_source() {
        let (source, ignored, json) = web_avatar("source.glb");
        assert!(ignored.is_empty(), "{ignored:?}");
        let sparse = json["accessors"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|a| a.get("sparse").is_some())
            .count();
        assert!(
            sparse >= 52,
            "the source's 52 morph targets are sparse accessors: {sparse}"
        );
        // Other exporters' names were matched; the two removed shapes are missing.
        for present in ["eyeBlinkLeft", "jawOpen", "mouthSmileRight", "browDownLeft"] {
            let i = crate::arkit::shape_index(present).unwrap();
            assert!(!source.targets[i].vertices.is_empty(), "{present}");
        }
        for missing in ["tongueOut", "cheekPuff"] {
            let i = crate::arkit::shape_index(missing).unwrap();
            assert!(source.targets[i].vertices.is_empty(), "{missing}");
        }
        let dense = |head: &ImportedHead| -> Vec<Vec<[f32; 3]>> {
            head.targets
                .iter()
                .map(|t| {
                    let mut d = vec![[0.0; 3]; head.rest.positions.len()];
                    for (v, delta) in t.vertices.iter().zip(&t.deltas) {
                        d[*v as usize] = *delta;
                    }
                    d
                })
                .collect()
        };
        let source_deltas = dense(&source);
        for (name, extensions) in [(
            "juno_web.glb",
            &[
                "EXT_meshopt_compression",
                "EXT_texture_webp",
                "KHR_mesh_quantization",
            ][..],
        )] {
            let (head, ignored, json) = web_avatar(name);
            assert!(ignored.is_empty(), "{name}: {ignored:?}");
            // The fixture really is written with what it tests.
            let required: Vec<&str> = json["extensionsRequired"]
                .as_array()
                .unwrap()
                .iter()
                .filter_map(|e| e.as_str())
                .collect();
            for e in extensions {
                assert!(required.contains(e), "{name} requires {required:?}");
            }
            let accessors = json["accessors"].as_array().unwrap();
            assert!(
                accessors
                    .iter()
                    .any(|a| a["componentType"] != 5126 && a["type"] == "VEC3"),
                "{name} has integer vectors"
            );
            let n = source.rest.positions.len();
            assert_eq!(head.rest.positions.len(), n, "{name}");
            assert_eq!(head.rest.indices.len(), source.rest.indices.len(), "{name}");
            // Each vertex matched to the source vertex nearest in position, texture
            // coordinate and colour, through a grid of 0.01-unit cells.
            let key = |p: [f32; 3]| p.map(|x| (x / 0.01).floor() as i64);
            let mut grid: std::collections::HashMap<[i64; 3], Vec<usize>> = Default::default();
            for (i, p) in source.rest.positions.iter().enumerate() {
                grid.entry(key(*p)).or_default().push(i);
            }
            let deltas = dense(&head);
            // Vertices can coincide at rest (the lips' inner contours), so every shape's
            // delta counts too.
            let distance = |a: usize, b: usize| {
                let (p, q) = (head.rest.positions[a], source.rest.positions[b]);
                let (u, w) = (head.rest.uvs[a], source.rest.uvs[b]);
                let (c, e) = (head.rest.colors[a], source.rest.colors[b]);
                (0..3)
                    .map(|k| (p[k] - q[k]).powi(2) + (c[k] - e[k]).powi(2))
                    .sum::<f32>()
                    + (0..2).map(|k| (u[k] - w[k]).powi(2)).sum::<f32>()
                    + deltas
                        .iter()
                        .zip(&source_deltas)
                        .map(|(t, s)| (0..3).map(|k| (t[a][k] - s[b][k]).powi(2)).sum::<f32>())
                        .sum::<f32>()
            };
            let mut worst = [0.0f32; 4];
            for a in 0..n {
                let [x, y, z] = key(head.rest.positions[a]);
                let b = (-1..=1)
                    .flat_map(|i| {
                        (-1..=1).flat_map(move |j| (-1..=1).map(move |k| [x + i, y + j, z + k]))
                    })
                    .filter_map(|cell| grid.get(&cell))
                    .flatten()
                    .copied()
                    .min_by(|&b, &c| distance(a, b).total_cmp(&distance(a, c)))
                    .unwrap_or_else(|| {
                        panic!("{name}: vertex {a} is far from every source vertex")
                    });
                let gap = |p: &[f32], q: &[f32]| {
                    p.iter()
                        .zip(q)
                        .map(|(x, y)| (x - y).abs())
                        .fold(0.0f32, f32::max)
                };
                worst[0] = worst[0].max(gap(&head.rest.positions[a], &source.rest.positions[b]));
                worst[1] = worst[1].max(gap(&head.rest.uvs[a], &source.rest.uvs[b]));
                worst[2] =
                    worst[2].max(gap(&head.rest.colors[a][..3], &source.rest.colors[b][..3]));
                for (t, s) in deltas.iter().zip(&source_deltas) {
                    worst[3] = worst[3].max(gap(&t[a], &s[b]));
                }
                assert_eq!(head.rest.texture_of[a], source.rest.texture_of[b], "{name}");
            }
            // 14-bit positions over a head ~2.5 units across, 12-bit UVs, 8-bit colours.
            assert!(worst[0] < 1e-3 && worst[3] < 1e-3, "{name}: {worst:?}");
            assert!(worst[1] < 1e-3, "{name}: {worst:?}");
            assert!(worst[2] < 0.01, "{name}: {worst:?}");
            assert_eq!(head.rest.textures.len(), 1, "{name}");
            assert_eq!(
                head.rest.textures[0], source.rest.textures[0],
                "{name}: lossless"
            );
        }
    }
}
