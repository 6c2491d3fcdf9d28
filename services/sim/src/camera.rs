//! The `camera` service: a synthetic camera publishing a moving test pattern on `image` at a
//! fixed rate, for benchmarks (`strata bench record`'s image-sized topic) and for trying a
//! pipeline that takes images without a camera.
//!
//! The pattern is computed once (a diagonal gradient with some noise, one row and a few bytes
//! longer than a frame); each frame is a window into it shifted by a few bytes, so frames differ from one
//! another as a scene does, and making one costs a copy, not a computation.

use std::time::Duration;

use serde::Deserialize;
use strata_interfaces::catalogue::IMAGE;
use strata_interfaces::msg::ImageInfo;
use strata_interfaces::Name;
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::{Executor, Flow, ProcessContext, Wake};

/// The largest frame a `camera` publishes, bytes.
pub const MAX_FRAME_BYTES: u64 = 16 << 20;

/// `[process.config]` of a camera process.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Columns.
    pub width_px: u32,
    /// Rows.
    pub height_px: u32,
    /// Pixel encoding (`mono8`, `rgb8`, `bgr8`, `rgba8`, `bgra8`).
    pub encoding: String,
    /// Frames per second (deployment time).
    pub rate_hz: f64,
}

impl Default for Config {
    fn default() -> Self {
        // 1024 × 1024 RGBA: 4 MiB a frame, at 30 Hz.
        Self {
            width_px: 1024,
            height_px: 1024,
            encoding: "rgba8".into(),
            rate_hz: 30.0,
        }
    }
}

impl Config {
    fn validate(&self) -> Result<(), String> {
        let Some(bpp) = ImageInfo::bytes_per_pixel(&self.encoding) else {
            return Err(format!(
                "encoding: unknown `{}` (mono8, rgb8, bgr8, rgba8, bgra8)",
                self.encoding
            ));
        };
        if self.width_px == 0 || self.height_px == 0 {
            return Err("width_px and height_px must be at least 1".into());
        }
        let bytes = u64::from(self.width_px) * u64::from(self.height_px) * u64::from(bpp);
        if bytes > MAX_FRAME_BYTES {
            return Err(format!(
                "a {} × {} {} frame is {bytes} bytes; at most {MAX_FRAME_BYTES}",
                self.width_px, self.height_px, self.encoding
            ));
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return Err("rate_hz must be in (0, 1000]".into());
        }
        Ok(())
    }

    /// The frame's header (stamp and sequence left to the publisher).
    pub fn info(&self) -> ImageInfo {
        let bpp = ImageInfo::bytes_per_pixel(&self.encoding).unwrap_or(1);
        ImageInfo {
            width_px: self.width_px,
            height_px: self.height_px,
            step_bytes: self.width_px * bpp,
            encoding: Name::new(&self.encoding).unwrap_or_default(),
            ..Default::default()
        }
    }
}

/// Checks a camera process's configuration.
pub fn check_config(spec: &ProcessSpec) -> Result<Config, FileError> {
    spec.parse_checked(Config::validate)
}

/// The test pattern: `frame_bytes` plus a row plus 256 bytes of a diagonal gradient with 4 bits
/// of noise (xorshift, fixed seed), so it compresses about as a textured scene does rather than
/// to nothing.
fn pattern(info: &ImageInfo) -> Vec<u8> {
    let step = info.step_bytes as usize;
    let len = step * (info.height_px as usize + 1) + 256;
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    (0..len)
        .map(|i| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (((i % step) + i / step) as u8) ^ (state as u8 & 0x0f)
        })
        .collect()
}

/// Frame `n`'s bytes: the pattern's window shifted by `n` mod 256 bytes.
fn frame(pattern: &[u8], frame_bytes: usize, n: u64) -> &[u8] {
    let shift = (n % 256) as usize;
    &pattern[shift..shift + frame_bytes]
}

/// Runs the camera until SIGTERM.
pub fn run(ctx: ProcessContext) -> anyhow::Result<()> {
    let config = check_config(&ctx.process)?;
    let info = config.info();
    let frame_bytes = info.step_bytes as usize * info.height_px as usize;
    let pattern = pattern(&info);
    let node = ctx.node()?;
    let images = node.slice_publisher(IMAGE)?;
    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    exec.tick_every(Duration::from_secs_f64(1.0 / config.rate_hz));
    tracing::info!(
        width_px = info.width_px,
        height_px = info.height_px,
        encoding = %config.encoding,
        rate_hz = config.rate_hz,
        frame_bytes,
        "camera ready"
    );
    let mut n = 0u64;
    let mut n_failed = 0u64;
    exec.run(|wake| {
        if let Wake::Tick { .. } = wake {
            if images
                .publish(info, frame(&pattern, frame_bytes, n))
                .is_err()
            {
                n_failed += 1;
            }
            n += 1;
        }
        Flow::Continue
    })?;
    if n_failed > 0 {
        tracing::warn!(n_failed, frames = n, "frames not published");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_whole_and_move_from_one_to_the_next() {
        let config = Config {
            width_px: 4,
            height_px: 3,
            encoding: "rgb8".into(),
            rate_hz: 30.0,
        };
        config.validate().unwrap();
        let info = config.info();
        assert_eq!(info.step_bytes, 12);
        let p = pattern(&info);
        let (a, b) = (frame(&p, 36, 0), frame(&p, 36, 1));
        assert_eq!((a.len(), b.len()), (36, 36));
        assert_ne!(a, b);
        assert_eq!(frame(&p, 36, 256), a, "the shift wraps every 256 frames");
        assert_eq!(frame(&p, 36, 255).len(), 36, "the last shift stays inside");
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        let bad = |c: Config, want: &str| {
            let e = c.validate().unwrap_err();
            assert!(e.contains(want), "{e}");
        };
        let ok = Config::default();
        assert_eq!(ok.validate(), Ok(()));
        assert_eq!(u64::from(ok.info().step_bytes) * 1024, 4 << 20, "4 MiB");
        bad(
            Config {
                encoding: "yuv".into(),
                ..ok.clone()
            },
            "unknown `yuv`",
        );
        bad(
            Config {
                width_px: 4096,
                height_px: 4096,
                ..ok.clone()
            },
            "at most",
        );
        bad(
            Config {
                rate_hz: 0.0,
                ..ok.clone()
            },
            "rate_hz",
        );
        bad(Config { height_px: 0, ..ok }, "at least 1");
    }
}
