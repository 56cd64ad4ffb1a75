//! Classic CAN frames over Linux SocketCAN (raw socket, non-blocking). The transport is a trait so
//! the protocol code above it can be exercised without a bus.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};

/// One classic CAN frame, standard or extended id, up to 8 data bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanFrame {
    pub id: u32,
    len: u8,
    data: [u8; 8],
}

impl CanFrame {
    /// `data` beyond 8 bytes is cut: classic CAN carries at most 8.
    pub fn new(id: u32, data: &[u8]) -> CanFrame {
        let len = data.len().min(8);
        let mut d = [0u8; 8];
        d[..len].copy_from_slice(&data[..len]);
        CanFrame {
            id,
            len: len as u8,
            data: d,
        }
    }

    pub fn data(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }

    /// The kernel's `struct can_frame`: id (host order, bit 31 = extended), len, 3 bytes of padding
    /// and reserved fields, 8 data bytes.
    fn to_wire(self) -> [u8; 16] {
        let mut w = [0u8; 16];
        let id = if self.id > 0x7FF {
            self.id | libc::CAN_EFF_FLAG
        } else {
            self.id
        };
        w[..4].copy_from_slice(&id.to_ne_bytes());
        w[4] = self.len;
        w[8..].copy_from_slice(&self.data);
        w
    }

    fn from_wire(w: &[u8; 16]) -> CanFrame {
        let raw = u32::from_ne_bytes([w[0], w[1], w[2], w[3]]);
        let id = if raw & libc::CAN_EFF_FLAG != 0 {
            raw & libc::CAN_EFF_MASK
        } else {
            raw & libc::CAN_SFF_MASK
        };
        CanFrame::new(id, &w[8..8 + (w[4].min(8) as usize)])
    }
}

pub trait CanTransport: Send {
    fn describe(&self) -> String;
    fn send(&mut self, frame: &CanFrame) -> std::io::Result<()>;
    /// The next received frame, or `None` when nothing is waiting.
    fn try_receive(&mut self) -> std::io::Result<Option<CanFrame>>;
}

/// A raw CAN socket bound to one interface (`can0`, `vcan0`).
pub struct CanSocket {
    fd: OwnedFd,
    interface: String,
}

impl CanSocket {
    pub fn open(interface: &str) -> std::io::Result<CanSocket> {
        let name = std::ffi::CString::new(interface).map_err(|_| {
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "interface name has a NUL")
        })?;
        // SAFETY: plain libc calls; the fd is owned right after creation.
        let raw = unsafe {
            libc::socket(
                libc::AF_CAN,
                libc::SOCK_RAW | libc::SOCK_NONBLOCK | libc::SOCK_CLOEXEC,
                libc::CAN_RAW,
            )
        };
        if raw < 0 {
            let e = std::io::Error::last_os_error();
            return Err(std::io::Error::new(
                e.kind(),
                format!("cannot open a CAN socket (is the can/can_raw kernel module loaded?): {e}"),
            ));
        }
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        let index = unsafe { libc::if_nametoindex(name.as_ptr()) };
        if index == 0 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!(
                    "no CAN interface {interface:?}: bring it up with \
                     `ip link set {interface} up type can bitrate 500000`"
                ),
            ));
        }
        // SAFETY: sockaddr_can is plain data; zeroed then filled with family and index.
        let mut addr: libc::sockaddr_can = unsafe { std::mem::zeroed() };
        addr.can_family = libc::AF_CAN as libc::sa_family_t;
        addr.can_ifindex = index as i32;
        let rc = unsafe {
            libc::bind(
                fd.as_raw_fd(),
                (&addr as *const libc::sockaddr_can).cast(),
                std::mem::size_of::<libc::sockaddr_can>() as libc::socklen_t,
            )
        };
        if rc != 0 {
            let e = std::io::Error::last_os_error();
            return Err(std::io::Error::new(
                e.kind(),
                format!("cannot bind to CAN interface {interface}: {e}"),
            ));
        }
        Ok(CanSocket {
            fd,
            interface: interface.to_string(),
        })
    }
}

impl CanTransport for CanSocket {
    fn describe(&self) -> String {
        self.interface.clone()
    }

    fn send(&mut self, frame: &CanFrame) -> std::io::Result<()> {
        let w = frame.to_wire();
        // SAFETY: writes 16 bytes from a stack buffer to our socket.
        let n = unsafe { libc::write(self.fd.as_raw_fd(), w.as_ptr().cast(), w.len()) };
        if n == w.len() as isize {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }

    fn try_receive(&mut self) -> std::io::Result<Option<CanFrame>> {
        let mut w = [0u8; 16];
        // SAFETY: reads at most 16 bytes into a stack buffer from our non-blocking socket.
        let n = unsafe { libc::read(self.fd.as_raw_fd(), w.as_mut_ptr().cast(), w.len()) };
        if n == w.len() as isize {
            return Ok(Some(CanFrame::from_wire(&w)));
        }
        let e = std::io::Error::last_os_error();
        if n < 0 && e.kind() == std::io::ErrorKind::WouldBlock {
            Ok(None)
        } else if n < 0 {
            Err(e)
        } else {
            Err(std::io::Error::other(format!(
                "short CAN read of {n} bytes"
            )))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_have_the_kernel_wire_layout() {
        let f = CanFrame::new(0x111, &[1, 2, 3]);
        let w = f.to_wire();
        assert_eq!(&w[..4], &0x111u32.to_ne_bytes());
        assert_eq!(w[4], 3);
        assert_eq!(&w[8..11], &[1, 2, 3]);
        assert_eq!(CanFrame::from_wire(&w), f);
        let ext = CanFrame::new(0x1234_5678 & libc::CAN_EFF_MASK, &[9; 12]);
        assert_eq!(ext.data().len(), 8, "classic CAN carries at most 8 bytes");
        assert_eq!(CanFrame::from_wire(&ext.to_wire()), ext);
        assert_eq!(
            std::mem::size_of::<libc::can_frame>(),
            16,
            "the layout above matches the kernel's"
        );
    }

    /// On a kernel with vcan (`ip link add vcan0 type vcan && ip link set vcan0 up`), a frame sent
    /// by one socket is received by another. Elsewhere the test says why it did nothing.
    #[test]
    fn frames_travel_over_vcan0_where_the_kernel_has_it() {
        let (mut tx, mut rx) = match (CanSocket::open("vcan0"), CanSocket::open("vcan0")) {
            (Ok(a), Ok(b)) => (a, b),
            (Err(e), _) | (_, Err(e)) => {
                eprintln!("skipped: no usable vcan0 on this machine ({e})");
                return;
            }
        };
        let f = crate::drivers::agilex::motion_command(crate::Velocity { v: 0.5, w: -0.3 });
        tx.send(&f).unwrap();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(2);
        loop {
            if let Some(got) = rx.try_receive().unwrap() {
                assert_eq!(got, f);
                break;
            }
            assert!(std::time::Instant::now() < deadline, "frame not received");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }
}
