//! The `ros2msg` definition texts of the messages in [`super::messages`],
//! and their concatenation with dependencies as ROS 2 tools write a schema:
//! the type's own text, then for each type it uses (depth first, each
//! once) a line of 80 `=`, a line `MSG: package/Type` and that type's
//! text. Field types are spelled with their package, so that no reader has
//! to resolve a name relative to the message's own package.

/// One type's definition: its name (`package/Type`), text and the types
/// its fields use.
struct Definition {
    name: &'static str,
    text: &'static str,
    uses: &'static [&'static str],
}

const DEFINITIONS: &[Definition] = &[
    Definition {
        name: "builtin_interfaces/Time",
        text: "int32 sec\nuint32 nanosec\n",
        uses: &[],
    },
    Definition {
        name: "std_msgs/Header",
        text: "builtin_interfaces/Time stamp\nstring frame_id\n",
        uses: &["builtin_interfaces/Time"],
    },
    Definition {
        name: "geometry_msgs/Point",
        text: "float64 x\nfloat64 y\nfloat64 z\n",
        uses: &[],
    },
    Definition {
        name: "geometry_msgs/Quaternion",
        text: "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
        uses: &[],
    },
    Definition {
        name: "geometry_msgs/Pose",
        text: "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
        uses: &["geometry_msgs/Point", "geometry_msgs/Quaternion"],
    },
    Definition {
        name: "geometry_msgs/PoseWithCovariance",
        text: "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
        uses: &["geometry_msgs/Pose"],
    },
    Definition {
        name: "geometry_msgs/PoseStamped",
        text: "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
        uses: &["std_msgs/Header", "geometry_msgs/Pose"],
    },
    Definition {
        name: "geometry_msgs/Vector3",
        text: "float64 x\nfloat64 y\nfloat64 z\n",
        uses: &[],
    },
    Definition {
        name: "geometry_msgs/Twist",
        text: "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
        uses: &["geometry_msgs/Vector3"],
    },
    Definition {
        name: "geometry_msgs/TwistWithCovariance",
        text: "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
        uses: &["geometry_msgs/Twist"],
    },
    Definition {
        name: "geometry_msgs/TwistStamped",
        text: "std_msgs/Header header\ngeometry_msgs/Twist twist\n",
        uses: &["std_msgs/Header", "geometry_msgs/Twist"],
    },
    Definition {
        name: "nav_msgs/Odometry",
        text: "std_msgs/Header header\nstring child_frame_id\n\
               geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
        uses: &[
            "std_msgs/Header",
            "geometry_msgs/PoseWithCovariance",
            "geometry_msgs/TwistWithCovariance",
        ],
    },
    Definition {
        name: "nav_msgs/Path",
        text: "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
        uses: &["std_msgs/Header", "geometry_msgs/PoseStamped"],
    },
];

/// The line between two definitions in a schema.
const SEPARATOR: &str =
    "================================================================================";

fn lookup(name: &str) -> &'static Definition {
    DEFINITIONS
        .iter()
        .find(|d| d.name == name)
        .unwrap_or_else(|| panic!("no definition of {name}: add it to DEFINITIONS"))
}

/// `package/msg/Type` as `package/Type`.
fn short(name: &str) -> String {
    name.replacen("/msg/", "/", 1)
}

/// The schema of one of the types in [`super::messages`], by its full name
/// (`nav_msgs/msg/Odometry`). A name without a definition here is a
/// programming error and panics.
pub fn definition(name: &str) -> String {
    let d = lookup(&short(name));
    definition_of(d.text, d.uses)
}

/// The schema of a message of our own: its `text`, then the definitions of
/// the types it `uses` and theirs (each by `package/Type`, and each one of
/// those here).
pub fn definition_of(text: &str, uses: &[&str]) -> String {
    let mut order: Vec<&'static Definition> = Vec::new();
    fn visit(name: &str, order: &mut Vec<&'static Definition>) {
        let d = lookup(name);
        if order.iter().any(|o| o.name == d.name) {
            return;
        }
        order.push(d);
        for u in d.uses {
            visit(u, order);
        }
    }
    for u in uses {
        visit(u, &mut order);
    }
    let mut out = text.to_owned();
    for d in order {
        if !out.ends_with('\n') {
            out.push('\n');
        }
        out.push_str(SEPARATOR);
        out.push_str("\nMSG: ");
        out.push_str(d.name);
        out.push('\n');
        out.push_str(d.text);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn odometry_lists_each_dependency_once_depth_first() {
        let text = definition("nav_msgs/msg/Odometry");
        let msgs: Vec<&str> = text
            .lines()
            .filter_map(|l| l.strip_prefix("MSG: "))
            .collect();
        assert_eq!(
            msgs,
            [
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "geometry_msgs/PoseWithCovariance",
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion",
                "geometry_msgs/TwistWithCovariance",
                "geometry_msgs/Twist",
                "geometry_msgs/Vector3",
            ]
        );
        assert!(text.starts_with("std_msgs/Header header\n"));
        assert_eq!(text.matches(SEPARATOR).count(), msgs.len());
    }
}
