//! An MCAP file written as a session goes: bounded chunks, each written whole once it is full or
//! [`McapWriter::flush`]ed, so a file cut off by a kill reads back up to its last complete chunk.
//! The summary (channel counts, chunk index) is written by [`McapWriter::finish`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pixelnav_files::SeamFile;

use crate::ros2::{self, Image, OdometryOut, Ros2Type};

/// How chunks are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    Zstd,
    Lz4,
    None,
}

impl std::str::FromStr for Compression {
    type Err = String;

    fn from_str(s: &str) -> Result<Compression, String> {
        match s {
            "zstd" => Ok(Compression::Zstd),
            "lz4" => Ok(Compression::Lz4),
            "none" => Ok(Compression::None),
            _ => Err(format!("{s:?} is not zstd, lz4 or none")),
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub struct WriterOptions {
    pub compression: Compression,
    /// A chunk is closed once it holds this many (uncompressed) bytes.
    pub chunk_bytes: u64,
}

impl Default for WriterOptions {
    fn default() -> WriterOptions {
        WriterOptions {
            compression: Compression::Lz4,
            chunk_bytes: 1 << 20,
        }
    }
}

/// An MCAP write that failed, with the file.
#[derive(Debug, thiserror::Error)]
#[error("{}: {reason}", path.display())]
pub struct McapFileError {
    pub path: PathBuf,
    pub reason: String,
}

/// A channel of an [`McapWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Channel(u16);

pub struct McapWriter {
    path: PathBuf,
    /// None once finished or failed.
    inner: Option<mcap::Writer<SeamFile>>,
    /// Next sequence number per channel.
    sequence: BTreeMap<u16, u32>,
    /// Reused for every message's bytes.
    buf: Vec<u8>,
}

impl McapWriter {
    /// Creates `path`, which must not exist (a recording is never overwritten).
    pub fn create(path: &Path, options: WriterOptions) -> Result<McapWriter, McapFileError> {
        let file = SeamFile::create_new(path).map_err(|e| McapFileError {
            path: e.path,
            reason: e.reason,
        })?;
        let compression = match options.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::None => None,
        };
        let inner = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("pixelnav ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            // One thread: the recorder must not take the pipeline's cores.
            .compression_threads(0)
            .chunk_size(Some(options.chunk_bytes))
            // Chunks are built in memory and written whole: never half a chunk on disk but the
            // one being written when the process dies.
            .disable_seeking(true)
            .create(file);
        let mut w = McapWriter {
            path: path.to_path_buf(),
            inner: None,
            sequence: BTreeMap::new(),
            buf: Vec::new(),
        };
        w.inner = Some(inner.map_err(|e| w.mcap_error(e))?);
        Ok(w)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn error(&self, e: impl std::fmt::Display) -> McapFileError {
        McapFileError {
            path: self.path.clone(),
            reason: e.to_string(),
        }
    }

    /// An mcap error with its causes: "I/O error ..." alone does not say the disk is full.
    fn mcap_error(&self, e: mcap::McapError) -> McapFileError {
        let mut reason = e.to_string();
        let mut source = std::error::Error::source(&e);
        while let Some(s) = source {
            reason.push_str(&format!(": {s}"));
            source = s.source();
        }
        self.error(reason)
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<SeamFile>, McapFileError> {
        let e = self.error("the recording is finished or failed");
        self.inner.as_mut().ok_or(e)
    }

    /// Runs `f` on the writer; a failure leaves the writer unusable (the file keeps its complete
    /// chunks).
    fn with<T>(
        &mut self,
        f: impl FnOnce(&mut mcap::Writer<SeamFile>) -> mcap::McapResult<T>,
    ) -> Result<T, McapFileError> {
        let r = f(self.writer()?);
        r.map_err(|e| {
            // Dropping an mcap writer finishes the file; a failed one is only closed, so the file
            // ends after its last complete chunk.
            if let Some(w) = self.inner.take() {
                drop(w.into_inner());
            }
            self.mcap_error(e)
        })
    }

    /// A channel of ROS 2 messages in CDR.
    pub fn ros2_channel(&mut self, topic: &str, t: &Ros2Type) -> Result<Channel, McapFileError> {
        let (name, def) = (t.name, t.definition.as_bytes());
        let id = self.with(|w| {
            let schema = w.add_schema(name, "ros2msg", def)?;
            w.add_channel(schema, topic, "cdr", &BTreeMap::new())
        })?;
        Ok(Channel(id))
    }

    /// A channel of JSON messages described by `schema` (a JSON Schema).
    pub fn json_channel(
        &mut self,
        topic: &str,
        name: &str,
        schema: &serde_json::Value,
    ) -> Result<Channel, McapFileError> {
        let def = schema.to_string();
        let id = self.with(|w| {
            let schema = w.add_schema(name, "jsonschema", def.as_bytes())?;
            w.add_channel(schema, topic, "json", &BTreeMap::new())
        })?;
        Ok(Channel(id))
    }

    /// Writes `self.buf` as the next message of `ch`, logged at `log_ns`.
    fn write_buf(&mut self, ch: Channel, log_ns: u64) -> Result<(), McapFileError> {
        let seq = self.sequence.entry(ch.0).or_insert(0);
        let header = mcap::records::MessageHeader {
            channel_id: ch.0,
            sequence: *seq,
            log_time: log_ns,
            publish_time: log_ns,
        };
        *seq = seq.wrapping_add(1);
        let buf = std::mem::take(&mut self.buf);
        let r = self.with(|w| w.write_to_known_channel(&header, &buf));
        self.buf = buf;
        r
    }

    pub fn image(&mut self, ch: Channel, log_ns: u64, m: &Image) -> Result<(), McapFileError> {
        ros2::encode_image(m, &mut self.buf);
        self.write_buf(ch, log_ns)
    }

    pub fn twist_stamped(
        &mut self,
        ch: Channel,
        log_ns: u64,
        stamp_ns: u64,
        frame_id: &str,
        v: f64,
        w: f64,
    ) -> Result<(), McapFileError> {
        ros2::encode_twist_stamped(stamp_ns, frame_id, v, w, &mut self.buf);
        self.write_buf(ch, log_ns)
    }

    pub fn odometry(
        &mut self,
        ch: Channel,
        log_ns: u64,
        m: &OdometryOut,
    ) -> Result<(), McapFileError> {
        ros2::encode_odometry(m, &mut self.buf);
        self.write_buf(ch, log_ns)
    }

    pub fn json(
        &mut self,
        ch: Channel,
        log_ns: u64,
        m: &serde_json::Value,
    ) -> Result<(), McapFileError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, m).expect("a JSON value serializes");
        self.write_buf(ch, log_ns)
    }

    /// Closes the current chunk and writes it, so that a kill from here on loses nothing before.
    pub fn flush(&mut self) -> Result<(), McapFileError> {
        self.with(|w| w.flush())
    }

    /// Writes the summary and the footer and syncs the file; messages written per channel topic.
    pub fn finish(&mut self) -> Result<BTreeMap<String, u64>, McapFileError> {
        let summary = self.with(|w| w.finish())?;
        let counts = summary
            .stats
            .map(|s| s.channel_message_counts)
            .unwrap_or_default();
        let topics = counts
            .into_iter()
            .filter_map(|(id, n)| Some((summary.channels.get(&id)?.topic.clone(), n)))
            .collect();
        if let Some(w) = self.inner.take() {
            w.into_inner().sync().map_err(|e| McapFileError {
                path: e.path,
                reason: e.reason,
            })?;
        }
        Ok(topics)
    }
}
