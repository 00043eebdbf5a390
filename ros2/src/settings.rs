//! The node's ROS parameters: their names, defaults and checks in one table, so the command
//! line, a parameters file and `ros2 param set` at run time all go through the same rules and a
//! bad value is refused with its reason instead of reaching a request.

use std::time::Duration;

use ros2_client::ParameterValue;

/// How the uncertainty grid is computed, or whether at all.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// `entropy` for a model that outputs class probabilities (one forward), else
    /// `noise_variance`: decided from the served model once it is known.
    Auto,
    NoiseVariance,
    Entropy,
    OneMinusMax,
    /// No `/map_uncertainty`: the node only predicts.
    None,
}

impl Method {
    pub const NAMES: &'static str = "auto, noise_variance, entropy, one_minus_max, none";

    pub fn parse(s: &str) -> Option<Method> {
        Some(match s {
            "auto" => Method::Auto,
            "noise_variance" => Method::NoiseVariance,
            "entropy" => Method::Entropy,
            "one_minus_max" => Method::OneMinusMax,
            "none" => Method::None,
            _ => return None,
        })
    }

    /// The service's name for a method it computes.
    pub fn service_name(self) -> Option<&'static str> {
        match self {
            Method::NoiseVariance => Some("noise_variance"),
            Method::Entropy => Some("entropy"),
            Method::OneMinusMax => Some("one_minus_max"),
            Method::Auto | Method::None => None,
        }
    }
}

/// Every setting the node reads per map; a snapshot is taken when a prediction starts, so a
/// change applies from the next map on.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Base URL of `mapmae-server` (HTTP mode).
    pub server_url: String,
    /// Cell values (as fractions of 100) above which a cell is observed occupied and below which
    /// it is observed free; between them it is treated as unknown and predicted.
    pub occupied_thresh: f64,
    pub free_thresh: f64,
    pub uncertainty_method: Method,
    /// Forwards and noise of `noise_variance`.
    pub uncertainty_samples: i64,
    pub uncertainty_sigma: f64,
    /// Most predictions started per second; 0 for as fast as they finish.
    pub rate: f64,
    /// One request's time limit.
    pub request_timeout: Duration,
    /// Longest wait between retries while the server is unreachable.
    pub retry_max_delay: Duration,
    /// A map whose header stamp is older than this by the node's clock when its prediction is
    /// ready is not published; zero turns it off. The clock is `/clock` under `use_sim_time`
    /// (ros2-client's built-in parameter), so a replayed bag is judged by its own time.
    pub max_age: Duration,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            server_url: "http://127.0.0.1:8080".into(),
            occupied_thresh: 0.65,
            free_thresh: 0.196,
            uncertainty_method: Method::Auto,
            uncertainty_samples: 8,
            uncertainty_sigma: 0.05,
            rate: 0.0,
            request_timeout: Duration::from_secs(30),
            retry_max_delay: Duration::from_secs(5),
            max_age: Duration::ZERO,
        }
    }
}

fn seconds(name: &str, v: f64, min: f64, max: f64) -> Result<Duration, String> {
    if !(v.is_finite() && (min..=max).contains(&v)) {
        return Err(format!(
            "{name} = {v} must be between {min} and {max} seconds"
        ));
    }
    Ok(Duration::from_secs_f64(v))
}

impl Settings {
    /// The declared parameters with their current values, as the node offers them to
    /// `ros2 param list/get`.
    pub fn declared(&self) -> Vec<(&'static str, ParameterValue)> {
        let method = match self.uncertainty_method {
            Method::Auto => "auto",
            Method::None => "none",
            m => m.service_name().unwrap_or("auto"),
        };
        vec![
            (
                "server_url",
                ParameterValue::String(self.server_url.clone()),
            ),
            (
                "occupied_thresh",
                ParameterValue::Double(self.occupied_thresh),
            ),
            ("free_thresh", ParameterValue::Double(self.free_thresh)),
            ("uncertainty_method", ParameterValue::String(method.into())),
            (
                "uncertainty_samples",
                ParameterValue::Integer(self.uncertainty_samples),
            ),
            (
                "uncertainty_sigma",
                ParameterValue::Double(self.uncertainty_sigma),
            ),
            ("rate", ParameterValue::Double(self.rate)),
            (
                "request_timeout",
                ParameterValue::Double(self.request_timeout.as_secs_f64()),
            ),
            (
                "retry_max_delay",
                ParameterValue::Double(self.retry_max_delay.as_secs_f64()),
            ),
            (
                "max_age",
                ParameterValue::Double(self.max_age.as_secs_f64()),
            ),
        ]
    }

    /// Sets one parameter, or says why not (unknown name, wrong type, out of range); on an
    /// error nothing changes.
    pub fn apply(&mut self, name: &str, value: &ParameterValue) -> Result<(), String> {
        let mut next = self.clone();
        let double = || match value {
            ParameterValue::Double(d) => Ok(*d),
            // `-p rate:=2` reads as an integer; ROS users expect it to mean 2.0.
            ParameterValue::Integer(i) => Ok(*i as f64),
            other => Err(format!("{name} must be a number, got {other:?}")),
        };
        match name {
            "server_url" => match value {
                ParameterValue::String(s) => {
                    let url =
                        reqwest::Url::parse(s).map_err(|e| format!("server_url `{s}`: {e}"))?;
                    if url.scheme() != "http" {
                        return Err(format!("server_url `{s}`: only http:// is supported"));
                    }
                    next.server_url = s.clone();
                }
                other => return Err(format!("server_url must be a string, got {other:?}")),
            },
            "occupied_thresh" => next.occupied_thresh = double()?,
            "free_thresh" => next.free_thresh = double()?,
            "uncertainty_method" => match value {
                ParameterValue::String(s) => {
                    next.uncertainty_method = Method::parse(s).ok_or_else(|| {
                        format!("uncertainty_method `{s}` is not one of {}", Method::NAMES)
                    })?
                }
                other => {
                    return Err(format!(
                        "uncertainty_method must be a string, got {other:?}"
                    ))
                }
            },
            "uncertainty_samples" => match value {
                ParameterValue::Integer(n) if (2..=32).contains(n) => next.uncertainty_samples = *n,
                other => {
                    return Err(format!(
                        "uncertainty_samples must be an integer in 2..=32, got {other:?}"
                    ))
                }
            },
            "uncertainty_sigma" => {
                let s = double()?;
                if !(s.is_finite() && s > 0.0 && s <= 0.5) {
                    return Err(format!("uncertainty_sigma = {s} must be in (0, 0.5]"));
                }
                next.uncertainty_sigma = s;
            }
            "rate" => {
                let r = double()?;
                if !(r.is_finite() && (0.0..=1000.0).contains(&r)) {
                    return Err(format!(
                        "rate = {r} must be between 0 (no limit) and 1000 Hz"
                    ));
                }
                next.rate = r;
            }
            "request_timeout" => next.request_timeout = seconds(name, double()?, 0.1, 3600.0)?,
            "retry_max_delay" => next.retry_max_delay = seconds(name, double()?, 0.05, 600.0)?,
            "max_age" => next.max_age = seconds(name, double()?, 0.0, 1e9)?,
            other => return Err(format!("`{other}` is not a parameter of this node")),
        }
        for (field, v) in [
            ("occupied_thresh", next.occupied_thresh),
            ("free_thresh", next.free_thresh),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(format!("{field} = {v} must be a fraction in [0, 1]"));
            }
        }
        if next.free_thresh > next.occupied_thresh {
            return Err(format!(
                "free_thresh = {} must not exceed occupied_thresh = {}",
                next.free_thresh, next.occupied_thresh
            ));
        }
        *self = next;
        Ok(())
    }

    /// Least time between two prediction starts.
    pub fn min_interval(&self) -> Duration {
        if self.rate > 0.0 {
            Duration::from_secs_f64(1.0 / self.rate)
        } else {
            Duration::ZERO
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_declared_parameter_reads_back_through_apply() {
        let d = Settings::default();
        let mut s = Settings::default();
        for (name, value) in d.declared() {
            s.apply(name, &value)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
        }
        assert_eq!(s, d);
    }

    #[test]
    fn bad_values_are_refused_and_change_nothing() {
        let mut s = Settings::default();
        let before = s.clone();
        for (name, value) in [
            ("rate", ParameterValue::Double(-1.0)),
            ("rate", ParameterValue::String("fast".into())),
            ("free_thresh", ParameterValue::Double(0.9)),
            ("occupied_thresh", ParameterValue::Double(1.5)),
            ("uncertainty_method", ParameterValue::String("vibes".into())),
            ("uncertainty_samples", ParameterValue::Integer(1)),
            ("uncertainty_sigma", ParameterValue::Double(0.0)),
            ("server_url", ParameterValue::String("ftp://x".into())),
            ("server_url", ParameterValue::String("not a url".into())),
            ("request_timeout", ParameterValue::Double(f64::NAN)),
            ("no_such_thing", ParameterValue::Boolean(true)),
        ] {
            let e = s.apply(name, &value).unwrap_err();
            assert!(e.contains(name.split('_').next().unwrap()), "{name}: {e}");
            assert_eq!(s, before, "{name} changed the settings");
        }
    }

    #[test]
    fn values_apply_with_integers_read_as_numbers() {
        let mut s = Settings::default();
        s.apply("rate", &ParameterValue::Integer(2)).unwrap();
        assert_eq!(s.min_interval(), Duration::from_millis(500));
        s.apply("uncertainty_method", &ParameterValue::String("none".into()))
            .unwrap();
        assert_eq!(s.uncertainty_method, Method::None);
        s.apply("max_age", &ParameterValue::Double(1.5)).unwrap();
        assert_eq!(s.max_age, Duration::from_millis(1500));
        assert_eq!(Settings::default().min_interval(), Duration::ZERO);
    }
}
