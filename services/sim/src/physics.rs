//! The unicycle base: commanded velocities pass through velocity and acceleration limits, the
//! pose integrates exactly along the arc, and the disk footprint stops at the first contact.

use pixelnav_config::Limits;

use crate::world::World;
use pixelnav_geometry::{Pose, Unicycle};

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseState {
    pub pose: Pose,
    /// Executed velocities.
    pub v: f64,
    pub w: f64,
}

/// What one physics step did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOutcome {
    /// The object the footprint touches after the step, if any.
    pub contact: Option<u32>,
    /// True when that contact began in this step (one collision event).
    pub new_contact: bool,
}

/// Velocities the base executes after `dt` when commanded (`v_cmd`, `w_cmd`).
pub fn limit(limits: &Limits, v: f64, w: f64, v_cmd: f64, w_cmd: f64, dt: f64) -> (f64, f64) {
    let v_target = v_cmd.clamp(limits.v_min.min(0.0).max(-limits.v_max), limits.v_max);
    let v_target = v_target.max(limits.v_min.min(v_target));
    let w_target = w_cmd.clamp(-limits.w_max, limits.w_max);
    let dv = (v_target - v).clamp(-limits.a_max * dt, limits.a_max * dt);
    let dw = (w_target - w).clamp(-limits.alpha_max * dt, limits.alpha_max * dt);
    (v + dv, w + dw)
}

pub struct Physics {
    pub radius_m: f64,
    pub limits: Limits,
    in_contact: Option<u32>,
}

/// Sub-steps per physics step, so the base stops close to the surface it hits.
const SUBSTEPS: usize = 8;

impl Physics {
    pub fn new(radius_m: f64, limits: Limits) -> Physics {
        Physics {
            radius_m,
            limits,
            in_contact: None,
        }
    }

    /// Forgets the current contact (after the robot was moved by hand).
    pub fn reset_contact(&mut self) {
        self.in_contact = None;
    }

    pub fn step(
        &mut self,
        world: &World,
        s: &mut BaseState,
        v_cmd: f64,
        w_cmd: f64,
        dt: f64,
    ) -> StepOutcome {
        let (v, w) = limit(&self.limits, s.v, s.w, v_cmd, w_cmd, dt);
        s.v = v;
        s.w = w;
        let h = dt / SUBSTEPS as f64;
        let mut contact = None;
        for _ in 0..SUBSTEPS {
            let next = Unicycle::arc(s.pose, v, w, h);
            if let Some(obj) = world.collides(next.position(), self.radius_m) {
                // Turning in place while touching is allowed; moving into the surface is not.
                let rotated = Pose::new(s.pose.x, s.pose.y, next.theta);
                s.pose = rotated;
                s.v = 0.0;
                contact = Some(obj);
                break;
            }
            s.pose = next;
        }
        if contact.is_none() {
            contact = world.collides(s.pose.position(), self.radius_m + 1e-3);
        }
        let new_contact = contact.is_some() && contact != self.in_contact;
        self.in_contact = contact;
        StepOutcome {
            contact,
            new_contact,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CORRIDOR: &str = include_str!("../testdata/corridor-with-box.toml");

    #[test]
    fn limits_bound_speed_and_acceleration() {
        let l = Limits::default();
        let (v, w) = limit(&l, 0.0, 0.0, 10.0, -10.0, 0.1);
        assert!((v - l.a_max * 0.1).abs() < 1e-12);
        assert!((w + l.alpha_max * 0.1).abs() < 1e-12);
        let (mut v, mut w) = (0.0, 0.0);
        for _ in 0..100 {
            (v, w) = limit(&l, v, w, 10.0, 10.0, 0.1);
        }
        assert!((v - l.v_max).abs() < 1e-12 && (w - l.w_max).abs() < 1e-12);
        let (v, _) = limit(&l, 0.0, 0.0, -1.0, 0.0, 0.1);
        assert_eq!(v, 0.0, "no reversing when v_min = 0");
    }

    #[test]
    fn driving_into_a_box_stops_at_contact_and_counts_one_collision() {
        let world = World::parse("c", CORRIDOR).unwrap();
        let mut phys = Physics::new(0.3, Limits::default());
        let mut s = BaseState::default();
        let mut events = 0;
        let mut touching = None;
        for _ in 0..300 {
            let o = phys.step(&world, &mut s, 0.5, 0.0, 0.1);
            events += o.new_contact as u32;
            touching = o.contact.or(touching);
        }
        assert_eq!(events, 1);
        assert_eq!(touching, Some(2));
        // The box face is at x = 4.5; the disk stops within a sub-step of touching it.
        assert!(s.pose.x < 4.2 && s.pose.x > 4.1, "x = {}", s.pose.x);
    }
}
