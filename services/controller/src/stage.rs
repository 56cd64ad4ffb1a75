//! The controller stage without its transport: the freshest subgoal pixel and the odometry's
//! placements are remembered, and every mask becomes one velocity command.

use pixelnav_config::RobotConfig;
use pixelnav_types::{
    Command, MaskHeader, Odometry, PlacedWatch, Stage, SubgoalPixel, monotonic_ns,
};

use crate::{ControllerConfig, PlanInput, Planner};

pub struct ControllerStage {
    planner: Planner,
    placed: PlacedWatch,
    last_subgoal: Option<SubgoalPixel>,
    /// The last command sent: the planner's warm start.
    previous: (f32, f32),
    timeout_ns: u64,
    max_age_ns: u64,
    control_period_s: f64,
}

impl ControllerStage {
    pub fn new(cfg: ControllerConfig, robot: &RobotConfig) -> anyhow::Result<ControllerStage> {
        Ok(ControllerStage {
            planner: Planner::for_robot(cfg, robot)?,
            placed: PlacedWatch::new(),
            last_subgoal: None,
            previous: (0.0, 0.0),
            timeout_ns: robot.command_timeout().as_nanos() as u64,
            max_age_ns: (cfg.behaviour.subgoal_max_age_s * 1e9) as u64,
            control_period_s: robot.control_period_s,
        })
    }

    pub fn on_subgoal_pixel(&mut self, subgoal: &SubgoalPixel) {
        self.last_subgoal = Some(*subgoal);
    }

    /// The controller does not wait for odometry: it only learns that the robot was placed by
    /// hand, and then forgets its obstacle memory and warm start.
    pub fn on_odometry(&mut self, odometry: &Odometry) {
        if self.placed.placed(odometry) {
            self.planner.placed();
            self.previous = (0.0, 0.0);
        }
    }

    /// Plans on `mask` (received at `received_ns`) toward the freshest subgoal pixel; the command
    /// is valid for the robot's command timeout.
    pub fn on_mask(&mut self, header: &MaskHeader, mask: &[u8], received_ns: u64) -> Command {
        let capture_ns = header.trace.capture_ns;
        let fresh = self.last_subgoal.filter(|s| {
            s.valid
                && !s.goal_reached
                && capture_ns.saturating_sub(s.trace.capture_ns) <= self.max_age_ns
        });
        let goal_reached = self.last_subgoal.is_some_and(|s| s.goal_reached);
        let (v0, w0) = self.previous;
        let plan = self.planner.plan(&PlanInput {
            mask,
            width: header.width as usize,
            height: header.height as usize,
            subgoal_px: fresh.map(|s| (s.u, s.v)),
            v0,
            w0,
            seed: header.trace.frame_id,
        });
        let (v, w) = if goal_reached {
            (0.0, 0.0)
        } else {
            (plan.v, plan.w)
        };
        let now = monotonic_ns();
        self.previous = (v, w);
        self.planner.advance(self.control_period_s, v, w);
        Command {
            trace: header.trace.derive(Stage::Controller, received_ns, now),
            v,
            w,
            issued_ns: now,
            deadline_ns: now + self.timeout_ns,
            idle: plan.idle || goal_reached,
            goal_reached,
            _reserved: [0; 6],
        }
    }

    /// The command that leaves the base stopped when the controller exits, with the pipeline's
    /// deadline.
    pub fn stop_command(&self) -> Command {
        let now = monotonic_ns();
        Command {
            issued_ns: now,
            deadline_ns: now + self.timeout_ns,
            idle: true,
            ..Command::default()
        }
    }
}
