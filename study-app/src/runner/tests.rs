//! The runner on an in-memory store: the consent, a failed write and a withdrawal.
use super::*;
use crate::session::SessionInfo;
use clock::ManualClock;
use protocols::questionnaire::{Answer, Questionnaire};

/// Rows in memory; `failing` makes every write fail, as a full disk does.
#[derive(Debug, Default)]
struct MemoryStore {
    rows: Vec<TrialRecord>,
    consent: Option<String>,
    failing: bool,
}

impl SessionStore for MemoryStore {
    type Error = String;

    fn recorded_trials(&self) -> usize {
        self.rows.len()
    }

    fn append(&mut self, record: &TrialRecord) -> Result<(), String> {
        if self.failing {
            return Err("no space left on device".into());
        }
        self.rows.push(record.clone());
        Ok(())
    }

    fn record_consent(&mut self, given_utc: &str, _: &str) -> Result<(), String> {
        if self.failing {
            return Err("read-only file system".into());
        }
        self.consent = Some(given_utc.to_owned());
        Ok(())
    }

    fn record_questionnaire(
        &mut self,
        _: &protocols::Protocol,
        _: &Questionnaire,
        _: &[Option<Answer>],
        _: &str,
    ) -> Result<(), String> {
        Ok(())
    }
}

fn runner(store: MemoryStore) -> Runner<MemoryStore, ManualClock> {
    let protocol = protocols::miencap().expect("the reference protocol");
    let schedule = protocols::schedule(&protocol, 1, 0).expect("a schedule");
    let info = SessionInfo {
        app_version: "test".into(),
        participant_id: "M01".into(),
        session_id: "1".into(),
    };
    let session = Session::new(&protocol, schedule, info, 0);
    Runner::new(
        session,
        store,
        ManualClock::new(time::OffsetDateTime::UNIX_EPOCH),
    )
}

fn answer_first_trial(runner: &mut Runner<MemoryStore, ManualClock>) {
    while runner.session().screen() == &Screen::Instructions {
        runner.handle(Event::Continue).expect("the next page");
    }
    runner.handle(Event::Tick).expect("tick");
    runner
        .handle(Event::Answer {
            question: 0,
            value: ResponseValue::Option("anger".into()),
        })
        .expect("an answer");
    for question in [1, 2] {
        runner
            .handle(Event::Answer {
                question,
                value: ResponseValue::Point(4),
            })
            .expect("an answer");
    }
}

/// No trial without a stored consent: a failed write returns to the consent screen.
#[test]
fn a_consent_that_cannot_be_stored_keeps_the_participant_on_the_consent_screen() {
    let mut runner = runner(MemoryStore {
        failing: true,
        ..MemoryStore::default()
    });
    runner.handle(Event::Continue).expect("agree");
    assert_eq!(runner.session().screen(), &Screen::Consent);
    assert_eq!(runner.consent_error(), Some("read-only file system"));
    runner.store.failing = false;
    runner.handle(Event::Continue).expect("agree");
    assert_eq!(runner.session().screen(), &Screen::Instructions);
    assert!(runner.store().consent.is_some() && runner.consent_error().is_none());
}

/// A write that fails keeps the record; the next Continue stores that same record, once.
#[test]
fn a_failed_write_is_kept_and_stored_by_the_next_continue() {
    let mut runner = runner(MemoryStore::default());
    runner.handle(Event::Continue).expect("agree");
    runner.clock_mut().set(2.0);
    answer_first_trial(&mut runner);
    runner.store.failing = true;
    runner.clock_mut().set(3.0);
    runner.handle(Event::Continue).expect("continue");
    assert_eq!(runner.session().screen(), &Screen::Trial { index: 0 });
    assert_eq!(
        runner.session().write_error(),
        Some("no space left on device")
    );
    // Answers are refused until the record is stored; Enter retries.
    assert!(
        runner
            .handle(Event::Answer {
                question: 1,
                value: ResponseValue::Point(1),
            })
            .is_err()
    );
    runner.store.failing = false;
    runner.clock_mut().set(9.0);
    runner.handle(Event::Key("enter".into())).expect("retry");
    assert_eq!(runner.session().screen(), &Screen::Trial { index: 1 });
    assert_eq!(runner.store().rows.len(), 1);
    let response = runner.store().rows[0].responses[1]
        .as_ref()
        .expect("answered");
    assert_eq!(response.value, ResponseValue::Point(4));
    assert!((response.rt_s - 0.0).abs() < 1e-12, "answered at the onset");
}

/// Withdrawing closes the runner; what was stored stays.
#[test]
fn a_withdrawn_session_takes_no_more_events() {
    let mut runner = runner(MemoryStore::default());
    runner.handle(Event::Continue).expect("agree");
    answer_first_trial(&mut runner);
    runner.handle(Event::Continue).expect("stored");
    runner.handle(Event::Pause).expect("pause");
    runner.handle(Event::Withdraw).expect("withdraw");
    assert!(runner.withdrawn());
    assert_eq!(runner.handle(Event::Resume), Err(Refusal::Closed));
    assert_eq!(runner.recorded_trials(), 1);
}
