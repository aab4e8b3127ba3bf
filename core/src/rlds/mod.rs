//! Reading RLDS datasets (Fractal / RT-1, BridgeData V2) from their TFRecord shards, with no
//! TensorFlow dependency: [`tfrecord`] framing with CRC-32C checks, a minimal [`example`] protobuf
//! decoder for `tf.train.Example`, and [`import`] into Robot Flow episodes.

pub mod example;
pub mod import;
pub mod tfrecord;

pub use example::{Example, ExampleError, Feature};
pub use import::{import_shards, ImportSummary, ImportedEpisode, RldsError};
pub use tfrecord::{crc32c, masked_crc32c, TfRecordError, TfRecordReader};
