//! Any bytes as a trial CSV, through `analysis anova`'s long and wide readers and the report's
//! trial reader: an error or data, never a panic.
#![no_main]

use std::io::Write;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("mien-fuzz-{}.csv", std::process::id()));
    let Ok(mut file) = std::fs::File::create(&path) else {
        return;
    };
    if file.write_all(data).is_err() {
        return;
    }
    drop(file);
    let spec = analysis::Spec {
        subject: "participant".into(),
        within: vec!["a".into(), "b".into()],
        dv: "score".into(),
        ..Default::default()
    };
    if let Ok(loaded) = analysis::load_csv(&path, &spec) {
        let _ = analysis::analyze(&loaded, &spec, &Default::default());
    }
    let wide = analysis::Spec {
        wide_separator: Some("_".into()),
        ..spec
    };
    let _ = analysis::load_csv(&path, &wide);
    if let Ok(protocol) = protocols::miencap() {
        let _ = analysis::report::trials::read_trials(
            std::slice::from_ref(&path),
            &protocol,
            &Default::default(),
        );
    }
});
