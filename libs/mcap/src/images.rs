//! Images read back out of an MCAP file, ours or a ROS 2 bag's: every `sensor_msgs/msg/Image`
//! (rgb8, bgr8, rgba8, bgra8, mono8) and `sensor_msgs/msg/CompressedImage` (JPEG, PNG) channel,
//! decoded to RGB8 for a camera replay.

use std::path::Path;

use crate::ros2::{decode_compressed_image, decode_image};

pub const IMAGE: &str = "sensor_msgs/msg/Image";
pub const COMPRESSED_IMAGE: &str = "sensor_msgs/msg/CompressedImage";

/// An image channel of a file: its topic, message type and message count.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageChannel {
    pub topic: String,
    pub schema: String,
    /// Each message's log time, in file order (read in the same pass, so that a replay does not
    /// decompress the file once more to pace itself).
    pub log_times_ns: Vec<u64>,
}

/// Why a file or one of its images cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ImageReadError {
    #[error("{}: not a readable MCAP file: {reason}", path.display())]
    File {
        path: std::path::PathBuf,
        reason: String,
    },
    #[error("{0}")]
    Image(String),
}

/// The largest record a replay reads (a 4K RGB frame is 25 MB): a damaged length field is an
/// error, not an allocation of petabytes.
const MAX_RECORD_BYTES: usize = 256 << 20;

/// The messages of an MCAP file held in `bytes`, in file order, each record no larger than
/// [`MAX_RECORD_BYTES`].
struct Messages<'a> {
    reader: mcap::sans_io::MessageReader,
    rest: &'a [u8],
}

fn messages(bytes: &[u8]) -> Messages<'_> {
    let options =
        mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(MAX_RECORD_BYTES);
    Messages {
        reader: mcap::sans_io::MessageReader::new_with_options(options),
        rest: bytes,
    }
}

impl Iterator for Messages<'_> {
    type Item = mcap::McapResult<mcap::Message<'static>>;

    fn next(&mut self) -> Option<Self::Item> {
        use mcap::sans_io::MessageReadEvent;
        loop {
            match self.reader.next_event()? {
                Ok(MessageReadEvent::ReadRequest(n)) => {
                    let n = n.min(self.rest.len());
                    self.reader.insert(n).copy_from_slice(&self.rest[..n]);
                    self.reader.notify_read(n);
                    self.rest = &self.rest[n..];
                }
                Ok(MessageReadEvent::Message(m)) => return Some(Ok(m)),
                Err(e) => return Some(Err(e)),
            }
        }
    }
}

/// The image channels of an MCAP file held in `bytes`, in topic order. Reads the whole file
/// (a file cut off by a kill reads up to its last complete chunk).
pub fn image_channels(path: &Path, bytes: &[u8]) -> Result<Vec<ImageChannel>, ImageReadError> {
    let mut found: std::collections::BTreeMap<String, ImageChannel> = Default::default();
    for m in messages(bytes) {
        let m = match m {
            Ok(m) => m,
            Err(_) if !found.is_empty() => break, // the end of a cut-off file
            Err(e) => return Err(file_error(path, e)),
        };
        let Some(schema) = m.channel.schema.as_ref() else {
            continue;
        };
        if schema.name == IMAGE || schema.name == COMPRESSED_IMAGE {
            found
                .entry(m.channel.topic.clone())
                .or_insert_with(|| ImageChannel {
                    topic: m.channel.topic.clone(),
                    schema: schema.name.clone(),
                    log_times_ns: Vec::new(),
                })
                .log_times_ns
                .push(m.log_time);
        }
    }
    Ok(found.into_values().collect())
}

fn file_error(path: &Path, e: impl std::fmt::Display) -> ImageReadError {
    ImageReadError::File {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// The messages of one image topic in file order: log time (ns) and the raw message bytes.
pub fn image_messages<'a>(
    bytes: &'a [u8],
    topic: &'a str,
) -> impl Iterator<Item = (u64, std::borrow::Cow<'a, [u8]>, String)> + 'a {
    messages(bytes)
        // A cut-off file ends at its last complete chunk.
        .map_while(Result::ok)
        .filter(move |m| m.channel.topic == topic)
        .map(|m| {
            let schema = m.channel.schema.as_ref().map(|s| s.name.clone());
            (m.log_time, m.data, schema.unwrap_or_default())
        })
}

/// One image message as RGB8 pixels, width and height.
pub fn decode_rgb8(schema: &str, data: &[u8]) -> Result<(Vec<u8>, u32, u32), ImageReadError> {
    let bad = |e: &dyn std::fmt::Display| ImageReadError::Image(format!("{schema}: {e}"));
    if schema == COMPRESSED_IMAGE {
        let (format, bytes) = decode_compressed_image(data).map_err(|e| bad(&e))?;
        let img = image::load_from_memory(bytes)
            .map_err(|e| bad(&format!("{format} image: {e}")))?
            .into_rgb8();
        let (w, h) = img.dimensions();
        return Ok((img.into_raw(), w, h));
    }
    let m = decode_image(data).map_err(|e| bad(&e))?;
    let channels: usize = match m.encoding {
        "rgb8" | "bgr8" => 3,
        "rgba8" | "bgra8" => 4,
        "mono8" | "8UC1" => 1,
        other => {
            return Err(bad(&format!(
                "encoding {other:?} is not one of rgb8, bgr8, rgba8, bgra8, mono8"
            )));
        }
    };
    let (w, h, step) = (m.width as usize, m.height as usize, m.step as usize);
    if step < w * channels || m.data.len() < step * h.saturating_sub(1) + w * channels {
        return Err(bad(&format!(
            "{}x{} {} needs {} bytes at step {step}, the message has {}",
            m.width,
            m.height,
            m.encoding,
            step * h,
            m.data.len()
        )));
    }
    let mut rgb = Vec::with_capacity(w * h * 3);
    for row in 0..h {
        let px = &m.data[row * step..row * step + w * channels];
        for p in px.chunks_exact(channels) {
            rgb.extend_from_slice(&match (m.encoding, channels) {
                ("bgr8" | "bgra8", _) => [p[2], p[1], p[0]],
                (_, 1) => [p[0]; 3],
                _ => [p[0], p[1], p[2]],
            });
        }
    }
    Ok((rgb, m.width, m.height))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::{Image, encode_image};

    #[test]
    fn bgr_and_mono_images_become_rgb_and_odd_encodings_are_refused() {
        let mut buf = Vec::new();
        let bgr = [1u8, 2, 3, 4, 5, 6, 0, 0]; // 2x1 with 2 bytes of row padding
        let mut img = Image {
            stamp_ns: 0,
            frame_id: "camera",
            width: 2,
            height: 1,
            encoding: "bgr8",
            step: 8,
            data: &bgr,
        };
        encode_image(&img, &mut buf);
        assert_eq!(
            decode_rgb8(IMAGE, &buf).unwrap(),
            (vec![3, 2, 1, 6, 5, 4], 2, 1)
        );
        img.encoding = "mono8";
        img.width = 8;
        encode_image(&img, &mut buf);
        assert_eq!(decode_rgb8(IMAGE, &buf).unwrap().0.len(), 24);
        img.encoding = "16UC1";
        encode_image(&img, &mut buf);
        let e = decode_rgb8(IMAGE, &buf).unwrap_err().to_string();
        assert!(e.contains("16UC1"), "{e}");
        img.encoding = "rgb8";
        img.width = 3;
        encode_image(&img, &mut buf);
        assert!(
            decode_rgb8(IMAGE, &buf).is_err(),
            "3 rgb8 pixels need 9 bytes"
        );
    }
}
