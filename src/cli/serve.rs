//! `gearbox-diag serve`: logging, the runtime and the listener around [`crate::service::run`].

use std::io::IsTerminal;

use tokio::net::TcpListener;
use tracing_subscriber::EnvFilter;

use crate::service::{self, AppState, LogFormat, ServeConfig};

/// Runs the server until SIGTERM or ctrl-c.
pub fn run(config: ServeConfig) -> Result<(), String> {
    init_logging(config.log_format);
    service::admission::tune_allocator();
    let state = AppState::new(&config).map_err(|e| format!("cannot start the server: {e}"))?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("gearbox-http")
        .build()
        .map_err(|e| format!("cannot start the async runtime: {e}"))?;
    runtime.block_on(async {
        let listener = TcpListener::bind(config.addr)
            .await
            .map_err(|e| format!("cannot listen on {}: {e}", config.addr))?;
        let addr = listener
            .local_addr()
            .map_err(|e| format!("cannot read the bound address: {e}"))?;
        if let Some(path) = &config.addr_file {
            crate::atomic_file::write_atomic(path, format!("{addr}\n").as_bytes())
                .map_err(|e| format!("cannot write the bound address: {e}"))?;
        }
        tracing::info!(%addr, admin = state.admin_token.is_some(), "listening");
        service::run(listener, service::shutdown::signal(), state)
            .await
            .map_err(|e| format!("server error: {e}"))
    })
}

/// Log lines to standard error, text or JSON; the level comes from RUST_LOG (default `info`).
fn init_logging(format: LogFormat) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    // A second init (tests calling run twice) is harmless; ignore it.
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().with_current_span(true).try_init(),
    };
}
