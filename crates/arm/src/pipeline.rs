//! The 1 kHz command path from a target twist to a joint velocity command: twist shaper, damped
//! least-squares resolution, joint shaper.

use crate::chain::{JointVector, SerialChain};
use crate::error::Error;
use crate::limits::JointLimits;
use crate::resolve::{Resolution, ResolutionSettings, Resolver};
use crate::shaper::{JointCommand, JointShaper};
use crate::twist::{Twist, TwistShaper, TwistShaperSettings};

/// Settings of [`ArmShaper`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[non_exhaustive]
pub struct ArmShaperSettings {
    /// The twist shaper's (its `period` is also the joint shaper's).
    pub twist: TwistShaperSettings,
    /// The resolution's.
    pub resolution: ResolutionSettings,
}

impl ArmShaperSettings {
    /// These settings with [`ArmShaperSettings::twist`] set to `twist`.
    pub fn with_twist(mut self, twist: TwistShaperSettings) -> Self {
        self.twist = twist;
        self
    }
    /// These settings with [`ArmShaperSettings::resolution`] set to `resolution`.
    pub fn with_resolution(mut self, resolution: ResolutionSettings) -> Self {
        self.resolution = resolution;
        self
    }
}

/// One step of [`ArmShaper`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapedCommand {
    /// The shaped twist that was resolved.
    pub twist: Twist,
    /// Its resolution into joint velocities.
    pub resolution: Resolution,
    /// The joint command, within every joint limit.
    pub command: JointCommand,
}

/// Target twist to joint velocity command at 1 kHz: [`TwistShaper`] (jerk-limited twist), then
/// [`Resolver`] (DLS with posture term) at the measured configuration, then [`JointShaper`]
/// (joint limits hold at every step). Allocation-free per step.
#[derive(Debug, Clone)]
pub struct ArmShaper {
    chain: SerialChain,
    twist: TwistShaper,
    resolver: Resolver,
    joints: JointShaper,
}

impl ArmShaper {
    /// A shaper at rest at `q0` for `chain` within `limits` (margins already applied).
    pub fn new(
        chain: SerialChain,
        limits: &JointLimits,
        settings: &ArmShaperSettings,
        q0: &JointVector,
    ) -> Result<Self, Error> {
        Ok(Self {
            twist: TwistShaper::new(settings.twist)?,
            resolver: Resolver::new(settings.resolution, limits)?,
            joints: JointShaper::new(limits, q0, settings.twist.period)?,
            chain,
        })
    }

    /// The chain.
    pub fn chain(&self) -> &SerialChain {
        &self.chain
    }

    /// The joint shaper (its commanded state).
    pub fn joints(&self) -> &JointShaper {
        &self.joints
    }

    /// The twist shaper.
    pub fn twist(&self) -> &TwistShaper {
        &self.twist
    }

    /// One step toward `target` (the latest filtered twist, held between its 100 Hz updates) at
    /// the measured configuration `q`.
    pub fn step(&mut self, target: &Twist, q: &JointVector) -> Result<ShapedCommand, Error> {
        self.step_with_posture(target, q, 1.0)
    }

    /// [`ArmShaper::step`] with the null-space posture term weighted by `posture_weight` in
    /// [0, 1] ([`Resolver::resolve_with_posture`]): a caller that scales its target twist down
    /// to stop (a watchdog's ramp) passes the same scale, so that at zero every joint comes to
    /// rest rather than drifting toward the posture.
    pub fn step_with_posture(
        &mut self,
        target: &Twist,
        q: &JointVector,
        posture_weight: f64,
    ) -> Result<ShapedCommand, Error> {
        let kinematics = self.chain.kinematics(q)?;
        let twist = self.twist.step(target)?;
        let resolution =
            self.resolver
                .resolve_with_posture(&kinematics.jacobian, q, &twist, posture_weight)?;
        let command = self.joints.step(&resolution.joint_velocity)?;
        Ok(ShapedCommand {
            twist,
            resolution,
            command,
        })
    }
}
