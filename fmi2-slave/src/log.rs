//! Logging of an instance: the sink, the standard categories, fmi2SetDebugLogging, the
//! messages of refused calls, the model's events and the call log (logCalls, FMI2_LOG_CALLS).

use crate::instance::Instance;
use crate::model::{EventLog, Model};
use crate::state::{Call, CallResult, Status};

/// Messages go to a sink: the C logger callback in an FMU, a vector in tests.
pub trait LogSink {
    fn log(&self, status: Status, category: &str, message: &str);
}

/// Log categories declared by every FMU of this layer.
pub const STANDARD_LOG_CATEGORIES: &[(&str, &str)] = &[
    (
        "logEvents",
        "Cycle resets and other events, with their time",
    ),
    ("logStatusWarning", "Calls that returned fmi2Warning"),
    (
        "logStatusDiscard",
        "Calls that returned fmi2Discard: the physics left its valid domain",
    ),
    (
        "logStatusError",
        "Calls that returned fmi2Error: illegal calls and bad arguments, with the reason",
    ),
    ("logStatusFatal", "Calls that returned fmi2Fatal"),
    (
        "logCalls",
        "Every FMI call with its arguments and the status it returned; off unless named in \
         fmi2SetDebugLogging (alone or through logAll) or FMI2_LOG_CALLS is set in the environment",
    ),
    ("logAll", "Every message"),
];

/// Where the calls are logged when `FMI2_LOG_CALLS` is set: `1` (or `logger`) sends them to
/// the logger (category logCalls), any other value is a file they are appended to. A prefix
/// `warning:`, `discard:` or `error:` before the file logs only the calls that returned that
/// status or worse (e.g. `FMI2_LOG_CALLS=warning:/tmp/calls.log` to check a long run for
/// problems without a line per call).
pub const LOG_CALLS_VARIABLE: &str = "FMI2_LOG_CALLS";

/// The call log of an instance.
pub(crate) enum CallLog {
    Off,
    Logger,
    /// The file and the least severe status logged.
    File(std::sync::Mutex<std::fs::File>, Status),
}

impl CallLog {
    pub(crate) fn from_environment() -> CallLog {
        let Ok(v) = std::env::var(LOG_CALLS_VARIABLE) else {
            return CallLog::Off;
        };
        if v == "1" || v == "logger" {
            return CallLog::Logger;
        }
        let (least, file) = match v.split_once(':') {
            Some(("warning", f)) => (Status::Warning, f),
            Some(("discard", f)) => (Status::Discard, f),
            Some(("error", f)) => (Status::Error, f),
            _ => (Status::Ok, v.as_str()),
        };
        if file.is_empty() || file == "0" {
            return CallLog::Off;
        }
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(file)
            .map(|f| CallLog::File(std::sync::Mutex::new(f), least))
            .unwrap_or(CallLog::Off)
    }
}

pub(crate) struct Events<'a, L: LogSink> {
    pub(crate) sink: &'a L,
    pub(crate) enabled: bool,
    pub(crate) model: &'static str,
}

impl<L: LogSink> EventLog for Events<'_, L> {
    fn events_enabled(&self) -> bool {
        self.enabled
    }
    fn event(&self, message: &str) {
        if self.enabled {
            self.sink.log(Status::Ok, "logEvents", message);
        }
    }
    fn warning(&self, message: &str) {
        self.sink.log(
            Status::Warning,
            "logStatusWarning",
            &format!("[{}] fmi2DoStep: {message}", self.model),
        );
    }
}

impl<M: Model, L: LogSink> Instance<M, L> {
    pub(crate) fn category_enabled(&self, category: &str) -> bool {
        self.logging_on
            && self
                .categories
                .iter()
                .zip(&self.enabled)
                .any(|(c, &e)| e && (*c == category || *c == "logAll"))
    }

    /// Log a message of a status other than OK (always delivered: refusals are never silent).
    pub(crate) fn log_status(&self, status: Status, message: &str) {
        let category = match status {
            Status::Warning => "logStatusWarning",
            Status::Discard => "logStatusDiscard",
            Status::Fatal => "logStatusFatal",
            _ => "logStatusError",
        };
        self.sink.log(
            status,
            category,
            &format!("[{}] {message}", M::INFO.model_identifier),
        );
    }

    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> CallResult {
        self.check(Call::SetDebugLogging)?;
        for c in categories {
            if !self.categories.contains(c) {
                return Err(self.error(format!(
                    "fmi2SetDebugLogging: unknown log category '{c}' (declared: {})",
                    self.categories.join(", ")
                )));
            }
        }
        self.logging_on = on;
        for (c, e) in self.categories.iter().zip(self.enabled.iter_mut()) {
            *e = categories.is_empty() || categories.contains(c);
        }
        self.log_events = self.category_enabled("logEvents");
        // The calls only when asked for by name (every call is a message: not by default).
        if !matches!(self.calls, CallLog::File(..)) {
            let named = categories
                .iter()
                .any(|c| *c == "logCalls" || *c == "logAll");
            self.calls = if on && named {
                CallLog::Logger
            } else {
                CallLog::Off
            };
        }
        Ok(())
    }

    /// Whether a call that returned `status` is logged (the C ABI then describes it).
    #[inline]
    pub fn logs_call(&self, status: Status) -> bool {
        match self.calls {
            CallLog::Off => false,
            CallLog::Logger => true,
            CallLog::File(_, least) => status as i32 >= least as i32,
        }
    }

    /// Log one call: its description and the status it returned (and the reason, if it was
    /// refused).
    pub fn log_call(&mut self, call: &str, status: Status) {
        let reason = self.refusal.take().filter(|_| status != Status::Ok);
        let status = match reason {
            Some(r) => format!("{}: {r}", crate::state::status_name(status)),
            None => crate::state::status_name(status).to_string(),
        };
        match &self.calls {
            CallLog::Off => {}
            CallLog::Logger => {
                self.sink
                    .log(Status::Ok, "logCalls", &format!("{call} -> {status}"))
            }
            CallLog::File(f, _) => {
                use std::io::Write;
                if let Ok(mut f) = f.lock() {
                    let _ = writeln!(
                        f,
                        "{} {}: {call} -> {status}",
                        M::INFO.model_identifier,
                        self.instance_name
                    );
                }
            }
        }
    }
}
