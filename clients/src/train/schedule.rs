//! The learning-rate schedule: linear warm-up, then cosine decay to a floor (MAE's recipe).
//! Warm-up matters for AdamW on transformers: the second-moment estimates are noise for the
//! first few hundred updates, and full-size steps then blow the attention logits up.

use serde::{Deserialize, Serialize};

use super::error::{Result, TrainError};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LrSchedule {
    pub base_lr: f64,
    pub min_lr: f64,
    pub warmup_steps: u64,
    /// Updates of the run.
    pub total_steps: u64,
    /// Horizon of the cosine when it differs from `total_steps` (a cosine planned for a longer
    /// run, cut short by the cool-down below).
    #[serde(default)]
    pub cosine_steps: Option<u64>,
    /// The last `cooldown_steps` updates fall linearly from the cosine's value to `min_lr`.
    #[serde(default)]
    pub cooldown_steps: u64,
}

impl LrSchedule {
    pub fn validate(&self) -> Result<()> {
        let finite = self.base_lr.is_finite() && self.min_lr.is_finite();
        if !finite || self.base_lr <= 0.0 || self.min_lr < 0.0 || self.min_lr > self.base_lr {
            return Err(TrainError::Invalid(format!(
                "learning rates must satisfy 0 <= min ({}) <= base ({}), base > 0",
                self.min_lr, self.base_lr
            )));
        }
        if self.total_steps == 0 || self.warmup_steps > self.total_steps {
            return Err(TrainError::Invalid(format!(
                "need 0 <= warm-up ({}) <= total steps ({}), total > 0",
                self.warmup_steps, self.total_steps
            )));
        }
        if self.cosine_steps.is_some_and(|c| c < self.warmup_steps) {
            return Err(TrainError::Invalid(
                "the cosine horizon must not end inside the warm-up".into(),
            ));
        }
        if self.cooldown_steps > self.total_steps - self.warmup_steps {
            return Err(TrainError::Invalid(format!(
                "cool-down ({}) longer than the steps after warm-up ({})",
                self.cooldown_steps,
                self.total_steps - self.warmup_steps
            )));
        }
        Ok(())
    }

    /// Rate for the update made at `step` (0-based): `base * (step + 1) / warmup` during
    /// warm-up, then `min + (base - min) * (1 + cos(pi * t)) / 2` with `t` going from 0 to 1
    /// between the warm-up's end and the cosine horizon (`cosine_steps`, default
    /// `total_steps`); in the last `cooldown_steps` updates, a straight line from the cosine's
    /// value at the cool-down's start to `min` at the last update. Steps past the end keep the
    /// floor.
    pub fn lr(&self, step: u64) -> f64 {
        if step < self.warmup_steps {
            return self.base_lr * (step + 1) as f64 / self.warmup_steps as f64;
        }
        if step >= self.total_steps {
            return self.min_lr;
        }
        let start = self.total_steps - self.cooldown_steps;
        if step < start {
            return self.cosine(step);
        }
        let from = self.cosine(start);
        let frac = (step - start + 1) as f64 / self.cooldown_steps as f64;
        from + (self.min_lr - from) * frac
    }

    fn cosine(&self, step: u64) -> f64 {
        let horizon = self.cosine_steps.unwrap_or(self.total_steps);
        let decay = horizon - self.warmup_steps;
        if decay == 0 {
            return self.base_lr;
        }
        let t = ((step - self.warmup_steps) as f64 / decay as f64).min(1.0);
        self.min_lr + (self.base_lr - self.min_lr) * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
    }

    /// Whether both schedules give bit-identical rates for the first `steps` updates: then a
    /// run resumed at `steps` under `other` is exactly the run `other` would have made.
    pub fn agrees_until(&self, other: &LrSchedule, steps: u64) -> bool {
        (0..steps).all(|s| self.lr(s).to_bits() == other.lr(s).to_bits())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warm_up_is_linear_then_cosine_reaches_the_floor() {
        let s = LrSchedule {
            base_lr: 1e-3,
            min_lr: 1e-5,
            warmup_steps: 10,
            total_steps: 110,
            cosine_steps: None,
            cooldown_steps: 0,
        };
        s.validate().unwrap();
        assert!((s.lr(0) - 1e-4).abs() < 1e-12);
        assert!((s.lr(4) - 5e-4).abs() < 1e-12);
        assert!((s.lr(10) - 1e-3).abs() < 1e-12);
        // Halfway through the decay: the midpoint of base and floor.
        assert!((s.lr(60) - (1e-3 + 1e-5) / 2.0).abs() < 1e-12);
        assert!((s.lr(110) - 1e-5).abs() < 1e-15);
        assert!((s.lr(500) - 1e-5).abs() < 1e-15);
        let decreasing = (10..110).all(|i| s.lr(i + 1) <= s.lr(i));
        assert!(decreasing);
    }

    #[test]
    fn bad_schedules_are_refused() {
        let ok = LrSchedule {
            base_lr: 1e-3,
            min_lr: 0.0,
            warmup_steps: 5,
            total_steps: 10,
            cosine_steps: None,
            cooldown_steps: 0,
        };
        assert!(ok.validate().is_ok());
        assert!(LrSchedule {
            warmup_steps: 11,
            ..ok
        }
        .validate()
        .is_err());
        assert!(LrSchedule { min_lr: 1.0, ..ok }.validate().is_err());
        assert!(LrSchedule {
            base_lr: f64::NAN,
            ..ok
        }
        .validate()
        .is_err());
        assert!(LrSchedule {
            total_steps: 0,
            warmup_steps: 0,
            ..ok
        }
        .validate()
        .is_err());
    }

    #[test]
    fn a_cut_short_cosine_cools_down_linearly_and_keeps_the_past() {
        let planned = LrSchedule {
            base_lr: 1e-3,
            min_lr: 1e-5,
            warmup_steps: 10,
            total_steps: 200,
            cosine_steps: None,
            cooldown_steps: 0,
        };
        let cut = LrSchedule {
            total_steps: 120,
            cosine_steps: Some(200),
            cooldown_steps: 40,
            ..planned
        };
        cut.validate().unwrap();
        // Identical until the cool-down starts at 80, then a line down to the floor at 119.
        assert!(cut.agrees_until(&planned, 80));
        assert!(!cut.agrees_until(&planned, 81));
        let at80 = planned.lr(80);
        assert!((cut.lr(99) - (at80 + (1e-5 - at80) * 20.0 / 40.0)).abs() < 1e-15);
        assert!((cut.lr(119) - 1e-5).abs() < 1e-18);
        assert!((80..119).all(|s| cut.lr(s + 1) < cut.lr(s)));
        assert!(LrSchedule {
            cooldown_steps: 111,
            ..cut
        }
        .validate()
        .is_err());
        // Shortening the plan without a cool-down rewrites the whole cosine: not the same run.
        let shorter = LrSchedule {
            total_steps: 120,
            ..planned
        };
        assert!(!shorter.agrees_until(&planned, 20));
    }
}
