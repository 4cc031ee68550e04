//! The six control methods compared in the paper's Fig. 18 (`docs/MODEL.md` §6).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::tracking::Tracking;

/// One row of `docs/MODEL.md` §6.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// `rcf`: the RCF loop without F (Fig. 12).
    Rcf,
    /// `c-rcf`: conventional RCF, hysteresis not considered (Fig. 15).
    CRcf,
    /// `c-pd-rcf`: conventional PD, hysteresis not considered (Fig. 16).
    CPdRcf,
    /// `hs-c-pd-rcf`: conventional PD with hysteresis considered (Fig. 17).
    HsCPdRcf,
    /// `proposed`: improved PD with hysteresis considered (Fig. 13).
    Proposed,
    /// `proposed-inverse`: the proposed method with the exact PI inverse
    /// (§1.4) in place of dividing by `K_s` (beyond the paper).
    ProposedInverse,
}

/// An unknown method id.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("unknown method '{0}'; the methods are rcf, c-rcf, c-pd-rcf, hs-c-pd-rcf, proposed, proposed-inverse")]
pub struct UnknownMethod(pub String);

impl UnknownMethod {
    /// Stable machine-readable code.
    pub fn code(&self) -> &'static str {
        "method.unknown"
    }
}

impl Method {
    /// All methods, in the order of the paper's comparison.
    pub const ALL: [Method; 6] = [Method::Rcf, Method::CRcf, Method::CPdRcf, Method::HsCPdRcf, Method::Proposed, Method::ProposedInverse];

    /// The id used on every interface.
    pub fn id(self) -> &'static str {
        match self {
            Method::Rcf => "rcf",
            Method::CRcf => "c-rcf",
            Method::CPdRcf => "c-pd-rcf",
            Method::HsCPdRcf => "hs-c-pd-rcf",
            Method::Proposed => "proposed",
            Method::ProposedInverse => "proposed-inverse",
        }
    }

    /// The paper's name and figure.
    pub fn paper_name(self) -> &'static str {
        match self {
            Method::Rcf => "RCF without F (Fig. 12)",
            Method::CRcf => "C-RCF (Fig. 15)",
            Method::CPdRcf => "C-PD-RCF (Fig. 16)",
            Method::HsCPdRcf => "Hs-C-PD-RCF (Fig. 17)",
            Method::Proposed => "proposed (Fig. 13)",
            Method::ProposedInverse => "proposed + exact PI inverse (beyond the paper)",
        }
    }

    /// Which tracking controller F the method uses.
    pub fn tracking(self) -> Tracking {
        match self {
            Method::Rcf | Method::CRcf => Tracking::None,
            Method::CPdRcf | Method::HsCPdRcf => Tracking::Pd,
            Method::Proposed | Method::ProposedInverse => Tracking::ImprovedPd,
        }
    }

    /// Whether `K_s` enters `D~` and `A`; otherwise they use `K_s = 1` (D15, §3.3).
    pub fn considers_hysteresis(self) -> bool {
        !matches!(self, Method::CRcf | Method::CPdRcf)
    }

    /// Whether the command comes from the exact PI inverse.
    pub fn uses_inverse(self) -> bool {
        matches!(self, Method::ProposedInverse)
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.id())
    }
}

impl FromStr for Method {
    type Err = UnknownMethod;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL.into_iter().find(|m| m.id() == s).ok_or_else(|| UnknownMethod(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_round_trip_and_table_matches_section_6() {
        for m in Method::ALL {
            assert_eq!(m.id().parse::<Method>().unwrap(), m);
            assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{}\"", m.id()));
        }
        assert_eq!("pid".parse::<Method>().unwrap_err().code(), "method.unknown");
        let table: Vec<_> = Method::ALL.iter().map(|m| (m.tracking(), m.considers_hysteresis())).collect();
        assert_eq!(
            table,
            vec![
                (Tracking::None, true),
                (Tracking::None, false),
                (Tracking::Pd, false),
                (Tracking::Pd, true),
                (Tracking::ImprovedPd, true),
                (Tracking::ImprovedPd, true),
            ]
        );
    }
}
