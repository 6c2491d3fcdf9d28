//! What a deployment says of supervision that its supervisor's pure policy reads: when an
//! ended process starts again, and what restarts with a failed one (Erlang/OTP's terms). The
//! manifest (`strata_runtime::manifest`) parses them; `strata_supervisor::policy` acts on them.

use serde::{Deserialize, Serialize};

/// When a process that ended is started again (Erlang/OTP's terms).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RestartPolicy {
    /// Always restarted.
    #[default]
    Permanent,
    /// Restarted only when it failed (non-zero exit, signal, hang).
    Transient,
    /// Never restarted.
    Temporary,
}

/// What restarts with a failed process (Erlang/OTP's restart strategies).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    /// Only the failed process.
    #[default]
    OneForOne,
    /// The failed process and the group's members started after it.
    RestForOne,
    /// Every member of the group.
    OneForAll,
}
