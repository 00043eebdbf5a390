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
    pub total_steps: u64,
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
        Ok(())
    }

    /// Rate for the update made at `step` (0-based): `base * (step + 1) / warmup` during
    /// warm-up, then `min + (base - min) * (1 + cos(pi * t)) / 2` with `t` going from 0 to 1
    /// over the remaining steps. Steps past the end keep the floor.
    pub fn lr(&self, step: u64) -> f64 {
        if step < self.warmup_steps {
            return self.base_lr * (step + 1) as f64 / self.warmup_steps as f64;
        }
        let decay = self.total_steps - self.warmup_steps;
        if decay == 0 {
            return self.base_lr;
        }
        let t = ((step - self.warmup_steps) as f64 / decay as f64).min(1.0);
        self.min_lr + (self.base_lr - self.min_lr) * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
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
}
