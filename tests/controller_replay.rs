//! The controller's stage replayed on a session that the real recorder wrote from the real
//! pipeline: fed the masks, subgoal pixels and odometry in the order the controller service had
//! them, it must give the very commands the service published.
//!
//! The session (`tests/fixtures/controller-session`, with the robot and method files it ran with)
//! came from `pixelnav up` with sim (lockstep, space1), traversability, features, localizer,
//! subgoal, controller and `pixelnav service recorder --stage-inputs --every 1000000` (masks and
//! subgoal pixels recorded, camera frames not). Re-record it after a change that is meant to
//! change the controller's commands.

use std::path::Path;

use pixelnav_bus::Node;
use pixelnav_config::RobotConfig;
use pixelnav_config::load_validated;
use pixelnav_controller::ControllerConfig;
use pixelnav_controller::stage::ControllerStage;
use pixelnav_recorder::read::{Message, read_session};
use pixelnav_types::{Command, MaskHeader, Odometry, Stage, SubgoalPixel};

/// What the controller service received, at the time it had it.
enum Input {
    SubgoalPixel(SubgoalPixel),
    Odometry(Odometry),
    /// A mask, taken at `received_ns` (the controller's stamp on the command it gave).
    Mask(MaskHeader, Vec<u8>, u64),
}

fn controller_received_ns(c: &Command) -> Option<u64> {
    let stamps = c.trace.stamps();
    let s = stamps
        .iter()
        .find(|s| s.stage == Stage::Controller as u32)?;
    Some(s.received_ns)
}

/// The comparison is at the 4 decimals `commands.csv` has.
fn summary(c: &Command) -> String {
    format!(
        "frame {} v {:.4} w {:.4} idle {} goal {}",
        c.trace.frame_id, c.v, c.w, c.idle, c.goal_reached
    )
}

#[test]
fn the_controller_stage_replays_a_recorded_session_command_for_command() {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .join("tests/fixtures/controller-session");
    let robot = RobotConfig::load(dir.join("robot.toml")).unwrap();
    let method = dir.join("method.toml");
    let cfg = load_validated::<ControllerConfig>(&method).unwrap();
    let messages = read_session(&dir).unwrap();

    let recorded: Vec<Command> = messages
        .iter()
        .filter_map(|m| match &m.message {
            Message::Command(c) if controller_received_ns(c).is_some() => Some(*c),
            _ => None,
        })
        .collect();
    let mut inputs: Vec<(u64, Input)> = Vec::new();
    for m in messages {
        match m.message {
            Message::SubgoalPixel(p) => inputs.push((m.published_ns, Input::SubgoalPixel(p))),
            Message::Odometry(o) => inputs.push((m.published_ns, Input::Odometry(o))),
            Message::Mask { header, mask } => {
                // Only the masks the controller took (it skips to the latest).
                let taken = recorded
                    .iter()
                    .find(|c| c.trace.frame_id == header.trace.frame_id);
                if let Some(at) = taken.and_then(controller_received_ns) {
                    inputs.push((at, Input::Mask(header, mask, at)));
                }
            }
            Message::Command(_) | Message::Subgoal(_) => {}
        }
    }
    inputs.sort_by_key(|(at, _)| *at);
    let masks = inputs
        .iter()
        .filter(|(_, i)| matches!(i, Input::Mask(..)))
        .count();
    assert_eq!(
        masks,
        recorded.len(),
        "every command's mask is in the session"
    );

    let mut stage = ControllerStage::new(cfg, &robot).unwrap();
    let replayed = Node::testing(inputs, |(_, input), out: &mut Vec<Command>| {
        match input {
            Input::SubgoalPixel(p) => stage.on_subgoal_pixel(&p),
            Input::Odometry(o) => stage.on_odometry(&o),
            Input::Mask(h, mask, at) => out.push(stage.on_mask(&h, &mask, at)),
        }
        Ok::<(), std::convert::Infallible>(())
    })
    .unwrap();

    assert!(recorded.len() >= 20, "{} commands", recorded.len());
    let moving = recorded.iter().filter(|c| c.v > 0.05).count();
    assert!(moving >= 10, "the session drives: {moving} moving commands");
    let steering = recorded.iter().filter(|c| c.w.abs() > 0.01).count();
    assert!(steering >= 5, "and steers: {steering} commands turn");
    for (i, (r, o)) in recorded.iter().zip(&replayed).enumerate() {
        assert_eq!(summary(o), summary(r), "command {i} of {}", recorded.len());
    }
    assert_eq!(replayed.len(), recorded.len());
}
