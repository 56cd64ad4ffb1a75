//! `pixelnav service <name> ...`: runs one pipeline service in this process. The supervisor starts
//! each service this way, one process per service.

use anyhow::Result;
use clap::Subcommand;

#[derive(Subcommand)]
pub enum ServiceCommand {
    /// Camera and base of a simulated robot.
    Sim(pixelnav_sim::service::SimArgs),
}

pub fn run(cmd: ServiceCommand) -> Result<()> {
    match cmd {
        ServiceCommand::Sim(a) => pixelnav_sim::service::run(a),
    }
}
