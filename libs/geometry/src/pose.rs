//! The robot base on the ground: its pose, and the unicycle model that moves it (the paper's
//! eq. 4).

use crate::plane::{Vec2, wrap_angle};

/// Pose of the robot base on the ground: position (m) and heading (rad, counter-clockwise). The
/// position is the base's rotation centre, the origin of the robot frame (x forward, y left) in
/// which the camera model places ground points.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl Pose {
    pub fn new(x: f64, y: f64, theta: f64) -> Pose {
        Pose { x, y, theta }
    }

    pub fn position(&self) -> Vec2 {
        Vec2::new(self.x, self.y)
    }

    /// A point given in this pose's frame (x forward, y left), in the world frame.
    pub fn to_world(&self, local: Vec2) -> Vec2 {
        self.position().plus(local.rotate(self.theta))
    }

    /// A world point in this pose's frame.
    pub fn to_local(&self, world: Vec2) -> Vec2 {
        world.minus(self.position()).rotate(-self.theta)
    }
}

/// The unicycle model: forward speed `v` (m/s) along the heading, turn rate `w` (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Unicycle;

impl Unicycle {
    /// One step of the paper's eq. 4 (explicit Euler):
    ///
    /// ```text
    /// x_{k+1} = x_k + v cos(theta_k) dt,  y_{k+1} = y_k + v sin(theta_k) dt,
    /// theta_{k+1} = theta_k + w dt
    /// ```
    ///
    /// The position moves along the current heading, then the heading turns (not wrapped: a
    /// rollout's heading only enters through sin and cos). MPPI's rollouts use it; the fused
    /// kernel's inline copy is pinned to it by a test in the controller.
    pub fn step(pose: Pose, v: f64, w: f64, dt: f64) -> Pose {
        let (s, c) = pose.theta.sin_cos();
        Pose::new(
            pose.x + v * c * dt,
            pose.y + v * s * dt,
            pose.theta + w * dt,
        )
    }

    /// Exact integration of constant (v, w) over `dt`, along the arc, the heading wrapped to
    /// (-pi, pi]: the simulator's base.
    pub fn arc(pose: Pose, v: f64, w: f64, dt: f64) -> Pose {
        let (x, y, th) = if w.abs() < 1e-9 {
            (
                pose.x + v * dt * pose.theta.cos(),
                pose.y + v * dt * pose.theta.sin(),
                pose.theta,
            )
        } else {
            let th2 = pose.theta + w * dt;
            (
                pose.x + v / w * (th2.sin() - pose.theta.sin()),
                pose.y - v / w * (th2.cos() - pose.theta.cos()),
                th2,
            )
        };
        Pose::new(x, y, wrap_angle(th))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_integration_closes_a_circle() {
        let mut p = Pose::default();
        for _ in 0..100 {
            p = Unicycle::arc(p, 1.0, std::f64::consts::TAU / 10.0, 0.1);
        }
        assert!(p.x.abs() < 1e-9 && p.y.abs() < 1e-9);
    }

    #[test]
    fn euler_step_moves_along_the_old_heading_then_turns() {
        let p = Unicycle::step(
            Pose::new(1.0, 2.0, std::f64::consts::FRAC_PI_2),
            0.5,
            1.0,
            0.2,
        );
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 2.1).abs() < 1e-12);
        assert!((p.theta - (std::f64::consts::FRAC_PI_2 + 0.2)).abs() < 1e-12);
        // Small steps converge to the exact arc.
        let (mut e, mut a) = (Pose::default(), Pose::default());
        for _ in 0..1000 {
            e = Unicycle::step(e, 0.5, 0.8, 0.001);
        }
        a = Unicycle::arc(a, 0.5, 0.8, 1.0);
        assert!((e.x - a.x).abs() < 1e-3 && (e.y - a.y).abs() < 1e-3);
    }

    #[test]
    fn frames_round_trip() {
        let p = Pose::new(1.0, -2.0, 0.7);
        let q = Vec2::new(0.3, 0.4);
        let back = p.to_local(p.to_world(q));
        assert!((back.x - q.x).abs() < 1e-12 && (back.y - q.y).abs() < 1e-12);
    }
}
