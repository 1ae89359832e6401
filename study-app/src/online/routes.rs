//! The study server's HTTP routes (axum): the participant page (shipped inside the binary),
//! the study and session API the page speaks, the stimuli, and the experimenter's progress.
//! Each handler is a thin shell over [`Study`]; SQLite's writes are quick, so handlers call
//! it directly.
//!
//! - `GET /` (and any path without an extension): the page; its link's parameters are the
//!   session's (`?PROLIFIC_PID=…&STUDY_ID=…&SESSION_ID=…`).
//! - `GET /api/study`: the protocol's texts, questions, questionnaires and timeline.
//! - `POST /api/sessions` `{"link": {…}}`: starts (or, for a known participant, finds) a
//!   session: `{"token", …the view}`.
//! - `GET /api/sessions/{token}`: the session's view (a reload; the resume policy applies).
//! - `POST /api/sessions/{token}/events`: one page event ([`super::drive::PageEvent`]); the
//!   answer, after the row is durable, is the next view.
//! - `POST /api/sessions/{token}/heartbeat`: keeps the session's slot.
//! - `GET /media/{file}`: a stimulus file, from the stimulus folder only.
//! - `GET /fonts/{index}`: the protocol's font files, which draw its texts on the page too.
//! - `GET /api/progress` with `Authorization: Bearer <admin token>`: sessions by state.

use std::collections::BTreeMap;
use std::sync::Arc;

use axum::Json;
use axum::Router;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::Deserialize;

use super::drive::PageEvent;
use super::study::{Study, StudyError};
use super::view::StudyView;

const PAGE: &str = include_str!("page/index.html");
const SCRIPT: &str = include_str!("page/app.js");
const STYLE: &str = include_str!("page/app.css");

/// The server's routes over `study`.
pub fn router(study: Arc<Study>) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/app.js", get(script))
        .route("/app.css", get(style))
        .route("/api/study", get(study_view))
        .route("/api/sessions", post(start))
        .route("/api/sessions/{token}", get(resume))
        .route("/api/sessions/{token}/events", post(event))
        .route("/api/sessions/{token}/heartbeat", post(heartbeat))
        .route("/api/progress", get(progress))
        .route("/media/{*file}", get(media))
        .route("/fonts/{index}", get(font))
        .fallback(get(page))
        .layer(axum::extract::DefaultBodyLimit::max(256 * 1024))
        .with_state(study)
}

fn text(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(content_type)),
            (header::CACHE_CONTROL, HeaderValue::from_static("no-cache")),
        ],
        body,
    )
        .into_response()
}

async fn page() -> Response {
    text("text/html; charset=utf-8", PAGE)
}

async fn script() -> Response {
    text("text/javascript; charset=utf-8", SCRIPT)
}

async fn style() -> Response {
    text("text/css; charset=utf-8", STYLE)
}

/// An error as the page reads it: `{"error": …}` with a status saying whose it is.
fn refused(error: StudyError) -> Response {
    let status = match &error {
        StudyError::UnknownSession => StatusCode::NOT_FOUND,
        StudyError::Refused(_) => StatusCode::GONE,
        StudyError::Drive(super::drive::DriveError::OtherScreen(_)) => StatusCode::CONFLICT,
        StudyError::Drive(super::drive::DriveError::Refused(_)) => StatusCode::UNPROCESSABLE_ENTITY,
        StudyError::Drive(super::drive::DriveError::NotStored(_)) | StudyError::Db(_) => {
            StatusCode::SERVICE_UNAVAILABLE
        }
    };
    (
        status,
        Json(serde_json::json!({ "error": error.to_string() })),
    )
        .into_response()
}

async fn study_view(State(study): State<Arc<Study>>) -> Response {
    Json(StudyView::of(&study.protocol)).into_response()
}

#[derive(Debug, Deserialize)]
struct StartRequest {
    #[serde(default)]
    link: BTreeMap<String, String>,
}

async fn start(State(study): State<Arc<Study>>, Json(request): Json<StartRequest>) -> Response {
    // Link parameters are short names and values; anything else is not a study link.
    if request.link.len() > 32
        || request
            .link
            .iter()
            .any(|(k, v)| k.len() > 64 || v.len() > 256)
    {
        return refused(StudyError::Refused(
            "the study link's parameters are too long".into(),
        ));
    }
    let token = match study.start(request.link) {
        Ok(token) => token,
        Err(e) => return refused(e),
    };
    match study.with_session(&token, false, |_| Ok(())) {
        Ok(view) => {
            let mut body = serde_json::to_value(view).unwrap_or_default();
            body["token"] = serde_json::Value::String(token);
            Json(body).into_response()
        }
        Err(e) => refused(e),
    }
}

fn valid_token(token: &str) -> bool {
    token.len() == 32 && token.bytes().all(|b| b.is_ascii_hexdigit())
}

async fn resume(State(study): State<Arc<Study>>, Path(token): Path<String>) -> Response {
    if !valid_token(&token) {
        return refused(StudyError::UnknownSession);
    }
    match study.with_session(&token, true, |_| Ok(())) {
        Ok(view) => Json(view).into_response(),
        Err(e) => refused(e),
    }
}

async fn event(
    State(study): State<Arc<Study>>,
    Path(token): Path<String>,
    Json(event): Json<PageEvent>,
) -> Response {
    if !valid_token(&token) {
        return refused(StudyError::UnknownSession);
    }
    match study.apply(&token, event) {
        Ok(view) => Json(view).into_response(),
        Err(e) => refused(e),
    }
}

async fn heartbeat(State(study): State<Arc<Study>>, Path(token): Path<String>) -> Response {
    if !valid_token(&token) {
        return refused(StudyError::UnknownSession);
    }
    match study.db.seen(&token, super::study::unix_now()) {
        Ok(()) => StatusCode::NO_CONTENT.into_response(),
        Err(e) => refused(e.into()),
    }
}

async fn progress(State(study): State<Arc<Study>>, headers: HeaderMap) -> Response {
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "));
    if given != Some(study.options.admin_token.as_str()) {
        return (
            StatusCode::UNAUTHORIZED,
            "the experimenter's token is needed",
        )
            .into_response();
    }
    match study.db.progress() {
        Ok(counts) => Json(counts).into_response(),
        Err(e) => refused(e.into()),
    }
}

/// One of the protocol's font files (read and checked when the protocol was loaded).
async fn font(State(study): State<Arc<Study>>, Path(index): Path<usize>) -> Response {
    let Some(font) = study.protocol.texts.fonts.get(index) else {
        return (StatusCode::NOT_FOUND, "no such font").into_response();
    };
    let content_type = if font.name.to_ascii_lowercase().ends_with(".otf") {
        "font/otf"
    } else {
        "font/ttf"
    };
    (
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(content_type)),
            (
                header::CACHE_CONTROL,
                HeaderValue::from_static("public, max-age=86400"),
            ),
        ],
        font.bytes.clone(),
    )
        .into_response()
}

/// A stimulus file: a path inside the stimulus folder (no `..`, no absolute or hidden part,
/// no symbolic link out of it), of a kind the page shows.
async fn media(State(study): State<Arc<Study>>, Path(file): Path<String>) -> Response {
    let not_found = || (StatusCode::NOT_FOUND, "no such stimulus").into_response();
    let parts: Vec<&str> = file.split('/').collect();
    if parts
        .iter()
        .any(|p| p.is_empty() || p.starts_with('.') || p.contains('\\') || p.contains('\0'))
    {
        return not_found();
    }
    let content_type = match file
        .rsplit('.')
        .next()
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("png") => "image/png",
        Some("jpg" | "jpeg") => "image/jpeg",
        Some("mp4" | "m4v") => "video/mp4",
        Some("mov") => "video/quicktime",
        Some("webm") => "video/webm",
        _ => return not_found(),
    };
    let folder = match std::fs::canonicalize(&study.options.stimuli) {
        Ok(f) => f,
        Err(_) => return not_found(),
    };
    let path = match std::fs::canonicalize(folder.join(&file)) {
        Ok(p) if p.starts_with(&folder) => p,
        _ => return not_found(),
    };
    match tokio::fs::read(&path).await {
        Ok(bytes) => (
            [
                (header::CONTENT_TYPE, HeaderValue::from_static(content_type)),
                (
                    header::CACHE_CONTROL,
                    HeaderValue::from_static("private, max-age=3600"),
                ),
            ],
            bytes,
        )
            .into_response(),
        Err(_) => not_found(),
    }
}
