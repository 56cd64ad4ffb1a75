//! The low-level planner of the paper (section 3.5) and the `controller` service.
//!
//! The cost is split into terms the way nav2's MPPI splits its critics: the subgoal term and the
//! control term are evaluated in the vectorised rollout ([`mppi`]), the obstacle term reads a grid
//! precomputed from the mask ([`obstacles`]). [`Planner`] turns one mask and one subgoal pixel into
//! one command.

pub mod contours;
pub mod fastmath;
pub mod mppi;
pub mod obstacles;
pub mod savgol;
pub mod service;

use pixelnav_camera::GroundCamera;
use pixelnav_config::Limits;
use serde::{Deserialize, Serialize};

use crate::mppi::{CostWeights, Mppi, MppiConfig, Problem, Solution};
use crate::obstacles::{ObstacleGrid, ObstaclePoints, ObstacleSampling, sample_obstacle_points};

/// The `[controller]` section of the method configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    pub mppi: MppiConfig,
    pub cost: CostWeights,
    pub obstacles: ObstacleSampling,
    pub grid: GridConfig,
    pub behaviour: Behaviour,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridConfig {
    /// Cell size of the precomputed obstacle-count grid, metres.
    pub cell_m: f64,
}

impl Default for GridConfig {
    fn default() -> Self {
        GridConfig { cell_m: 0.05 }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Behaviour {
    /// A subgoal pixel older than this (capture time, relative to the mask's) is not used.
    pub subgoal_max_age_s: f64,
}

impl Default for Behaviour {
    fn default() -> Self {
        Behaviour {
            subgoal_max_age_s: 3.0,
        }
    }
}

/// One control step's input.
pub struct PlanInput<'a> {
    /// Binary traversability mask (1 = safe), `width * height`.
    pub mask: &'a [u8],
    pub width: usize,
    pub height: usize,
    /// Subgoal pixel in camera image coordinates (with distortion); `None` = no subgoal.
    pub subgoal_px: Option<(f32, f32)>,
    pub v0: f32,
    pub w0: f32,
    /// Seeds the random choice of contour points.
    pub seed: u64,
}

/// One control step's output, with what was used to compute it.
pub struct Plan {
    pub v: f32,
    pub w: f32,
    pub idle: bool,
    pub obstacles: ObstaclePoints,
    pub solution: Solution,
}

pub struct Planner {
    cfg: ControllerConfig,
    camera: GroundCamera,
    ideal: GroundCamera,
    limits: Limits,
    mppi: Mppi,
    last_grid: Option<ObstacleGrid>,
}

impl Planner {
    pub fn new(
        cfg: ControllerConfig,
        camera: GroundCamera,
        limits: Limits,
    ) -> Result<Planner, String> {
        if !(cfg.cost.r_safe_m.is_finite() && cfg.cost.r_safe_m > 0.0) {
            return Err(format!(
                "controller.cost.r_safe_m: must be positive, got {}",
                cfg.cost.r_safe_m
            ));
        }
        if !(cfg.grid.cell_m > 0.0 && cfg.grid.cell_m <= 0.5) {
            return Err("controller.grid.cell_m: must be in (0, 0.5] metres".into());
        }
        let mut ideal = camera;
        ideal.intrinsics.distortion = [0.0; 5];
        Ok(Planner {
            mppi: Mppi::new(cfg.mppi)?,
            cfg,
            camera,
            ideal,
            limits,
            last_grid: None,
        })
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    pub fn mppi(&self) -> &Mppi {
        &self.mppi
    }

    pub fn grid(&self) -> Option<&ObstacleGrid> {
        self.last_grid.as_ref()
    }

    /// How far a rollout can get: the grid must cover it.
    fn reach(&self) -> f32 {
        let m = &self.cfg.mppi;
        ((self.limits.v_max * m.dt_s * m.horizon as f64) + self.cfg.cost.r_safe_m + 0.5).min(20.0)
            as f32
    }

    /// The weighted obstacle terms of the cost on a grid around the robot.
    pub fn obstacle_grid(&self, ground: &[(f32, f32)]) -> ObstacleGrid {
        let c = &self.cfg.cost;
        ObstacleGrid::build(
            ground,
            &[
                (c.r_safe_m as f32, c.w_obst as f32),
                (c.r_collision_m as f32, c.w_collision as f32),
            ],
            self.reach(),
            self.cfg.grid.cell_m as f32,
        )
    }

    /// Prepares the next control step's warm start after `elapsed_s`.
    pub fn advance(&mut self, elapsed_s: f64) {
        self.mppi.shift(elapsed_s);
    }

    pub fn plan(&mut self, input: &PlanInput) -> Plan {
        let obstacles = sample_obstacle_points(
            input.mask,
            input.width,
            input.height,
            &self.camera,
            &self.cfg.obstacles,
            input.seed,
        );
        let grid = self.obstacle_grid(&obstacles.ground);
        let subgoal = input.subgoal_px.map(|(u, v)| {
            let (x, y) = self.camera.intrinsics.undistort_pixel(u as f64, v as f64);
            (x as f32, y as f32)
        });
        let problem = Problem {
            camera: &self.ideal,
            subgoal_px: subgoal,
            obstacles: &grid,
            weights: &self.cfg.cost,
            limits: &self.limits,
            v0: input.v0,
            w0: input.w0,
        };
        let solution = self.mppi.solve(&problem);
        self.last_grid = Some(grid);
        let idle = subgoal.is_none() || (solution.v.abs() < 0.02 && solution.w.abs() < 0.05);
        let (v, w) = if subgoal.is_none() {
            (0.0, 0.0)
        } else {
            (solution.v, solution.w)
        };
        Plan {
            v,
            w,
            idle,
            obstacles,
            solution,
        }
    }
}
