//! The policy side of the loop, at 100 Hz: a task-space position DS of the TCP point, its
//! closed-form value function on the streamed sphere, the default filter, and an orientation
//! hold (docs/math.md, "Bridge: end-effector twist").
//!
//! - Position: the linear DS p_dot = -k (p - p*) ([`ds_models::LinearDs`] with A = -k I and
//!   attractor p*, the goal) in the base frame, with V from [`reach_value::ClosedFormValue`] on a
//!   [`geometry::Ball`] (the watchdog's sphere, radius plus `safety_buffer`: the paper's
//!   r_buf), moved each tick with `set_safety` (quasi-static, as the paper uses it), filtered by
//!   [`safety_qp::BarrierFilter`]. The filtered velocity is then scaled down uniformly to
//!   `max_linear_speed` when it is faster; a uniform scale s in (0, 1] keeps every barrier row
//!   that holds at V >= 0 (s (grad V . c) >= -s alpha V >= -alpha V), so the speed limit does not
//!   undo the filter.
//! - Orientation: held at the start orientation R* by w = k_w log(R* R^T) (axis-angle in the
//!   base frame), capped at `max_angular_speed`.
//! - The twist handed to the arm is (p_dot_ee, w_s): the TCP point's velocity and the angular
//!   velocity, which is what the TCP's geometric Jacobian maps to (`arm::Resolver`); for a
//!   spatial twist (v_s, w_s) of an SE(3) policy the point velocity is
//!   p_dot_ee = v_s + w_s x p_ee ([`point_velocity`]), the paper's mapping.
//!
//! A tick allocates nothing (the value function and filter are built once; `set_safety` copies
//! the ball).

use crate::watchdog::SphereEstimate;
use arm::Twist;
use ds_models::LinearDs;
use geometry::{Ball, SafetyFunction};
use nalgebra::{Isometry3, Matrix3, UnitQuaternion, Vector3};
use reach_value::{ClosedFormSettings, ClosedFormValue};
use safety_qp::{BarrierFilter, BarrierSettings, Fallback, FilterStatus, SafetyFilter};

/// The value function of the position DS on one sphere.
pub type SphereValue = ClosedFormValue<LinearDs<3>, Ball<3>>;

/// The policy's settings. Units: m, s, rad. No `Default`: the goal and speeds belong to the
/// cell the arm is in (the configuration file gives them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicySettings {
    /// p*: the TCP point's goal, m, base frame (the DS's attractor).
    pub goal: [f64; 3],
    /// k > 0: the DS gain, 1/s (p_dot = -k (p - p*)).
    pub gain: f64,
    /// The fastest commanded TCP speed, m/s (> 0): faster filtered velocities are scaled down.
    pub max_linear_speed: f64,
    /// k_w >= 0: the orientation hold's gain, 1/s.
    pub orientation_gain: f64,
    /// The fastest commanded angular speed, rad/s (> 0).
    pub max_angular_speed: f64,
    /// Added to the sphere's radius, m (>= 0): the paper's buffer r_buf - r.
    pub safety_buffer: f64,
    /// The filter's settings ([`BarrierSettings::default`] is the project's default filter).
    pub filter: BarrierSettings,
    /// The value function's settings ([`ClosedFormSettings::default`]).
    pub value: ClosedFormSettings,
}

/// Why the policy could not be built or could not run a tick.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PolicyError {
    /// A setting is out of range.
    #[error("policy setting {what} = {value} is out of range ({range})")]
    BadSetting {
        /// Which setting.
        what: &'static str,
        /// Its value.
        value: f64,
        /// The accepted range.
        range: &'static str,
    },
    /// The DS could not be built.
    #[error("policy DS: {0}")]
    Ds(#[from] ds_models::Error),
    /// A sphere could not be built.
    #[error("policy sphere: {0}")]
    Sphere(#[from] geometry::Error),
    /// The value function refused (e.g. the first sphere reaches into the goal's eta-ball).
    #[error("policy value function: {0}")]
    Value(#[from] reach_value::Error),
    /// The filter failed (a non-finite state, V or h).
    #[error("policy filter: {0}")]
    Filter(#[from] safety_qp::Error),
    /// The TCP pose is not finite.
    #[error("policy: the TCP pose is not finite")]
    NotFinite,
}

/// What the filter did at a tick, as the loop logs it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolicyStatus {
    /// The filter's status.
    Filter(FilterStatus),
    /// The sphere reached into the goal's eta-ball (Assumption 3 fails, V is undefined): the
    /// tick commands zero linear velocity and V, grad V keep the previous sphere; h is the new
    /// sphere's.
    GoalBlocked,
}

/// One policy tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicyTick {
    /// The nominal twist (f(p), w).
    pub nominal: Twist,
    /// The filtered twist (f(p) + u, scaled to `max_linear_speed`; w).
    pub filtered: Twist,
    /// V(p), m (of the previous sphere when [`PolicyStatus::GoalBlocked`]).
    pub value: f64,
    /// h(p), m: distance to the buffered sphere's surface.
    pub safety: f64,
    /// What the filter did.
    pub status: PolicyStatus,
    /// ||p - p*||, m.
    pub distance_to_goal: f64,
}

/// p_dot_ee = v_s + w_s x p_ee: the velocity of the point `point` (base frame) of a body moving
/// with the spatial twist (v_s, w_s) (paper, Sec. "SE(3) LieFlow on the Franka Arm",
/// Deployment).
pub fn point_velocity(
    spatial_linear: &Vector3<f64>,
    angular: &Vector3<f64>,
    point: &Vector3<f64>,
) -> Vector3<f64> {
    spatial_linear + angular.cross(point)
}

/// The 100 Hz policy (module docs).
pub struct TaskPolicy {
    settings: PolicySettings,
    goal: Vector3<f64>,
    orientation: UnitQuaternion<f64>,
    filter: BarrierFilter<Vec<SphereValue>, 3>,
}

impl std::fmt::Debug for TaskPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TaskPolicy")
            .field("settings", &self.settings)
            .field("orientation", &self.orientation)
            .finish_non_exhaustive()
    }
}

fn check(what: &'static str, value: f64, ok: bool, range: &'static str) -> Result<(), PolicyError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(PolicyError::BadSetting { what, value, range })
    }
}

impl TaskPolicy {
    /// The policy holding `orientation` (the TCP's start orientation), with `sphere` as the
    /// obstacle until the first [`TaskPolicy::tick`] with another.
    pub fn new(
        settings: PolicySettings,
        orientation: UnitQuaternion<f64>,
        sphere: &SphereEstimate,
    ) -> Result<Self, PolicyError> {
        let s = &settings;
        check("gain", s.gain, s.gain > 0.0, "> 0 1/s")?;
        check(
            "max_linear_speed",
            s.max_linear_speed,
            s.max_linear_speed > 0.0,
            "> 0 m/s",
        )?;
        check(
            "orientation_gain",
            s.orientation_gain,
            s.orientation_gain >= 0.0,
            ">= 0 1/s",
        )?;
        check(
            "max_angular_speed",
            s.max_angular_speed,
            s.max_angular_speed > 0.0,
            "> 0 rad/s",
        )?;
        check(
            "safety_buffer",
            s.safety_buffer,
            s.safety_buffer >= 0.0,
            ">= 0 m",
        )?;
        for (g, what) in s.goal.iter().zip(["goal x", "goal y", "goal z"]) {
            check(what, *g, true, "finite, m")?;
        }
        let goal = Vector3::from(s.goal);
        let ds = LinearDs::new(-s.gain * Matrix3::identity(), goal)?;
        let ball = buffered(sphere, s.safety_buffer)?;
        let value = ClosedFormValue::new(ds, ball, s.value)?;
        let filter = BarrierFilter::new(vec![value], s.filter)?;
        Ok(Self {
            settings,
            goal,
            orientation,
            filter,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &PolicySettings {
        &self.settings
    }

    /// The buffered sphere in use.
    pub fn sphere(&self) -> &Ball<3> {
        self.filter.values()[0].safety()
    }

    /// One tick at the TCP pose `tcp`, with the watchdog's sphere (`None`: keep the last one).
    pub fn tick(
        &mut self,
        tcp: &Isometry3<f64>,
        sphere: Option<&SphereEstimate>,
    ) -> Result<PolicyTick, PolicyError> {
        let p = tcp.translation.vector;
        if !(p.iter().all(|v| v.is_finite()) && tcp.rotation.coords.iter().all(|v| v.is_finite())) {
            return Err(PolicyError::NotFinite);
        }
        let angular = self.orientation_hold(&tcp.rotation);
        let distance_to_goal = (p - self.goal).norm();
        let mut blocked = None;
        if let Some(sphere) = sphere {
            let ball = buffered(sphere, self.settings.safety_buffer)?;
            match self.filter.values_mut()[0].set_safety(ball) {
                Ok(()) => {}
                Err(reach_value::Error::AttractorNotClear { .. }) => blocked = Some(ball),
                Err(e) => return Err(e.into()),
            }
        }
        let outcome = self.filter.filter(&p)?;
        let nominal = Twist {
            linear: outcome.nominal,
            angular,
        };
        let value = outcome.value.unwrap_or(outcome.safety);
        if let Some(ball) = blocked {
            return Ok(PolicyTick {
                nominal,
                filtered: Twist {
                    linear: Vector3::zeros(),
                    angular,
                },
                value,
                safety: ball.value(&p),
                status: PolicyStatus::GoalBlocked,
                distance_to_goal,
            });
        }
        let mut linear = outcome.command;
        let speed = linear.norm();
        if speed > self.settings.max_linear_speed {
            linear *= self.settings.max_linear_speed / speed;
        }
        Ok(PolicyTick {
            nominal,
            filtered: Twist { linear, angular },
            value,
            safety: outcome.safety,
            status: PolicyStatus::Filter(outcome.status),
            distance_to_goal,
        })
    }

    /// w = k_w log(R* R^T), capped at `max_angular_speed`.
    fn orientation_hold(&self, rotation: &UnitQuaternion<f64>) -> Vector3<f64> {
        let error = (self.orientation * rotation.inverse()).scaled_axis();
        let mut w = self.settings.orientation_gain * error;
        let speed = w.norm();
        if speed > self.settings.max_angular_speed {
            w *= self.settings.max_angular_speed / speed;
        }
        w
    }
}

/// The watchdog's sphere with the buffer added.
fn buffered(sphere: &SphereEstimate, buffer: f64) -> Result<Ball<3>, geometry::Error> {
    Ball::new(Vector3::from(sphere.centre), sphere.radius + buffer)
}

/// The filter status as the log records it.
pub fn status_record(status: PolicyStatus) -> crate::log::FilterStatusRecord {
    use crate::log::FilterStatusRecord as R;
    match status {
        PolicyStatus::Filter(FilterStatus::Passthrough) => R::Passthrough,
        PolicyStatus::Filter(FilterStatus::Corrected) => R::Corrected,
        PolicyStatus::Filter(FilterStatus::Infeasible {
            fallback: Fallback::Priority { kept },
        }) => R::InfeasiblePriority {
            kept: u32::try_from(kept).unwrap_or(u32::MAX),
        },
        PolicyStatus::Filter(FilterStatus::Infeasible {
            fallback: Fallback::Stop,
        })
        | PolicyStatus::GoalBlocked => R::InfeasibleStop,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use std::time::Duration;

    fn settings() -> PolicySettings {
        PolicySettings {
            goal: [0.45, 0.2, 0.4],
            gain: 1.0,
            max_linear_speed: 0.1,
            orientation_gain: 1.0,
            max_angular_speed: 0.5,
            safety_buffer: 0.02,
            filter: BarrierSettings::default(),
            value: ClosedFormSettings::default(),
        }
    }

    fn sphere(centre: [f64; 3]) -> SphereEstimate {
        SphereEstimate {
            body: 0,
            centre,
            radius: 0.05,
            inflation: 0.0,
            age: Duration::ZERO,
        }
    }

    #[test]
    fn a_far_sphere_passes_the_ds_through_at_the_speed_cap() {
        let mut p =
            TaskPolicy::new(settings(), UnitQuaternion::identity(), &sphere([2.0; 3])).unwrap();
        let tcp = Isometry3::translation(0.55, 0.0, 0.5);
        let t = p.tick(&tcp, None).unwrap();
        assert_eq!(t.status, PolicyStatus::Filter(FilterStatus::Passthrough));
        let f = -(Vector3::new(0.55, 0.0, 0.5) - Vector3::new(0.45, 0.2, 0.4));
        assert!((t.nominal.linear - f).norm() < 1e-12);
        assert!((t.filtered.linear.norm() - 0.1).abs() < 1e-12);
        assert!(t.filtered.linear.normalize().dot(&f.normalize()) > 1.0 - 1e-12);
        assert!(t.angular_is_zero());
    }

    impl PolicyTick {
        fn angular_is_zero(&self) -> bool {
            self.filtered.angular.norm() < 1e-15
        }
    }

    #[test]
    fn a_sphere_in_the_path_is_corrected_and_keeps_the_barrier_row() {
        let mut p =
            TaskPolicy::new(settings(), UnitQuaternion::identity(), &sphere([2.0; 3])).unwrap();
        let tcp = Isometry3::translation(0.55, 0.0, 0.5);
        // Halfway along the straight line to the goal.
        let s = sphere([0.5, 0.1, 0.45]);
        let t = p.tick(&tcp, Some(&s)).unwrap();
        assert_eq!(t.status, PolicyStatus::Filter(FilterStatus::Corrected));
        assert!(t.value >= -1e-9 || t.safety > 0.0);
        let h: f64 = (Vector3::new(0.55, 0.0, 0.5) - Vector3::new(0.5, 0.1, 0.45)).norm() - 0.07;
        assert!((t.safety - h).abs() < 1e-12);
        assert!(t.filtered.linear.norm() <= 0.1 + 1e-12);
        assert!((t.filtered.linear - t.nominal.linear).norm() > 1e-3);
    }

    #[test]
    fn a_sphere_on_the_goal_blocks_and_commands_no_linear_velocity() {
        let mut p =
            TaskPolicy::new(settings(), UnitQuaternion::identity(), &sphere([2.0; 3])).unwrap();
        let tcp = Isometry3::translation(0.55, 0.0, 0.5);
        let t = p.tick(&tcp, Some(&sphere([0.45, 0.2, 0.4]))).unwrap();
        assert_eq!(t.status, PolicyStatus::GoalBlocked);
        assert_eq!(t.filtered.linear, Vector3::zeros());
        assert!(t.safety > 0.0);
        // The previous sphere is kept.
        assert_eq!(p.sphere().centre(), &Vector3::from([2.0; 3]));
    }

    #[test]
    fn the_orientation_hold_turns_back_toward_the_start() {
        let mut p =
            TaskPolicy::new(settings(), UnitQuaternion::identity(), &sphere([2.0; 3])).unwrap();
        let tilted = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.2));
        let tcp = Isometry3::from_parts(nalgebra::Translation3::new(0.55, 0.0, 0.5), tilted);
        let t = p.tick(&tcp, None).unwrap();
        assert!((t.filtered.angular - Vector3::new(0.0, 0.0, -0.2)).norm() < 1e-12);
        let far = UnitQuaternion::from_scaled_axis(Vector3::new(2.0, 0.0, 0.0));
        let tcp = Isometry3::from_parts(nalgebra::Translation3::new(0.55, 0.0, 0.5), far);
        let t = p.tick(&tcp, None).unwrap();
        assert!((t.filtered.angular.norm() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn bad_settings_are_refused() {
        let o = UnitQuaternion::identity();
        let s = sphere([2.0; 3]);
        for bad in [
            PolicySettings {
                gain: 0.0,
                ..settings()
            },
            PolicySettings {
                max_linear_speed: f64::NAN,
                ..settings()
            },
            PolicySettings {
                safety_buffer: -0.1,
                ..settings()
            },
            PolicySettings {
                goal: [0.0, f64::INFINITY, 0.0],
                ..settings()
            },
        ] {
            assert!(matches!(
                TaskPolicy::new(bad, o, &s),
                Err(PolicyError::BadSetting { .. })
            ));
        }
        // A first sphere on the goal breaks Assumption 3.
        assert!(matches!(
            TaskPolicy::new(settings(), o, &sphere([0.45, 0.2, 0.4])),
            Err(PolicyError::Value(_))
        ));
        let mut p = TaskPolicy::new(settings(), o, &s).unwrap();
        let nan = Isometry3::translation(f64::NAN, 0.0, 0.0);
        assert_eq!(p.tick(&nan, None).err(), Some(PolicyError::NotFinite));
    }

    #[test]
    fn the_point_velocity_is_the_rigid_body_velocity() {
        // A body turning about z at 1 rad/s through the origin: the point (1, 0, 0) moves
        // along +y at 1 m/s.
        let v = point_velocity(
            &Vector3::zeros(),
            &Vector3::new(0.0, 0.0, 1.0),
            &Vector3::new(1.0, 0.0, 0.0),
        );
        assert!((v - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-15);
    }
}
