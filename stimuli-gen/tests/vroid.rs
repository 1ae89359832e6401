//! A VRoid-style avatar through the command line: `characters --check` says which target is
//! each shape, and `pose --set jawOpen=…` opens its mouth (through `Fcl_MTH_A`, its
//! `jawOpen` being an empty placeholder). The fixture is `tests/data/web-avatar/vroid_web.glb`
//! (`make-vroid.mjs`).
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use std::path::Path;
use std::process::Command;

fn stimuli_gen(args: &[&str]) -> std::process::Output {
    let folder = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/web-avatar");
    Command::new(env!("CARGO_BIN_EXE_stimuli-gen"))
        .args(args)
        .arg("--characters")
        .arg(folder)
        .output()
        .unwrap()
}

#[test]
fn the_check_says_which_target_is_each_shape() {
    let check = stimuli_gen(&["characters", "--check", "vroid_web"]);
    let report = String::from_utf8_lossy(&check.stdout);
    assert!(check.status.success(), "{report}");
    assert!(report.contains("50 of the 52 ARKit"), "{report}");
    for line in [
        "eyeBlinkLeft (juno): `eyeBlinkLeft`; `Fcl_EYE_Close_L` is another version, not added",
        "jawOpen (juno): `Fcl_MTH_A` (VRoid's shape, an approximation; [aliases] overrides it); `jawOpen` moves no vertex",
        "mouthSmileLeft (juno): the left half of `Fcl_MTH_Joy`",
    ] {
        assert!(report.contains(line), "`{line}` in:\n{report}");
    }
    // Only shapes with a choice are listed.
    assert_eq!(report.matches(" (juno): ").count(), 4, "{report}");
}

#[test]
fn jaw_open_opens_the_mouth_of_a_vroid_avatar() {
    let dir = std::env::temp_dir().join(format!("mien-vroid-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let pose = |name: &str, set: &str| -> image::RgbImage {
        let out = dir.join(name);
        let done = stimuli_gen(&[
            "pose",
            "--character",
            "vroid_web",
            "--size",
            "128",
            "--set",
            set,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            done.status.success(),
            "{}",
            String::from_utf8_lossy(&done.stderr)
        );
        image::open(&out).unwrap().to_rgb8()
    };
    let (closed, open) = (
        pose("closed.png", "jawOpen=0"),
        pose("open.png", "jawOpen=0.7"),
    );
    // The lower half of the face changes where the mouth opens; the eyes' rows do not.
    let changed = |rows: std::ops::Range<u32>| {
        rows.flat_map(|y| (0..128).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let (a, b) = (closed.get_pixel(x, y).0, open.get_pixel(x, y).0);
                (0..3).any(|c| a[c].abs_diff(b[c]) > 40)
            })
            .count()
    };
    let (eyes, mouth) = (changed(52..68), changed(88..112));
    assert!(mouth > 150, "{mouth} pixels of the mouth changed");
    assert!(eyes < 10, "{eyes} pixels of the eyes changed");
    let _ = std::fs::remove_dir_all(&dir);
}
