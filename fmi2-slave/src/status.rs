//! The status getters (fmi2GetStatus, fmi2GetRealStatus, fmi2GetIntegerStatus,
//! fmi2GetBooleanStatus, fmi2GetStringStatus) of a synchronous FMU: what it can report, and
//! fmi2Discard for what it cannot (FMI 2.0 §2.1.3).

use crate::instance::{Instance, LogSink};
use crate::model::Model;
use crate::state::{Call, CallResult, Refused, Status, StatusKind};

impl<M: Model, L: LogSink> Instance<M, L> {
    /// The frame of the status getters: the state check, then `value` or, for a kind this
    /// function cannot report, fmi2Discard ("fmi2Discard is returned also if the slave is not
    /// able to return the required status information", FMI 2.0 §2.1.3).
    fn status_query<T>(&mut self, call: &str, kind: StatusKind, value: Option<T>) -> CallResult<T> {
        self.check_named(Call::GetStatus, call)?;
        value.ok_or_else(|| {
            let why = if matches!(kind, StatusKind::DoStepStatus | StatusKind::PendingStatus) {
                " (fmi2DoStep is synchronous and never returns fmi2Pending)"
            } else {
                ""
            };
            self.refuse(
                Refused::Discard,
                format!(
                    "{call}: {} is not available from this function{why}",
                    kind.name()
                ),
            )
        })
    }

    /// fmi2GetStatus: nothing to report for a synchronous FMU.
    pub fn status(&mut self, call: &str, kind: StatusKind) -> CallResult<Status> {
        self.status_query(call, kind, None)
    }

    /// fmi2GetRealStatus: fmi2LastSuccessfulTime.
    pub fn real_status(&mut self, kind: StatusKind) -> CallResult<f64> {
        let value = (kind == StatusKind::LastSuccessfulTime).then_some(self.snapshot.time);
        self.status_query("fmi2GetRealStatus", kind, value)
    }

    /// fmi2GetIntegerStatus: no integer status kinds exist.
    pub fn integer_status(&mut self, kind: StatusKind) -> CallResult<i32> {
        self.status_query("fmi2GetIntegerStatus", kind, None)
    }

    /// fmi2GetBooleanStatus: fmi2Terminated.
    pub fn boolean_status(&mut self, kind: StatusKind) -> CallResult<bool> {
        let value = (kind == StatusKind::Terminated).then_some(self.snapshot.terminated);
        self.status_query("fmi2GetBooleanStatus", kind, value)
    }

    /// fmi2GetStringStatus: fmi2PendingStatus only, which a synchronous FMU never has.
    pub fn string_status(&mut self, kind: StatusKind) -> CallResult<()> {
        self.status_query("fmi2GetStringStatus", kind, None)
    }
}
