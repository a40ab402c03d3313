//! Errors of the model's functions: values with a reason, never a panic on bad input.

use std::fmt;

/// Why a model function refused its input.
#[derive(Clone, Debug, PartialEq)]
pub enum ModelError {
    /// An input vector or parameter holds NaN or ±∞; `what` names it, `index` the entry.
    NonFinite { what: &'static str, index: usize },
    /// A Jacobian whose inverse was asked for is singular or too badly conditioned.
    SingularJacobian {
        what: &'static str,
        condition: f64,
        limit: f64,
    },
    /// The arm has too few joints for what was asked (a camera velocity needs six).
    TooFewJoints { n: usize, needed: usize },
    /// The mass matrix is not positive definite (physically invalid parameters).
    MassMatrixNotPositiveDefinite,
    /// A camera intrinsic parameter is out of range; `key` names it.
    InvalidIntrinsics { key: &'static str, value: f64 },
    /// Fewer usable feature points than the pose needs (6 unknowns, 2 equations a point).
    TooFewPoints { usable: usize, min: usize },
    /// More points than the fixed capacity.
    TooManyPoints { given: usize, max: usize },
    /// The image Jacobian of eq. (22) has rank below 6 or is badly conditioned, so the
    /// pseudo-inverse of eq. (23) would amplify noise without bound.
    IllConditionedImageJacobian { condition: f64, limit: f64 },
    /// No pose could be computed from the frame's points in closed form (a non-planar target
    /// of fewer than 6 points, or points that no pose in front of the camera explains).
    NoClosedFormPose { points: usize },
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelError::NonFinite { what, index } => {
                write!(f, "{what}[{index}] is not a finite number")
            }
            ModelError::SingularJacobian {
                what,
                condition,
                limit,
            } => write!(
                f,
                "{what} is singular or nearly so: condition number {condition:.3e} exceeds {limit:.1e}"
            ),
            ModelError::TooFewJoints { n, needed } => {
                write!(f, "the arm has {n} joints, at least {needed} are needed")
            }
            ModelError::MassMatrixNotPositiveDefinite => {
                write!(
                    f,
                    "mass matrix is not positive definite: the inertial parameters are not physical"
                )
            }
            ModelError::InvalidIntrinsics { key, value } => {
                write!(
                    f,
                    "camera intrinsic `{key}` = {value} must be finite and positive"
                )
            }
            ModelError::TooFewPoints { usable, min } => {
                write!(
                    f,
                    "{usable} usable feature points, at least {min} are needed"
                )
            }
            ModelError::TooManyPoints { given, max } => {
                write!(
                    f,
                    "{given} feature points given, at most {max} are supported"
                )
            }
            ModelError::IllConditionedImageJacobian { condition, limit } => write!(
                f,
                "image Jacobian is rank-deficient or badly conditioned: condition number {condition:.3e} exceeds {limit:.1e}"
            ),
            ModelError::NoClosedFormPose { points } => write!(
                f,
                "no pose from the frame's {points} points: a planar target needs 4, a non-planar one 6, all in front of the camera"
            ),
        }
    }
}

impl std::error::Error for ModelError {}

/// Checks that every entry of `v` is finite, naming the first that is not.
pub(crate) fn check_finite<'a>(
    what: &'static str,
    v: impl IntoIterator<Item = &'a f64>,
) -> Result<(), ModelError> {
    for (index, x) in v.into_iter().enumerate() {
        if !x.is_finite() {
            return Err(ModelError::NonFinite { what, index });
        }
    }
    Ok(())
}
