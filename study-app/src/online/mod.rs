//! Online studies: the same protocol in participants' browsers. `study-app serve` runs an
//! HTTP server (axum on tokio) whose participant page — HTML, CSS and a small JavaScript
//! runner of Mien's own, shipped inside the binary, no build step — shows each screen the
//! server's session runner is on; the page times each trial on the browser's clock and sends
//! it whole, and the server replays it into the runner (`drive`), which checks and stores the
//! row in SQLite (`db`) before the page hears back. `study-app export` writes the database as
//! the lab's results (`export`).
//!
//! - `db` — the database and [`db::SqliteStore`], the runner's storage there;
//! - `drive` — the page's events into the runner (pure);
//! - `view` — what the page is told (pure);
//! - `study` — sessions started, found and driven, without HTTP;
//! - `routes` — the HTTP shell;
//! - `export` — the database as `sub-*/…_trials.csv` and the rest of the lab's layout.

pub mod cli;
pub mod db;
pub mod drive;
pub mod export;
pub mod routes;
pub mod study;
pub mod view;

use std::net::SocketAddr;
use std::sync::Arc;

pub use study::{ResumePolicy, ServeOptions, Study};

/// Serves `study` on `listen` until the process is stopped; `ready` is called with the bound
/// address (port 0 picks a free one) once the server accepts connections.
pub fn serve(
    study: Study,
    listen: SocketAddr,
    ready: impl FnOnce(SocketAddr),
) -> Result<(), String> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the server's runtime: {e}"))?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(listen)
            .await
            .map_err(|e| format!("cannot listen on {listen}: {e}"))?;
        let bound = listener
            .local_addr()
            .map_err(|e| format!("cannot listen on {listen}: {e}"))?;
        ready(bound);
        axum::serve(listener, routes::router(Arc::new(study)))
            .await
            .map_err(|e| format!("the server stopped: {e}"))
    })
}
