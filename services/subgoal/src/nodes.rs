//! The taught images the stage matches against and the route through them: the graph in the
//! service and the benchmark, one image in `pixelnav inspect subgoal`.

use std::collections::HashMap;

use pixelnav_graph::{Graph, node_ahead, shortest_path};

use crate::paper::Features;

/// Keypoints (x, y) and unit descriptors of one taught image, decoded.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NodeImage {
    pub points: Vec<(f64, f64)>,
    pub descriptors: Vec<f32>,
}

impl NodeImage {
    pub fn features(&self, dim: usize) -> Features<'_> {
        Features {
            points: &self.points,
            descriptors: &self.descriptors,
            dim,
        }
    }
}

/// What the stage needs of a taught route.
pub trait TaughtRoute {
    fn node_count(&self) -> usize;
    /// Length of one descriptor of the node images.
    fn descriptor_dim(&self) -> usize;
    /// The image features of `node` (< `node_count()`).
    fn node_image(&self, node: u32) -> NodeImage;
    /// Nodes from `from` to `to` inclusive, or `None` when `to` cannot be reached.
    fn path(&self, from: u32, to: u32) -> Option<Vec<u32>>;
    /// The first node of `path` at least `metres` along it (the last when it is shorter).
    fn node_ahead(&self, path: &[u32], metres: f64) -> Option<u32>;
}

impl TaughtRoute for Graph {
    fn node_count(&self) -> usize {
        self.len()
    }

    fn descriptor_dim(&self) -> usize {
        self.meta.descriptor_dim
    }

    fn node_image(&self, node: u32) -> NodeImage {
        let nf = &self.features[node as usize];
        NodeImage {
            points: nf
                .keypoints
                .iter()
                .map(|k| (k[0] as f64, k[1] as f64))
                .collect(),
            descriptors: nf.descriptors_f32(self.meta.descriptor_dim),
        }
    }

    fn path(&self, from: u32, to: u32) -> Option<Vec<u32>> {
        shortest_path(self, from as usize, to as usize)
    }

    fn node_ahead(&self, path: &[u32], metres: f64) -> Option<u32> {
        node_ahead(self, path, metres)
    }
}

/// One subgoal image, node 0, and no route beyond it.
#[derive(Debug, Clone, PartialEq)]
pub struct OneImage {
    pub image: NodeImage,
    pub dim: usize,
}

impl TaughtRoute for OneImage {
    fn node_count(&self) -> usize {
        1
    }

    fn descriptor_dim(&self) -> usize {
        self.dim
    }

    fn node_image(&self, _node: u32) -> NodeImage {
        self.image.clone()
    }

    fn path(&self, from: u32, to: u32) -> Option<Vec<u32>> {
        (from == 0 && to == 0).then(|| vec![0])
    }

    fn node_ahead(&self, path: &[u32], _metres: f64) -> Option<u32> {
        path.last().copied()
    }
}

/// Node images decoded once and kept while the robot stays near them.
#[derive(Debug, Default)]
pub struct NodeCache {
    images: HashMap<u32, NodeImage>,
}

impl NodeCache {
    /// At most this many nodes are kept: the robot moves on, and a graph's worth of decoded
    /// descriptors is large.
    const MAX_NODES: usize = 64;

    pub fn get(&mut self, route: &impl TaughtRoute, node: u32) -> &NodeImage {
        self.images
            .entry(node)
            .or_insert_with(|| route.node_image(node))
    }

    /// Empties the cache once it holds more than [`Self::MAX_NODES`].
    pub fn trim(&mut self) {
        if self.images.len() > Self::MAX_NODES {
            self.images.clear();
        }
    }
}
