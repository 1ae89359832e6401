//! Renders real (small) stimulus sets through the CLI and checks the outputs.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use protocols::manifest::Manifest;

/// The networks a render of the reference protocol trains (models/<name>.safetensors).
const MODELS: [&str; 6] = [
    "emotion",
    "nrt",
    "rt",
    "adapt_juno",
    "adapt_rafe",
    "adapt_milo",
];

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stimuli-gen"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-stimuli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn render(out: &Path, extra: &[&str]) -> std::process::Output {
    let output = bin()
        .args(["render", "--size", "64", "--duration", "0.5", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "stimuli-gen failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// Every stimulus of the character milo, with the character files of `characters` and the
/// learned methods trained on small databases.
fn render_milo(out: &Path, characters: &Path) {
    let characters = characters.to_str().unwrap();
    let only = ["--only", "character=milo", "--quick-models", "--characters"];
    render(out, &[&only[..], &[characters]].concat());
}

fn manifest(out: &Path) -> Manifest {
    let path = out.join("manifest.json");
    Manifest::parse(&path, &std::fs::read_to_string(&path).unwrap()).unwrap()
}

fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

#[test]
fn the_manifest_lists_every_protocol_cell_once_with_matching_hashes() {
    let out = scratch("all");
    render(&out, &["--quick-models"]);
    let m = manifest(&out);
    let protocol = protocols::miencap().unwrap();
    assert_eq!(m.protocol_sha256, protocol.sha256);
    assert_eq!(m.generator.as_ref().unwrap().size, 64);
    // Every human emotion, every character × emotion × method, and the practice stimulus:
    // one image and one clip each.
    let mut cells = BTreeMap::new();
    for e in &m.stimuli {
        *cells
            .entry((e.stimulus_id.clone(), e.labels["media"].clone()))
            .or_insert(0) += 1;
        let bytes = std::fs::read(out.join(&e.file)).unwrap();
        let hash = protocols::hex_sha256(&bytes);
        assert_eq!(hash, e.sha256, "{}", e.file);
        if e.file.ends_with(".mp4") {
            assert_eq!(e.frames, 12);
            assert_eq!(e.fps, Some(24.0));
        } else {
            assert_eq!(e.frames, 1);
            assert!(bytes.starts_with(b"\x89PNG"));
        }
    }
    assert!(cells.values().all(|n| *n == 1));
    let emotions = [
        "neutral",
        "anger",
        "sadness",
        "fear",
        "disgust",
        "happiness",
        "surprise",
    ];
    for media in ["image", "video"] {
        for e in emotions {
            assert!(cells.contains_key(&(format!("human_{e}"), media.to_string())));
            for c in ["mira", "juno", "rafe", "milo"] {
                for method in ["blendshape", "nrt", "rt"] {
                    assert!(cells.contains_key(&(format!("{c}_{e}_{method}"), media.to_string())));
                }
            }
        }
        assert!(cells.contains_key(&(
            "practice_mira_surprise_blendshape".to_string(),
            media.to_string()
        )));
    }
    assert_eq!(cells.len(), 2 * (7 + 84 + 1));
    assert!(out.join("contact-sheet.png").exists());
    assert!(out.join("tracks/mira_anger_nrt_landmarks.csv").exists());
    assert!(out.join("performances/anger.csv").exists());
    for model in MODELS {
        assert!(
            out.join(format!("models/{model}.safetensors")).exists(),
            "{model}"
        );
    }
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("models/metrics.json")).unwrap())
            .unwrap();
    assert_eq!(metrics["primary"], "mira");
    // Every network's training loss fell from its first epoch to its last.
    let curves = metrics["metrics"]["loss_curves"].as_object().unwrap();
    for name in MODELS {
        let (first, last) = (
            curves[name][0].as_f64().unwrap(),
            curves[name][1].as_f64().unwrap(),
        );
        assert!(last < first, "{name}: loss {first} → {last}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn two_runs_give_identical_files() {
    let (a, b) = (scratch("det-a"), scratch("det-b"));
    let args = [
        "--only",
        "character=juno",
        "--only",
        "emotion=fear,happiness",
        "--only",
        "method=blendshape",
    ];
    render(&a, &args);
    render(&b, &args);
    let (fa, fb) = (files(&a), files(&b));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (k, v) in &fa {
        assert!(v == &fb[k], "{} differs between runs", k.display());
    }
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

/// The apex row of a landmarks CSV: the geometric features (last 13 columns).
fn apex_features(out: &Path, id: &str, apex: u32) -> Vec<f64> {
    let text = std::fs::read_to_string(out.join(format!("tracks/{id}_landmarks.csv"))).unwrap();
    let row = text
        .lines()
        .skip(1)
        .find(|l| l.split(',').next() == Some(&apex.to_string()))
        .unwrap();
    let cells: Vec<f64> = row.split(',').map(|c| c.parse().unwrap()).collect();
    cells[cells.len() - 13..].to_vec()
}

#[test]
fn apex_frames_of_different_emotions_differ_in_landmark_features() {
    let out = scratch("emotions");
    render(
        &out,
        &["--only", "character=rafe", "--only", "method=blendshape"],
    );
    let m = manifest(&out);
    let mut features = BTreeMap::new();
    for e in m.stimuli.iter().filter(|e| e.file.ends_with(".png")) {
        features.insert(
            e.labels["emotion"].clone(),
            apex_features(&out, &e.stimulus_id, e.apex_frame.unwrap()),
        );
    }
    assert_eq!(features.len(), 7);
    let names: Vec<&String> = features.keys().collect();
    for (i, a) in names.iter().enumerate() {
        for b in &names[i + 1..] {
            let d: f64 = features[*a]
                .iter()
                .zip(&features[*b])
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(d > 0.03, "{a} and {b} apex features differ by only {d}");
        }
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn unimplemented_methods_are_refused_not_faked() {
    let dir = scratch("refuse");
    std::fs::create_dir_all(&dir).unwrap();
    let text = protocols::MIENCAP_PROTOCOL_TOML
        .replace(
            r#"levels = ["blendshape", "nrt", "rt"]"#,
            r#"levels = ["blendshape", "nrt", "mocap"]"#,
        )
        .replace("rt = \"RT MienCap\"", "mocap = \"Optical mocap\"");
    std::fs::write(dir.join("protocol.toml"), &text).unwrap();
    let output = bin()
        .args(["render", "--size", "64", "--protocol"])
        .arg(dir.join("protocol.toml"))
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("28 stimuli use capture methods this build does not implement (mocap"),
        "{stderr}"
    );
    // At the level the protocol lists, which stands for its own name.
    let offset = text.find("\"mocap\"]").unwrap();
    let line = text[..offset].lines().count();
    let column = offset - text[..offset].rfind('\n').unwrap();
    assert!(
        stderr.contains(&format!("protocol.toml:{line}:{column}:")),
        "{stderr}"
    );
    assert!(!dir.join("out/manifest.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_custom_character_file_runs_through_every_method() {
    let dir = scratch("custom");
    std::fs::create_dir_all(dir.join("characters")).unwrap();
    // A lab's own milo: wider head, another hair style and a rig whose smile also opens the jaw.
    let text = stimuli_gen::character::BUILT_IN[3]
        .1
        .replacen("width = 1.14", "width = 1.3", 1)
        .replacen("style = \"quiff\"", "style = \"bob\"", 1)
        .replacen(
            "drives = { mouthSmileLeft = 1.0 }",
            "drives = { mouthSmileLeft = 1.0, jawOpen = 0.2 }",
            1,
        );
    std::fs::write(dir.join("characters/milo.toml"), text).unwrap();
    let out = dir.join("out");
    render_milo(&out, &dir.join("characters"));
    let m = manifest(&out);
    assert_eq!(m.stimuli.len(), 2 * 21);
    let controllers =
        std::fs::read_to_string(out.join("tracks/milo_happiness_rt_controllers.csv")).unwrap();
    assert!(
        controllers
            .lines()
            .next()
            .unwrap()
            .contains("lip_corner_up_l")
    );
    assert!(out.join("models/adapt_milo.safetensors").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_malformed_character_file_is_reported_with_its_location() {
    let dir = scratch("badchar");
    std::fs::create_dir_all(&dir).unwrap();
    let text =
        stimuli_gen::character::BUILT_IN[2]
            .1
            .replacen("jawOpen = 0.85", "jawOpen = \"wide\"", 1);
    std::fs::write(dir.join("rafe.toml"), &text).unwrap();
    let output = bin()
        .args([
            "render",
            "--size",
            "64",
            "--duration",
            "0.2",
            "--only",
            "character=rafe",
            "--only",
            "method=blendshape",
            "--characters",
        ])
        .arg(&dir)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    let line = text.lines().position(|l| l.contains("\"wide\"")).unwrap() + 1;
    assert!(stderr.contains(&format!("rafe.toml:{line}:")), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn imported_live_link_performances_drive_the_characters() {
    let dir = scratch("livelink");
    std::fs::create_dir_all(dir.join("perf")).unwrap();
    let status = bin()
        .args([
            "performance",
            "--emotion",
            "surprise",
            "--live-link",
            "--out",
        ])
        .arg(dir.join("perf/surprise.csv"))
        .status()
        .unwrap();
    assert!(status.success());
    render(
        &dir.join("out"),
        &[
            "--only",
            "emotion=surprise",
            "--only",
            "character=milo",
            "--only",
            "method=blendshape",
            "--performances",
            dir.join("perf").to_str().unwrap(),
        ],
    );
    let m = manifest(&dir.join("out"));
    assert_eq!(m.stimuli.len(), 2);
    // A broken take is reported at its line and column.
    let take = std::fs::read_to_string(dir.join("perf/surprise.csv")).unwrap();
    let broken = take.replacen(",61,", ",61,oops", 1);
    std::fs::write(dir.join("perf/surprise.csv"), broken).unwrap();
    let output = bin()
        .args([
            "render",
            "--size",
            "64",
            "--only",
            "emotion=surprise",
            "--only",
            "character=milo",
            "--only",
            "method=blendshape",
            "--performances",
        ])
        .arg(dir.join("perf"))
        .arg("--out")
        .arg(dir.join("out2"))
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("surprise.csv:2:"), "{stderr}");
    assert!(stderr.contains("is not a number"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_render_killed_midway_leaves_no_manifest_vouching_for_unfinished_files() {
    let out = scratch("killed");
    let args = ["--only", "character=mira", "--only", "method=blendshape"];
    render(&out, &args);
    for delay_ms in [150u64, 400, 900, 1600] {
        let mut child = bin()
            .args([
                "render",
                "--size",
                "64",
                "--duration",
                "0.5",
                "--seed",
                &delay_ms.to_string(),
                "--out",
            ])
            .arg(&out)
            .args(args)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        // Whatever survives: either no manifest, or one whose every file matches its hash.
        if out.join("manifest.json").exists() {
            for e in manifest(&out).stimuli {
                let bytes = std::fs::read(out.join(&e.file)).unwrap();
                let hash = protocols::hex_sha256(&bytes);
                assert_eq!(
                    hash, e.sha256,
                    "after a kill at {delay_ms} ms the manifest vouches for a changed {}",
                    e.file
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// `characters --check`: a built-in has all 52 shapes; a glTF head exported with a shape
/// renamed to a viseme lacks that one and lists the viseme as not a blendshape.
#[test]
fn characters_check_reports_the_shapes_a_character_has() {
    let out = bin()
        .args(["characters", "--check", "mira"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("mira (") && text.contains("52 of the 52 ARKit blendshapes"),
        "{text}"
    );
    assert!(!text.contains("missing"), "{text}");

    let dir = scratch("check");
    juno_as_gltf(&dir, "juno_cc", |mut glb| {
        // Renamed in place, to a name of the same length (the GLB's chunk sizes stay valid).
        let at = glb.windows(11).position(|w| w == b"\"tongueOut\"").unwrap();
        glb[at..at + 11].copy_from_slice(b"\"viseme_aa\"");
        glb
    });
    let out = bin()
        .args(["characters", "--check", "juno_cc", "--characters"])
        .arg(&dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("51 of the 52 ARKit blendshapes"), "{text}");
    assert!(text.contains("missing: tongueOut"), "{text}");
    assert!(
        text.contains(
            "not blendshapes (not driven; name them in [aliases] if they are): viseme_aa"
        ),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A character whose glTF requires an extension the import does not read stops `render`
/// before anything is written, naming the file, the extension and the fix.
#[test]
fn a_character_the_import_cannot_read_stops_the_render_before_writing() {
    let dir = scratch("unreadable-character");
    juno_as_gltf(&dir, "juno", |glb| {
        // The file now requires an extension.
        edit_json(glb, |json| {
            json["extensionsUsed"] = serde_json::json!(["KHR_draco_mesh_compression"]);
            json["extensionsRequired"] = serde_json::json!(["KHR_draco_mesh_compression"]);
        })
    });
    let out = dir.join("stimuli");
    // juno's blendshape stimuli rendered with the characters of `dir`: refused (exit 1), with
    // what stderr says, and nothing written.
    let refused = || {
        let done = bin()
            .args(["render", "--size", "64", "--duration", "0.2"])
            .args(["--only", "character=juno", "--only", "method=blendshape"])
            .arg("--characters")
            .arg(&dir)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&done.stderr).into_owned();
        assert_eq!(done.status.code(), Some(1), "{err}");
        assert!(!out.exists(), "nothing written");
        err
    };
    let err = refused();
    assert!(
        err.contains("juno.glb")
            && err.contains("requires the extension KHR_draco_mesh_compression"),
        "{err}"
    );
    assert!(err.contains("without Draco compression"), "{err}");
    // A head from a character file of five lines (no landmark ids) that lacks a blendshape
    // the automatic landmarks read: refused before writing, saying which.
    juno_as_gltf(&dir, "juno", |glb| {
        edit_json(glb, |json| {
            let names = &mut json["meshes"][0]["extras"]["targetNames"];
            for name in names.as_array_mut().unwrap() {
                if name == "noseSneerLeft" {
                    *name = "viseme_nn".into();
                }
            }
        })
    });
    std::fs::write(
        dir.join("juno.toml"),
        "format_version = 1\nname = \"juno\"\nlabel = \"Juno\"\n[gltf]\nfile = \"juno.glb\"\n",
    )
    .unwrap();
    let err = refused();
    assert!(
        err.contains("juno.toml")
            && err.contains(
                "character `juno` has no landmark vertices: the automatic landmarks need the blendshapes noseSneerLeft"
            ),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `glb` with its JSON chunk edited (written again, with its chunk lengths).
fn edit_json(glb: Vec<u8>, edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let parsed = gltf::binary::Glb::from_slice(&glb).unwrap();
    let mut json: serde_json::Value = serde_json::from_slice(&parsed.json).unwrap();
    edit(&mut json);
    gltf::binary::Glb {
        header: parsed.header,
        json: std::borrow::Cow::Owned(serde_json::to_vec(&json).unwrap()),
        bin: parsed.bin.clone(),
    }
    .to_vec()
    .unwrap()
}

/// The committed web avatar (`tests/data/web-avatar`, five lines of character file, no
/// landmark ids: they are found from its blendshapes) as the secondary character milo: every
/// capture method renders it, NRT and RT give controller tracks that differ from the
/// baseline's and from each other, and `evaluate` reports it.
#[test]
fn an_imported_avatar_runs_through_every_method_and_is_evaluated() {
    let dir = scratch("imported-every-method");
    let characters = dir.join("characters");
    std::fs::create_dir_all(&characters).unwrap();
    let web = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/web-avatar/juno_web.glb");
    std::fs::write(
        characters.join("milo.toml"),
        format!("format_version = 1\nname = \"milo\"\nlabel = \"Milo, imported\"\n[gltf]\nfile = {web:?}\n"),
    )
    .unwrap();
    let out = dir.join("out");
    render_milo(&out, &characters);
    let folder = characters.to_str().unwrap();
    assert_eq!(manifest(&out).stimuli.len(), 2 * 21);
    let header =
        std::fs::read_to_string(out.join("tracks/milo_happiness_blendshape_controllers.csv"))
            .unwrap()
            .lines()
            .next()
            .unwrap()
            .to_owned();
    // The controllers are the head's shapes (none declared): jawOpen → jaw_open.
    assert!(
        header.contains("jaw_open") && header.contains("eye_blink_left"),
        "{header}"
    );
    let track = |method: &str| controller_track(&out, "milo_happiness", method);
    let (baseline, nrt, rt) = (track("blendshape"), track("nrt"), track("rt"));
    assert!(
        largest_gap(&baseline, &nrt) > 0.05,
        "nrt differs from the baseline"
    );
    assert!(
        largest_gap(&baseline, &rt) > 0.05,
        "rt differs from the baseline"
    );
    assert!(largest_gap(&nrt, &rt) > 0.05, "nrt and rt differ");
    assert!(out.join("models/adapt_milo.safetensors").exists());
    let evaluated = bin()
        .args(["evaluate", "--quick-models", "--actors", "1", "--out"])
        .arg(&out)
        .args(["--characters", folder])
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&evaluated.stdout);
    assert!(
        evaluated.status.success(),
        "{}",
        String::from_utf8_lossy(&evaluated.stderr)
    );
    assert!(
        report
            .lines()
            .any(|l| l.contains("milo") && l.contains("rt")),
        "{report}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// juno exported as `dir/juno.glb` (its bytes passed through `edit`) and a character file
/// `dir/<name>.toml` with juno's sections and a `[gltf]` section naming it.
fn juno_as_gltf(dir: &Path, name: &str, edit: impl FnOnce(Vec<u8>) -> Vec<u8>) {
    std::fs::create_dir_all(dir).unwrap();
    let exported = bin()
        .args(["export-gltf", "--character", "juno", "--out"])
        .arg(dir.join("juno.glb"))
        .output()
        .unwrap();
    assert!(
        exported.status.success(),
        "{}",
        String::from_utf8_lossy(&exported.stderr)
    );
    let glb = edit(std::fs::read(dir.join("juno.glb")).unwrap());
    std::fs::write(dir.join("juno.glb"), glb).unwrap();
    let juno = include_str!("../characters/juno.toml").replacen(
        "name = \"juno\"",
        &format!("name = \"{name}\""),
        1,
    );
    let landmarks =
        stimuli_gen::rig::Rig::procedural(&stimuli_gen::character::built_in("juno").unwrap().spec)
            .landmarks;
    std::fs::write(
        dir.join(format!("{name}.toml")),
        format!(
            "{juno}\n[gltf]\nfile = \"juno.glb\"\nlandmark_vertices = {:?}\n",
            landmarks.unwrap().to_vec()
        ),
    )
    .unwrap();
}

/// The shared Ready Player Me avatar (10 meshes, a skin of 67 joints, 17 JPEG textures, 52
/// ARKit and 15 viseme targets on head, eyes and teeth), from a character file of five lines:
/// every ARKit shape found, posed at rest and with an expression as a textured face that fills
/// the frame, and rendered as the secondary character milo through every capture method.
/// Ignored, with why, where `../shared` is not beside the checkout.
#[test]
#[cfg_attr(
    not(shared_avatar),
    ignore = "needs ../shared/characters/brunette-t.glb beside the checkout (test data, never copied in)"
)]
fn the_shared_avatar_poses_from_a_five_line_character_file() {
    let avatar =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/characters/brunette-t.glb");
    let dir = scratch("shared-avatar");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("brunette.toml"),
        format!(
            "format_version = 1\nname = \"brunette\"\nlabel = \"Ready Player Me avatar\"\n[gltf]\nfile = {:?}\n",
            avatar.canonicalize().unwrap()
        ),
    )
    .unwrap();
    let check = bin()
        .args(["characters", "--check", "brunette", "--characters"])
        .arg(&dir)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&check.stdout);
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    assert!(report.contains("52 of the 52 ARKit"), "{report}");
    let pose = |name: &str, set: &[&str]| -> image::RgbImage {
        let out = dir.join(name);
        let mut command = bin();
        command
            .args([
                "pose",
                "--character",
                "brunette",
                "--size",
                "128",
                "--characters",
            ])
            .arg(&dir)
            .arg("--out")
            .arg(&out);
        for s in set {
            command.args(["--set", s]);
        }
        let done = command.output().unwrap();
        assert!(
            done.status.success(),
            "{}",
            String::from_utf8_lossy(&done.stderr)
        );
        image::open(&out).unwrap().to_rgb8()
    };
    let rest = pose("rest.png", &[]);
    let smile = pose(
        "smile.png",
        &[
            "jawOpen=0.5",
            "mouthSmileLeft=1",
            "mouthSmileRight=1",
            "eyeBlinkLeft=1",
            "eyeBlinkRight=1",
        ],
    );
    let background = *rest.get_pixel(0, 0);
    let face = rest.pixels().filter(|p| **p != background).count();
    assert!(
        face as f64 > 0.35 * (128.0 * 128.0),
        "the face fills the frame: {face} of 16384 pixels"
    );
    let colours: std::collections::BTreeSet<[u8; 3]> = rest.pixels().map(|p| p.0).collect();
    assert!(colours.len() > 2000, "textured: {} colours", colours.len());
    let changed = rest
        .pixels()
        .zip(smile.pixels())
        .filter(|(a, b)| a.0.iter().zip(b.0).any(|(x, y)| x.abs_diff(y) > 24))
        .count();
    assert!(
        changed > 200,
        "the expression moves the face: {changed} pixels"
    );
    // As the secondary character milo (landmarks found from its blendshapes): every method
    // renders it, and NRT and RT differ from the baseline and from each other.
    let as_milo = dir.join("as-milo");
    std::fs::create_dir_all(&as_milo).unwrap();
    std::fs::write(
        as_milo.join("milo.toml"),
        std::fs::read_to_string(dir.join("brunette.toml"))
            .unwrap()
            .replace("name = \"brunette\"", "name = \"milo\""),
    )
    .unwrap();
    let out = dir.join("out");
    render_milo(&out, &as_milo);
    assert_eq!(manifest(&out).stimuli.len(), 2 * 21);
    let track = |method: &str| controller_track(&out, "milo_happiness", method);
    let (baseline, nrt, rt) = (track("blendshape"), track("nrt"), track("rt"));
    assert!(largest_gap(&baseline, &nrt) > 0.05 && largest_gap(&baseline, &rt) > 0.05);
    assert!(largest_gap(&nrt, &rt) > 0.01, "nrt and rt differ");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The controller values of `tracks/<stimulus>_<method>_controllers.csv`, per frame.
fn controller_track(out: &Path, stimulus: &str, method: &str) -> Vec<Vec<f64>> {
    let path = out.join(format!("tracks/{stimulus}_{method}_controllers.csv"));
    std::fs::read_to_string(&path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').skip(2).map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// The largest difference between two tracks' values.
fn largest_gap(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max)
}

/// The committed web avatar is skinned to a skeleton (make.mjs: Neck, and Head above it): a
/// performance's head rotation turns the head joint, so its face turns about the joint and
/// the neck's base stays; `pose --head` shows it.
#[test]
fn an_imported_avatar_turns_its_head_joint_and_its_neck_base_stays() {
    let folder = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/web-avatar");
    let file = stimuli_gen::character::find("juno_web", std::slice::from_ref(&folder)).unwrap();
    let (rig, _) = stimuli_gen::rigs::load(&file).unwrap();
    let bone = rig.head_bone.as_ref().expect("the avatar's head joint");
    assert_eq!(bone.joint, "Head");
    let rest = vec![0.0; stimuli_gen::arkit::SHAPE_NAMES.len()];
    let still = rig.evaluate(&rest);
    let stimuli_gen::rig::Posed {
        positions: turned,
        model,
        ..
    } = rig.posed(&rest, [0.4, 0.0, 0.0]);
    assert_eq!(model, nalgebra::Matrix4::identity());
    let moved = |v: usize| {
        (0..3)
            .map(|k| (turned[v][k] - still[v][k]).powi(2))
            .sum::<f32>()
            .sqrt()
    };
    let (base, top) = (0..still.len()).fold((0usize, 0usize), |(lo, hi), v| {
        let y = |i: usize| still[i][1];
        (
            if y(v) < y(lo) { v } else { lo },
            if y(v) > y(hi) { v } else { hi },
        )
    });
    assert!(
        bone.weights[base] < 1e-3 && moved(base) < 1e-4,
        "the neck's base stays"
    );
    assert!(
        bone.weights[top] > 0.999 && moved(top) > 0.05,
        "the crown turns"
    );
    let dir = scratch("head-joint");
    std::fs::create_dir_all(&dir).unwrap();
    for (name, head) in [("rest.png", "0,0,0"), ("turned.png", "25,0,0")] {
        let done = bin()
            .args([
                "pose",
                "--character",
                "juno_web",
                "--size",
                "64",
                "--head",
                head,
            ])
            .arg("--characters")
            .arg(&folder)
            .arg("--out")
            .arg(dir.join(name))
            .output()
            .unwrap();
        assert!(
            done.status.success(),
            "{}",
            String::from_utf8_lossy(&done.stderr)
        );
    }
    assert_ne!(
        std::fs::read(dir.join("rest.png")).unwrap(),
        std::fs::read(dir.join("turned.png")).unwrap()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../protocols/examples/{name}"))
}

/// The row of a track CSV at `frame`.
fn track_row(path: &Path, frame: u32) -> String {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .find(|l| l.split(',').next() == Some(&frame.to_string()))
        .unwrap_or_else(|| panic!("{}: no frame {frame}", path.display()))
        .to_owned()
}

#[test]
fn any_factor_names_render_through_the_roles_with_every_method() {
    let dir = scratch("roles");
    let out = dir.join("out");
    let protocol = example("retarget-roles.toml");
    let protocol = protocol.to_str().unwrap();
    let seed = ["--seed", "7"];
    render(
        &out,
        &[&["--protocol", protocol, "--quick-models"][..], &seed].concat(),
    );
    let m = manifest(&out);
    assert_eq!(m.stimuli.len(), 2 + 2 * 2 * 3);
    for id in [
        "lead_angry_linear",
        "second_glad_offline",
        "second_angry_live",
    ] {
        let e = m.stimuli.iter().find(|e| e.stimulus_id == id).unwrap();
        assert_eq!(e.file, format!("images/{id}.png"));
        assert!(e.labels.contains_key("avatar") && e.labels.contains_key("retarget"));
    }
    // The learned methods trained on the roles' characters: mira primary, rafe adapted.
    assert!(out.join("models/adapt_rafe.safetensors").exists());
    assert!(!out.join("models/adapt_juno.safetensors").exists());
    // `lead × angry × linear` is mira × anger × blendshape: the reference's stimulus, frame
    // for frame, and the take is the built-in actor's anger.
    let reference = dir.join("reference");
    render(
        &reference,
        &[&["--only", "stimulus_id=mira_anger_blendshape"][..], &seed].concat(),
    );
    let apex = m
        .stimuli
        .iter()
        .find(|e| e.stimulus_id == "lead_angry_linear")
        .and_then(|e| e.apex_frame)
        .unwrap();
    for track in ["controllers", "landmarks"] {
        assert_eq!(
            track_row(
                &out.join(format!("tracks/lead_angry_linear_{track}.csv")),
                apex
            ),
            track_row(
                &reference.join(format!("tracks/mira_anger_blendshape_{track}.csv")),
                apex
            ),
        );
    }
    assert_eq!(
        std::fs::read(out.join("performances/anger.csv")).unwrap(),
        std::fs::read(reference.join("performances/anger.csv")).unwrap()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_role_value_that_names_nothing_is_reported_at_its_place_in_the_protocol() {
    let dir = scratch("badrole");
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(example("retarget-roles.toml")).unwrap();
    for (find, replace, at, says) in [
        (
            "second = \"rafe\"",
            "second = \"raef\"",
            "\"raef\"",
            "level `second` stands for `raef`, which is no built-in character",
        ),
        (
            "glad = \"happiness\"",
            "glad = \"joy\"",
            "\"joy\"",
            "level `glad` stands for `joy`, which is no built-in performance",
        ),
        (
            "glad = \"happiness\"",
            "glad = \"takes/glad.csv\"",
            "\"takes/glad.csv\"",
            "stands for the performance file",
        ),
        (
            "live = \"rt\"",
            "live = \"mocap\"",
            "\"mocap\"",
            "4 stimuli use capture methods this build does not implement (mocap",
        ),
    ] {
        let edited = text.replacen(find, replace, 1);
        let path = dir.join("protocol.toml");
        std::fs::write(&path, &edited).unwrap();
        let output = bin()
            .args(["render", "--size", "64", "--duration", "0.2", "--protocol"])
            .arg(&path)
            .arg("--out")
            .arg(dir.join("out"))
            .output()
            .unwrap();
        assert!(!output.status.success());
        let stderr = String::from_utf8_lossy(&output.stderr);
        let offset = edited.find(at).unwrap();
        let line = edited[..offset].lines().count();
        let column = offset - edited[..offset].rfind('\n').map_or(0, |i| i + 1) + 1;
        assert!(
            stderr.contains(&format!("protocol.toml:{line}:{column}")),
            "{find}: {stderr}"
        );
        assert!(stderr.contains(says), "{find}: {stderr}");
        assert!(!dir.join("out").exists(), "nothing is written");
    }
    // Without [roles], stimuli-gen says what to declare.
    let edited = text.replacen("[roles]\n", "[nothing]\n", 1);
    let start = edited.find("[nothing]").unwrap();
    let end = edited[start..].find("\n\n").unwrap() + start;
    let edited = format!("{}{}", &edited[..start], &edited[end..]);
    std::fs::write(dir.join("protocol.toml"), &edited).unwrap();
    let output = bin()
        .args(["render", "--protocol"])
        .arg(dir.join("protocol.toml"))
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("declares no [roles]"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
