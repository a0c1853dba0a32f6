//! Errors returned by the engine. Every variant names the object, the field and what is wrong,
//! so that a front end can pass the message to the user unchanged.

use thiserror::Error;

/// Everything that can go wrong while building or stepping a [`crate::Simulation`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TalusError {
    /// A physical parameter is outside its admissible range.
    #[error("{object}: field `{field}` = {value} is invalid: {problem}")]
    InvalidParameter {
        /// What the parameter belongs to, e.g. `material 'glass'` or `particle 12`.
        object: String,
        /// Name of the field, as in the scenario file.
        field: &'static str,
        /// The rejected value.
        value: ParamValue,
        /// What the admissible range is.
        problem: String,
    },
    /// A material index that was never added.
    #[error("{object}: material index {index} does not exist ({count} materials defined)")]
    UnknownMaterial {
        /// Who referred to it.
        object: String,
        /// The index.
        index: usize,
        /// How many materials exist.
        count: usize,
    },
    /// The requested time step is above the safety fraction of the critical step.
    #[error(
        "time step {dt:.4e} s exceeds {fraction} x the critical step {critical:.4e} s, \
         which is set by {limiter}; use a step of at most {max:.4e} s, or allow it explicitly \
         (allow_unstable_dt)"
    )]
    UnstableTimestep {
        /// Requested step (s).
        dt: f64,
        /// Critical step (s).
        critical: f64,
        /// Safety fraction applied to the critical step.
        fraction: f64,
        /// The largest admissible step, `fraction * critical` (s).
        max: f64,
        /// Which particle size, material and law set the critical step.
        limiter: String,
    },
    /// A contact law cannot reach the requested restitution.
    #[error("{pair}: {problem}")]
    Calibration {
        /// The material pair.
        pair: String,
        /// What failed.
        problem: String,
    },
    /// The integration became unphysical; the step and particle are named.
    #[error(
        "simulation blew up at step {step} (t = {time:.6e} s), particle id {particle_id}: {reason}. \
         Try a smaller time step or a softer material."
    )]
    BlowUp {
        /// Step at which it was detected.
        step: u64,
        /// Simulated time (s).
        time: f64,
        /// Stable id of the offending particle.
        particle_id: u64,
        /// What was detected.
        reason: String,
    },
    /// The simulation has nothing to step or is otherwise misconfigured.
    #[error("{0}")]
    Setup(String),
    /// A long placement stopped because its caller asked it to (a Ctrl-C during start-up).
    #[error("{0}: stopped on request before it was done")]
    Stopped(String),
}

/// A rejected value: a number or a vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// A number.
    Number(f64),
    /// A vector, written as its components.
    Vector([f64; 3]),
}

impl From<f64> for ParamValue {
    fn from(x: f64) -> Self {
        ParamValue::Number(x)
    }
}

impl From<glam::DVec3> for ParamValue {
    fn from(v: glam::DVec3) -> Self {
        ParamValue::Vector(v.to_array())
    }
}

impl std::fmt::Display for ParamValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ParamValue::Number(x) => write!(f, "{x}"),
            ParamValue::Vector([x, y, z]) => write!(f, "[{x}, {y}, {z}]"),
        }
    }
}

/// Result alias used throughout the engine.
pub type Result<T> = std::result::Result<T, TalusError>;

/// The error for `field` of `object` holding `value`, which `problem` explains.
pub(crate) fn invalid(object: &str, field: &'static str, value: f64, problem: &str) -> TalusError {
    TalusError::InvalidParameter { object: object.into(), field, value: value.into(), problem: problem.into() }
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn positive(object: &str, field: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(TalusError::InvalidParameter {
            object: object.to_string(),
            field,
            value: value.into(),
            problem: "must be a finite number > 0".into(),
        })
    }
}

/// Checks that every component of `v` is finite.
pub(crate) fn finite_vector(object: &str, field: &'static str, v: glam::DVec3) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(TalusError::InvalidParameter {
            object: object.to_string(),
            field,
            value: v.into(),
            problem: "every component must be a finite number".into(),
        })
    }
}

/// Checks that `value` is finite and in the closed interval `[lo, hi]`.
pub(crate) fn in_closed(object: &str, field: &'static str, value: f64, lo: f64, hi: f64) -> Result<()> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(TalusError::InvalidParameter {
            object: object.to_string(),
            field,
            value: value.into(),
            problem: format!("must be a finite number in [{lo}, {hi}]"),
        })
    }
}

/// Checks that `value` is finite and at least zero.
pub(crate) fn non_negative(object: &str, field: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(TalusError::InvalidParameter {
            object: object.to_string(),
            field,
            value: value.into(),
            problem: "must be a finite number >= 0".into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_and_ranges_read_plainly() {
        let e = non_negative("material 'glass'", "friction", -0.4).unwrap_err();
        assert_eq!(e.to_string(), "material 'glass': field `friction` = -0.4 is invalid: must be a finite number >= 0");
        let v: ParamValue = glam::DVec3::new(0.0, f64::NAN, 1.0).into();
        assert_eq!(v.to_string(), "[0, NaN, 1]");
    }
}
