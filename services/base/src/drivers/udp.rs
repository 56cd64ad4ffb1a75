//! Generic UDP velocity sink: one datagram per set-point (see [`crate::wire`]).

use std::net::{SocketAddr, UdpSocket};

use crate::wire::{Encoding, SetPoint};
use crate::{BaseDriver, Velocity};

pub struct UdpSink {
    socket: UdpSocket,
    target: SocketAddr,
    encoding: Encoding,
}

impl UdpSink {
    pub fn connect(target: &str, encoding: Encoding) -> std::io::Result<UdpSink> {
        let target: SocketAddr = target.parse().map_err(|e| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("UDP target {target:?} is not host:port ({e})"),
            )
        })?;
        let bind = if target.is_ipv4() {
            "0.0.0.0:0"
        } else {
            "[::]:0"
        };
        let socket = UdpSocket::bind(bind)?;
        Ok(UdpSink {
            socket,
            target,
            encoding,
        })
    }

    fn put(&mut self, p: SetPoint) -> std::io::Result<()> {
        self.socket
            .send_to(&p.encode(self.encoding), self.target)
            .map(|_| ())
    }
}

impl BaseDriver for UdpSink {
    fn describe(&self) -> String {
        format!("udp {} ({:?})", self.target, self.encoding)
    }

    fn send(&mut self, seq: u32, velocity: Velocity, valid_ms: u16) -> std::io::Result<()> {
        self.put(SetPoint::moving(seq, velocity, valid_ms))
    }

    fn stop(&mut self, seq: u32) -> std::io::Result<()> {
        self.put(SetPoint::stopped(seq))
    }
}
