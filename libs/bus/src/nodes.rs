//! Housekeeping of iceoryx2 resources: dead processes' leftovers and the services of a pipeline.

use iceoryx2::prelude::*;
use pixelnav_types::PipelineName;

use crate::BusError;

/// Removes the shared-memory resources of every dead node on this host; returns how many nodes
/// were cleaned. Safe to call at any time: live nodes are never touched.
pub fn cleanup_dead_nodes() -> Result<usize, BusError> {
    crate::quiet_iceoryx2_logs();
    let mut cleaned = 0;
    Node::<ipc::Service>::list(crate::namespace::config()?, |state| {
        if let NodeState::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            cleaned += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(|e| BusError::new("nodes", format!("cannot list nodes: {e:?}")))?;
    Ok(cleaned)
}

/// Names of the iceoryx2 services that exist for `pipeline` (a service exists while any process
/// holds it, or until its dead holders are cleaned up).
pub fn pipeline_services(pipeline: &PipelineName) -> Result<Vec<String>, BusError> {
    crate::quiet_iceoryx2_logs();
    let prefix = pipeline.service_name("");
    let mut names = Vec::new();
    ipc::Service::list(crate::namespace::config()?, |details| {
        let name = details.static_details.name().to_string();
        if name.starts_with(&prefix) {
            names.push(name);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| BusError::new(prefix.clone(), format!("cannot list services: {e:?}")))?;
    names.sort();
    names.dedup();
    Ok(names)
}
