//! Where ACT's InfoNCE negatives come from (paper appendix B.6 and a choice
//! it leaves open), and how trainer.json records the choice.

use serde::{Deserialize, Serialize};

/// The plans whose predictions ACT's InfoNCE term contrasts with the
/// recorded plan's (`TrainerState::act_negative_kind`).
///
/// trainer.json keeps the two flags every run has written since the
/// choice existed (`act_permutation`, and `act_prior` when true), so runs
/// made before this type read back unchanged; both flags true is refused
/// when the file is read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "ActNegativesRecord", into = "ActNegativesRecord")]
pub enum ActNegatives {
    /// Other elements' plans, by cyclic shifts across the batch (the
    /// paper's ACT, appendix B.6).
    #[default]
    Cyclic,
    /// Temporal permutations of each element's own plan (appendix B.6's
    /// order-sensitive variant).
    Permutation,
    /// Plans drawn from CEM's own prior (the unicycle prior the planner
    /// samples its first candidates from, section 3.4 and appendix "CEM
    /// Planning Hyperparameters"): the term then asks the recorded plan's
    /// prediction to be nearer the goal than the predictions of the plans
    /// CEM compares. Not the paper's.
    Prior,
}

impl ActNegatives {
    /// Every kind, in the order `--act-negatives` lists them.
    pub const ALL: [ActNegatives; 3] = [Self::Cyclic, Self::Permutation, Self::Prior];

    /// The name `wmnav train --act-negatives` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cyclic => "cyclic",
            Self::Permutation => "permutation",
            Self::Prior => "prior",
        }
    }
}

impl std::fmt::Display for ActNegatives {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ActNegatives {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown ACT negatives {s:?}: use cyclic, permutation or prior"))
    }
}

/// trainer.json's layout of [`ActNegatives`].
#[derive(Serialize, Deserialize)]
struct ActNegativesRecord {
    #[serde(default)]
    act_permutation: bool,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    act_prior: bool,
}

impl TryFrom<ActNegativesRecord> for ActNegatives {
    type Error = String;

    fn try_from(r: ActNegativesRecord) -> Result<Self, String> {
        match (r.act_permutation, r.act_prior) {
            (false, false) => Ok(Self::Cyclic),
            (true, false) => Ok(Self::Permutation),
            (false, true) => Ok(Self::Prior),
            (true, true) => Err(
                "act_permutation and act_prior are both true: ACT's negatives are \
                 permutations or prior draws, not both; set one of them to false"
                    .into(),
            ),
        }
    }
}

impl From<ActNegatives> for ActNegativesRecord {
    fn from(k: ActNegatives) -> Self {
        ActNegativesRecord {
            act_permutation: k == ActNegatives::Permutation,
            act_prior: k == ActNegatives::Prior,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back() {
        for k in ActNegatives::ALL {
            assert_eq!(k.name().parse::<ActNegatives>(), Ok(k));
        }
        assert!("shifted".parse::<ActNegatives>().is_err());
    }

    #[test]
    fn the_record_keeps_the_flags_earlier_runs_wrote() {
        let json = |k: ActNegatives| serde_json::to_value(k).unwrap();
        assert_eq!(
            json(ActNegatives::Cyclic),
            serde_json::json!({ "act_permutation": false })
        );
        assert_eq!(
            json(ActNegatives::Permutation),
            serde_json::json!({ "act_permutation": true })
        );
        assert_eq!(
            json(ActNegatives::Prior),
            serde_json::json!({ "act_permutation": false, "act_prior": true })
        );
        let read = |v: serde_json::Value| serde_json::from_value::<ActNegatives>(v);
        assert_eq!(read(serde_json::json!({})).unwrap(), ActNegatives::Cyclic);
        for k in ActNegatives::ALL {
            assert_eq!(read(json(k)).unwrap(), k);
        }
        let both = read(serde_json::json!({ "act_permutation": true, "act_prior": true }));
        assert!(both.unwrap_err().to_string().contains("not both"));
    }
}
