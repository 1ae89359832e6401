use std::borrow::Cow;

use super::*;
use crate::character;
use crate::gltf_write::export_glb;
use crate::rig::Rig;

fn load_rig(
    spec: &crate::character::CharacterSpec,
    gltf: &GltfMesh,
    path: &Path,
) -> Result<(Rig, Vec<String>), Diagnostic> {
    load_head(gltf, &spec.aliases, path).map(|(head, notes)| {
        (
            Rig::from_parts(spec, head.rest, head.targets, head.landmarks),
            notes.not_blendshapes,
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
/// `Fcl_EYE_Close_L` beside its `eyeBlinkLeft`): the exact name is the shape, the other is
/// passed over and said to be, and nothing is summed.
#[test]
fn of_two_versions_of_one_shape_the_exact_name_is_the_shape() {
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
    let (head, notes) = load_head(&gltf, &spec.aliases, &path).unwrap();
    let blink = crate::arkit::shape_index("eyeBlinkLeft").unwrap();
    assert_eq!(
        head.targets[blink], rig.targets[blink],
        "one target, not a sum"
    );
    let choice = notes
        .choices
        .iter()
        .find(|c| c.shape == "eyeBlinkLeft")
        .expect("the choice is reported");
    assert_eq!(
        choice.chosen.as_ref().map(|c| c.0.as_str()),
        Some("eyeBlinkLeft")
    );
    assert_eq!(
        choice.passed_over,
        [("Fcl_EYE_Close_L".to_owned(), PassedOver::AnotherVersion)]
    );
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
        views.push(
            serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}),
        );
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
    let (head, notes) = load_head(&gltf, &Default::default(), &path).unwrap();
    assert!(notes.not_blendshapes.is_empty());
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
    assert_eq!(
        head.rest.textures[0].pixels().unwrap().get_pixel(1, 0).0,
        [0, 0, 255, 255]
    );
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
    let (head, notes) =
        load_head(&gltf, &Default::default(), &path).unwrap_or_else(|e| panic!("{e}"));
    (head, notes.not_blendshapes, glb_json(&path))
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
                .unwrap_or_else(|| panic!("{name}: vertex {a} is far from every source vertex"));
            let gap = |p: &[f32], q: &[f32]| {
                p.iter()
                    .zip(q)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0f32, f32::max)
            };
            worst[0] = worst[0].max(gap(&head.rest.positions[a], &source.rest.positions[b]));
            worst[1] = worst[1].max(gap(&head.rest.uvs[a], &source.rest.uvs[b]));
            worst[2] = worst[2].max(gap(&head.rest.colors[a][..3], &source.rest.colors[b][..3]));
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
            head.rest.textures[0].pixels().unwrap(),
            source.rest.textures[0].pixels().unwrap(),
            "{name}: lossless"
        );
    }
}
