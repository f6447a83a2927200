//! Where the library crates' events go: they emit through the `log` facade, and the binary
//! prints them on stderr, one line each, as they were printed before the facade (no level or
//! timestamp prefix on `info`; `warning:` and `error:` before the others). `WINDMPC_LOG` picks
//! the level (`off`, `error`, `warn`, `info`, the default, `debug`, `trace`). `fly`'s status
//! line and flight log are the binary's own and do not go through here; a subcommand's `--quiet`
//! still silences its progress at the source.
use log::{Level, LevelFilter, Log, Metadata, Record};
use std::io::Write;

struct Stderr;

impl Log for Stderr {
    fn enabled(&self, metadata: &Metadata) -> bool {
        metadata.level() <= log::max_level()
    }

    fn log(&self, record: &Record) {
        if !self.enabled(record.metadata()) {
            return;
        }
        let prefix = match record.level() {
            Level::Error => "error: ",
            Level::Warn => "warning: ",
            Level::Info => "",
            Level::Debug | Level::Trace => "debug: ",
        };
        // A closed stderr (a dead pipe) must not stop the program.
        let _ = writeln!(std::io::stderr().lock(), "{prefix}{}", record.args());
    }

    fn flush(&self) {
        let _ = std::io::stderr().flush();
    }
}

/// Installs the stderr logger at `WINDMPC_LOG`'s level (default `info`).
pub fn init() {
    let level =
        std::env::var("WINDMPC_LOG").ok().and_then(|v| v.parse::<LevelFilter>().ok()).unwrap_or(LevelFilter::Info);
    if log::set_logger(&Stderr).is_ok() {
        log::set_max_level(level);
    }
}
