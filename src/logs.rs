//! Logs on stderr, for a person at a terminal or for a fleet's log shipper.
//!
//! `text` is the human format; `json` writes one JSON object per line (`timestamp`, `level`,
//! `target`, the event's fields with `message` among them, and the spans it is in), what log
//! collectors such as Fluent Bit, Vector or Loki's promtail parse without a custom pattern.
//! ANSI colour codes are written only when stderr is a terminal, so `swpd 2> file` and a
//! container runtime's log capture get plain text.

use std::io::IsTerminal;

use serde::Deserialize;

/// How log lines are written (`log_format` in `swpd.toml`, `--log-format`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    /// One human-readable line per event.
    #[default]
    Text,
    /// One JSON object per line.
    Json,
}

impl std::str::FromStr for LogFormat {
    type Err = String;

    fn from_str(s: &str) -> Result<LogFormat, String> {
        match s {
            "text" => Ok(LogFormat::Text),
            "json" => Ok(LogFormat::Json),
            other => Err(format!("unknown log format {other:?}: text or json")),
        }
    }
}

/// Installs the process's log subscriber on stderr in `format`, filtered by `RUST_LOG` or,
/// without it, at `default_level` (`info`, `warn`, ...). Call once, early in `main`.
pub fn init(format: LogFormat, default_level: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level));
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    match format {
        LogFormat::Text => builder.with_ansi(std::io::stderr().is_terminal()).init(),
        LogFormat::Json => builder.json().flatten_event(true).with_current_span(true).init(),
    }
}
