"""rosbag2 MCAPs written with mcap_ros2.writer and the ROS 2 message definitions (the
`.msg` text of sensor_msgs, geometry_msgs, std_msgs, builtin_interfaces as ros2 bag record
stores them: the type, then each dependency after a line of '=' and `MSG: <type>`)."""

from __future__ import annotations

import io
import math

SEP = "=" * 80 + "\n"
TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
VECTOR3 = "float64 x\nfloat64 y\nfloat64 z\n"
QUATERNION = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
MULTIARRAY_DIMENSION = "string label\nuint32 size\nuint32 stride\n"
MULTIARRAY_LAYOUT = "MultiArrayDimension[] dim\nuint32 data_offset\n"


def _deps(*pairs: tuple[str, str]) -> str:
    return "".join(f"{SEP}MSG: {name}\n{text}" for name, text in pairs)


MSGDEFS = {
    "sensor_msgs/msg/JointState": "std_msgs/Header header\n\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
                                  "float64[] effort\n"
                                  + _deps(("std_msgs/Header", HEADER), ("builtin_interfaces/Time", TIME)),
    "sensor_msgs/msg/Imu": "std_msgs/Header header\n\ngeometry_msgs/Quaternion orientation\n"
                           "float64[9] orientation_covariance\n\ngeometry_msgs/Vector3 angular_velocity\n"
                           "float64[9] angular_velocity_covariance\n\ngeometry_msgs/Vector3 linear_acceleration\n"
                           "float64[9] linear_acceleration_covariance\n"
                           + _deps(("std_msgs/Header", HEADER), ("builtin_interfaces/Time", TIME),
                                   ("geometry_msgs/Quaternion", QUATERNION), ("geometry_msgs/Vector3", VECTOR3)),
    "geometry_msgs/msg/WrenchStamped": "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n"
                                       + _deps(("std_msgs/Header", HEADER), ("builtin_interfaces/Time", TIME),
                                               ("geometry_msgs/Wrench", "Vector3 force\nVector3 torque\n"),
                                               ("geometry_msgs/Vector3", VECTOR3)),
    "std_msgs/msg/Float64MultiArray": "MultiArrayLayout layout\nfloat64[] data\n"
                                      + _deps(("std_msgs/MultiArrayLayout", MULTIARRAY_LAYOUT),
                                              ("std_msgs/MultiArrayDimension", MULTIARRAY_DIMENSION)),
    "std_msgs/msg/String": "string data\n",
}

T0_NS = 1_765_000_000_000_000_000  # header stamps: Unix ns, Dec 2025
LATENCY_NS = 700_000  # log time = stamp + this (the recorder sees a message after its stamp)


def _stamp(t_ns: int) -> dict:
    return {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}


def needle_quaternion(theta: float, phi: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) turning +z onto the needle axis at azimuth theta, elevation phi (the
    convention of `sim.fktable.quaternion_angles`): rotation by phi about the horizontal
    axis (cos theta, sin theta, 0) -- its z column is (sin phi sin theta, -sin phi cos theta, cos phi)."""
    s = math.sin(phi / 2)
    return math.cos(phi / 2), s * math.cos(theta), s * math.sin(theta), 0.0


def truth(i: int) -> dict[str, float]:
    """The known signals of sample i (SI)."""
    t = i * 1e-3
    return {"slave_q1_m": 0.01 * math.sin(2 * math.pi * t), "slave_q2_m": 0.004 + 0.002 * t,
            "master_q1_m": 0.011 * math.sin(2 * math.pi * t), "theta": 0.3 + 0.1 * t, "phi": 0.2 + 0.05 * t,
            "force_n": 1.5 + 0.5 * t, "line1_pa": 2.0e5 + 1e3 * i, "line2_pa": 1.5e5}


def write_bag(n: int = 200, *, joint_stamps: bool = True, extra_topic: bool = True, corrupt_at: int | None = None,
              chunk_size: int = 1 << 20) -> bytes:
    """A bag of `n` samples at 1 kHz on /joint_states (JointState, joints master_q1,
    slave_q1, slave_q2), /needle_imu (Imu), /needle_wrench (WrenchStamped), /pressures
    (Float64MultiArray, no header: log times) and, with `extra_topic`, /chatter (String,
    unmapped). `joint_stamps=False` leaves the JointState stamps unset (zero).
    `corrupt_at` cuts the CDR of that /joint_states message short."""
    from mcap_ros2.writer import Writer

    buf = io.BytesIO()
    w = Writer(buf, chunk_size=chunk_size)
    schemas = {name: w.register_msgdef(name, text) for name, text in MSGDEFS.items()}
    for i in range(n):
        t_ns = T0_NS + i * 1_000_000
        v = truth(i)
        head = {"stamp": _stamp(t_ns if joint_stamps else 0), "frame_id": "base"}
        js = {"header": head, "name": ["master_q1", "slave_q1", "slave_q2"],
              "position": [v["master_q1_m"], v["slave_q1_m"], v["slave_q2_m"]], "velocity": [], "effort": []}
        if corrupt_at == i:
            _write_raw_cut(w, schemas["sensor_msgs/msg/JointState"], js, t_ns + LATENCY_NS)
        else:
            w.write_message("/joint_states", schemas["sensor_msgs/msg/JointState"], js, log_time=t_ns + LATENCY_NS,
                            publish_time=t_ns + LATENCY_NS)
        qw, qx, qy, qz = needle_quaternion(v["theta"], v["phi"])
        imu = {"header": {"stamp": _stamp(t_ns), "frame_id": "needle"},
               "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}, "orientation_covariance": [0.0] * 9,
               "angular_velocity": {"x": 0.0, "y": 0.0, "z": 0.0}, "angular_velocity_covariance": [0.0] * 9,
               "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 9.81}, "linear_acceleration_covariance": [0.0] * 9}
        w.write_message("/needle_imu", schemas["sensor_msgs/msg/Imu"], imu, log_time=t_ns + LATENCY_NS,
                        publish_time=t_ns + LATENCY_NS)
        wrench = {"header": {"stamp": _stamp(t_ns), "frame_id": "tip"},
                  "wrench": {"force": {"x": 0.0, "y": 0.0, "z": v["force_n"]}, "torque": {"x": 0.0, "y": 0.0, "z": 0.0}}}
        w.write_message("/needle_wrench", schemas["geometry_msgs/msg/WrenchStamped"], wrench,
                        log_time=t_ns + LATENCY_NS, publish_time=t_ns + LATENCY_NS)
        arr = {"layout": {"dim": [], "data_offset": 0}, "data": [v["line1_pa"] / 1e3, v["line2_pa"] / 1e3]}  # kPa
        w.write_message("/pressures", schemas["std_msgs/msg/Float64MultiArray"], arr, log_time=t_ns + LATENCY_NS,
                        publish_time=t_ns + LATENCY_NS)
        if extra_topic and i % 100 == 0:
            w.write_message("/chatter", schemas["std_msgs/msg/String"], {"data": f"hello {i}"},
                            log_time=t_ns + LATENCY_NS, publish_time=t_ns + LATENCY_NS)
    w.finish()
    return buf.getvalue()


def _write_raw_cut(w, schema, message: dict, log_time: int) -> None:
    """A JointState whose CDR is cut after its header: a well-formed MCAP, corrupt CDR."""
    from mcap_ros2._dynamic import serialize_dynamic

    encode = serialize_dynamic(schema.name, schema.data.decode())[schema.name]
    data = encode(message)[:20]
    topic = "/joint_states"
    mw = w._writer  # the wrapped mcap Writer: the channel mcap_ros2 registered for the topic
    channel_id = w._channel_ids[topic]
    mw.add_message(channel_id=channel_id, log_time=log_time, data=data, publish_time=log_time)


PROFILE = """\
name = "ros-rig"
ignore = []
[columns]
"/joint_states.position[master_q1]" = "master_q1_m"
"/joint_states.position[slave_q1]" = "slave_q1_m"
"/joint_states.position[slave_q2]" = "slave_q2_m"
"/needle_imu.orientation.w" = "imu_qw"
"/needle_imu.orientation.x" = "imu_qx"
"/needle_imu.orientation.y" = "imu_qy"
"/needle_imu.orientation.z" = "imu_qz"
"/needle_wrench.wrench.force.z" = "needle_force_N"
"/pressures.data[0]" = { signal = "line1", unit = "kPa" }
"/pressures.data[1]" = { signal = "line2", unit = "kPa" }
"""
