//! ROS 2 messages as a rosbag2 holds them: the standard types a run is
//! logged as and a bag is read from ([`messages`]), their CDR bytes
//! ([`cdr`]) and their `ros2msg` definitions ([`definitions`]).
//!
//! The messages are hand-written serde structs matching the ROS 2
//! definitions, not types decoded from a bag's schemas at run time: the
//! reader needs three fixed types and the writer knows what it writes, so
//! a wrong field order or width is a compile-time struct, checked against
//! the independent Python readers in the tests, rather than a schema
//! parser of our own.
//!
//! ```
//! use infeat_sim::world::dataset::ros::{cdr, Odometry, Pose, RosMessage, Twist};
//!
//! let mut odom = Odometry::default();
//! odom.pose.pose = Pose::planar(1.0, 2.0, 0.3);
//! odom.twist.twist = Twist::planar(0.5, 0.1);
//! let bytes = cdr::encode(&odom);
//! let back: Odometry = cdr::decode(&bytes)?;
//! assert!((back.pose.pose.orientation.yaw() - 0.3).abs() < 1e-12);
//! assert!(Odometry::definition().contains("MSG: geometry_msgs/Quaternion"));
//! # Ok::<(), cdr::CdrError>(())
//! ```

pub mod cdr;
pub mod definitions;
pub mod messages;

pub use messages::{
    Covariance, Header, Odometry, Path, Point, Pose, PoseStamped, PoseWithCovariance, Quaternion,
    RosMessage, Time, Twist, TwistStamped, TwistWithCovariance, Vector3,
};
