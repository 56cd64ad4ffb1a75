//! The expert route: a polyline with arc length, and pure pursuit along it (the route-following
//! baseline and the simulated teach run).

use crate::plane::{Vec2, nearest_on_segment};
use crate::pose::Pose;

/// The expert route: a polyline from start to goal.
#[derive(Debug, Clone)]
pub struct Route {
    pub points: Vec<Vec2>,
    /// Arc length at each point.
    pub cumulative: Vec<f64>,
    pub goal_radius_m: f64,
}

/// Where a point lies relative to the route.
#[derive(Debug, Clone, Copy)]
pub struct RouteProjection {
    /// Arc length of the nearest route point.
    pub s: f64,
    pub distance: f64,
    pub point: Vec2,
    pub heading: f64,
}

impl Route {
    pub fn new(points: Vec<Vec2>, goal_radius_m: f64) -> Route {
        let mut cumulative = vec![0.0];
        for w in points.windows(2) {
            let last = *cumulative.last().expect("non-empty");
            cumulative.push(last + w[1].minus(w[0]).norm());
        }
        Route {
            points,
            cumulative,
            goal_radius_m,
        }
    }

    pub fn length(&self) -> f64 {
        *self.cumulative.last().expect("a route has points")
    }

    pub fn start(&self) -> (Vec2, f64) {
        self.at(0.0)
    }

    pub fn goal(&self) -> Vec2 {
        *self.points.last().expect("a route has points")
    }

    /// Position and heading at arc length `s` (clamped to the route).
    pub fn at(&self, s: f64) -> (Vec2, f64) {
        let s = s.clamp(0.0, self.length());
        let i = match self.cumulative.iter().position(|c| *c >= s) {
            Some(0) | None => 1.min(self.points.len() - 1),
            Some(i) => i,
        };
        let (a, b) = (self.points[i - 1], self.points[i]);
        let seg = self.cumulative[i] - self.cumulative[i - 1];
        let t = if seg > 0.0 {
            (s - self.cumulative[i - 1]) / seg
        } else {
            0.0
        };
        let d = b.minus(a);
        (a.plus(d.scale(t)), d.y.atan2(d.x))
    }

    pub fn project(&self, p: Vec2) -> RouteProjection {
        let mut best = RouteProjection {
            s: 0.0,
            distance: f64::INFINITY,
            point: self.points[0],
            heading: 0.0,
        };
        for i in 1..self.points.len() {
            let (a, b) = (self.points[i - 1], self.points[i]);
            let ab = b.minus(a);
            let (q, t) = nearest_on_segment(p, a, b);
            let d = p.minus(q).norm();
            if d < best.distance {
                best = RouteProjection {
                    s: self.cumulative[i - 1] + t * ab.norm(),
                    distance: d,
                    point: q,
                    heading: ab.y.atan2(ab.x),
                };
            }
        }
        best
    }
}

/// Pure pursuit along the route: the velocities that steer toward a point `lookahead` ahead.
pub fn pure_pursuit(
    route: &Route,
    pose: Pose,
    lookahead: f64,
    v_max: f64,
    w_max: f64,
) -> (f64, f64) {
    let proj = route.project(pose.position());
    let (target, _) = route.at(proj.s + lookahead);
    let local = pose.to_local(target);
    let dist = local.norm().max(1e-6);
    let curvature = 2.0 * local.y / (dist * dist);
    let heading_err = local.y.atan2(local.x);
    // Slow down in turns and when the target is behind.
    let v = (v_max * (1.0 - heading_err.abs() / std::f64::consts::FRAC_PI_2)).clamp(0.05, v_max);
    let w = (v * curvature).clamp(-w_max, w_max);
    if heading_err.abs() > std::f64::consts::FRAC_PI_2 {
        return (0.0, w_max * heading_err.signum());
    }
    (v, w)
}
