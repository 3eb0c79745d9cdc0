//! The goal chart x_hat = Log(H_o^-1 H) and the twists of a chart velocity (docs/math.md,
//! "SE(3) charts").

use crate::{adjoint, exp, log, right_jacobian, right_jacobian_inverse, Error};
use nalgebra::{Isometry3, Vector3, Vector6};

/// An end-effector twist in the base frame: the frame origin's (the TCP's) linear velocity p_dot
/// (m/s) and the angular velocity w (rad/s), both in base coordinates. The same split as the
/// arm's twist shaper takes.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct BaseTwist {
    /// p_dot, m/s.
    pub linear: Vector3<f64>,
    /// w, rad/s.
    pub angular: Vector3<f64>,
}

/// The chart of poses around a goal pose H_o: x_hat = Log(H_o^-1 H) in R^6 (translation first),
/// zero at the goal, with H = H_o Exp(x_hat) back (the paper's Sec. "SE(3) Reachability").
///
/// With G = H_o^-1 H = Exp(x_hat) and H_o fixed, H^-1 H_dot = G^-1 G_dot = J_r(x_hat) x_hat_dot:
/// the chart velocity's body twist is J_r(x_hat) x_hat_dot, and back
/// x_hat_dot = J_r(x_hat)^-1 V_b.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoalChart {
    goal: Isometry3<f64>,
    goal_inverse: Isometry3<f64>,
}

fn check_pose(what: &'static str, h: &Isometry3<f64>) -> Result<(), Error> {
    let finite = h.translation.vector.iter().all(|v| v.is_finite())
        && h.rotation.quaternion().coords.iter().all(|v| v.is_finite());
    if finite {
        Ok(())
    } else {
        Err(Error::NotFinite { what })
    }
}

fn check_vector(what: &'static str, v: &Vector6<f64>) -> Result<(), Error> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(Error::NotFinite { what })
    }
}

impl GoalChart {
    /// The chart around `goal`; an error for a non-finite pose.
    pub fn new(goal: Isometry3<f64>) -> Result<Self, Error> {
        check_pose("goal pose", &goal)?;
        Ok(Self {
            goal,
            goal_inverse: goal.inverse(),
        })
    }

    /// H_o.
    pub fn goal(&self) -> &Isometry3<f64> {
        &self.goal
    }

    /// x_hat = Log(H_o^-1 H), rotation angle in [0, pi].
    pub fn chart(&self, pose: &Isometry3<f64>) -> Result<Vector6<f64>, Error> {
        check_pose("pose", pose)?;
        Ok(log(&(self.goal_inverse * pose)))
    }

    /// H = H_o Exp(x_hat).
    pub fn pose(&self, x_hat: &Vector6<f64>) -> Result<Isometry3<f64>, Error> {
        check_vector("chart vector", x_hat)?;
        Ok(self.goal * exp(x_hat))
    }

    /// The end-effector position p(x_hat) = t_o + R_o J_l(phi) rho of H_o Exp(x_hat)
    /// ([`crate::chart_position`]).
    pub fn position(&self, x_hat: &Vector6<f64>) -> Result<Vector3<f64>, Error> {
        check_vector("chart vector", x_hat)?;
        Ok(crate::chart_position(&self.goal, x_hat))
    }

    /// The body twist H^-1 H_dot = J_r(x_hat) x_hat_dot (translation first, moving frame).
    pub fn body_twist(
        &self,
        x_hat: &Vector6<f64>,
        x_hat_dot: &Vector6<f64>,
    ) -> Result<Vector6<f64>, Error> {
        check_vector("chart vector", x_hat)?;
        check_vector("chart velocity", x_hat_dot)?;
        Ok(right_jacobian(x_hat) * x_hat_dot)
    }

    /// The spatial twist H_dot H^-1 = Ad_H J_r(x_hat) x_hat_dot (translation first, base frame:
    /// its linear part is the velocity of the point at the base origin).
    pub fn spatial_twist(
        &self,
        x_hat: &Vector6<f64>,
        x_hat_dot: &Vector6<f64>,
    ) -> Result<Vector6<f64>, Error> {
        let body = self.body_twist(x_hat, x_hat_dot)?;
        Ok(adjoint(&(self.goal * exp(x_hat))) * body)
    }

    /// The base-frame twist (p_dot, w) = (R v_b, R w_b) of a chart velocity, R the rotation of
    /// H_o Exp(x_hat).
    pub fn base_twist(
        &self,
        x_hat: &Vector6<f64>,
        x_hat_dot: &Vector6<f64>,
    ) -> Result<BaseTwist, Error> {
        let body = self.body_twist(x_hat, x_hat_dot)?;
        let rotation = (self.goal * exp(x_hat)).rotation;
        Ok(BaseTwist {
            linear: rotation * body.fixed_rows::<3>(0).into_owned(),
            angular: rotation * body.fixed_rows::<3>(3).into_owned(),
        })
    }

    /// The chart velocity of a base-frame twist at x_hat: x_hat_dot = J_r(x_hat)^-1 (R^T p_dot,
    /// R^T w), the inverse of [`GoalChart::base_twist`] (rotation angles below 2 pi).
    pub fn chart_velocity(
        &self,
        x_hat: &Vector6<f64>,
        twist: &BaseTwist,
    ) -> Result<Vector6<f64>, Error> {
        check_vector("chart vector", x_hat)?;
        let joined = crate::join(&twist.linear, &twist.angular);
        check_vector("twist", &joined)?;
        let inverse = (self.goal * exp(x_hat)).rotation.inverse();
        let body = crate::join(&(inverse * twist.linear), &(inverse * twist.angular));
        Ok(right_jacobian_inverse(x_hat) * body)
    }
}
