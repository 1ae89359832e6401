use super::*;
use crate::character;

#[test]
fn topology_does_not_depend_on_pose() {
    let spec = character::built_in("mira").unwrap().spec;
    let rest = build(&spec, &FacePose::default());
    let posed = build(
        &spec,
        &FacePose {
            jaw_open: 1.0,
            upper_lid: [1.0, -0.5],
            corner_dy: [0.1, -0.1],
            ..FacePose::default()
        },
    );
    assert_eq!(rest.mesh.indices, posed.mesh.indices);
    assert_eq!(rest.mesh.positions.len(), posed.mesh.positions.len());
    assert_eq!(rest.landmarks, posed.landmarks);
    assert_ne!(rest.mesh.positions, posed.mesh.positions);
}

#[test]
fn landmarks_follow_the_ibug_layout() {
    let spec = character::built_in("mira").unwrap().spec;
    let g = build(&spec, &FacePose::default());
    let p = |i: usize| g.mesh.positions[g.landmarks[i] as usize];
    // Subject's right (36, 48, 0) is image left (−x).
    assert!(p(36)[0] < 0.0 && p(45)[0] > 0.0);
    assert!(p(48)[0] < p(54)[0]);
    assert!(p(0)[0] < 0.0 && p(16)[0] > 0.0);
    assert!(p(8)[1] < p(57)[1], "chin below the lower lip");
    assert!(p(19)[1] > p(37)[1], "brow above the upper lid");
    assert!(p(30)[1] > p(51)[1], "nose tip above the upper lip");
    assert!(p(51)[1] > p(57)[1], "upper lip above lower lip");
}
