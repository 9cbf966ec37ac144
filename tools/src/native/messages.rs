//! The FMUs' log messages.
//!
//! FMI 2.0: the logger callback handed to the FMUs is fmi-sys's C function
//! `callback_logger_handler` (a printf-style variadic function cannot be written in stable
//! Rust); it formats the message and forwards it to the `log` crate with the instance name as
//! target and module path "logger", where the logger installed here ([`install_logger`]) takes
//! it. FMI 3.0's callback is not variadic: it is a Rust function
//! ([`super::imported3::log_message`]) that calls [`keep`] directly. Both keep the last messages
//! per instance name in a thread-local buffer: the FMU calls the logger on the thread that made
//! the call, and each thread has its own instances, so the same instance name on two threads
//! does not mix.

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
        let text = record.args().to_string();
        keep(record.target(), level_status(record.level()), &text);
    }

    fn flush(&self) {}
}

/// Keep (and with [`echo_fmu_messages`] print) a message the instance `instance` logged with
/// status `status` ("OK", "Warning", ...): the last [`KEEP_MESSAGES`] per instance name on this
/// thread. FMI's `#` escape (a literal `#` is doubled, FMI 2.0 and FMI 3.0 `2_3:156`) is undone
/// here. The FMI 2.0 messages come through the `log` crate ([`Capture`]), the FMI 3.0 ones
/// straight from the callback of [`super::imported3`].
pub(crate) fn keep(instance: &str, status: &str, text: &str) {
    let text = text.replace("##", "#");
    if ECHO.load(Ordering::Relaxed) {
        eprintln!("[{status}] {instance}: {text}");
    }
    MESSAGES.with(|m| {
        let mut m = m.borrow_mut();
        let q = m.entry(instance.to_string()).or_default();
        if q.len() == KEEP_MESSAGES {
            q.pop_front();
        }
        q.push_back(format!("[{status}] {text}"));
    });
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
