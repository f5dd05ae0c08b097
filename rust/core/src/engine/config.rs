//! Engine configuration: autoreset semantics, reward weights, and their validation.

use super::*;

/// Autoreset semantics (Gymnasium's names).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Autoreset {
    /// An env that ended is reset by the next step (its action ignored, reward 0).
    NextStep,
    /// An env that ends is reset in the same step; its last observation goes to `final_obs`.
    SameStep,
    /// Ended envs stay ended until reset with a mask.
    Disabled,
}

impl std::str::FromStr for Autoreset {
    type Err = crate::error::Error;
    /// `"next_step"`, `"same_step"` or `"disabled"`; anything else is a config error of field
    /// `autoreset`.
    fn from_str(s: &str) -> crate::error::Result<Autoreset> {
        match s {
            "next_step" => Ok(Autoreset::NextStep),
            "same_step" => Ok(Autoreset::SameStep),
            "disabled" => Ok(Autoreset::Disabled),
            o => Err(crate::error::Error::config("<engine>", "autoreset", format!("must be next_step, same_step or disabled, got `{o}`"))),
        }
    }
}

/// Reward weights: `reward = -(w_ct sum|l_n| T + w_h sum e^2 T + w_d sum d^2 T) / (P T)` over
/// the `P` control periods of a decision step, minus `w_div corridor (remaining time) / (P T)`
/// when the episode ends by divergence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardWeights {
    /// Weight of the cross-track error (1/m).
    pub cross_track: Real,
    /// Weight of the squared heading error (1/rad^2).
    pub heading: Real,
    /// Weight of the squared rudder angle (1/rad^2).
    pub rudder: Real,
    /// Weight of the divergence penalty.
    pub divergence: Real,
}

impl Default for RewardWeights {
    fn default() -> Self {
        RewardWeights { cross_track: 1.0, heading: 0.1, rudder: 0.01, divergence: 1.0 }
    }
}

/// Engine configuration (validated by [`Engine::new`]).
#[derive(Debug, Clone, PartialEq)]
pub struct EngineConfig {
    /// Worker threads (`None`: all cores; 1: serial).
    pub threads: Option<usize>,
    /// Control periods per decision step.
    pub decision_periods: u32,
    /// Action mapping.
    pub action_mode: ActionMode,
    /// Gain ranges.
    pub ranges: [GainRange; NUM_GAINS],
    /// Residual mode scale.
    pub residual_scale: Real,
    /// Heading controller.
    pub controller: Controller,
    /// Autoreset semantics.
    pub autoreset: Autoreset,
    /// Reward weights.
    pub reward: RewardWeights,
    /// Project mapped actions into the certified region (bisection towards the paper gains).
    pub project_certified: bool,
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            threads: None,
            decision_periods: 10,
            action_mode: ActionMode::Absolute,
            ranges: DEFAULT_RANGES,
            residual_scale: 0.5,
            controller: Controller::Fuzzy,
            autoreset: Autoreset::NextStep,
            reward: RewardWeights::default(),
            project_certified: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_names_parse_and_name_the_field() {
        use std::str::FromStr;
        for (s, a) in [("next_step", Autoreset::NextStep), ("same_step", Autoreset::SameStep), ("disabled", Autoreset::Disabled)] {
            assert_eq!(Autoreset::from_str(s).unwrap(), a);
        }
        let e = Autoreset::from_str("sometimes").unwrap_err().to_string();
        assert_eq!(e, "<engine>: field `autoreset`: must be next_step, same_step or disabled, got `sometimes`");
        assert_eq!("pid".parse::<Controller>().unwrap(), Controller::Pid);
        assert!("lqr".parse::<Controller>().unwrap_err().to_string().contains("field `controller`"));
        assert_eq!("extended".parse::<ActionMode>().unwrap(), ActionMode::Extended);
    }
}
