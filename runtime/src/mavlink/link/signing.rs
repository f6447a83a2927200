//! MAVLink 2 message signing keys (<https://mavlink.io/en/guide/message_signing.html>).
//!
//! A key file holds the 32-byte secret either as 64 hexadecimal digits (whitespace around them
//! is ignored) or as exactly 32 raw bytes. The signature arithmetic is the `mavlink` crate's
//! ([`mavlink::SigningData`]): SHA-256 over key, header, payload, CRC, link id and timestamp, a
//! per-stream timestamp that must increase (replays are rejected).
//!
//! Refused, as ssh refuses a private key: a key file readable or writable by group or others
//! (Unix mode bits `0o077`; `chmod 600 FILE`), and an all-zero secret (an unset key).
//!
//! The signing timestamp never goes backwards across restarts (the spec: "the timestamp should
//! be stored ... and restored on startup"; a system whose clock is behind would otherwise sign
//! with timestamps the autopilot already saw and be refused as a replay): [`TimestampFile`]
//! beside the key (`KEY_FILE.timestamp`, decimal, in the spec's 10 us units since 2015-01-01)
//! holds the last timestamp used; on start the link signs from `max(persisted + 1, now)`
//! ([`seed_timestamp`]), and `fly` writes the last used timestamp back once a second from its
//! status thread (never from the control thread) and at exit.

use std::path::{Path, PathBuf};

/// A signing secret, the link id our signatures carry, and the link ids accepted on incoming
/// frames (a 256-bit set; all by default).
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey {
    /// The 32-byte secret.
    pub secret: [u8; 32],
    /// The link id our frames carry.
    pub link_id: u8,
    /// The link ids accepted on received frames (a bit set; all by default).
    pub accepted_link_ids: [u64; 4],
}

/// Every link id accepted.
pub const ANY_LINK_ID: [u64; 4] = [u64::MAX; 4];

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SigningKey {{ secret: <32 bytes>, link_id: {} }}", self.link_id)
    }
}

/// A key file that could not be used.
#[derive(Debug, thiserror::Error)]
#[error("signing key file {}: {reason}", path.display())]
pub struct KeyFileError {
    /// The key file.
    pub path: PathBuf,
    /// Why it was refused.
    pub reason: String,
}

impl SigningKey {
    /// Reads a key file (64 hex digits or 32 raw bytes).
    pub fn load(path: &Path, link_id: u8) -> Result<SigningKey, KeyFileError> {
        let err = |reason: String| KeyFileError { path: path.to_path_buf(), reason };
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let meta = std::fs::metadata(path).map_err(|e| err(format!("cannot read: {e}")))?;
            let mode = meta.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                return Err(err(format!(
                    "readable or writable by group or others (mode {mode:o}): `chmod 600 {}`",
                    path.display()
                )));
            }
        }
        let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read: {e}")))?;
        SigningKey::parse(&bytes, link_id).map_err(err)
    }

    /// Parses a key file's contents.
    pub fn parse(bytes: &[u8], link_id: u8) -> Result<SigningKey, String> {
        let text = std::str::from_utf8(bytes).ok().map(str::trim);
        let secret = match text {
            Some(t) if t.len() == 64 && t.bytes().all(|b| b.is_ascii_hexdigit()) => {
                std::array::from_fn(|i| u8::from_str_radix(&t[2 * i..2 * i + 2], 16).unwrap_or(0))
            }
            _ if bytes.len() == 32 => std::array::from_fn(|i| bytes[i]),
            _ => {
                return Err(format!("expected 64 hexadecimal digits or 32 raw bytes, found {} bytes", bytes.len()));
            }
        };
        if secret == [0u8; 32] {
            return Err("the secret is all zero (an unset key): generate one, e.g. `openssl rand -hex 32`".into());
        }
        Ok(SigningKey { secret, link_id, accepted_link_ids: ANY_LINK_ID })
    }

    /// Restricts incoming frames to signatures with these link ids (the configured links; the
    /// MAVLink signing spec lets a receiver keep one timestamp per link, so an unknown link id
    /// is a stranger's stream). An empty list accepts every link id.
    pub fn accepting_link_ids(mut self, ids: &[u8]) -> SigningKey {
        if !ids.is_empty() {
            self.accepted_link_ids = [0; 4];
            for &id in ids {
                self.accepted_link_ids[usize::from(id / 64)] |= 1 << (id % 64);
            }
        }
        self
    }

    /// Whether an incoming signature's link id is accepted.
    pub fn accepts_link_id(&self, id: u8) -> bool {
        self.accepted_link_ids[usize::from(id / 64)] & (1 << (id % 64)) != 0
    }

    /// The crate's signing state: sign what we send, accept only valid signatures.
    pub fn signing_data(&self) -> mavlink::SigningData {
        mavlink::SigningData::from_config(mavlink::SigningConfig::new(self.secret, self.link_id, true, false))
    }
}

/// The spec's timestamp (10 us units since 2015-01-01 00:00 UTC) of the system clock now.
pub fn now_timestamp() -> u64 {
    let us = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_micros());
    (us.saturating_sub(1_420_070_400u128 * 1_000_000) / 10) as u64
}

/// Raises the signing state's timestamp to at least `timestamp` (the crate's state is private:
/// a frame signed by us at that timestamp, verified once, is how it learns it). The frame's
/// stream is our own ids on our link id (no frame of the autopilot's has it). Returns whether
/// the state took it.
pub fn seed_timestamp(data: &mavlink::SigningData, key: &SigningKey, own: (u8, u8), timestamp: u64) -> bool {
    use mavlink::dialects::common::{HEARTBEAT_DATA, MavMessage};
    let mut raw = mavlink::MAVLinkV2MessageRaw::new();
    let header = mavlink::MavHeader { system_id: u32::from(own.0), component_id: own.1, sequence: 0 };
    raw.serialize_message_for_signing(header, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    *raw.signature_link_id_mut() = key.link_id;
    let ts = timestamp.min((1u64 << 48) - 1).to_le_bytes();
    raw.signature_timestamp_bytes_mut().copy_from_slice(&ts[..6]);
    let mut sig = [0u8; 6];
    raw.calculate_signature(&key.secret, &mut sig);
    raw.signature_value_mut().copy_from_slice(&sig);
    data.verify_signature(&raw)
}

/// The last signing timestamp used, persisted beside the key file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TimestampFile {
    /// The file.
    pub path: PathBuf,
}

impl TimestampFile {
    /// Where the timestamp of `key_file` is kept: `configured` (`signing.timestamp_file`), else
    /// `KEY_NAME.timestamp` in `state_directory` (systemd's `STATE_DIRECTORY`, the first of a
    /// colon-separated list: the unit's `StateDirectory`, writable under `ProtectSystem=strict`,
    /// where `/etc` beside the key is not), else beside the key.
    pub fn for_key(
        key_file: &Path,
        configured: Option<&Path>,
        state_directory: Option<&std::ffi::OsStr>,
    ) -> TimestampFile {
        if let Some(p) = configured {
            return TimestampFile { path: p.to_path_buf() };
        }
        let state =
            state_directory.and_then(|d| d.to_str()).and_then(|d| d.split(':').next()).filter(|d| !d.is_empty());
        match (state, key_file.file_name()) {
            (Some(dir), Some(name)) => {
                let mut name = name.to_owned();
                name.push(".timestamp");
                TimestampFile { path: Path::new(dir).join(name) }
            }
            _ => TimestampFile::beside(key_file),
        }
    }

    /// `KEY_FILE.timestamp`.
    pub fn beside(key_file: &Path) -> TimestampFile {
        let mut name = key_file.as_os_str().to_owned();
        name.push(".timestamp");
        TimestampFile { path: PathBuf::from(name) }
    }

    /// The persisted timestamp: 0 if the file does not exist; an unreadable or malformed one is
    /// an error (signing from the clock alone could go backwards).
    pub fn load(&self) -> Result<u64, KeyFileError> {
        let err = |reason: String| KeyFileError { path: self.path.clone(), reason };
        match std::fs::read_to_string(&self.path) {
            Ok(text) => text.trim().parse::<u64>().map_err(|e| {
                err(format!(
                    "signing timestamp file: expected a decimal number: {e} (delete it to start from the clock)"
                ))
            }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(0),
            Err(e) => Err(err(format!("signing timestamp file: cannot read: {e}"))),
        }
    }

    /// Writes `timestamp` (a temporary file renamed over the old one, mode 600): a crash in
    /// the middle leaves the old value.
    pub fn store(&self, timestamp: u64) -> std::io::Result<()> {
        let mut tmp = self.path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        {
            let mut opts = std::fs::OpenOptions::new();
            opts.write(true).create(true).truncate(true);
            #[cfg(unix)]
            {
                use std::os::unix::fs::OpenOptionsExt;
                opts.mode(0o600);
            }
            let mut f = opts.open(&tmp)?;
            std::io::Write::write_all(&mut f, format!("{timestamp}\n").as_bytes())?;
            f.sync_all()?;
        }
        std::fs::rename(&tmp, &self.path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_timestamp_goes_to_the_configured_file_else_the_state_directory_else_beside_the_key() {
        let key = Path::new("/etc/windmpc/mavlink.key");
        let c = Path::new("/var/lib/x/ts");
        assert_eq!(TimestampFile::for_key(key, Some(c), None).path, c);
        let sd = std::ffi::OsStr::new("/var/lib/windmpc:/var/lib/other");
        assert_eq!(
            TimestampFile::for_key(key, None, Some(sd)).path,
            Path::new("/var/lib/windmpc/mavlink.key.timestamp")
        );
        assert_eq!(TimestampFile::for_key(key, None, None).path, Path::new("/etc/windmpc/mavlink.key.timestamp"));
    }

    #[test]
    fn hex_and_raw_key_files_parse_and_others_are_refused() {
        let hex = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n";
        let k = SigningKey::parse(hex.as_bytes(), 3).unwrap();
        assert_eq!(k.secret[1], 0x11);
        assert_eq!(k.secret[31], 0xff);
        assert_eq!(SigningKey::parse(&[7u8; 32], 0).unwrap().secret, [7u8; 32]);
        assert!(SigningKey::parse(b"short", 0).unwrap_err().contains("5 bytes"));
        assert!(SigningKey::parse(&[0u8; 32], 0).unwrap_err().contains("all zero"));
        assert!(SigningKey::parse("0".repeat(64).as_bytes(), 0).unwrap_err().contains("all zero"));
    }

    #[cfg(unix)]
    #[test]
    fn a_key_file_readable_by_others_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let f = std::env::temp_dir().join(format!("windmpc-key-mode-{}", std::process::id()));
        std::fs::write(&f, "42".repeat(32)).unwrap();
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = SigningKey::load(&f, 0).unwrap_err().to_string();
        assert!(e.contains("mode 644") && e.contains("chmod 600"), "{e}");
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(SigningKey::load(&f, 0).unwrap().secret, [0x42; 32]);
        let _ = std::fs::remove_file(&f);
    }
}
