//! The log sink the tests that read only the messages share: every message kept, in order.

use std::cell::RefCell;

use fmi3_slave::{LogSink, Status};

#[derive(Default)]
pub struct Sink(pub RefCell<Vec<String>>);

impl LogSink for Sink {
    fn log(&self, _: Status, _: &str, message: &str) {
        self.0.borrow_mut().push(message.to_string());
    }
}

impl Sink {
    /// The last message logged, or "" if none.
    pub fn last(&self) -> String {
        self.0.borrow().last().cloned().unwrap_or_default()
    }
}
