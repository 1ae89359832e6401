//! Geometry as plain data: a coloured triangle mesh and a sparse morph target. The procedural
//! head (`face`) builds them, the glTF import (`gltf_head`) reads them, the rig (`rig`)
//! evaluates them; none of those needs another's code for it.

/// A coloured triangle mesh. `colors` are linear RGB plus a specular strength in `w`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<[f32; 3]>,
    /// The file's vertex normals (a glTF head's NORMAL, placed with the mesh, not yet
    /// normalized); empty: the renderer computes them from the posed mesh each frame.
    pub normals: Vec<[f32; 3]>,
    pub colors: Vec<[f32; 4]>,
    pub indices: Vec<u32>,
    /// Texture coordinates per vertex (glTF's TEXCOORD_0); empty for an untextured mesh.
    pub uvs: Vec<[f32; 2]>,
    /// Per vertex, 1 + the index in `textures` of its base-colour texture, or 0 for none.
    pub texture_of: Vec<u32>,
    /// Base-colour textures (sRGB RGBA8 once decoded), multiplied with the vertex colours;
    /// shared by clones of the mesh.
    pub textures: Vec<std::sync::Arc<crate::texture::Texture>>,
    /// Per vertex, how its material's alpha is used (glTF `alphaMode`); empty: all opaque.
    pub alpha_of: Vec<Alpha>,
}

/// A material's alpha (glTF 2.0 `alphaMode`), with the base colour factor's alpha.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Alpha {
    #[default]
    Opaque,
    /// Cut out where opacity × the texture's alpha is below `cutoff` (lashes, hair cards).
    Mask { cutoff: f32, opacity: f32 },
    /// Blended over what is behind it, drawn after everything opaque, far to near.
    Blend { opacity: f32 },
}

/// The head joint of an imported avatar's skeleton, at the rest pose: the point its head
/// turns about and, per vertex, how much of the vertex turns with it (the vertex's skin
/// weights on the joint and the joints below it; 1 for a mesh hung under the joint).
#[derive(Debug, Clone, PartialEq)]
pub struct HeadBone {
    pub joint: String,
    pub pivot: [f32; 3],
    pub weights: Vec<f32>,
}

/// One morph target, stored sparsely: the vertices it moves and by how much.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MorphTarget {
    pub vertices: Vec<u32>,
    pub deltas: Vec<[f32; 3]>,
    /// How it turns the normals of `vertices` (a glTF target's NORMAL), one per vertex; empty
    /// where the head's normals are computed from the posed mesh.
    pub normal_deltas: Vec<[f32; 3]>,
}
