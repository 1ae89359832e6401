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
//! - `GET /api/sessions/{token}/stimuli`: the addresses the page preloads before the trials.
//! - `POST /api/sessions/{token}/environment`: the browser, OS, window, screen and refresh
//!   rate of a page load (each load adds one).
//! - `GET /media/{file}`: a stimulus file, from the stimulus folder only; its manifest SHA-256
//!   as ETag (`If-None-Match` → 304), one byte range (`Range` → 206).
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
        .route("/api/sessions/{token}/environment", post(environment))
        .route("/api/sessions/{token}/stimuli", get(stimuli_to_load))
        .route("/api/progress", get(progress))
        .route("/media/{*file}", get(media))
        .route("/fonts/{index}", get(font))
        .fallback(get(fallback))
        .layer(axum::extract::DefaultBodyLimit::max(256 * 1024))
        .layer(axum::middleware::from_fn(isolation))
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

/// Any other address: the page (a study link may carry any path), but never for an API or
/// media address, which are only what they are.
async fn fallback(uri: axum::http::Uri) -> Response {
    let path = uri.path();
    if path.starts_with("/api/")
        || path == "/api"
        || path.starts_with("/media/")
        || path.starts_with("/fonts/")
    {
        return (StatusCode::NOT_FOUND, "no such address").into_response();
    }
    page().await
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

#[cfg(test)]
mod tests {
    use super::byte_range;

    #[test]
    fn byte_ranges_are_read_as_rfc_9110_gives_them() {
        assert_eq!(byte_range("bytes=0-99", 1000), Some((0, 99)));
        assert_eq!(byte_range("bytes=500-", 1000), Some((500, 999)));
        assert_eq!(byte_range("bytes=-100", 1000), Some((900, 999)));
        assert_eq!(byte_range("bytes=900-5000", 1000), Some((900, 999)));
        assert_eq!(byte_range("bytes=0-0, 5-9", 1000), Some((0, 0)));
        assert_eq!(byte_range("bytes=1000-", 1000), None);
        assert_eq!(byte_range("bytes=9-3", 1000), None);
        assert_eq!(byte_range("items=0-1", 1000), None);
        assert_eq!(byte_range("bytes=-5", 0), None);
    }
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
    let (token, existed) = match study.start(request.link) {
        Ok(started) => started,
        Err(e) => return refused(e),
    };
    // The participant's existing session: a resume, under the resume policy.
    match study.with_session(&token, existed, |_| Ok(())) {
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
        // The page is behind: the session's screen comes with the refusal.
        Err(e @ StudyError::Drive(super::drive::DriveError::OtherScreen(_))) => {
            match study.with_session(&token, false, |_| Ok(())) {
                Ok(view) => (
                    StatusCode::CONFLICT,
                    Json(serde_json::json!({ "error": e.to_string(), "view": view })),
                )
                    .into_response(),
                Err(e) => refused(e),
            }
        }
        Err(e) => refused(e),
    }
}

async fn heartbeat(State(study): State<Arc<Study>>, Path(token): Path<String>) -> Response {
    if !valid_token(&token) {
        return refused(StudyError::UnknownSession);
    }
    match study.db.seen(&token, super::study::unix_now()) {
        Ok(true) => StatusCode::NO_CONTENT.into_response(),
        Ok(false) => refused(StudyError::UnknownSession),
        Err(e) => refused(e.into()),
    }
}

async fn stimuli_to_load(State(study): State<Arc<Study>>, Path(token): Path<String>) -> Response {
    if !valid_token(&token) {
        return refused(StudyError::UnknownSession);
    }
    match study.stimuli_to_load(&token) {
        Ok(urls) => Json(urls).into_response(),
        Err(e) => refused(e),
    }
}

async fn environment(
    State(study): State<Arc<Study>>,
    Path(token): Path<String>,
    Json(environment): Json<serde_json::Map<String, serde_json::Value>>,
) -> Response {
    if !valid_token(&token) {
        return refused(StudyError::UnknownSession);
    }
    let text = serde_json::Value::Object(environment).to_string();
    if text.len() > 4096 {
        return refused(StudyError::Refused(
            "the environment report is too long".into(),
        ));
    }
    match study.db.session(&token) {
        Ok(Some(_)) => {}
        Ok(None) => return refused(StudyError::UnknownSession),
        Err(e) => return refused(e.into()),
    }
    match study
        .db
        .insert_environment(&token, &crate::storage::utc_now(), &text)
    {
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
async fn media(
    State(study): State<Arc<Study>>,
    Path(file): Path<String>,
    request_headers: HeaderMap,
) -> Response {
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
    let Ok(bytes) = tokio::fs::read(&path).await else {
        return not_found();
    };
    // The manifest's SHA-256 is the file's ETag (a stimulus changes only with its hash).
    let etag = study
        .stimulus_hash(&file)
        .map(|h| format!("\"{h}\""))
        .unwrap_or_else(|| format!("\"{}\"", protocols::hex_sha256(&bytes)));
    let etag_value = HeaderValue::from_str(&etag).unwrap_or(HeaderValue::from_static("\"\""));
    let mut headers = vec![
        (header::CONTENT_TYPE, HeaderValue::from_static(content_type)),
        (
            header::CACHE_CONTROL,
            HeaderValue::from_static("private, max-age=3600"),
        ),
        (header::ACCEPT_RANGES, HeaderValue::from_static("bytes")),
        (header::ETAG, etag_value),
    ];
    if request_headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == etag || t.trim() == "*"))
    {
        return (StatusCode::NOT_MODIFIED, headers_map(headers)).into_response();
    }
    let range = request_headers
        .get(header::RANGE)
        .and_then(|v| v.to_str().ok())
        .map(|v| byte_range(v, bytes.len() as u64));
    match range {
        None => (headers_map(headers), bytes).into_response(),
        Some(Some((start, end))) => {
            let content_range = format!("bytes {start}-{end}/{}", bytes.len());
            if let Ok(v) = HeaderValue::from_str(&content_range) {
                headers.push((header::CONTENT_RANGE, v));
            }
            let part = bytes[start as usize..=end as usize].to_vec();
            (StatusCode::PARTIAL_CONTENT, headers_map(headers), part).into_response()
        }
        Some(None) => {
            let unsatisfied = format!("bytes */{}", bytes.len());
            if let Ok(v) = HeaderValue::from_str(&unsatisfied) {
                headers.push((header::CONTENT_RANGE, v));
            }
            (StatusCode::RANGE_NOT_SATISFIABLE, headers_map(headers)).into_response()
        }
    }
}

fn headers_map(headers: Vec<(header::HeaderName, HeaderValue)>) -> HeaderMap {
    headers.into_iter().collect()
}

/// The one byte range of a `Range: bytes=…` header (`a-b`, `a-`, `-n`), inclusive, within a
/// body of `length` bytes; `None`: not satisfiable. Several ranges are answered with the
/// first (browsers ask for one).
pub fn byte_range(header: &str, length: u64) -> Option<(u64, u64)> {
    let spec = header
        .trim()
        .strip_prefix("bytes=")?
        .split(',')
        .next()?
        .trim();
    let (from, to) = spec.split_once('-')?;
    let (start, end) = match (from.trim(), to.trim()) {
        ("", n) => {
            let n: u64 = n.parse().ok()?;
            (length.checked_sub(n.min(length))?, length.checked_sub(1)?)
        }
        (a, "") => (a.parse().ok()?, length.checked_sub(1)?),
        (a, b) => (
            a.parse().ok()?,
            b.parse::<u64>().ok()?.min(length.checked_sub(1)?),
        ),
    };
    (start <= end && end < length).then_some((start, end))
}

/// The headers every response carries: cross-origin isolation (so the page's clock resolves
/// 5 µs), a content security policy allowing only the server's own page, scripts and media,
/// and no sniffing.
pub async fn isolation(request: axum::extract::Request, next: axum::middleware::Next) -> Response {
    let mut response = next.run(request).await;
    let headers = response.headers_mut();
    for (name, value) in [
        ("cross-origin-opener-policy", "same-origin"),
        ("cross-origin-embedder-policy", "require-corp"),
        ("cross-origin-resource-policy", "same-origin"),
        ("x-content-type-options", "nosniff"),
        (
            "content-security-policy",
            "default-src 'self'; img-src 'self' blob:; media-src 'self' blob:; style-src 'self' 'unsafe-inline'; font-src 'self'; object-src 'none'; base-uri 'none'; frame-ancestors 'none'",
        ),
    ] {
        headers.insert(name, HeaderValue::from_static(value));
    }
    response
}
