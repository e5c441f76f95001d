//! TensorBoard's event-file format, written by hand: it is small. A file is a sequence of
//! TFRecords — `u64` length, masked CRC-32C of the length, the bytes, masked CRC-32C of
//! the bytes, all little-endian — each holding one `tensorflow.Event` protocol buffer:
//! the first says `file_version: "brain.Event:2"`, the others carry a `Summary` of
//! scalars (`simple_value`), a text tensor (the text plugin) or the HParams plugin's
//! session start and end (`plugin_data.proto` of TensorBoard's hparams plugin). Only the fields
//! TensorBoard reads are encoded; the field numbers are those of TensorFlow's
//! `event.proto`, `summary.proto` and `tensor.proto`.
//!
//! Nothing here touches the filesystem: [`EventWriter`] appends to a byte buffer the
//! caller writes out.

/// CRC-32C (Castagnoli, reflected polynomial 0x82F63B78), bytewise from a table.
pub fn crc32c(bytes: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut table = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut crc = i as u32;
            let mut bit = 0;
            while bit < 8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0x82F6_3B78
                } else {
                    crc >> 1
                };
                bit += 1;
            }
            table[i] = crc;
            i += 1;
        }
        table
    };
    !bytes.iter().fold(!0u32, |crc, &b| {
        TABLE[((crc ^ b as u32) & 0xff) as usize] ^ (crc >> 8)
    })
}

/// TFRecord's masked CRC: rotated right by 15 and offset, so that a CRC of data that
/// itself contains CRCs stays well distributed.
pub fn masked_crc(bytes: &[u8]) -> u32 {
    let crc = crc32c(bytes);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// A protocol-buffer message under construction.
#[derive(Default)]
struct Message(Vec<u8>);

impl Message {
    fn varint(&mut self, mut value: u64) {
        while value >= 0x80 {
            self.0.push((value as u8) | 0x80);
            value >>= 7;
        }
        self.0.push(value as u8);
    }

    fn key(&mut self, field: u32, wire_type: u8) {
        self.varint(((field as u64) << 3) | wire_type as u64);
    }

    fn double(&mut self, field: u32, value: f64) {
        self.key(field, 1);
        self.0.extend_from_slice(&value.to_le_bytes());
    }

    fn float(&mut self, field: u32, value: f32) {
        self.key(field, 5);
        self.0.extend_from_slice(&value.to_le_bytes());
    }

    fn int(&mut self, field: u32, value: i64) {
        self.key(field, 0);
        self.varint(value as u64);
    }

    fn bytes(&mut self, field: u32, value: &[u8]) {
        self.key(field, 2);
        self.varint(value.len() as u64);
        self.0.extend_from_slice(value);
    }
}

/// A hyperparameter's value for TensorBoard's HParams plugin.
#[derive(Debug, Clone, PartialEq)]
pub enum HParam {
    Number(f64),
    Text(String),
    Bool(bool),
}

impl HParam {
    /// A manifest value as a hyperparameter: numbers, booleans and strings as they are,
    /// anything else as its JSON.
    pub fn of(value: &serde_json::Value) -> HParam {
        match value {
            serde_json::Value::Number(n) => HParam::Number(n.as_f64().unwrap_or(f64::NAN)),
            serde_json::Value::Bool(b) => HParam::Bool(*b),
            serde_json::Value::String(s) => HParam::Text(s.clone()),
            other => HParam::Text(other.to_string()),
        }
    }
}

/// Appends events to an in-memory event file.
pub struct EventWriter {
    bytes: Vec<u8>,
}

impl EventWriter {
    /// A file that starts with the version event, stamped `wall_time` (seconds since the
    /// epoch).
    pub fn new(wall_time: f64) -> EventWriter {
        let mut writer = EventWriter { bytes: Vec::new() };
        let mut event = Message::default();
        event.double(1, wall_time);
        event.bytes(3, b"brain.Event:2");
        writer.record(&event.0);
        writer
    }

    fn record(&mut self, data: &[u8]) {
        let length = (data.len() as u64).to_le_bytes();
        self.bytes.extend_from_slice(&length);
        self.bytes
            .extend_from_slice(&masked_crc(&length).to_le_bytes());
        self.bytes.extend_from_slice(data);
        self.bytes
            .extend_from_slice(&masked_crc(data).to_le_bytes());
    }

    fn event(&mut self, wall_time: f64, step: i64, value: &Message) {
        let mut summary = Message::default();
        summary.bytes(1, &value.0); // Summary.value
        let mut event = Message::default();
        event.double(1, wall_time);
        event.int(2, step);
        event.bytes(5, &summary.0); // Event.summary
        self.record(&event.0);
    }

    /// A scalar `tag` = `value` at `step`. TensorBoard stores scalars as f32.
    pub fn scalar(&mut self, tag: &str, step: i64, value: f64, wall_time: f64) {
        let mut v = Message::default();
        v.bytes(1, tag.as_bytes()); // Value.tag
        v.float(2, value as f32); // Value.simple_value
        self.event(wall_time, step, &v);
    }

    /// A text summary (Markdown) `tag` at `step`, shown by TensorBoard's text plugin.
    pub fn text(&mut self, tag: &str, step: i64, text: &str, wall_time: f64) {
        let mut plugin = Message::default();
        plugin.bytes(1, b"text"); // PluginData.plugin_name
        let mut metadata = Message::default();
        metadata.bytes(1, &plugin.0); // SummaryMetadata.plugin_data
        let mut tensor = Message::default();
        tensor.int(1, 7); // TensorProto.dtype = DT_STRING
        tensor.bytes(2, &[]); // TensorProto.tensor_shape: a scalar
        tensor.bytes(8, text.as_bytes()); // TensorProto.string_val
        let mut v = Message::default();
        v.bytes(1, tag.as_bytes());
        v.bytes(9, &metadata.0); // Value.metadata
        v.bytes(8, &tensor.0); // Value.tensor
        self.event(wall_time, step, &v);
    }

    /// The HParams plugin's start of a session (a run): its hyperparameters and the
    /// session group it belongs to (runs of one config, seeds apart, share a group, which
    /// the plugin averages over). The plugin builds its table from these.
    pub fn hparams_start(
        &mut self,
        hparams: &[(String, HParam)],
        group: &str,
        start_time: f64,
        wall_time: f64,
    ) {
        let mut info = Message::default();
        for (name, value) in hparams {
            // google.protobuf.Value
            let mut v = Message::default();
            match value {
                HParam::Number(x) => v.double(2, *x),
                HParam::Text(text) => v.bytes(3, text.as_bytes()),
                HParam::Bool(b) => v.int(4, i64::from(*b)),
            }
            let mut entry = Message::default();
            entry.bytes(1, name.as_bytes());
            entry.bytes(2, &v.0);
            info.bytes(1, &entry.0); // SessionStartInfo.hparams, a map entry
        }
        info.bytes(4, group.as_bytes()); // SessionStartInfo.group_name
        info.double(5, start_time); // SessionStartInfo.start_time_secs
        let mut data = Message::default();
        data.int(1, 0); // HParamsPluginData.version
        data.bytes(3, &info.0); // HParamsPluginData.session_start_info
        self.plugin_summary(
            "_hparams_/session_start_info",
            "hparams",
            &data.0,
            wall_time,
        );
    }

    /// The HParams plugin's end of a session: finished, or failed.
    pub fn hparams_end(&mut self, success: bool, end_time: f64, wall_time: f64) {
        let mut info = Message::default();
        info.int(1, if success { 1 } else { 2 }); // STATUS_SUCCESS, STATUS_FAILURE
        info.double(2, end_time); // SessionEndInfo.end_time_secs
        let mut data = Message::default();
        data.int(1, 0);
        data.bytes(4, &info.0); // HParamsPluginData.session_end_info
        self.plugin_summary("_hparams_/session_end_info", "hparams", &data.0, wall_time);
    }

    /// A summary whose content is a plugin's (`content` in its metadata), with the null
    /// tensor TensorBoard's own plugin summaries carry (a float 0).
    fn plugin_summary(&mut self, tag: &str, plugin: &str, content: &[u8], wall_time: f64) {
        let mut plugin_data = Message::default();
        plugin_data.bytes(1, plugin.as_bytes()); // PluginData.plugin_name
        plugin_data.bytes(2, content); // PluginData.content
        let mut metadata = Message::default();
        metadata.bytes(1, &plugin_data.0); // SummaryMetadata.plugin_data
        let mut tensor = Message::default();
        tensor.int(1, 1); // TensorProto.dtype = DT_FLOAT
        tensor.bytes(2, &[]); // a scalar
        tensor.float(5, 0.0); // TensorProto.float_val
        let mut v = Message::default();
        v.bytes(1, tag.as_bytes());
        v.bytes(9, &metadata.0);
        v.bytes(8, &tensor.0);
        self.event(wall_time, 0, &v);
    }

    /// The file's bytes so far.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// The bytes written since the last call (or since [`EventWriter::new`]), for a file
    /// appended to as a run goes.
    pub fn take_bytes(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.bytes)
    }
}

/// Where farm's records go in a TensorBoard run: scalars at the step of training env
/// steps, the same tags for a live run (`farm run --tensorboard`) and an export.
pub mod tags {
    use super::EventWriter;
    use crate::algo::{BanditPullRecord, EpisodeRecord, EvaluationRecord, UpdateRecord};
    use crate::env::Outcome;

    /// An episode: return, length, outcome (0/1 each), targets and the reward terms
    /// (`terms` names them, in the env's order).
    pub fn episode(w: &mut EventWriter, e: &EpisodeRecord, terms: &[String], wall: f64) {
        let step = e.env_steps as i64;
        w.scalar("episode/return", step, e.episode_return, wall);
        w.scalar("episode/length", step, e.length as f64, wall);
        for (outcome, tag) in [
            (Outcome::Goal, "episode/success"),
            (Outcome::Collision, "episode/collision"),
            (Outcome::Timeout, "episode/timeout"),
        ] {
            w.scalar(tag, step, f64::from(u8::from(e.outcome == outcome)), wall);
        }
        w.scalar(
            "episode/targets_reached",
            step,
            e.targets_reached as f64,
            wall,
        );
        for (name, &value) in terms.iter().zip(&e.reward_terms) {
            w.scalar(&format!("episode/reward/{name}"), step, value, wall);
        }
    }

    /// An APPO evaluation.
    pub fn evaluation(w: &mut EventWriter, e: &EvaluationRecord, wall: f64) {
        let step = e.env_steps as i64;
        w.scalar("eval/mean_return", step, e.mean_return, wall);
        w.scalar("eval/std_return", step, e.std_return, wall);
    }

    /// A bandit pull, at `step` (the training env steps of its update).
    pub fn pull(w: &mut EventWriter, p: &BanditPullRecord, step: i64, wall: f64) {
        w.scalar("bandit/clip", step, p.clip, wall);
        w.scalar("bandit/arm", step, p.arm as f64, wall);
        w.scalar("bandit/reward", step, p.reward, wall);
    }

    /// A learner update's diagnostics, under `train/` in CleanRL's and SB3's names.
    pub fn update(w: &mut EventWriter, u: &UpdateRecord, wall: f64) {
        let step = u.env_steps as i64;
        for (name, value) in u.diagnostics.scalars() {
            w.scalar(&format!("train/{name}"), step, value, wall);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RFC 3720's CRC-32C check values (B.4) and the usual "123456789".
    #[test]
    fn crc32c_matches_the_published_check_values() {
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
        assert_eq!(crc32c(&[0xFFu8; 32]), 0x62A8_AB43);
        let ascending: Vec<u8> = (0..32).collect();
        assert_eq!(crc32c(&ascending), 0x46DD_794E);
    }

    #[test]
    fn records_are_framed_with_length_and_both_crcs() {
        let writer = EventWriter::new(1.5);
        let bytes = writer.bytes();
        let length = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        assert_eq!(
            u32::from_le_bytes(bytes[8..12].try_into().unwrap()),
            masked_crc(&bytes[..8])
        );
        let data = &bytes[12..12 + length];
        assert_eq!(
            u32::from_le_bytes(bytes[12 + length..16 + length].try_into().unwrap()),
            masked_crc(data)
        );
        assert_eq!(bytes.len(), 16 + length);
        assert!(data.windows(13).any(|w| w == b"brain.Event:2"));
    }
}
