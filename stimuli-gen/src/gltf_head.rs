//! glTF 2.0 heads: how a lab brings a real character. Every mesh node of the file's scene is
//! placed by its world transform (skinned meshes at the rest pose); morph targets, named in
//! `mesh.extras.targetNames` (the Blender / three.js convention) after ARKit blendshapes or an
//! exporter's convention (`arkit::resolve`), become the rig's blendshapes, one weight driving
//! every mesh that has the target; where a mesh has two targets for one shape, one is chosen
//! (`targets`), never their sum. Colours come from the base-colour texture (through
//! `KHR_texture_transform`) times `COLOR_0` or the material's base colour. Buffers, quantized
//! and sparse accessors, meshopt compression and WebP textures are read by `gltf_read`. The
//! character file may add the 68 landmark vertices and a scale to head units.
//!
//! `gltf_write::export_glb` writes a head the same way, so a built-in character can be opened
//! in a modelling tool, edited and brought back.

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

/// What an import says about the file's morph targets beyond the head itself.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImportNotes {
    /// Morph targets whose names are not blendshapes (visemes, correctives), by name.
    pub not_blendshapes: Vec<String>,
    /// Per mesh and shape with more than one target, or an approximated one: which target
    /// drives it and why the others do not.
    pub choices: Vec<TargetChoice>,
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

/// Reads the head of a character whose file has a `[gltf]` section, with what the caller
/// reports about its morph targets (those that are not blendshapes, the choices made).
pub fn load_head(
    gltf: &GltfMesh,
    aliases: &std::collections::BTreeMap<String, String>,
    path: &Path,
) -> Result<(ImportedHead, ImportNotes), Diagnostic> {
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
    let mut meshes: Vec<targets::MeshTargets> = vec![];
    for instance in &instances {
        let names = target_names(&instance.mesh);
        let mut mesh_targets = targets::MeshTargets::new(
            instance
                .mesh
                .name()
                .map_or_else(|| format!("mesh {}", instance.mesh.index()), str::to_owned),
        );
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
                                    let texture = file.image_texture(image).map_err(|e| {
                                        let help = if e.contains("cannot read") {
                                            "put the texture file where the glTF's URI says, or export a .glb with the textures inside"
                                        } else {
                                            "re-export the texture as PNG, JPEG or WebP of at most 16384 pixels a side"
                                        };
                                        error(path, e, Some(help.into()))
                                    })?;
                                    rest.textures.push(std::sync::Arc::new(texture));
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
                let resolved = crate::arkit::resolve(&name, aliases);
                if resolved.is_empty() {
                    if !ignored.contains(&name) {
                        ignored.push(name);
                    }
                    continue;
                }
                let moves = match target.positions() {
                    Some(a) => vec3(&a)?,
                    None => vec![],
                };
                let turns = match (target.normals(), &normals) {
                    (Some(a), Some(_)) => vec3(&a)?,
                    _ => vec![],
                };
                // The target's moves, placed as their vertices are; which target of a shape
                // drives it is chosen once the whole mesh is read (`targets::choose`).
                let gathered = mesh_targets.target(&name, resolved);
                for v in 0..positions.len() {
                    let moved = moves.get(v).map_or_else(Vector3::zeros, |d| {
                        placement[v].transform_vector(&Vector3::from(*d)) * scale
                    });
                    let turned = turns
                        .get(v)
                        .map_or_else(Vector3::zeros, |d| normal_matrices[v] * Vector3::from(*d));
                    if moved.iter().chain(turned.iter()).any(|x| x.abs() > 1e-7) {
                        gathered.vertices.push(base + v as u32);
                        gathered.deltas.push(moved.into());
                        gathered.normal_deltas.push(turned.into());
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
        meshes.push(mesh_targets);
    }
    crate::texture::check_all(&rest.textures).map_err(|e| {
        error(
            path,
            e,
            Some(
                "re-export the texture as PNG, JPEG or WebP of at most 16384 pixels a side".into(),
            ),
        )
    })?;
    let choices = targets::choose(meshes, &rest.positions, &mut targets);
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
        ImportNotes {
            not_blendshapes: ignored,
            choices,
        },
    ))
}

#[cfg(test)]
mod tests;

mod targets;

pub use targets::{PassedOver, TargetChoice};
