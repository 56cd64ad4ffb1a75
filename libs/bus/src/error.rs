/// A bus failure, always naming the service it concerns.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("service '{service}': {reason}")]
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
