//! Nearest-known fill: every unknown pixel takes the class of the closest observed one. It is
//! both the `nearest` baseline and the prior that class models add to their logits (a
//! `mapmae_nearest_prior` in config.json), so the model learns only where the fill is wrong and
//! starts from the baseline instead of from a blank map.

/// For each pixel, the index of the nearest known pixel (exact Euclidean distance transform,
/// Felzenszwalb-Huttenlocher, two 1-D passes), or None when nothing is known. Ties go to the
/// pixel above in a column, and to the earlier parabola of the row's lower envelope.
pub fn nearest_known(known: &[bool], size: usize) -> Vec<Option<usize>> {
    const NONE: i64 = i64::MAX / 4;
    // Pass 1: per column, the nearest known row, swept a whole row at a time (the image is
    // row-major): down for the last known row above, then up for the next one below.
    let mut col_near = vec![NONE; size * size];
    let mut last = vec![NONE; size];
    for y in 0..size {
        let (k, row) = (
            &known[y * size..(y + 1) * size],
            &mut col_near[y * size..(y + 1) * size],
        );
        for ((l, &kn), c) in last.iter_mut().zip(k).zip(row.iter_mut()) {
            if kn {
                *l = y as i64;
            }
            *c = *l;
        }
    }
    let next = &mut last;
    next.fill(NONE);
    for y in (0..size).rev() {
        let yy = y as i64;
        let (k, row) = (
            &known[y * size..(y + 1) * size],
            &mut col_near[y * size..(y + 1) * size],
        );
        for ((n, &kn), c) in next.iter_mut().zip(k).zip(row.iter_mut()) {
            if kn {
                *n = yy;
            }
            if *c == NONE || (*n != NONE && (*n - yy).abs() < (yy - *c).abs()) {
                *c = *n;
            }
        }
    }
    // Pass 2: per row, lower envelope of parabolas f(x') + (x - x')^2.
    let mut out = vec![None; size * size];
    let mut v = vec![0usize; size];
    let mut z = vec![0f64; size + 1];
    let mut f = vec![0i64; size];
    let mut sites = Vec::with_capacity(size);
    for y in 0..size {
        let row = &col_near[y * size..(y + 1) * size];
        sites.clear();
        for (x, (&r, fx)) in row.iter().zip(f.iter_mut()).enumerate() {
            if r != NONE {
                let d = r - y as i64;
                *fx = d * d;
                sites.push(x);
            }
        }
        if sites.is_empty() {
            continue;
        }
        let mut k = 0usize;
        v[0] = sites[0];
        z[0] = f64::NEG_INFINITY;
        z[1] = f64::INFINITY;
        for &q in &sites[1..] {
            loop {
                let p = v[k];
                let s = ((f[q] + (q * q) as i64) - (f[p] + (p * p) as i64)) as f64
                    / (2.0 * (q as f64 - p as f64));
                if s <= z[k] && k > 0 {
                    k -= 1;
                    continue;
                }
                if s <= z[k] {
                    // k == 0 and the new parabola dominates from the left edge.
                    v[0] = q;
                    z[1] = f64::INFINITY;
                    break;
                }
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = f64::INFINITY;
                break;
            }
        }
        let mut k = 0usize;
        for (x, o) in out[y * size..(y + 1) * size].iter_mut().enumerate() {
            while z[k + 1] < x as f64 {
                k += 1;
            }
            let sx = v[k];
            *o = Some(row[sx] as usize * size + sx);
        }
    }
    out
}

/// Euclidean distance (px) between pixels `i` and `j` of a `size`-wide map.
pub fn distance(i: usize, j: usize, size: usize) -> f32 {
    let (dx, dy) = (
        (i % size) as f32 - (j % size) as f32,
        (i / size) as f32 - (j / size) as f32,
    );
    (dx * dx + dy * dy).sqrt()
}

/// The logit offsets of the nearest-known prior, (3, size, size) channel-major:
/// `weight(distance)` in the slot of the nearest known pixel's class, 0 elsewhere, where
/// `distance` is how far (px) that known pixel is. `slot_of(j)` is the class slot
/// ([`crate::grid::Class::slot`]) of known pixel j. With nothing known the prior is flat (all
/// zeros), so the model alone decides.
pub fn prior_logits(
    known: &[bool],
    size: usize,
    weight: impl Fn(f32) -> f32,
    slot_of: impl Fn(usize) -> usize,
) -> Vec<f32> {
    let mut out = vec![0f32; 3 * size * size];
    write_prior(&mut out, &nearest_known(known, size), size, weight, slot_of);
    out
}

/// [`prior_logits`] from a table [`nearest_known`] already made, into a zeroed (3, hw) `out`:
/// maps that share a known mask (the noisy copies of one map) share one table.
pub fn write_prior(
    out: &mut [f32],
    nearest: &[Option<usize>],
    size: usize,
    weight: impl Fn(f32) -> f32,
    slot_of: impl Fn(usize) -> usize,
) {
    let hw = nearest.len();
    for (i, near) in nearest.iter().enumerate() {
        if let Some(j) = *near {
            out[slot_of(j).min(2) * hw + i] = weight(distance(i, j, size));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Class;

    fn brute(known: &[bool], size: usize, i: usize) -> i64 {
        let (x, y) = ((i % size) as i64, (i / size) as i64);
        (0..size * size)
            .filter(|&j| known[j])
            .map(|j| {
                let (a, b) = ((j % size) as i64, (j / size) as i64);
                (a - x) * (a - x) + (b - y) * (b - y)
            })
            .min()
            .unwrap()
    }

    #[test]
    fn nearest_known_is_an_exact_distance_transform() {
        use rand::{Rng, SeedableRng};
        let size = 23;
        for seed in 0..20 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let p = 0.02 + 0.1 * (seed as f64 / 20.0);
            let known: Vec<bool> = (0..size * size).map(|_| rng.random_bool(p)).collect();
            if !known.iter().any(|&k| k) {
                continue;
            }
            let near = nearest_known(&known, size);
            for (i, n) in near.iter().enumerate() {
                let j = n.expect("some pixel is known");
                assert!(known[j]);
                let (x, y) = ((i % size) as i64, (i / size) as i64);
                let (a, b) = ((j % size) as i64, (j / size) as i64);
                let d = (a - x) * (a - x) + (b - y) * (b - y);
                assert_eq!(d, brute(&known, size, i), "seed {seed} pixel {i}");
            }
        }
    }

    #[test]
    fn prior_puts_the_weight_on_the_nearest_known_class() {
        let size = 6usize;
        // Column 0 known occupied, column 5 known outside, the rest unknown.
        let known: Vec<bool> = (0..size * size)
            .map(|i| i.is_multiple_of(size) || i % size == 5)
            .collect();
        let slot_of = |j: usize| if j.is_multiple_of(size) { 0 } else { 2 };
        let p = prior_logits(&known, size, |_| 2.5, slot_of);
        let hw = size * size;
        for i in 0..hw {
            let x = i % size;
            let want = if x <= 2 { 0 } else { 2 };
            for s in 0..3 {
                let v = if s == want { 2.5 } else { 0.0 };
                assert_eq!(p[s * hw + i], v, "pixel {i} slot {s}");
            }
        }
        assert!(prior_logits(&known, size, |_| 0.0, slot_of)
            .iter()
            .all(|&v| v == 0.0));
        // A weight by distance: column 1 is 1 px from column 0, column 2 is 2 px away.
        let by_distance = prior_logits(&known, size, |d| d, slot_of);
        assert_eq!(
            (by_distance[1], by_distance[2], by_distance[0]),
            (1.0, 2.0, 0.0)
        );
        let none = vec![false; hw];
        assert!(prior_logits(&none, size, |_| 2.5, slot_of)
            .iter()
            .all(|&v| v == 0.0));
        assert_eq!(
            Class::ALL.map(Class::slot),
            [1, 0, 2],
            "slots follow the class colours' channels"
        );
    }
}
