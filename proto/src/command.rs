//! The write commands of a rig, defined once (docs/ARCHITECTURE.md, zenoh and HTTP
//! interfaces): each command's name, zenoh key, HTTP route, the prefix of its
//! payload's error codes and the role it needs. The server's handler and both
//! adapters, and the client, take their list from here, so a command cannot be
//! known to one side and not the other.

use serde::{Deserialize, Serialize};

use crate::keys::Keys;

/// What a caller may do (docs/ARCHITECTURE.md, Security).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Read only.
    Viewer,
    /// Write commands.
    Operator,
    /// Operator, and manage the control lease.
    Admin,
}

impl Role {
    /// Every role, lowest first.
    pub const ALL: [Role; 3] = [Role::Viewer, Role::Operator, Role::Admin];

    /// The name (`viewer`, `operator`, `admin`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Viewer => "viewer",
            Self::Operator => "operator",
            Self::Admin => "admin",
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Through which interface a caller reached the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum Interface {
    /// A zenoh query.
    Zenoh,
    /// An HTTP request.
    Http,
}

impl Interface {
    /// The name (`zenoh`, `http`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Zenoh => "zenoh",
            Self::Http => "http",
        }
    }
}

impl std::fmt::Display for Interface {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The write commands (`fingerlab/<rig>/cmd/<name>`, `POST /api/v1/<name>`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// Install a reference trajectory.
    Reference,
    /// Change any subset of the gains, all or none.
    Gains,
    /// Switch the method, bumpless.
    Method,
    /// Start or stop a run.
    Run,
    /// Emergency stop: 0 kPa, safe state.
    Estop,
    /// Acquire, renew, release or take over the control lease.
    Lease,
    /// Fault injection (tests; only where the server enables it).
    Fault,
    /// Calibrate the camera's base direction on the newest frame at 0 kPa.
    Calibrate,
    /// Book the rig for one person and a time window, or cancel a booking (admin).
    Book,
}

impl Command {
    /// Every command.
    pub const ALL: [Command; 9] =
        [Command::Reference, Command::Gains, Command::Method, Command::Run, Command::Estop, Command::Lease, Command::Fault, Command::Calibrate, Command::Book];

    /// The name: the last chunk of its key and of its route.
    pub fn name(self) -> &'static str {
        match self {
            Self::Reference => "reference",
            Self::Gains => "gains",
            Self::Method => "method",
            Self::Run => "run",
            Self::Estop => "estop",
            Self::Lease => "lease",
            Self::Fault => "fault",
            Self::Calibrate => "calibrate",
            Self::Book => "book",
        }
    }

    /// The command of a name, if there is one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// Its zenoh key for one rig.
    pub fn key(self, keys: &Keys) -> String {
        keys.cmd(self.name())
    }

    /// Its HTTP route on a single-rig server.
    pub fn route(self) -> String {
        format!("/api/v1/{}", self.name())
    }

    /// The prefix of its payload's error codes (`trajectory.syntax`, `gains.wrong_type`).
    pub fn payload_kind(self) -> &'static str {
        match self {
            Self::Reference => "trajectory",
            other => other.name(),
        }
    }

    /// The role it needs. (Taking the lease from another holder needs admin:
    /// the lease policy decides that, not the command.)
    pub fn required_role(self) -> Role {
        match self {
            Self::Book => Role::Admin,
            _ => Role::Operator,
        }
    }
}

impl std::fmt::Display for Command {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cmd/{}", self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keys::RigId;

    #[test]
    fn names_keys_and_routes_agree() {
        let keys = Keys::new(&RigId::new("twin").unwrap());
        for c in Command::ALL {
            assert_eq!(Command::from_name(c.name()), Some(c));
            assert_eq!(c.key(&keys), format!("fingerlab/twin/cmd/{}", c.name()));
            assert_eq!(c.route(), format!("/api/v1/{}", c.name()));
        }
        assert_eq!(Command::from_name("nope"), None);
        assert_eq!(Command::Reference.payload_kind(), "trajectory");
        assert_eq!(serde_json::to_string(&Role::Admin).unwrap(), "\"admin\"");
        assert!(Role::Viewer < Role::Operator && Role::Operator < Role::Admin);
    }
}
