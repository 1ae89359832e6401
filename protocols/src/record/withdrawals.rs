//! The withdrawals log of a study's results: who withdrew or was deleted, when, by whom, why.

use serde::Serialize;

/// The folder of a study's results (`results/<study>/withdrawn/`) that withdrawn
/// participants' folders are moved to. Reports never read it.
pub const WITHDRAWN_FOLDER: &str = "withdrawn";
/// The log of withdrawals in that folder: a header, then one tab-separated line per action.
pub const WITHDRAWALS_LOG: &str = "withdrawals.tsv";
/// The log's columns.
pub const WITHDRAWALS_HEADER: &str = "participant_id\taction\ttime_utc\tby\treason";

/// One line of the withdrawals log.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Withdrawal {
    pub participant_id: String,
    /// `withdrawn` (files moved to the withdrawn folder) or `deleted` (then removed).
    pub action: String,
    pub time_utc: String,
    /// The experimenter who acted.
    pub by: String,
    /// Why, in the experimenter's words.
    pub reason: String,
}

impl Withdrawal {
    /// The log line (no newline); tabs and line breaks in free text become spaces.
    pub fn to_line(&self) -> String {
        let clean = |t: &str| t.replace(['\t', '\n', '\r'], " ");
        format!(
            "{}\t{}\t{}\t{}\t{}",
            clean(&self.participant_id),
            clean(&self.action),
            clean(&self.time_utc),
            clean(&self.by),
            clean(&self.reason)
        )
    }
}

/// Parses a withdrawals log; `Err((line, message))` at the first malformed line.
pub fn parse_withdrawals(text: &str) -> Result<Vec<Withdrawal>, (usize, String)> {
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, header)) if header.trim_end() == WITHDRAWALS_HEADER => {}
        _ => {
            return Err((
                1,
                format!(
                    "the header must be `{}`",
                    WITHDRAWALS_HEADER.replace('\t', "⇥")
                ),
            ));
        }
    }
    let mut out = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split('\t').collect();
        let [participant_id, action, time_utc, by, reason] = fields.as_slice() else {
            return Err((i + 1, format!("{} fields, expected 5", fields.len())));
        };
        if !matches!(*action, "withdrawn" | "deleted") {
            return Err((
                i + 1,
                format!("action `{action}`, expected withdrawn or deleted"),
            ));
        }
        out.push(Withdrawal {
            participant_id: (*participant_id).to_owned(),
            action: (*action).to_owned(),
            time_utc: (*time_utc).to_owned(),
            by: (*by).to_owned(),
            reason: (*reason).to_owned(),
        });
    }
    Ok(out)
}
