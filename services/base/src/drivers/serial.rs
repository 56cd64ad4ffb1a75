//! Generic serial velocity sink (USB-UART to a motor controller): the same set-points as UDP over
//! a raw 8N1 line. Writes never block the control loop: a full output buffer drops the set-point
//! (counted) rather than delaying the next, fresher one.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use crate::wire::{Encoding, SetPoint};
use crate::{BaseDriver, Velocity};

pub struct SerialSink {
    port: File,
    path: PathBuf,
    encoding: Encoding,
    pub dropped: u64,
}

/// termios speed constant of a baud rate.
fn speed(baud: u32) -> std::io::Result<libc::speed_t> {
    Ok(match baud {
        9600 => libc::B9600,
        19200 => libc::B19200,
        38400 => libc::B38400,
        57600 => libc::B57600,
        115200 => libc::B115200,
        230400 => libc::B230400,
        460800 => libc::B460800,
        921600 => libc::B921600,
        _ => {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("unsupported baud rate {baud}: use 9600..921600"),
            ));
        }
    })
}

impl SerialSink {
    pub fn open(path: &Path, baud: u32, encoding: Encoding) -> std::io::Result<SerialSink> {
        let speed = speed(baud)?;
        let port = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
            .open(path)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
        let fd = port.as_raw_fd();
        // SAFETY: termios is plain data; tcgetattr fills it for a valid open fd.
        let mut t: libc::termios = unsafe { std::mem::zeroed() };
        if unsafe { libc::tcgetattr(fd, &mut t) } != 0 {
            let e = std::io::Error::last_os_error();
            return Err(std::io::Error::new(
                e.kind(),
                format!("{} is not a serial port: {e}", path.display()),
            ));
        }
        // SAFETY: cfmakeraw/cfset*speed only modify the struct; tcsetattr applies it to fd.
        unsafe {
            libc::cfmakeraw(&mut t);
            libc::cfsetispeed(&mut t, speed);
            libc::cfsetospeed(&mut t, speed);
        }
        t.c_cflag |= libc::CLOCAL | libc::CREAD;
        if unsafe { libc::tcsetattr(fd, libc::TCSANOW, &t) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(SerialSink {
            port,
            path: path.to_path_buf(),
            encoding,
            dropped: 0,
        })
    }

    fn put(&mut self, p: SetPoint) -> std::io::Result<()> {
        match self.port.write(&p.encode(self.encoding)) {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                self.dropped += 1;
                Ok(())
            }
            Err(e) => Err(e),
        }
    }
}

impl BaseDriver for SerialSink {
    fn describe(&self) -> String {
        format!("serial {} ({:?})", self.path.display(), self.encoding)
    }

    fn send(&mut self, seq: u32, velocity: Velocity, valid_ms: u16) -> std::io::Result<()> {
        self.put(SetPoint::moving(seq, velocity, valid_ms))
    }

    fn stop(&mut self, seq: u32) -> std::io::Result<()> {
        let r = self.put(SetPoint::stopped(seq));
        // Make sure the stop leaves the UART before we go.
        // SAFETY: tcdrain on our own open fd.
        unsafe { libc::tcdrain(self.port.as_raw_fd()) };
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;
    use std::os::fd::FromRawFd;

    /// A pseudo-terminal pair: the slave is the "serial port", the master reads what was sent.
    fn pty() -> (File, File, PathBuf) {
        let (mut master, mut slave) = (0, 0);
        let mut name = [0 as libc::c_char; 128];
        // SAFETY: openpty fills the two fds and the name buffer (128 bytes is ample for /dev/pts/N).
        let rc = unsafe {
            libc::openpty(
                &mut master,
                &mut slave,
                name.as_mut_ptr(),
                std::ptr::null(),
                std::ptr::null(),
            )
        };
        assert_eq!(rc, 0, "openpty");
        // SAFETY: name is NUL-terminated by openpty.
        let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
            .to_string_lossy()
            .into_owned();
        // SAFETY: both fds are ours from openpty; the slave stays open so the line never hangs up.
        unsafe {
            (
                File::from_raw_fd(master),
                File::from_raw_fd(slave),
                PathBuf::from(path),
            )
        }
    }

    #[test]
    fn set_points_arrive_on_the_line_and_stop_is_last() {
        let (mut master, _slave, path) = pty();
        let mut sink = SerialSink::open(&path, 115200, Encoding::Text).unwrap();
        sink.send(1, Velocity { v: 0.3, w: 0.1 }, 300).unwrap();
        sink.stop(2).unwrap();
        let mut buf = vec![0u8; 256];
        let mut got = Vec::new();
        while !got.ends_with(b"\n") || got.iter().filter(|&&b| b == b'\n').count() < 2 {
            let n = master.read(&mut buf).unwrap();
            got.extend_from_slice(&buf[..n]);
        }
        let text = String::from_utf8(got).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines,
            ["cmd_vel 1 0.3000 0.1000 300", "cmd_vel 2 0.0000 0.0000 0"]
        );
    }

    #[test]
    fn a_path_that_is_not_a_serial_port_is_refused_by_name() {
        let e = SerialSink::open(Path::new("/dev/null"), 115200, Encoding::Text)
            .err()
            .unwrap();
        assert!(e.to_string().contains("/dev/null"), "{e}");
        let e = SerialSink::open(Path::new("/dev/null"), 1234, Encoding::Text)
            .err()
            .unwrap();
        assert!(e.to_string().contains("1234"), "{e}");
    }
}
