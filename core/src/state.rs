//! The robot's state as the paper splits it, and small value types shared by
//! every block.
//!
//! The paper's state is `s = [x, y, θ]` with known kinematics (eq. 18) and
//! `ξ = [v, ω]` with learned dynamics (eq. 19). One input `u` drives each
//! channel of `ξ`: the speed command drives `v`, the turn-rate command `ω`.

use crate::scalar::Scalar;

/// Planar pose `s = [x, y, θ]`: metres and radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose<T> {
    /// East, m.
    pub x: T,
    /// North, m.
    pub y: T,
    /// Heading from the x axis, counter-clockwise, rad.
    pub theta: T,
}

/// Body velocity `ξ = [v, ω]`: forward speed (m/s) and turn rate (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist<T> {
    /// Forward speed, m/s.
    pub v: T,
    /// Turn rate, rad/s (counter-clockwise positive).
    pub omega: T,
}

/// Full state `[s, ξ]` of the unicycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State<T> {
    /// Known-dynamics part.
    pub pose: Pose<T>,
    /// Learned-dynamics part.
    pub twist: Twist<T>,
}

/// The two channels of `ξ`, each with its own input, input-feature model
/// pair and online model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Forward speed `v`, driven by `v_cmd`.
    Speed = 0,
    /// Turn rate `ω`, driven by `ω_cmd`.
    TurnRate = 1,
}

impl Channel {
    /// Both channels in index order.
    pub const ALL: [Channel; 2] = [Channel::Speed, Channel::TurnRate];

    /// Index of the channel (0 = speed, 1 = turn rate).
    #[inline]
    pub const fn index(self) -> usize {
        self as usize
    }
}

impl<T: Scalar> State<T> {
    /// At rest at the origin, heading along x.
    pub const ZERO: Self = State {
        pose: Pose {
            x: T::ZERO,
            y: T::ZERO,
            theta: T::ZERO,
        },
        twist: Twist {
            v: T::ZERO,
            omega: T::ZERO,
        },
    };
}

impl<T: Scalar> Twist<T> {
    /// The channel's component.
    #[inline]
    pub fn get(&self, c: Channel) -> T {
        match c {
            Channel::Speed => self.v,
            Channel::TurnRate => self.omega,
        }
    }

    /// `true` when both components are finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.v.finite() && self.omega.finite()
    }
}

impl<T: Scalar> State<T> {
    /// `true` when every component is finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.pose.x.finite()
            && self.pose.y.finite()
            && self.pose.theta.finite()
            && self.twist.is_finite()
    }
}

/// A closed interval `[lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Interval<T> {
    /// Lower end.
    pub lo: T,
    /// Upper end.
    pub hi: T,
}

impl<T: Scalar> Interval<T> {
    /// `[0, 0]`.
    pub const ZERO: Self = Interval {
        lo: T::ZERO,
        hi: T::ZERO,
    };

    /// `[lo, hi]`; `None` unless both ends are finite and `lo <= hi`.
    pub fn new(lo: T, hi: T) -> Option<Self> {
        (lo.finite() && hi.finite() && lo <= hi).then_some(Self { lo, hi })
    }

    /// The point of the interval nearest to `x`. NaN has no nearest point:
    /// it maps to the point nearest to zero, the safe value of a command
    /// (an end would mean full reverse or a full turn).
    #[inline]
    pub fn clamp(&self, x: T) -> T {
        let x = if x.partial_cmp(&x).is_none() {
            T::ZERO
        } else {
            x
        };
        if x >= self.hi {
            self.hi
        } else if x > self.lo {
            x
        } else {
            self.lo
        }
    }

    /// `true` when `lo <= x <= hi`.
    #[inline]
    pub fn contains(&self, x: T) -> bool {
        self.lo <= x && x <= self.hi
    }
}
