use std::fmt;

/// A bus failure, always naming the service it concerns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BusError {
    pub service: String,
    pub reason: String,
}

impl BusError {
    pub fn new(service: impl Into<String>, reason: impl Into<String>) -> BusError {
        BusError {
            service: service.into(),
            reason: reason.into(),
        }
    }
}

impl fmt::Display for BusError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "service '{}': {}", self.service, self.reason)
    }
}

impl std::error::Error for BusError {}
