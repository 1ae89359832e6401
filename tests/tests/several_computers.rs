//! A lab with several computers and participants who withdraw: `study-app withdraw` moves a
//! participant's folder to `withdrawn/` with a log line, `analysis report` leaves them out and
//! counts them, deleting is a second, explicit step; a participant number two computers both
//! handed out is flagged by the report.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use std::path::Path;

use analysis::report::{ReportOptions, run};
use study_app::withdraw::{WithdrawRequest, withdraw};

fn request(participant: &str, delete: bool) -> WithdrawRequest {
    WithdrawRequest {
        participant_id: participant.into(),
        reason: "participant asked to withdraw".into(),
        by: "experimenter A".into(),
        now_utc: "2026-12-17T10:00:00Z".into(),
        delete,
    }
}

/// Six simulated participants of the style example under `root/results`.
fn simulated(name: &str) -> (protocols::Protocol, std::path::PathBuf, std::path::PathBuf) {
    let protocol = protocols::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/examples/style-uncanny.toml"),
    )
    .unwrap();
    let root = std::env::temp_dir().join(format!("mien-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let results = root.join("results");
    study_app::simulate::simulate(
        &protocol,
        &results,
        6,
        protocol.randomization.seed,
        std::time::Duration::ZERO,
        None,
    )
    .unwrap();
    (protocol, root, results)
}

/// A second computer gave participant number 2 to another person: the report flags the
/// number with both sessions.
#[test]
fn a_participant_number_used_by_two_ids_is_flagged() {
    let (protocol, root, results) = simulated("shared-number");
    let study = results.join(&protocol.study.id);
    // The second computer's session: S02's number and schedule under the id X02.
    let copy = study.join("sub-X02");
    std::fs::create_dir_all(&copy).unwrap();
    for entry in std::fs::read_dir(study.join("sub-S02")).unwrap() {
        let path = entry.unwrap().path();
        let name = path
            .file_name()
            .unwrap()
            .to_string_lossy()
            .replace("S02", "X02");
        let text = std::fs::read_to_string(&path)
            .unwrap()
            .replace("S02", "X02");
        std::fs::write(copy.join(name), text).unwrap();
    }
    let out = root.join("report");
    let report = run(
        &protocol,
        std::slice::from_ref(&results),
        &ReportOptions::new(out.clone()),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(report.participants, 7);
    assert_eq!(
        report.shared_numbers.len(),
        1,
        "{:?}",
        report.shared_numbers
    );
    let shared = &report.shared_numbers[0];
    assert_eq!(shared.number, 2);
    let ids: Vec<&str> = shared.sessions.iter().map(|(id, _)| id.as_str()).collect();
    assert_eq!(ids, ["S02", "X02"]);
    let markdown = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        markdown.contains("participant number 2 was used by sessions of different participants"),
        "{markdown}"
    );
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_withdrawn_participant_is_gone_from_the_report_and_counted() {
    let (protocol, root, results) = simulated("withdrawal");
    let study = results.join(&protocol.study.id);
    let outcome = withdraw(&study, &protocol, &request("S03", false)).unwrap();
    assert_eq!(outcome.folder, study.join("withdrawn/sub-S03"));
    assert_eq!(outcome.files, 3, "trials, sidecar, session file");
    assert!(!study.join("sub-S03").exists());
    assert!(
        outcome.folder.join("sub-S03_ses-1_trials.csv").exists(),
        "moved, not deleted"
    );
    let log = std::fs::read_to_string(&outcome.log).unwrap();
    assert_eq!(
        log,
        "participant_id\taction\ttime_utc\tby\treason\n\
         S03\twithdrawn\t2026-12-17T10:00:00Z\texperimenter A\tparticipant asked to withdraw\n"
    );

    // The report leaves them out, counts and names them, from the results folder or above it.
    for input in [&study, &results] {
        let out = root.join("report");
        let report = run(
            &protocol,
            std::slice::from_ref(input),
            &ReportOptions::new(out.clone()),
            &mut |_| {},
        )
        .unwrap();
        assert_eq!(report.participants, 5);
        assert_eq!(report.withdrawn, vec!["S03".to_owned()]);
        assert!(report.files.iter().all(|f| !f.contains("withdrawn")));
        let markdown = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(
            markdown.contains("1 participant(s) withdrew and are left out"),
            "{markdown}"
        );
    }

    // Deleting is a second step, and only of a participant already withdrawn.
    let error = withdraw(&study, &protocol, &request("S04", true))
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("participant S04 is not withdrawn"),
        "{error}"
    );
    assert!(study.join("sub-S04").exists());
    let again = withdraw(&study, &protocol, &request("S03", false))
        .unwrap_err()
        .to_string();
    assert!(again.contains("already withdrawn"), "{again}");
    let deleted = withdraw(&study, &protocol, &request("S03", true)).unwrap();
    assert!(!deleted.folder.exists());
    let log = std::fs::read_to_string(&deleted.log).unwrap();
    assert_eq!(log.lines().count(), 3);
    assert!(log.lines().last().unwrap().starts_with("S03\tdeleted\t"));
    let without_reason = WithdrawRequest {
        reason: " ".into(),
        ..request("S05", false)
    };
    assert!(
        withdraw(&study, &protocol, &without_reason)
            .unwrap_err()
            .to_string()
            .contains("--reason")
    );
    std::fs::remove_dir_all(&root).unwrap();
}
