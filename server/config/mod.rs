//! The configuration: one TOML file in, one [`Plan`] out.
//!
//! - [`file`], [`unit`], [`localisation`]: the file format — structs that deserialise the TOML,
//!   deny unknown fields and document every default;
//! - [`validate`]: every rule the values must satisfy, including the coherence of the whole
//!   (which back end drives and localises each part), listing every problem at once;
//! - [`error`]: errors that name file, line and field;
//! - [`tls`]: the certificate files a config names;
//! - [`plan`]: what a valid file asks for — the system model, the control settings, and the
//!   back ends to start with their settings.
//!
//! [`load`] is the one way in: `check-config` and `serve` both call it, so `check-config`
//! accepts exactly the configs `serve` starts (`serve` may still fail on the machine itself: a
//! port in use, a Motive host name that does not resolve). Nothing here imports an adapter; the
//! adapters take their piece of the plan.

pub(crate) mod error;
pub(crate) mod file;
pub(crate) mod localisation;
pub(crate) mod plan;
pub(crate) mod tls;
pub(crate) mod unit;
pub(crate) mod validate;

pub use error::{ConfigError, ConfigIssue, FieldPath, Issues, PathStep, parse, read};
pub use file::{
    Config, ControlConfig, FollowerConfig, FollowerLaw, FoxgloveConfig, GamepadConfig,
    LimitsConfig, RecordConfig, ServerConfig, SimulatorConfig, SpeedConfig, StrainConfig,
};
pub use localisation::{
    FilterConfig, LocalisationConfig, LocalisationSource, NatNetConfig, SimMocapConfig, Transport,
    UpAxis,
};
pub use plan::{
    BackendPlan, BodySelector, Drive, GripperPlan, LocalisationPlan, NatNetPlan, NatNetSettings,
    OdometryAnchor, Plan, RobotPlan, SimArmSetup, SimBaseModel, SimBaseSetup, SimGripperSetup,
    SimPlan, default_name,
};
pub use unit::{
    ArmConfig, BaseConfig, BaseKind, CmdVelType, DynamicsConfig, GripperConfig, GripperMsgType,
    GripperStateType, LocaliseFrom, PoseConfig, ReachConfig, RosVersion, RosbridgeConfig,
    SimArmConfig, SimBaseConfig, UnitConfig,
};
pub use validate::RobotParts;

use std::path::Path;

/// Reads, checks and plans a config file.
pub fn load(file: &Path) -> Result<Plan, ConfigError> {
    let (config, text) = read(file)?;
    plan(&config, &text, file)
}

/// Checks and plans config text (`file` names it in errors and names the system by default).
pub fn from_text(text: &str, file: &Path) -> Result<Plan, ConfigError> {
    let config = parse(text, file)?;
    plan(&config, text, file)
}

/// Checks and plans a parsed config; `text` is its source, for the lines of errors.
pub fn plan(config: &Config, text: &str, file: &Path) -> Result<Plan, ConfigError> {
    let dir = file.parent().unwrap_or(Path::new(""));
    let issues = validate::validate(config, dir);
    if issues.is_empty() {
        Ok(plan::build(config, file))
    } else {
        Err(error::invalid(file, text, issues))
    }
}

#[cfg(test)]
mod tests;
