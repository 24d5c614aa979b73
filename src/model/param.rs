//! The scalar parameters of the sheet a continuation can follow ([`ParamAxis`]): their names (the
//! scene keys, which the command line takes), their domains, and what each changes in the
//! system (`Ca` is a number in the residual; `c` the membrane law; `K_B` the bending; `alpha` the
//! Brinkman mobility). Reading and setting them in a scene or a system is
//! [`crate::run::steady`]'s.

use std::fmt;

/// A parameter of the sheet model that steady states can be followed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum ParamAxis {
    /// The capillary number `Ca` (scene key `ca`): `Ca > 0`.
    #[serde(rename = "ca")]
    Ca,
    /// The Yeoh coefficient `c` (scene key `c`): `c >= 0`, 0 is neo-Hookean.
    #[serde(rename = "c")]
    YeohC,
    /// The bending modulus (scene key `kb`): `>= 0`.
    #[serde(rename = "kb")]
    BendingModulus,
    /// The Brinkman screening `alpha` (scene key `hydro.alpha`): `> 0`, Brinkman kernel only.
    #[serde(rename = "hydro.alpha")]
    BrinkmanAlpha,
}

/// A parameter name that is none of [`ParamAxis::ALL`], or a value outside its domain.
#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    /// Not a continuation parameter.
    #[error("--param {0}: not a continuation parameter (one of ca, c, kb, hydro.alpha)")]
    Unknown(String),
    /// A value outside the parameter's domain (the message names the parameter and its domain).
    #[error("{0}")]
    Domain(String),
    /// `hydro.alpha` on a scene whose kernel has no screening length.
    #[error(
        "hydro.alpha is a parameter only of the brinkman kernel (hydro.kernel = \"brinkman\"); this scene's kernel is {0}"
    )]
    NotBrinkman(String),
    /// A second parameter set on a problem that has none.
    #[error("no second parameter (SheetProblem::with_second)")]
    NoSecond,
    /// Rebuilding the membrane for a new law failed.
    #[error(transparent)]
    Membrane(#[from] crate::model::mesh::MeshError),
    /// Rebuilding the mobility for a new kernel failed.
    #[error(transparent)]
    Mobility(#[from] crate::model::mobility::MobilityError),
}

impl ParamAxis {
    /// Every parameter, in the order the command line lists them.
    pub const ALL: [ParamAxis; 4] =
        [ParamAxis::Ca, ParamAxis::YeohC, ParamAxis::BendingModulus, ParamAxis::BrinkmanAlpha];

    /// The scene key (and command-line name): `ca`, `c`, `kb`, `hydro.alpha`.
    pub fn key(self) -> &'static str {
        match self {
            ParamAxis::Ca => "ca",
            ParamAxis::YeohC => "c",
            ParamAxis::BendingModulus => "kb",
            ParamAxis::BrinkmanAlpha => "hydro.alpha",
        }
    }

    /// Whether `value` lies in the parameter's domain: `ca > 0`, `c >= 0`, `kb >= 0`,
    /// `hydro.alpha > 0` (that it is a parameter of the scene's kernel is checked with the scene,
    /// [`crate::run::steady::check_param`]). The message names the parameter and its domain.
    pub fn check(self, value: f64) -> Result<(), ParamError> {
        let key = self.key();
        if !value.is_finite() {
            return Err(ParamError::Domain(format!("{key} = {value} is not finite")));
        }
        let ok = match self {
            ParamAxis::Ca | ParamAxis::BrinkmanAlpha => value > 0.0,
            ParamAxis::YeohC | ParamAxis::BendingModulus => value >= 0.0,
        };
        if ok {
            return Ok(());
        }
        let domain = match self {
            ParamAxis::Ca => "ca must be > 0 (the capillary number)",
            ParamAxis::YeohC => "c must be >= 0 (the Yeoh coefficient; 0 is neo-Hookean)",
            ParamAxis::BendingModulus => "kb must be >= 0 (the bending modulus)",
            ParamAxis::BrinkmanAlpha => "hydro.alpha must be > 0 (the Brinkman screening)",
        };
        Err(ParamError::Domain(format!("{key} = {value}: {domain}")))
    }

    /// The relative step of a one-sided difference `dG/dp` is taken against `max(|p|, scale)`:
    /// 1e-4 for `c` and `kb` (whose natural values are small and may be 0), 1 otherwise.
    pub fn difference_scale(self) -> f64 {
        match self {
            ParamAxis::YeohC | ParamAxis::BendingModulus => 1e-4,
            ParamAxis::Ca | ParamAxis::BrinkmanAlpha => 1.0,
        }
    }
}

impl fmt::Display for ParamAxis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.key())
    }
}

impl std::str::FromStr for ParamAxis {
    type Err = ParamError;
    fn from_str(s: &str) -> Result<ParamAxis, ParamError> {
        ParamAxis::ALL.into_iter().find(|a| a.key() == s).ok_or_else(|| ParamError::Unknown(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_domains_are_checked() {
        for a in ParamAxis::ALL {
            assert_eq!(a.key().parse::<ParamAxis>().unwrap(), a);
            assert_eq!(a.to_string(), a.key());
        }
        assert!(matches!("nope".parse::<ParamAxis>(), Err(ParamError::Unknown(_))));
        assert!(ParamAxis::Ca.check(0.0).is_err() && ParamAxis::Ca.check(0.1).is_ok());
        assert!(ParamAxis::YeohC.check(0.0).is_ok() && ParamAxis::YeohC.check(-1e-9).is_err());
        assert!(ParamAxis::BendingModulus.check(f64::NAN).is_err());
        assert!(ParamAxis::BrinkmanAlpha.check(0.0).is_err());
        assert!(ParamAxis::YeohC.check(-1.0).unwrap_err().to_string().contains("c must be >= 0"));
    }
}
