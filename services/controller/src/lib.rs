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
    /// Not in the paper (0 = off; the paper has no temporal context): obstacle points that left
    /// the field of view are remembered this long, moved with the robot's own motion, for the
    /// near-field collision term. An obstacle at the robot's side or right under the camera
    /// (closer than the image's bottom row reaches) still counts.
    pub obstacle_memory_s: f64,
}

impl Default for Behaviour {
    fn default() -> Self {
        Behaviour {
            subgoal_max_age_s: 3.0,
            obstacle_memory_s: 0.0,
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
    /// Remembered obstacle points in the current robot frame, with their age in seconds.
    memory: Vec<(f32, f32, f32)>,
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
            memory: Vec::new(),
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

    /// The weighted obstacle terms of the cost on a grid around the robot: the paper's count of
    /// sampled points within r_safe, plus (if enabled) the count of all contour points within
    /// r_collision.
    pub fn obstacle_grid(&self, points: &ObstaclePoints) -> ObstacleGrid {
        let c = &self.cfg.cost;
        let (reach, cell) = (self.reach(), self.cfg.grid.cell_m as f32);
        let mut grid = ObstacleGrid::build(
            &points.ground,
            &[(c.r_safe_m as f32, c.w_obst as f32)],
            reach,
            cell,
        );
        if c.w_collision != 0.0 {
            let near = ObstacleGrid::build(
                &points.dense_ground,
                &[(c.r_collision_m as f32, c.w_collision as f32)],
                reach,
                cell,
            );
            grid.values
                .iter_mut()
                .zip(&near.values)
                .for_each(|(a, b)| *a += b);
        }
        grid
    }

    /// Prepares the next control step: shifts the warm start by `elapsed_s` and moves the
    /// remembered obstacles by the motion (v, w) the base made meanwhile.
    pub fn advance(&mut self, elapsed_s: f64, v: f32, w: f32) {
        self.mppi.shift(elapsed_s);
        let dt = elapsed_s as f32;
        let (dth, dx) = (w * dt, v * dt);
        let (s, c) = dth.sin_cos();
        let keep = self.cfg.behaviour.obstacle_memory_s as f32;
        self.memory.retain_mut(|p| {
            // The old frame's point in the new frame: translate along the old heading, then turn.
            let (x, y) = (p.0 - dx * (dth / 2.0).cos(), p.1 - dx * (dth / 2.0).sin());
            *p = (c * x + s * y, -s * x + c * y, p.2 + dt);
            p.2 <= keep
        });
    }

    /// Whether a ground point in the robot frame is seen by the camera (in front of the image's
    /// bottom row and inside the horizontal field of view).
    fn in_view(&self, x: f32, y: f32) -> bool {
        let k = &self.camera.intrinsics;
        let depth = x as f64 - self.camera.forward_offset_m;
        if depth <= 0.0 {
            return false;
        }
        let v = k.cy + k.fy * self.camera.height_m / depth;
        let u = k.cx - k.fx * y as f64 / depth;
        v < k.height as f64 - 1.0 && u > 0.0 && u < k.width as f64 - 1.0
    }

    pub fn plan(&mut self, input: &PlanInput) -> Plan {
        let mut obstacles = sample_obstacle_points(
            input.mask,
            input.width,
            input.height,
            &self.camera,
            &self.cfg.obstacles,
            input.seed,
        );
        if self.cfg.behaviour.obstacle_memory_s > 0.0 {
            // What the camera sees now replaces the memory inside the field of view; outside
            // it, remembered points stand in for what the camera cannot see.
            let fresh: Vec<(f32, f32, f32)> = obstacles
                .dense_ground
                .iter()
                .map(|p| (p.0, p.1, 0.0))
                .collect();
            let remembered: Vec<(f32, f32, f32)> = self
                .memory
                .iter()
                .copied()
                .filter(|p| !self.in_view(p.0, p.1))
                .collect();
            obstacles
                .dense_ground
                .extend(remembered.iter().map(|p| (p.0, p.1)));
            self.memory = fresh;
            self.memory.extend(remembered);
            // Bound the memory: thin out old points past a few thousand.
            if self.memory.len() > 4000 {
                let step = self.memory.len() / 4000 + 1;
                self.memory = self.memory.iter().copied().step_by(step).collect();
            }
        }
        let grid = self.obstacle_grid(&obstacles);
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
