//! One simulated robot: what it knows of its map, what it sends, and where it goes next.
//!
//! The load should look like a fleet, not like one request replayed: each robot explores its own
//! map, so every request has a different visible set (hence different batch shapes in the
//! engine) and the robot's next move depends on the answer it got, which is what makes the loop
//! closed in the first place.

use std::collections::BTreeSet;

use image::{RgbImage, RgbaImage};
use rand::seq::SliceRandom;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use mapmae::grid::{footprint_window, Class, ClassMap, PatchGrid, MAP_SIZE, PATCH};
use mapmae::planning::cell::MOVES;

use super::verify::{fully_known_patches, Marker, Sent};

/// Pixels a robot moves per step (half its footprint, so consecutive views overlap).
pub const STEP: usize = 24;

/// What each request of the robot's loop sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scenario {
    /// Reveal a square footprint around the robot each step and send what is known so far,
    /// unknown pixels transparent (the server's `unknown_cells` default).
    Explore,
    /// Send the whole map with the outer `rings` patch rings hidden (the paper's FoV study, and
    /// the README's benchmark shape: `/v1/inpaint?fov_rings=2`).
    Fov { rings: usize },
}

/// A robot's state on its current map.
pub struct World {
    pub truth: ClassMap,
    pub known: Vec<bool>,
    pub pos: (usize, usize),
    pub steps: usize,
    footprint: usize,
}

/// Where a robot can stand: free pixels.
fn free_pixels(map: &ClassMap) -> Vec<(usize, usize)> {
    let mut v = Vec::new();
    for y in 0..map.height {
        for x in 0..map.width {
            if map.get(x, y) == Class::Free {
                v.push((x, y));
            }
        }
    }
    v
}

impl World {
    /// A robot on a random free pixel of `truth`; `None` for a map without free space or of
    /// another size than the model's.
    pub fn new(truth: ClassMap, footprint: usize, rng: &mut ChaCha8Rng) -> Option<World> {
        if truth.width != MAP_SIZE || truth.height != MAP_SIZE {
            return None;
        }
        let free = free_pixels(&truth);
        let pos = *free.get(rng.random_range(0..free.len().max(1)))?;
        let known = vec![false; truth.data.len()];
        let mut w = World {
            truth,
            known,
            pos,
            steps: 0,
            footprint,
        };
        w.reveal();
        Some(w)
    }

    /// The sensor footprint's window on `(x, y)`, the one the studies' robots sense.
    fn window(&self, (x, y): (usize, usize)) -> (usize, usize, usize, usize) {
        footprint_window(x, y, self.footprint, self.truth.width, self.truth.height)
    }

    /// Marks the footprint around the robot as observed.
    pub fn reveal(&mut self) {
        let (x0, y0, x1, y1) = self.window(self.pos);
        let w = self.truth.width;
        for y in y0..y1 {
            for x in x0..x1 {
                self.known[y * w + x] = true;
            }
        }
    }

    /// Share of the map's non-outside pixels observed so far.
    pub fn coverage(&self) -> f64 {
        let (mut inside, mut seen) = (0usize, 0usize);
        for (c, &k) in self.truth.data.iter().zip(&self.known) {
            if *c != Class::Outside {
                inside += 1;
                seen += k as usize;
            }
        }
        if inside == 0 {
            1.0
        } else {
            seen as f64 / inside as f64
        }
    }

    fn segment_free(&self, a: (usize, usize), b: (usize, usize)) -> bool {
        let n = STEP;
        (0..=n).all(|i| {
            let t = i as f64 / n as f64;
            let x = (a.0 as f64 + (b.0 as f64 - a.0 as f64) * t).round() as usize;
            let y = (a.1 as f64 + (b.1 as f64 - a.1 as f64) * t).round() as usize;
            x < self.truth.width && y < self.truth.height && self.truth.get(x, y) == Class::Free
        })
    }

    /// Moves greedily towards the most unobserved space the prediction calls free (a one-step
    /// frontier explorer on the predicted map), ties broken at random; a random reachable move
    /// when nothing new is in reach. Returns false when the robot cannot move at all.
    pub fn step(&mut self, predicted: &RgbImage, rng: &mut ChaCha8Rng) -> bool {
        let mut candidates: Vec<(usize, usize)> = MOVES
            .iter()
            .filter_map(|&(dx, dy)| {
                let x = self.pos.0 as isize + dx * STEP as isize;
                let y = self.pos.1 as isize + dy * STEP as isize;
                (x >= 0 && y >= 0).then_some((x as usize, y as usize))
            })
            .filter(|&p| self.segment_free(self.pos, p))
            .collect();
        if candidates.is_empty() {
            return false;
        }
        candidates.shuffle(rng);
        let w = self.truth.width;
        let gain = |p: (usize, usize)| -> usize {
            let (x0, y0, x1, y1) = self.window(p);
            let mut g = 0;
            for y in y0..y1 {
                for x in x0..x1 {
                    if !self.known[y * w + x] {
                        let free = predicted
                            .get_pixel_checked(x as u32, y as u32)
                            .is_some_and(|px| Class::nearest(px.0) == Class::Free);
                        g += if free { 4 } else { 1 };
                    }
                }
            }
            g
        };
        let mut best = candidates[0];
        let mut best_gain = gain(best);
        for &c in &candidates[1..] {
            let g = gain(c);
            if g > best_gain {
                best = c;
                best_gain = g;
            }
        }
        self.pos = best;
        self.steps += 1;
        self.reveal();
        true
    }

    /// The request this world implies: the image to send, its PNG bytes, and the expectations
    /// to check the answer against.
    pub fn request(&self, scenario: Scenario, marker: Marker) -> Result<(Sent, Vec<u8>), String> {
        let mut rgb = self.truth.to_rgb();
        let side = MAP_SIZE;
        match scenario {
            Scenario::Explore => {
                let xy = (0u32, 0u32);
                marker.paint(&mut rgb, xy);
                let mut known = self.known.clone();
                known[0] = true;
                known[1] = true;
                let mut rgba = RgbaImage::new(side as u32, side as u32);
                for ((o, p), &k) in rgba.pixels_mut().zip(rgb.pixels()).zip(&known) {
                    *o = image::Rgba([p[0], p[1], p[2], if k { 255 } else { 0 }]);
                }
                let png = encode_png(image::DynamicImage::ImageRgba8(rgba))?;
                let expected_visible = fully_known_patches(&known, None);
                Ok((
                    Sent {
                        rgb,
                        known,
                        marker,
                        marker_xy: xy,
                        expected_visible,
                    },
                    png,
                ))
            }
            Scenario::Fov { rings } => {
                let g = PatchGrid::default();
                let visible: BTreeSet<usize> = g.fov_visible(rings);
                let xy = ((rings * PATCH) as u32, (rings * PATCH) as u32);
                marker.paint(&mut rgb, xy);
                let known: Vec<bool> = (0..side * side)
                    .map(|i| visible.contains(&g.patch_of_pixel(i % side, i / side)))
                    .collect();
                let png = encode_png(image::DynamicImage::ImageRgb8(rgb.clone()))?;
                Ok((
                    Sent {
                        rgb,
                        known,
                        marker,
                        marker_xy: xy,
                        expected_visible: visible.into_iter().collect(),
                    },
                    png,
                ))
            }
        }
    }
}

/// Fast-compression PNG: the load generator shares the CPU with the server under test, so its
/// own encoding should cost as little as possible.
fn encode_png(img: image::DynamicImage) -> Result<Vec<u8>, String> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut buf = Vec::new();
    img.write_with_encoder(PngEncoder::new_with_quality(
        &mut buf,
        CompressionType::Fast,
        FilterType::Adaptive,
    ))
    .map_err(|e| format!("cannot encode the request PNG: {e}"))?;
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn corridor_map() -> ClassMap {
        // Outside everywhere, a free horizontal corridor y in 100..124, x in 10..214.
        let mut m = ClassMap::filled(224, 224, Class::Outside);
        for y in 100..124 {
            for x in 10..214 {
                m.set(x, y, Class::Free);
            }
        }
        m
    }

    #[test]
    fn robot_starts_on_free_space_and_reveals_its_footprint() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let w = World::new(corridor_map(), 48, &mut rng).unwrap();
        assert_eq!(w.truth.get(w.pos.0, w.pos.1), Class::Free);
        let seen = w.known.iter().filter(|&&k| k).count();
        assert!(seen > 0 && seen <= 48 * 48, "{seen}");
        assert!(w.known[w.pos.1 * 224 + w.pos.0]);
    }

    #[test]
    fn robot_moves_only_through_free_space_and_coverage_grows() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut w = World::new(corridor_map(), 48, &mut rng).unwrap();
        let predicted = w.truth.to_rgb();
        let c0 = w.coverage();
        for _ in 0..20 {
            let before = w.pos;
            assert!(w.step(&predicted, &mut rng));
            assert_eq!(w.truth.get(w.pos.0, w.pos.1), Class::Free);
            // A corridor 24 px high: every move is horizontal.
            assert_eq!(w.pos.1, before.1);
        }
        assert!(w.coverage() > c0);
        assert_eq!(w.steps, 20);
    }

    #[test]
    fn a_robot_walled_in_cannot_move() {
        let mut m = ClassMap::filled(224, 224, Class::Occupied);
        m.set(50, 50, Class::Free);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut w = World::new(m, 48, &mut rng).unwrap();
        assert!(!w.step(&RgbImage::new(224, 224), &mut rng));
        assert!(World::new(ClassMap::filled(10, 10, Class::Free), 48, &mut rng).is_none());
        assert!(World::new(ClassMap::filled(224, 224, Class::Outside), 48, &mut rng).is_none());
    }

    #[test]
    fn explore_request_sends_known_pixels_opaque_and_the_rest_transparent() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let w = World::new(corridor_map(), 48, &mut rng).unwrap();
        let marker = Marker { agent: 3, seq: 9 };
        let (sent, png) = w.request(Scenario::Explore, marker).unwrap();
        let img = image::load_from_memory(&png).unwrap().to_rgba8();
        for (i, p) in img.pixels().enumerate() {
            assert_eq!(p[3] == 255, sent.known[i], "pixel {i}");
            assert!(p[3] == 0 || p[3] == 255);
        }
        assert_eq!(Marker::read(&sent.rgb, (0, 0)), Some(marker));
        assert_eq!(
            sent.expected_visible,
            fully_known_patches(&sent.known, None)
        );
    }

    #[test]
    fn fov_request_expects_the_centre_block_visible_and_pasted_back() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let w = World::new(corridor_map(), 48, &mut rng).unwrap();
        let (sent, png) = w
            .request(Scenario::Fov { rings: 2 }, Marker { agent: 1, seq: 2 })
            .unwrap();
        assert_eq!(sent.expected_visible.len(), 100);
        assert_eq!(sent.known.iter().filter(|&&k| k).count(), 100 * 256);
        assert!(sent.known[32 * 224 + 32] && !sent.known[31 * 224 + 31]);
        let img = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!(img, sent.rgb);
    }
}
