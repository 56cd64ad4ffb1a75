//! The world's 2-D primitives, from the shared geometry library (this path stays for the
//! command's and the tests' imports).

pub use pixelnav_geometry::plane::{
    Vec2, point_in_polygon, point_segment_distance, ray_circle, ray_segment, wrap_angle,
};
