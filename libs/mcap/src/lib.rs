//! MCAP files (the format of Foxglove and of ROS 2 bags) for recorded sessions: a writer with
//! ROS 2 channels (CDR, `ros2msg` schemas) and JSON-schema channels in bounded chunks that
//! survive a kill ([`writer`]), the ROS 2 messages themselves ([`ros2`], [`cdr`]), and images
//! read back for a replay ([`images`]). Which topic goes to which channel is the recorder's.

pub mod cdr;
pub mod images;
pub mod ros2;
pub mod writer;

pub use writer::{Channel, Compression, McapFileError, McapWriter, WriterOptions};
