//! Binary-image tools the converters share: flood fills, connected components and an exact
//! Euclidean distance transform.
//!
//! Masks are row-major `&[bool]` of `w * h`; callers guarantee the length (all are built here).

use mapmae::grid::{Class, ClassMap};

/// Value standing for "no feature pixel" in the distance transform; finite so the lower-envelope
/// arithmetic never meets inf - inf.
const FAR: f64 = 1e20;

/// 4-neighbours of pixel `i`, clipped to the image.
fn neighbours4(i: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let x = i % w;
    let y = i / w;
    [
        (x > 0).then(|| i - 1),
        (x + 1 < w).then(|| i + 1),
        (y > 0).then(|| i - w),
        (y + 1 < h).then(|| i + w),
    ]
    .into_iter()
    .flatten()
}

/// The four diagonal neighbours of pixel `i`, clipped to the image.
fn diagonals(i: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let x = i % w;
    let y = i / w;
    let (l, r, u, d) = (x > 0, x + 1 < w, y > 0, y + 1 < h);
    [
        (l && u).then(|| i - w - 1),
        (r && u).then(|| i - w + 1),
        (l && d).then(|| i + w - 1),
        (r && d).then(|| i + w + 1),
    ]
    .into_iter()
    .flatten()
}

/// Pixels of `passable` 4-connected to the given seed pixels (seeds that are not passable are
/// ignored).
pub fn flood(passable: &[bool], w: usize, h: usize, seeds: &[usize]) -> Vec<bool> {
    let mut reached = vec![false; passable.len()];
    let mut stack: Vec<usize> = Vec::new();
    for &s in seeds {
        if s < passable.len() && passable[s] && !reached[s] {
            reached[s] = true;
            stack.push(s);
        }
    }
    while let Some(i) = stack.pop() {
        for n in neighbours4(i, w, h) {
            if passable[n] && !reached[n] {
                reached[n] = true;
                stack.push(n);
            }
        }
    }
    reached
}

/// Indices of the image border pixels.
pub fn border_pixels(w: usize, h: usize) -> Vec<usize> {
    if w == 0 || h == 0 {
        return Vec::new();
    }
    let mut v: Vec<usize> = (0..w).collect();
    v.extend((0..w).map(|x| (h - 1) * w + x));
    for y in 1..h.saturating_sub(1) {
        v.push(y * w);
        v.push(y * w + w - 1);
    }
    v
}

/// Pixels of `passable` 4-connected to the image border.
pub fn flood_from_border(passable: &[bool], w: usize, h: usize) -> Vec<bool> {
    flood(passable, w, h, &border_pixels(w, h))
}

/// One connected component of a mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Component {
    pub size: usize,
    pub touches_border: bool,
}

/// Labels the connected components of `mask`; `labels[i]` is the component index + 1, or 0
/// off the mask.
pub fn components(mask: &[bool], w: usize, h: usize, eight: bool) -> (Vec<u32>, Vec<Component>) {
    let mut labels = vec![0u32; mask.len()];
    let mut comps = Vec::new();
    let mut stack = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || labels[start] != 0 {
            continue;
        }
        let id = comps.len() as u32 + 1;
        let mut c = Component {
            size: 0,
            touches_border: false,
        };
        labels[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            c.size += 1;
            let (x, y) = (i % w, i / w);
            if x == 0 || y == 0 || x + 1 == w || y + 1 == h {
                c.touches_border = true;
            }
            let diag = diagonals(i, w, h).filter(|_| eight);
            for n in neighbours4(i, w, h).chain(diag) {
                if mask[n] && labels[n] == 0 {
                    labels[n] = id;
                    stack.push(n);
                }
            }
        }
        comps.push(c);
    }
    (labels, comps)
}

/// Squared distances of a sampled 1-D function's lower envelope of parabolas (Felzenszwalb &
/// Huttenlocher): `d[q] = min_p (q - p)^2 + f[p]`.
fn edt_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let qf = q as f64;
        let mut s;
        // z[0] is -inf, so the envelope never pops its first parabola and k cannot underflow.
        loop {
            let p = v[k] as f64;
            s = ((f[q] + qf * qf) - (f[v[k]] + p * p)) / (2.0 * qf - 2.0 * p);
            if s <= z[k] {
                k -= 1;
            } else {
                break;
            }
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate() {
        let qf = q as f64;
        while z[k + 1] < qf {
            k += 1;
        }
        let p = v[k] as f64;
        *dq = (qf - p) * (qf - p) + f[v[k]];
    }
}

/// Exact squared Euclidean distance from every pixel to the nearest `feature` pixel (0 on
/// features; about 1e20 when there is none). Meijster-style: a binary image's column pass is
/// two row-major scans of vertical distances, then the exact lower-envelope pass runs along
/// rows; both stay cache-friendly on multi-megapixel maps.
pub fn edt_sq(feature: &[bool], w: usize, h: usize) -> Vec<f64> {
    let far = (w + h + 1) as u32;
    let mut g = vec![far; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            g[i] = if feature[i] {
                0
            } else if y > 0 {
                g[i - w].saturating_add(1).min(far)
            } else {
                far
            };
        }
    }
    for y in (0..h.saturating_sub(1)).rev() {
        for x in 0..w {
            let i = y * w + x;
            let below = g[i + w].saturating_add(1);
            if below < g[i] {
                g[i] = below;
            }
        }
    }
    let mut out = vec![0.0; w * h];
    let mut f = vec![0.0; w];
    let mut v = vec![0usize; w];
    let mut z = vec![0.0; w + 1];
    for y in 0..h {
        for (fx, &gx) in f.iter_mut().zip(&g[y * w..(y + 1) * w]) {
            *fx = if gx >= far {
                FAR
            } else {
                (gx as f64) * (gx as f64)
            };
        }
        edt_1d(&f, &mut out[y * w..(y + 1) * w], &mut v, &mut z);
    }
    out
}

/// Turns every run of outside of at most `max_run` px along a row or a column that has
/// `bound` at both ends into `fill`. Both passes read the map as it was on entry, so the
/// result does not depend on their order.
pub fn fill_short_runs(map: &mut ClassMap, max_run: usize, bound: Class, fill: Class) {
    let (w, h) = (map.width, map.height);
    let src = map.data.clone();
    let mut pass = |idx: &[usize]| {
        let mut i = 0;
        while i < idx.len() {
            if src[idx[i]] != Class::Outside {
                i += 1;
                continue;
            }
            let start = i;
            while i < idx.len() && src[idx[i]] == Class::Outside {
                i += 1;
            }
            let closed =
                start > 0 && src[idx[start - 1]] == bound && i < idx.len() && src[idx[i]] == bound;
            if closed && i - start <= max_run {
                for &j in &idx[start..i] {
                    map.data[j] = fill;
                }
            }
        }
    };
    let mut line = Vec::with_capacity(w.max(h));
    for y in 0..h {
        line.clear();
        line.extend(y * w..(y + 1) * w);
        pass(&line);
    }
    for x in 0..w {
        line.clear();
        line.extend((0..h).map(|y| y * w + x));
        pass(&line);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute_edt(feature: &[bool], w: usize, h: usize) -> Vec<f64> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                (0..w * h)
                    .filter(|&j| feature[j])
                    .map(|j| {
                        let (fx, fy) = ((j % w) as f64, (j / w) as f64);
                        (x - fx).powi(2) + (y - fy).powi(2)
                    })
                    .fold(FAR, f64::min)
            })
            .collect()
    }

    #[test]
    fn edt_matches_brute_force() {
        let (w, h) = (23, 17);
        for seed in 0..6u64 {
            let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
            let feature: Vec<bool> = (0..w * h)
                .map(|_| {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    s.is_multiple_of(5 + seed * 9)
                })
                .collect();
            assert_eq!(
                edt_sq(&feature, w, h),
                brute_edt(&feature, w, h),
                "seed {seed}"
            );
        }
        let none = vec![false; 12];
        assert!(edt_sq(&none, 4, 3).iter().all(|&d| d >= FAR));
    }

    #[test]
    fn flood_respects_walls_and_4_connectivity() {
        // A diagonal wall blocks 4-connected flooding.
        let w = 4;
        let passable = vec![
            true, true, true, false, //
            true, true, false, true, //
            true, false, true, true, //
            false, true, true, true,
        ];
        let r = flood(&passable, w, 4, &[0]);
        assert_eq!(r.iter().filter(|&&b| b).count(), 6);
        assert!(!r[15]);
        let b = flood_from_border(&passable, w, 4);
        assert_eq!(b.iter().filter(|&&x| x).count(), 12);
    }

    #[test]
    fn components_count_sizes_and_border_contact() {
        let mask = vec![
            true, false, false, false, false, //
            false, false, true, true, false, //
            false, false, true, false, false, //
            false, true, false, false, false,
        ];
        let (labels, c4) = components(&mask, 5, 4, false);
        assert_eq!(c4.len(), 3);
        assert_eq!(c4[1].size, 3);
        assert!(!c4[1].touches_border);
        assert!(c4[0].touches_border && c4[2].touches_border);
        assert_eq!(labels[7], labels[12]);
        let (_, c8) = components(&mask, 5, 4, true);
        assert_eq!(c8.len(), 2);
        assert_eq!(c8[1].size, 4);
    }
}
