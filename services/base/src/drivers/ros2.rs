//! ROS 2 robots without linking ROS: `geometry_msgs/msg/Twist` on `cmd_vel` through zenoh, for a
//! robot running `zenoh-bridge-ros2dds` (which maps the zenoh key `cmd_vel` to the ROS topic
//! `/cmd_vel`). The CDR encoding is always built (and tested); the zenoh transport needs the
//! `ros2-zenoh` cargo feature.

use crate::Velocity;

/// A `geometry_msgs/msg/Twist` as a ROS 2 serialized message: the 4-byte CDR encapsulation header
/// (little-endian CDR) and six float64 (linear x y z, angular x y z), 8-byte aligned after the header.
pub fn twist_cdr(v: Velocity) -> [u8; 52] {
    let mut b = [0u8; 52];
    b[..4].copy_from_slice(&[0x00, 0x01, 0x00, 0x00]);
    let fields = [v.v, 0.0, 0.0, 0.0, 0.0, v.w];
    for (i, f) in fields.iter().enumerate() {
        b[4 + 8 * i..12 + 8 * i].copy_from_slice(&f.to_le_bytes());
    }
    b
}

#[cfg(feature = "ros2-zenoh")]
pub use transport::ZenohTwist;

#[cfg(feature = "ros2-zenoh")]
mod transport {
    use zenoh::Wait;

    use super::twist_cdr;
    use crate::{BaseDriver, Velocity};

    pub struct ZenohTwist {
        // Declared before the session so it is undeclared first.
        publisher: zenoh::pubsub::Publisher<'static>,
        _session: zenoh::Session,
        key: String,
        endpoint: Option<String>,
    }

    impl ZenohTwist {
        /// `endpoint`: a zenoh locator of the bridge (`tcp/192.168.1.10:7447`), or `None` to find
        /// it by multicast scouting on the local network.
        pub fn open(key: &str, endpoint: Option<&str>) -> std::io::Result<ZenohTwist> {
            let err = |e: zenoh::Error| std::io::Error::other(format!("zenoh: {e}"));
            let mut config = zenoh::Config::default();
            if let Some(ep) = endpoint {
                config
                    .insert_json5("connect/endpoints", &format!("[{ep:?}]"))
                    .and_then(|_| config.insert_json5("scouting/multicast/enabled", "false"))
                    .map_err(|e| std::io::Error::other(format!("zenoh endpoint {ep:?}: {e}")))?;
            }
            let session = zenoh::open(config).wait().map_err(err)?;
            let publisher = session
                .declare_publisher(key.to_string())
                .wait()
                .map_err(err)?;
            Ok(ZenohTwist {
                publisher,
                _session: session,
                key: key.to_string(),
                endpoint: endpoint.map(str::to_string),
            })
        }

        fn put(&mut self, v: Velocity) -> std::io::Result<()> {
            self.publisher
                .put(twist_cdr(v).to_vec())
                .wait()
                .map_err(|e| std::io::Error::other(format!("zenoh put: {e}")))
        }
    }

    impl BaseDriver for ZenohTwist {
        fn describe(&self) -> String {
            format!(
                "ROS 2 Twist on zenoh key {:?} via {}",
                self.key,
                self.endpoint.as_deref().unwrap_or("scouting")
            )
        }

        fn send(&mut self, _seq: u32, velocity: Velocity, _valid_ms: u16) -> std::io::Result<()> {
            self.put(velocity)
        }

        fn stop(&mut self, _seq: u32) -> std::io::Result<()> {
            self.put(Velocity::default())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn twist_has_the_ros2_cdr_layout() {
        let b = twist_cdr(Velocity { v: 0.5, w: -0.25 });
        assert_eq!(&b[..4], &[0, 1, 0, 0], "CDR little-endian encapsulation");
        assert_eq!(&b[4..12], &0.5f64.to_le_bytes(), "linear.x");
        assert!(b[12..44].iter().all(|x| *x == 0), "linear.y/z, angular.x/y");
        assert_eq!(&b[44..52], &(-0.25f64).to_le_bytes(), "angular.z");
    }

    /// Publisher and subscriber in one process over zenoh (peer mode, loopback).
    #[cfg(feature = "ros2-zenoh")]
    #[test]
    fn twists_arrive_at_a_zenoh_subscriber() {
        use crate::BaseDriver;
        use zenoh::Wait;
        let key = format!("pixelnav/test/{}/cmd_vel", std::process::id());
        // The "bridge" listens on a loopback port; no multicast scouting needed.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut listen = zenoh::Config::default();
        listen
            .insert_json5("listen/endpoints", &format!("[{endpoint:?}]"))
            .unwrap();
        listen
            .insert_json5("scouting/multicast/enabled", "false")
            .unwrap();
        let sub_session = zenoh::open(listen).wait().unwrap();
        let sub = sub_session.declare_subscriber(&key).wait().unwrap();
        let mut driver = ZenohTwist::open(&key, Some(&endpoint)).unwrap();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        loop {
            driver.send(1, Velocity { v: 0.3, w: 0.1 }, 100).unwrap();
            if let Ok(Some(s)) = sub.recv_timeout(std::time::Duration::from_millis(100)) {
                let bytes = s.payload().to_bytes();
                assert_eq!(&bytes[..], &twist_cdr(Velocity { v: 0.3, w: 0.1 })[..]);
                break;
            }
            assert!(std::time::Instant::now() < deadline, "no Twist received");
        }
    }
}
