use super::*;

fn sample() -> Performance {
    synthesize(
        &Actor::built_in(2, 7),
        "happiness",
        Intensity::Strong,
        7,
        24.0,
        84,
    )
    .unwrap()
}

#[test]
fn synthesis_is_deterministic_and_reaches_the_prototype() {
    let a = sample();
    assert_eq!(a, sample());
    assert_eq!(a.frames.len(), 84);
    let smile = arkit::index("mouthSmileLeft").unwrap();
    let apex = a.frames[a.apex_frame].weights[smile];
    assert!(apex > 0.6, "smile at apex {apex}");
    assert!(a.frames[0].weights[smile] < 0.05, "starts neutral");
    let other = synthesize(
        &Actor::built_in(3, 7),
        "happiness",
        Intensity::Strong,
        7,
        24.0,
        84,
    )
    .unwrap();
    assert_ne!(a, other, "actors differ");
    let normal = synthesize(
        &Actor::built_in(2, 7),
        "happiness",
        Intensity::Normal,
        7,
        24.0,
        84,
    )
    .unwrap();
    assert!(normal.frames[normal.apex_frame].weights[smile] < apex);
}

#[test]
fn the_utterance_closes_the_lips_for_b() {
    // The B of "by" starts 0.96 s into the utterance at rate 1.
    let w = speech_at(0.995, 1.0);
    assert!(w[arkit::index("mouthPressLeft").unwrap()] > 0.3);
    assert_eq!(speech_at(-0.1, 1.0), [0.0; arkit::COUNT]);
}

#[test]
fn mien_csv_round_trips() {
    let p = sample();
    let back = from_csv(Path::new("p.csv"), &to_csv(&p), 24.0).unwrap();
    assert_eq!(back.frames.len(), p.frames.len());
    for (a, b) in p.frames.iter().zip(&back.frames) {
        for i in 0..arkit::COUNT {
            assert!((a.weights[i] - b.weights[i]).abs() < 1e-5);
        }
    }
}

#[test]
fn live_link_face_csv_round_trips() {
    let p = sample();
    let text = to_live_link_csv(&p);
    assert!(text.starts_with("Timecode,BlendShapeCount,EyeBlinkLeft,"));
    assert!(
        text.lines()
            .nth(1)
            .unwrap()
            .starts_with("00:00:00:00.000,61,")
    );
    let back = from_csv(Path::new("take.csv"), &text, 24.0).unwrap();
    assert_eq!(back.frames.len(), p.frames.len());
    for (a, b) in p.frames.iter().zip(&back.frames) {
        for i in 0..arkit::COUNT {
            assert!(
                (a.weights[i] - b.weights[i]).abs() < 1e-4,
                "{}",
                arkit::NAMES[i]
            );
        }
        assert!((a.head[0] - b.head[0]).abs() < 1e-4);
    }
}

#[test]
fn malformed_performances_are_located() {
    let text = to_csv(&sample());
    let bad = text.replacen("jawOpen", "jawOpn", 1);
    let err = from_csv(Path::new("p.csv"), &bad, 24.0).unwrap_err();
    assert_eq!(
        (err.line, err.help.as_deref()),
        (1, Some("did you mean `jawOpen`?"))
    );

    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[3] = lines[3].replacen(",0.", ",zero", 1);
    let err = from_csv(Path::new("p.csv"), &lines.join("\n"), 24.0).unwrap_err();
    assert_eq!(err.line, 4);
    assert!(err.message.contains("is not a number"), "{err}");
    assert!(err.column > 1);

    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[5].push_str(",1");
    let err = from_csv(Path::new("p.csv"), &lines.join("\n"), 24.0).unwrap_err();
    assert_eq!(err.line, 6);

    let err = from_csv(Path::new("p.csv"), "", 24.0).unwrap_err();
    assert!(err.message.contains("empty"));
}
