//! How far the localizer's estimate was behind the robot, read off an episode's navigation record
//! against the taught path: the number that showed the paper's motion model falling metres behind
//! along corridors of similar views.

use pixelnav_sim::episode::EpisodeResult;
use pixelnav_sim::render::Pose;

use crate::{EvalError, PreparedSpace};

/// What a space's runs are measured against: the graph's node frames and the taught path.
#[derive(Debug, Clone)]
pub struct LagReference {
    node_frames: Vec<u32>,
    taught: Vec<Pose>,
}

impl LagReference {
    pub fn of(space: &PreparedSpace) -> Result<LagReference, EvalError> {
        let node_frames = pixelnav_graph::Graph::load(&space.graph)?
            .nodes
            .iter()
            .map(|n| n.frame)
            .collect();
        let truth = space.teach.join("truth.csv");
        let taught = pixelnav_sim::teach::read_truth(&truth).map_err(|reason| EvalError::Data {
            path: truth,
            reason: reason.to_string(),
        })?;
        Ok(LagReference {
            node_frames,
            taught,
        })
    }

    /// The run's lag, 90th percentile; none without localized samples.
    pub fn p90_m(&self, r: &EpisodeResult) -> Option<f64> {
        quantile(&lag_m(r, &self.node_frames, &self.taught), 0.9)
    }
}

/// For each navigation sample with a localized node: the distance along the taught path from
/// that node's frame to the taught frame nearest the robot's true position then, metres
/// (positive: the estimate is behind). `node_frames[i]` is node i's frame in `taught`.
pub fn lag_m(r: &EpisodeResult, node_frames: &[u32], taught: &[Pose]) -> Vec<f64> {
    if taught.is_empty() || r.path.is_empty() {
        return Vec::new();
    }
    let mut along = vec![0.0; taught.len()];
    for i in 1..taught.len() {
        along[i] =
            along[i - 1] + (taught[i].x - taught[i - 1].x).hypot(taught[i].y - taught[i - 1].y);
    }
    r.navigation
        .iter()
        .filter_map(|n| {
            let frame =
                (*node_frames.get(n.localized_node? as usize)? as usize).min(taught.len() - 1);
            // The path sample at (or just after) the navigation sample's time.
            let i = r
                .path
                .partition_point(|p| p[0] < n.t - 1e-6)
                .min(r.path.len() - 1);
            let (x, y) = (r.path[i][1], r.path[i][2]);
            let nearest = (0..taught.len()).min_by(|a, b| {
                let d = |k: usize| (taught[k].x - x).hypot(taught[k].y - y);
                d(*a).total_cmp(&d(*b))
            })?;
            Some(along[nearest] - along[frame])
        })
        .collect()
}

/// The `q` quantile (0..=1) of `values`, nearest rank; None when empty.
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[((v.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize])
}

#[cfg(test)]
mod tests {
    use super::*;
    use pixelnav_sim::episode::NavigationSample;

    #[test]
    fn lag_is_the_distance_along_the_taught_path_from_the_estimate_to_the_robot() {
        // Taught: a straight line, one frame every 0.1 m; nodes every 5th frame.
        let taught: Vec<Pose> = (0..100)
            .map(|i| Pose::new(i as f64 * 0.1, 0.0, 0.0))
            .collect();
        let node_frames: Vec<u32> = (0..20).map(|i| i * 5).collect();
        let sample = |t: f64, node: u32| NavigationSample {
            t,
            localized_node: Some(node),
            ..NavigationSample::default()
        };
        let r = EpisodeResult {
            // The robot 0.3 m beside the route, at x = 2.0 then 4.0.
            path: vec![[0.2, 2.0, 0.3, 0.0], [0.4, 4.0, 0.3, 0.0]],
            navigation: vec![
                sample(0.2, 4),
                sample(0.4, 10),
                NavigationSample {
                    localized_node: None,
                    ..sample(0.4, 0)
                },
            ],
            ..EpisodeResult::empty("w", None)
        };
        let lag = lag_m(&r, &node_frames, &taught);
        assert_eq!(lag.len(), 2, "samples without a node are skipped");
        assert!(
            (lag[0] - 0.0).abs() < 1e-9,
            "node 4 is frame 20, x = 2.0: {lag:?}"
        );
        assert!(
            (lag[1] - -1.0).abs() < 1e-9,
            "node 10 is 1 m ahead of x = 4.0: {lag:?}"
        );
        assert_eq!(quantile(&[3.0, 1.0, 2.0], 0.5), Some(2.0));
        assert_eq!(quantile(&[], 0.9), None);
    }
}
