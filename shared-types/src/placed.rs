//! "The robot was placed by hand": the one way a service notices an operator's intervention.

use crate::Odometry;

/// Watches the `placed` counter of [`Odometry`]: when it changes, the robot was carried, so the
/// motion since the last message is not in the pose and whatever a stage remembers of its
/// surroundings (the controller's obstacle memory and warm start, the localizer's belief, the
/// subgoal stage's held angle and fallback nodes) is about another place.
///
/// The count starts at zero, the value of a run nobody has touched: a service (re)started after
/// an intervention sees one change on its first odometry message, which costs nothing as it
/// remembers nothing yet. Usage, in the service's odometry drain:
///
/// ```
/// # use pixelnav_types::{Odometry, PlacedWatch};
/// let mut watch = PlacedWatch::new();
/// let carried = Odometry { placed: 1, ..Odometry::default() };
/// assert!(!watch.placed(&Odometry::default()));
/// assert!(watch.placed(&carried)); // forget the surroundings here
/// assert!(!watch.placed(&carried));
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlacedWatch {
    seen: u32,
}

impl PlacedWatch {
    pub fn new() -> PlacedWatch {
        PlacedWatch::default()
    }

    /// Whether `odometry` reports a placement this watch has not seen yet (and remembers it).
    pub fn placed(&mut self, odometry: &Odometry) -> bool {
        let changed = odometry.placed != self.seen;
        self.seen = odometry.placed;
        changed
    }

    /// Placements seen so far.
    pub fn count(&self) -> u32 {
        self.seen
    }
}
