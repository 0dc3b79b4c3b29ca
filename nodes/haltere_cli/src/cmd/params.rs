//! `haltere params --derived`: Table 5-2 computed from Table 5-1 (§5.2.3), SI units.

use crate::output::{write_json, CliError, CliResult};
use clap::Args;
use fly_plant::{AttitudeLoopDesign, Species};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ParamsArgs {
    /// Print the derived parameters of Table 5-2 (the only mode so far)
    #[arg(long, required = true)]
    pub derived: bool,
    /// Species preset YAML (default: Calliphora vicina, Table 5-1)
    #[arg(long)]
    pub species: Option<PathBuf>,
    /// Write the JSON here as well as to stdout
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(a: ParamsArgs) -> CliResult {
    let species = match &a.species {
        Some(p) => Species::from_yaml_file(p)
            .map_err(|e| CliError::Usage(format!("invalid species file: {e}")))?,
        None => Species::calliphora_vicina(),
    };
    let d = species
        .derive(&AttitudeLoopDesign::default())
        .map_err(|e| CliError::Usage(e.to_string()))?;
    println!(
        "{}",
        serde_json::to_string_pretty(&d).map_err(anyhow::Error::from)?
    );
    if let Some(p) = &a.json {
        write_json(p, &d)?;
    }
    Ok(())
}
