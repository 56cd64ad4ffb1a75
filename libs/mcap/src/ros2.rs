//! The ROS 2 messages a session's standard topics are written as, so that Foxglove and ROS 2's
//! bag tools read them without our code: `sensor_msgs/msg/Image` (frames, masks),
//! `geometry_msgs/msg/TwistStamped` (commands), `nav_msgs/msg/Odometry`. Each schema is the
//! `ros2msg` text rosbag2 stores: the message's definition, then every nested one after a line
//! of `=`.

use crate::cdr::{CdrError, CdrReader, CdrWriter};

const SEPARATOR: &str =
    "================================================================================\n";

const HEADER: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const TIME: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
const TWIST: &str =
    "MSG: geometry_msgs/Twist\ngeometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n";
const VECTOR3: &str = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n";

/// A ROS 2 message type: its name as schemas carry it and its `ros2msg` definition.
pub struct Ros2Type {
    pub name: &'static str,
    pub definition: String,
}

fn definition(main: &str, nested: &[&str]) -> String {
    let mut s = main.to_string();
    for n in nested {
        s.push_str(SEPARATOR);
        s.push_str(n);
    }
    s
}

pub fn image_type() -> Ros2Type {
    Ros2Type {
        name: "sensor_msgs/msg/Image",
        definition: definition(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
            &[HEADER, TIME],
        ),
    }
}

pub fn twist_stamped_type() -> Ros2Type {
    Ros2Type {
        name: "geometry_msgs/msg/TwistStamped",
        definition: definition(
            "std_msgs/Header header\ngeometry_msgs/Twist twist\n",
            &[HEADER, TIME, TWIST, VECTOR3],
        ),
    }
}

pub fn odometry_type() -> Ros2Type {
    Ros2Type {
        name: "nav_msgs/msg/Odometry",
        definition: definition(
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
            &[
                HEADER,
                TIME,
                "MSG: geometry_msgs/PoseWithCovariance\ngeometry_msgs/Pose pose\nfloat64[36] covariance\n",
                "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
                "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n",
                "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
                "MSG: geometry_msgs/TwistWithCovariance\ngeometry_msgs/Twist twist\nfloat64[36] covariance\n",
                TWIST,
                VECTOR3,
            ],
        ),
    }
}

/// `std_msgs/Header`: a CLOCK_MONOTONIC stamp in ns as seconds and nanoseconds.
fn header(w: &mut CdrWriter, stamp_ns: u64, frame_id: &str) {
    w.i32((stamp_ns / 1_000_000_000) as i32)
        .u32((stamp_ns % 1_000_000_000) as u32)
        .string(frame_id);
}

/// A raw image as `sensor_msgs/msg/Image` (`encoding` as ROS names it: "rgb8", "mono8"),
/// borrowing its pixels: what is encoded, and what is decoded.
#[derive(Debug)]
pub struct Image<'a> {
    pub stamp_ns: u64,
    pub frame_id: &'a str,
    pub width: u32,
    pub height: u32,
    pub encoding: &'a str,
    pub step: u32,
    pub data: &'a [u8],
}

pub fn encode_image(m: &Image, out: &mut Vec<u8>) {
    let mut w = CdrWriter::new(out);
    header(&mut w, m.stamp_ns, m.frame_id);
    w.u32(m.height)
        .u32(m.width)
        .string(m.encoding)
        .u8(0)
        .u32(m.step)
        .bytes(m.data);
}

fn vector3(w: &mut CdrWriter, v: [f64; 3]) {
    w.f64(v[0]).f64(v[1]).f64(v[2]);
}

/// A planar velocity command (`v` forward, `w` counter-clockwise) as `TwistStamped`.
pub fn encode_twist_stamped(stamp_ns: u64, frame_id: &str, v: f64, w_z: f64, out: &mut Vec<u8>) {
    let mut w = CdrWriter::new(out);
    header(&mut w, stamp_ns, frame_id);
    vector3(&mut w, [v, 0.0, 0.0]);
    vector3(&mut w, [0.0, 0.0, w_z]);
}

/// A planar pose and velocity as `nav_msgs/msg/Odometry`; covariances are zero (unknown).
pub struct OdometryOut<'a> {
    pub stamp_ns: u64,
    pub frame_id: &'a str,
    pub child_frame_id: &'a str,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub v: f64,
    pub w: f64,
}

pub fn encode_odometry(m: &OdometryOut, out: &mut Vec<u8>) {
    let mut w = CdrWriter::new(out);
    header(&mut w, m.stamp_ns, m.frame_id);
    w.string(m.child_frame_id);
    vector3(&mut w, [m.x, m.y, 0.0]);
    let (s, c) = (m.theta / 2.0).sin_cos();
    w.f64(0.0).f64(0.0).f64(s).f64(c);
    for _ in 0..36 {
        w.f64(0.0);
    }
    vector3(&mut w, [m.v, 0.0, 0.0]);
    vector3(&mut w, [0.0, 0.0, m.w]);
    for _ in 0..36 {
        w.f64(0.0);
    }
}

pub fn decode_image(cdr: &[u8]) -> Result<Image<'_>, CdrError> {
    let mut r = CdrReader::new(cdr)?;
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id")?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    let encoding = r.string("encoding")?;
    let _big_endian = r.u8("is_bigendian")?;
    let step = r.u32("step")?;
    let data = r.bytes("data")?;
    Ok(Image {
        stamp_ns: (sec.max(0) as u64) * 1_000_000_000 + nanosec as u64,
        frame_id,
        width,
        height,
        encoding,
        step,
        data,
    })
}

/// `sensor_msgs/msg/CompressedImage`'s payload: its format ("jpeg", "png", ...) and bytes.
pub fn decode_compressed_image(cdr: &[u8]) -> Result<(&str, &[u8]), CdrError> {
    let mut r = CdrReader::new(cdr)?;
    r.i32("header.stamp.sec")?;
    r.u32("header.stamp.nanosec")?;
    r.string("header.frame_id")?;
    let format = r.string("format")?;
    Ok((format, r.bytes("data")?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_image_decodes_to_what_was_encoded() {
        let data: Vec<u8> = (0..2 * 3 * 3).map(|i| i as u8).collect();
        let mut buf = Vec::new();
        encode_image(
            &Image {
                stamp_ns: 12_345_000_000_678,
                frame_id: "camera",
                width: 3,
                height: 2,
                encoding: "rgb8",
                step: 9,
                data: &data,
            },
            &mut buf,
        );
        let m = decode_image(&buf).unwrap();
        assert_eq!((m.width, m.height, m.step), (3, 2, 9));
        assert_eq!((m.encoding, m.frame_id), ("rgb8", "camera"));
        assert_eq!(m.stamp_ns, 12_345_000_000_678);
        assert_eq!(m.data, &data[..]);
        assert!(decode_image(&buf[..buf.len() - 1]).is_err());
    }

    #[test]
    fn odometry_has_the_size_ros_2_gives_it() {
        let mut buf = Vec::new();
        encode_odometry(
            &OdometryOut {
                stamp_ns: 1,
                frame_id: "odom",
                child_frame_id: "base_link",
                x: 1.0,
                y: 2.0,
                theta: 0.5,
                v: 0.3,
                w: 0.1,
            },
            &mut buf,
        );
        // Header: stamp 8 bytes, frame id 4 + 5 (to 17); child id length at 20, text to 34;
        // the first float64 at 40: pose 7 + 36, twist 6 + 36 of them.
        assert_eq!(buf.len(), 4 + 40 + 8 * (7 + 36 + 6 + 36));
    }
}
