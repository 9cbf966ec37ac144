//! The FMUs' log messages.
//!
//! The logger callback handed to the FMUs is fmi-sys's C function `callback_logger_handler`
//! (a printf-style variadic function cannot be written in stable Rust); it formats the message
//! and forwards it to the `log` crate with the instance name as target and module path
//! "logger". The logger installed here keeps the last messages per instance name in a
//! thread-local buffer: the FMU calls the logger on the thread that made the call, and each
//! thread has its own instances, so the same instance name on two threads does not mix.

use std::cell::RefCell;
use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

const KEEP_MESSAGES: usize = 20;

thread_local! {
    static MESSAGES: RefCell<HashMap<String, VecDeque<String>>> = RefCell::new(HashMap::new());
}

static ECHO: AtomicBool = AtomicBool::new(false);

struct Capture;

static CAPTURE: Capture = Capture;

fn level_status(level: log::Level) -> &'static str {
    // fmi-sys maps OK -> Info, Warning -> Warn, Discard -> Trace, Error and Fatal -> Error.
    match level {
        log::Level::Info => "OK",
        log::Level::Warn => "Warning",
        log::Level::Trace => "Discard",
        log::Level::Error => "Error",
        log::Level::Debug => "Debug",
    }
}

impl log::Log for Capture {
    fn enabled(&self, _: &log::Metadata) -> bool {
        true
    }

    fn log(&self, record: &log::Record) {
        if record.module_path() != Some("logger") {
            return; // the importer's own trace output
        }
        // The C handler has undone the printf escapes (%%); FMI's '#' escape is undone here.
        let text = record.args().to_string().replace("##", "#");
        let status = level_status(record.level());
        if ECHO.load(Ordering::Relaxed) {
            eprintln!("[{status}] {}: {text}", record.target());
        }
        MESSAGES.with(|m| {
            let mut m = m.borrow_mut();
            let q = m.entry(record.target().to_string()).or_default();
            if q.len() == KEEP_MESSAGES {
                q.pop_front();
            }
            q.push_back(format!("[{status}] {text}"));
        });
    }

    fn flush(&self) {}
}

/// Install the capturing logger (once per process). Returns false if another `log` logger was
/// installed first (the FMUs' messages then go there and errors cannot quote them).
pub fn install_logger() -> bool {
    static INSTALLED: OnceLock<bool> = OnceLock::new();
    *INSTALLED.get_or_init(|| {
        let ok = log::set_logger(&CAPTURE).is_ok();
        if ok {
            log::set_max_level(log::LevelFilter::Trace);
        }
        ok
    })
}

/// Echo every FMU message to stderr as it arrives.
pub fn echo_fmu_messages(on: bool) {
    ECHO.store(on, Ordering::Relaxed);
}

/// The last messages the instance `name` logged on this thread.
pub fn messages(name: &str) -> Vec<String> {
    MESSAGES.with(|m| {
        m.borrow()
            .get(name)
            .map(|q| q.iter().cloned().collect())
            .unwrap_or_default()
    })
}

pub(crate) fn clear_messages(name: &str) {
    MESSAGES.with(|m| {
        m.borrow_mut().remove(name);
    });
}
