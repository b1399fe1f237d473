"""ROS 2 message definitions (ros2msg text with dependencies) for writing synthetic test bags."""

SEP = "\n================================================================================\nMSG: "
HEADER = "builtin_interfaces/Time stamp\nstring frame_id" + SEP + "builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
VEC = "geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z"
QUAT = "geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w"
POINT = "geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z"

IMU = (
    "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
    "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
    "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance"
    + SEP
    + "std_msgs/Header\n"
    + HEADER
    + SEP
    + QUAT
    + SEP
    + VEC
)
ODOM = (
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
    "geometry_msgs/TwistWithCovariance twist"
    + SEP
    + "std_msgs/Header\n"
    + HEADER
    + SEP
    + "geometry_msgs/PoseWithCovariance\ngeometry_msgs/Pose pose\nfloat64[36] covariance"
    + SEP
    + "geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation"
    + SEP
    + POINT
    + SEP
    + QUAT
    + SEP
    + "geometry_msgs/TwistWithCovariance\ngeometry_msgs/Twist twist\nfloat64[36] covariance"
    + SEP
    + "geometry_msgs/Twist\ngeometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular"
    + SEP
    + VEC
)
FLOAT64 = "float64 data"


def header(t: float) -> dict:
    sec = int(t)
    return {"stamp": {"sec": sec, "nanosec": int(round((t - sec) * 1e9))}, "frame_id": "base_link"}


POSE_STAMPED = (
    "std_msgs/Header header\ngeometry_msgs/Pose pose"
    + SEP
    + "std_msgs/Header\n"
    + HEADER
    + SEP
    + "geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation"
    + SEP
    + POINT
    + SEP
    + QUAT
)
TWIST_STAMPED = (
    "std_msgs/Header header\ngeometry_msgs/Twist twist"
    + SEP
    + "std_msgs/Header\n"
    + HEADER
    + SEP
    + "geometry_msgs/Twist\ngeometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular"
    + SEP
    + VEC
)
VECTOR3_STAMPED = (
    "std_msgs/Header header\ngeometry_msgs/Vector3 vector" + SEP + "std_msgs/Header\n" + HEADER + SEP + VEC
)
QUATERNION_STAMPED = (
    "std_msgs/Header header\ngeometry_msgs/Quaternion quaternion" + SEP + "std_msgs/Header\n" + HEADER + SEP + QUAT
)
