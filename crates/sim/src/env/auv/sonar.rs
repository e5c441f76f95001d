//! The sonar: detection range from the active sonar equation, and a fan of ray-cast beams.
//!
//! **Range (Eq. 7–9).** The echo margin at distance d is
//!
//! ```text
//! EM(d) = SL − 2·TL(f, d) + TS − NL(f) + DI − DT
//! TL(f, d) = 20·log10(d) + d·a(f)·10⁻³              (d in m, a in dB/km)
//! a(f) = 0.11 f²/(1 + f²) + 44 f²/(4100 + f²) + 2.75·10⁻⁴ f² + 0.003   (Thorp, f in kHz)
//! ```
//!
//! EM falls monotonically in d, so r_m = max{d : EM(d) ≥ 0} is found by bisection. The
//! ambient noise NL is the Stojanovic (2006) spectrum — the power sum of turbulence,
//! shipping, wind and thermal noise — plus 10·log10(B) for a receiver of bandwidth B, or
//! a fixed level if the config gives one. The defaults give NL ≈ 71.41 dB and
//! r_m ≈ 15.01 m.
//!
//! **Beams.** Each beam is a ray from the vehicle; its reading is the distance to the
//! first obstacle circle or wall it meets, capped at r_m. A ray that starts inside an
//! obstacle (or outside the site) reads 0: the vehicle is in contact.

use crate::config::{ConfigError, check_positive, check_range};
use serde::{Deserialize, Serialize};

/// Sonar parameters; defaults are the decisions in docs/DESIGN.md §3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonarConfig {
    /// Centre frequency f (kHz).
    pub frequency_khz: f64,
    /// Source level SL (dB re 1 µPa at 1 m).
    pub source_level_db: f64,
    /// Target strength TS (dB).
    pub target_strength_db: f64,
    /// Directivity index DI (dB).
    pub directivity_index_db: f64,
    /// Detection threshold DT (dB).
    pub detection_threshold_db: f64,
    /// Ambient noise model.
    pub noise: NoiseConfig,
    /// Number of beams in the fan.
    pub beams: u32,
    /// Angular width of the fan (degrees), centred on the heading. 360 spaces the beams
    /// evenly all round, starting dead ahead.
    pub fov_deg: f64,
}

impl Default for SonarConfig {
    fn default() -> Self {
        SonarConfig {
            frequency_khz: 200.0,
            source_level_db: 140.0,
            target_strength_db: -20.0,
            directivity_index_db: 15.0,
            detection_threshold_db: 15.0,
            noise: NoiseConfig::default(),
            beams: 32,
            fov_deg: 360.0,
        }
    }
}

/// Ambient noise NL(f): the Stojanovic spectrum over a receiver band, or a fixed level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Shipping activity s ∈ [0, 1].
    pub shipping: f64,
    /// Wind speed w (m/s).
    pub wind_speed: f64,
    /// Receiver bandwidth B (Hz).
    pub bandwidth_hz: f64,
    /// If set, NL in dB, replacing the spectrum.
    pub level_db: Option<f64>,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig {
            shipping: 0.5,
            wind_speed: 5.0,
            bandwidth_hz: 10_000.0,
            level_db: None,
        }
    }
}

/// Largest and smallest distances the range bisection considers (m).
const RANGE_BRACKET: (f64, f64) = (1e-3, 1e5);

impl SonarConfig {
    /// Rejects out-of-range values, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_range("frequency_khz", self.frequency_khz, 0.1, 2000.0)?;
        for (name, value) in [
            ("source_level_db", self.source_level_db),
            ("target_strength_db", self.target_strength_db),
            ("directivity_index_db", self.directivity_index_db),
            ("detection_threshold_db", self.detection_threshold_db),
        ] {
            check_range(name, value, -300.0, 300.0)?;
        }
        check_range("noise.shipping", self.noise.shipping, 0.0, 1.0)?;
        check_range("noise.wind_speed", self.noise.wind_speed, 0.0, 100.0)?;
        check_positive("noise.bandwidth_hz", self.noise.bandwidth_hz)?;
        if let Some(level) = self.noise.level_db {
            check_range("noise.level_db", level, -300.0, 300.0)?;
        }
        if !(1..=1024).contains(&self.beams) {
            return Err(ConfigError::new(
                "beams",
                format!("must be in [1, 1024], got {}", self.beams),
            ));
        }
        check_range("fov_deg", self.fov_deg, 0.0, 360.0)?;
        if self.fov_deg == 0.0 && self.beams > 1 {
            return Err(ConfigError::new(
                "fov_deg",
                "must be positive when there is more than one beam",
            ));
        }
        let range = self.detection_range();
        if !(range > RANGE_BRACKET.0 && range < RANGE_BRACKET.1) {
            return Err(ConfigError::new(
                "",
                format!(
                    "the sonar equation gives no usable range (r_m = {range:.3e} m): \
                     raise source_level_db or lower the losses"
                ),
            ));
        }
        Ok(())
    }

    /// Thorp's attenuation a(f) in dB/km, Eq. (8b).
    pub fn attenuation_db_per_km(&self) -> f64 {
        thorp_attenuation(self.frequency_khz)
    }

    /// NL(f) in dB.
    pub fn noise_level_db(&self) -> f64 {
        match self.noise.level_db {
            Some(level) => level,
            None => {
                stojanovic_noise_db(
                    self.frequency_khz,
                    self.noise.shipping,
                    self.noise.wind_speed,
                ) + 10.0 * crate::math::log10(self.noise.bandwidth_hz)
            }
        }
    }

    /// Transmission loss TL(f, d), Eq. (8a).
    pub fn transmission_loss_db(&self, distance: f64) -> f64 {
        20.0 * crate::math::log10(distance) + distance * self.attenuation_db_per_km() * 1e-3
    }

    /// Echo margin EM(d), Eq. (7).
    pub fn echo_margin_db(&self, distance: f64) -> f64 {
        self.source_level_db - 2.0 * self.transmission_loss_db(distance) + self.target_strength_db
            - self.noise_level_db()
            + self.directivity_index_db
            - self.detection_threshold_db
    }

    /// r_m = max{d : EM(d) ≥ 0}, Eq. (9), by bisection on the monotone EM.
    pub fn detection_range(&self) -> f64 {
        let (mut low, mut high) = RANGE_BRACKET;
        if self.echo_margin_db(low) < 0.0 {
            return 0.0;
        }
        if self.echo_margin_db(high) >= 0.0 {
            return high;
        }
        for _ in 0..200 {
            let mid = 0.5 * (low + high);
            if self.echo_margin_db(mid) >= 0.0 {
                low = mid;
            } else {
                high = mid;
            }
        }
        low
    }

    /// Beam angles relative to the heading (rad), in beam order.
    pub fn beam_angles(&self) -> Vec<f64> {
        let n = self.beams as usize;
        let fov = self.fov_deg.to_radians();
        if self.fov_deg >= 360.0 {
            (0..n).map(|k| fov * k as f64 / n as f64).collect()
        } else if n == 1 {
            vec![0.0]
        } else {
            (0..n)
                .map(|k| -fov / 2.0 + fov * k as f64 / (n - 1) as f64)
                .collect()
        }
    }
}

/// Thorp's absorption a(f) in dB/km for f in kHz, Eq. (8b).
pub fn thorp_attenuation(f: f64) -> f64 {
    let f2 = f * f;
    0.11 * f2 / (1.0 + f2) + 44.0 * f2 / (4100.0 + f2) + 2.75e-4 * f2 + 0.003
}

/// Stojanovic's (2006) ambient-noise power spectral density in dB re µPa per Hz, at f kHz,
/// for shipping activity `s` and wind speed `w` (m/s): the power sum of its four parts.
pub fn stojanovic_noise_db(f: f64, s: f64, w: f64) -> f64 {
    let lg = crate::math::log10;
    let turbulence = 17.0 - 30.0 * lg(f);
    let shipping = 40.0 + 20.0 * (s - 0.5) + 26.0 * lg(f) - 60.0 * lg(f + 0.03);
    let wind = 50.0 + 7.5 * w.sqrt() + 20.0 * lg(f) - 40.0 * lg(f + 0.4);
    let thermal = -15.0 + 20.0 * lg(f);
    let power: f64 = [turbulence, shipping, wind, thermal]
        .iter()
        .map(|db| crate::math::powf(10f64, db / 10.0))
        .sum();
    10.0 * crate::math::log10(power)
}

/// Distance along the unit ray (`origin`, `direction`) to the circle (`center`, `radius`):
/// `Some(0)` if the origin is inside or on it, `None` if the ray misses.
#[inline]
pub fn ray_circle(
    origin: [f64; 2],
    direction: [f64; 2],
    center: [f64; 2],
    radius: f64,
) -> Option<f64> {
    let f = [origin[0] - center[0], origin[1] - center[1]];
    let c = f[0] * f[0] + f[1] * f[1] - radius * radius;
    if c <= 0.0 {
        return Some(0.0);
    }
    let b = f[0] * direction[0] + f[1] * direction[1];
    if b >= 0.0 {
        return None; // outside and pointing away
    }
    let discriminant = b * b - c;
    if discriminant < 0.0 {
        return None;
    }
    Some(-b - discriminant.sqrt())
}

/// Distance along the unit ray from `origin` to the walls of the site [0, w] × [0, h];
/// 0 if the origin is on or outside a wall.
#[inline]
pub fn ray_walls(origin: [f64; 2], direction: [f64; 2], size: [f64; 2]) -> f64 {
    let mut t = f64::INFINITY;
    for axis in 0..2 {
        let (p, d, extent) = (origin[axis], direction[axis], size[axis]);
        if p <= 0.0 || p >= extent {
            return 0.0;
        }
        if d > 0.0 {
            t = t.min((extent - p) / d);
        } else if d < 0.0 {
            t = t.min(-p / d);
        }
    }
    t
}
