//! V4L2 capture with memory-mapped streaming, through the kernel's ioctl interface directly (the
//! few structures we need are laid out as byte arrays at the offsets of `linux/videodev2.h`, checked
//! for 64-bit Linux, so no bindgen or C toolchain is needed on the robot).

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::time::Duration;

use pixelnav_types::monotonic_ns;

use crate::decode::{DecodeError, mjpeg_to_rgb, yuyv_to_rgb};

// ioctl request numbers for 64-bit Linux (x86_64, aarch64), from videodev2.h.
const VIDIOC_QUERYCAP: u64 = 0x8068_5600;
const VIDIOC_S_FMT: u64 = 0xc0d0_5605;
const VIDIOC_REQBUFS: u64 = 0xc014_5608;
const VIDIOC_QUERYBUF: u64 = 0xc058_5609;
const VIDIOC_QBUF: u64 = 0xc058_560f;
const VIDIOC_DQBUF: u64 = 0xc058_5611;
const VIDIOC_STREAMON: u64 = 0x4004_5612;
const VIDIOC_STREAMOFF: u64 = 0x4004_5613;
const VIDIOC_S_PARM: u64 = 0xc0cc_5616;

const BUF_TYPE_VIDEO_CAPTURE: u32 = 1;
const MEMORY_MMAP: u32 = 1;
const CAP_VIDEO_CAPTURE: u32 = 0x1;
const CAP_STREAMING: u32 = 0x0400_0000;
const CAP_DEVICE_CAPS: u32 = 0x8000_0000;
const BUF_FLAG_ERROR: u32 = 0x40;
const BUF_FLAG_TIMESTAMP_MASK: u32 = 0xe000;
const BUF_FLAG_TIMESTAMP_MONOTONIC: u32 = 0x2000;

/// The pixel formats we decode, as V4L2 fourcc codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PixelFormat {
    Mjpeg,
    Yuyv,
}

impl PixelFormat {
    fn fourcc(self) -> u32 {
        match self {
            PixelFormat::Mjpeg => u32::from_le_bytes(*b"MJPG"),
            PixelFormat::Yuyv => u32::from_le_bytes(*b"YUYV"),
        }
    }
}

fn fourcc_name(code: u32) -> String {
    String::from_utf8_lossy(&code.to_le_bytes()).into_owned()
}

/// A kernel structure as bytes, 8-byte aligned like the C one.
#[repr(C, align(8))]
struct Raw<const N: usize>([u8; N]);

impl<const N: usize> Raw<N> {
    /// The C structure's size (the Rust one may be padded up to the alignment).
    const LEN: usize = N;

    fn zeroed() -> Raw<N> {
        Raw([0; N])
    }
    fn u32_at(&self, at: usize) -> u32 {
        u32::from_ne_bytes(self.0[at..at + 4].try_into().unwrap())
    }
    fn i64_at(&self, at: usize) -> i64 {
        i64::from_ne_bytes(self.0[at..at + 8].try_into().unwrap())
    }
    fn set_u32(&mut self, at: usize, v: u32) {
        self.0[at..at + 4].copy_from_slice(&v.to_ne_bytes());
    }
}

// Structure sizes and the offsets used (videodev2.h, LP64).
type Capability = Raw<104>; // capabilities @84, device_caps @88
type Format = Raw<208>; // type @0, pix @8: width, height, pixelformat, field, bytesperline, sizeimage
type StreamParm = Raw<204>; // type @0, capture.timeperframe @12 (numerator, denominator)
type RequestBuffers = Raw<20>; // count @0, type @4, memory @8
type Buffer = Raw<88>; // index @0, type @4, bytesused @8, flags @12, timestamp @24, sequence @56,
// memory @60, m.offset @64, length @72

struct Mapping {
    ptr: *mut libc::c_void,
    len: usize,
}

// SAFETY: the mapping is owned by the camera and only read through &self/&mut self.
unsafe impl Send for Mapping {}

pub struct V4l2Camera {
    fd: OwnedFd,
    path: PathBuf,
    buffers: Vec<Mapping>,
    format: PixelFormat,
    pub width: u32,
    pub height: u32,
    stride: u32,
    /// Frames the driver flagged as corrupt, or that did not decode; skipped.
    pub bad_frames: u64,
}

fn ioctl<const N: usize>(fd: &OwnedFd, request: u64, arg: &mut Raw<N>) -> std::io::Result<()> {
    debug_assert_eq!(((request >> 16) & 0x3fff) as usize, Raw::<N>::LEN);
    loop {
        // SAFETY: `arg` has the size the request encodes (checked in the tests below).
        let rc = unsafe { libc::ioctl(fd.as_raw_fd(), request as _, arg.0.as_mut_ptr()) };
        if rc == 0 {
            return Ok(());
        }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
}

impl V4l2Camera {
    /// Opens `path` and starts streaming `format` at (close to) `width`x`height` and `fps`.
    pub fn open(
        path: &Path,
        format: PixelFormat,
        width: u32,
        height: u32,
        fps: u32,
    ) -> std::io::Result<V4l2Camera> {
        if std::mem::size_of::<usize>() != 8 {
            return Err(std::io::Error::other(
                "V4L2 capture is implemented for 64-bit Linux only",
            ));
        }
        let named = |e: std::io::Error, what: &str| {
            std::io::Error::new(e.kind(), format!("{}: {what}: {e}", path.display()))
        };
        let c_path = std::ffi::CString::new(path.as_os_str().as_encoded_bytes())
            .map_err(|_| std::io::Error::other("device path has a NUL byte"))?;
        // SAFETY: opening a device node; the fd is owned right away.
        let raw = unsafe {
            libc::open(
                c_path.as_ptr(),
                libc::O_RDWR | libc::O_NONBLOCK | libc::O_CLOEXEC,
            )
        };
        if raw < 0 {
            return Err(named(std::io::Error::last_os_error(), "cannot open"));
        }
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };

        let mut cap = Capability::zeroed();
        ioctl(&fd, VIDIOC_QUERYCAP, &mut cap).map_err(|e| named(e, "not a V4L2 device"))?;
        let caps = if cap.u32_at(84) & CAP_DEVICE_CAPS != 0 {
            cap.u32_at(88)
        } else {
            cap.u32_at(84)
        };
        if caps & CAP_VIDEO_CAPTURE == 0 || caps & CAP_STREAMING == 0 {
            return Err(std::io::Error::other(format!(
                "{}: not a streaming video capture device (capabilities 0x{caps:08x})",
                path.display()
            )));
        }

        let mut fmt = Format::zeroed();
        fmt.set_u32(0, BUF_TYPE_VIDEO_CAPTURE);
        fmt.set_u32(8, width);
        fmt.set_u32(12, height);
        fmt.set_u32(16, format.fourcc());
        ioctl(&fd, VIDIOC_S_FMT, &mut fmt).map_err(|e| named(e, "cannot set the format"))?;
        let (w, h, got) = (fmt.u32_at(8), fmt.u32_at(12), fmt.u32_at(16));
        if got != format.fourcc() {
            return Err(std::io::Error::other(format!(
                "{}: the camera offers {} instead of {} at {w}x{h}; try --format {}",
                path.display(),
                fourcc_name(got),
                fourcc_name(format.fourcc()),
                if format == PixelFormat::Mjpeg {
                    "yuyv"
                } else {
                    "mjpeg"
                }
            )));
        }
        let stride = fmt.u32_at(24).max(w * 2);

        // Frame rate is a request: many cameras pick the nearest they support, some ignore it.
        let mut parm = StreamParm::zeroed();
        parm.set_u32(0, BUF_TYPE_VIDEO_CAPTURE);
        parm.set_u32(12, 1);
        parm.set_u32(16, fps.max(1));
        let _ = ioctl(&fd, VIDIOC_S_PARM, &mut parm);

        let mut req = RequestBuffers::zeroed();
        req.set_u32(0, 4);
        req.set_u32(4, BUF_TYPE_VIDEO_CAPTURE);
        req.set_u32(8, MEMORY_MMAP);
        ioctl(&fd, VIDIOC_REQBUFS, &mut req).map_err(|e| named(e, "cannot get buffers"))?;
        let mut camera = V4l2Camera {
            fd,
            path: path.to_path_buf(),
            buffers: Vec::new(),
            format,
            width: w,
            height: h,
            stride,
            bad_frames: 0,
        };
        for index in 0..req.u32_at(0) {
            let mut buf = camera.buffer(index);
            ioctl(&camera.fd, VIDIOC_QUERYBUF, &mut buf).map_err(|e| named(e, "QUERYBUF"))?;
            let len = buf.u32_at(72) as usize;
            // SAFETY: mapping the driver's buffer at the offset it gave us.
            let ptr = unsafe {
                libc::mmap(
                    std::ptr::null_mut(),
                    len,
                    libc::PROT_READ | libc::PROT_WRITE,
                    libc::MAP_SHARED,
                    camera.fd.as_raw_fd(),
                    buf.u32_at(64) as libc::off_t,
                )
            };
            if ptr == libc::MAP_FAILED {
                return Err(named(
                    std::io::Error::last_os_error(),
                    "cannot map a buffer",
                ));
            }
            camera.buffers.push(Mapping { ptr, len });
            ioctl(&camera.fd, VIDIOC_QBUF, &mut buf).map_err(|e| named(e, "QBUF"))?;
        }
        let mut on = Raw::<4>::zeroed();
        on.set_u32(0, BUF_TYPE_VIDEO_CAPTURE);
        ioctl(&camera.fd, VIDIOC_STREAMON, &mut on).map_err(|e| named(e, "cannot stream"))?;
        Ok(camera)
    }

    fn buffer(&self, index: u32) -> Buffer {
        let mut b = Buffer::zeroed();
        b.set_u32(0, index);
        b.set_u32(4, BUF_TYPE_VIDEO_CAPTURE);
        b.set_u32(60, MEMORY_MMAP);
        b
    }

    pub fn describe(&self) -> String {
        format!(
            "{} {:?} {}x{}",
            self.path.display(),
            self.format,
            self.width,
            self.height
        )
    }

    /// Waits up to `timeout` for the next good frame, decodes it into `rgb` and returns its
    /// capture time (the driver's monotonic timestamp where it gives one). `None`: no frame in
    /// time.
    pub fn next_frame(
        &mut self,
        rgb: &mut Vec<u8>,
        timeout: Duration,
    ) -> std::io::Result<Option<u64>> {
        let mut pfd = libc::pollfd {
            fd: self.fd.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one pollfd on our own fd.
        let n = unsafe { libc::poll(&mut pfd, 1, timeout.as_millis().min(60_000) as i32) };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            return if e.kind() == std::io::ErrorKind::Interrupted {
                Ok(None)
            } else {
                Err(e)
            };
        }
        if n == 0 {
            return Ok(None);
        }
        let mut buf = self.buffer(0);
        match ioctl(&self.fd, VIDIOC_DQBUF, &mut buf) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(None),
            Err(e) => return Err(e),
        }
        let flags = buf.u32_at(12);
        let capture = if flags & BUF_FLAG_TIMESTAMP_MASK == BUF_FLAG_TIMESTAMP_MONOTONIC {
            (buf.i64_at(24) * 1_000_000_000 + buf.i64_at(32) * 1000) as u64
        } else {
            monotonic_ns()
        };
        let index = buf.u32_at(0) as usize;
        let used = buf.u32_at(8) as usize;
        let result = match self.buffers.get(index) {
            Some(m) if flags & BUF_FLAG_ERROR == 0 => {
                // SAFETY: the driver filled `used` bytes of this mapping and hands it to us until
                // we queue it again below.
                let data =
                    unsafe { std::slice::from_raw_parts(m.ptr as *const u8, used.min(m.len)) };
                self.decode(data, rgb)
            }
            _ => Err(DecodeError(
                "the driver flagged the frame as corrupt".into(),
            )),
        };
        ioctl(&self.fd, VIDIOC_QBUF, &mut buf)?;
        match result {
            Ok(()) => Ok(Some(capture)),
            Err(_) => {
                self.bad_frames += 1;
                Ok(None)
            }
        }
    }

    fn decode(&self, data: &[u8], rgb: &mut Vec<u8>) -> Result<(), DecodeError> {
        match self.format {
            PixelFormat::Yuyv => yuyv_to_rgb(data, self.width, self.height, self.stride, rgb),
            PixelFormat::Mjpeg => {
                let (w, h) = mjpeg_to_rgb(data, rgb)?;
                if (w, h) != (self.width, self.height) {
                    return Err(DecodeError(format!(
                        "MJPEG frame is {w}x{h}, the stream {}x{}",
                        self.width, self.height
                    )));
                }
                Ok(())
            }
        }
    }
}

impl Drop for V4l2Camera {
    fn drop(&mut self) {
        let mut off = Raw::<4>::zeroed();
        off.set_u32(0, BUF_TYPE_VIDEO_CAPTURE);
        let _ = ioctl(&self.fd, VIDIOC_STREAMOFF, &mut off);
        for m in &self.buffers {
            // SAFETY: unmapping what open() mapped.
            unsafe { libc::munmap(m.ptr, m.len) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The request numbers encode the structure sizes (bits 16..29): they must agree.
    #[test]
    fn ioctl_numbers_match_the_structure_sizes() {
        let size = |req: u64| ((req >> 16) & 0x3fff) as usize;
        assert_eq!(size(VIDIOC_QUERYCAP), Capability::LEN);
        assert_eq!(size(VIDIOC_S_FMT), Format::LEN);
        assert_eq!(size(VIDIOC_S_PARM), StreamParm::LEN);
        assert_eq!(size(VIDIOC_REQBUFS), RequestBuffers::LEN);
        for req in [VIDIOC_QUERYBUF, VIDIOC_QBUF, VIDIOC_DQBUF] {
            assert_eq!(size(req), Buffer::LEN);
        }
        assert_eq!(std::mem::align_of::<Buffer>(), 8);
        assert_eq!(fourcc_name(PixelFormat::Mjpeg.fourcc()), "MJPG");
        assert_eq!(PixelFormat::Yuyv.fourcc(), 0x5659_5559);
    }

    #[test]
    fn a_file_that_is_not_a_camera_is_refused_by_name() {
        let e = V4l2Camera::open(Path::new("/dev/null"), PixelFormat::Mjpeg, 640, 480, 30)
            .err()
            .unwrap();
        assert!(
            e.to_string().contains("/dev/null: not a V4L2 device"),
            "{e}"
        );
        let e = V4l2Camera::open(
            Path::new("/dev/video-none"),
            PixelFormat::Yuyv,
            640,
            480,
            30,
        )
        .err()
        .unwrap();
        assert!(e.to_string().contains("cannot open"), "{e}");
    }

    /// With a camera (or the vivid test driver: `modprobe vivid`) at /dev/video0, frames stream.
    /// Elsewhere the test says why it did nothing.
    #[test]
    fn frames_stream_from_dev_video0_where_there_is_one() {
        let path = Path::new("/dev/video0");
        if !path.exists() {
            eprintln!("skipped: no /dev/video0 on this machine");
            return;
        }
        let mut cam = V4l2Camera::open(path, PixelFormat::Yuyv, 640, 480, 30)
            .or_else(|_| V4l2Camera::open(path, PixelFormat::Mjpeg, 640, 480, 30))
            .unwrap();
        let mut rgb = Vec::new();
        let mut got = 0;
        for _ in 0..50 {
            if cam
                .next_frame(&mut rgb, Duration::from_secs(2))
                .unwrap()
                .is_some()
            {
                got += 1;
            }
            if got == 3 {
                break;
            }
        }
        assert_eq!(got, 3, "three frames from {}", cam.describe());
        assert_eq!(rgb.len(), (cam.width * cam.height * 3) as usize);
    }
}
