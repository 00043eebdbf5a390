//! Binary-image tools the converters share: flood fills, connected components, an exact
//! Euclidean distance transform, and disk dilation/closing built on it.
//!
//! Masks are row-major `&[bool]` of `w * h`; callers guarantee the length (all are built here).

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

/// Neighbours of pixel `i` for 4- or 8-connectivity, clipped to the image.
fn neighbours(i: usize, w: usize, h: usize, eight: bool) -> Vec<usize> {
    let mut v: Vec<usize> = neighbours4(i, w, h).collect();
    if eight {
        let x = i % w;
        let y = i / w;
        for (dx, dy) in [(-1i64, -1i64), (1, -1), (-1, 1), (1, 1)] {
            let nx = x as i64 + dx;
            let ny = y as i64 + dy;
            if nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h {
                v.push(ny as usize * w + nx as usize);
            }
        }
    }
    v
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
            for n in neighbours(i, w, h, eight) {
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
/// features; about 1e20 when there is none).
pub fn edt_sq(feature: &[bool], w: usize, h: usize) -> Vec<f64> {
    let mut grid: Vec<f64> = feature.iter().map(|&f| if f { 0.0 } else { FAR }).collect();
    let n = w.max(h);
    let mut f = vec![0.0; n];
    let mut d = vec![0.0; n];
    let mut v = vec![0usize; n];
    let mut z = vec![0.0; n + 1];
    for x in 0..w {
        for y in 0..h {
            f[y] = grid[y * w + x];
        }
        edt_1d(&f[..h], &mut d[..h], &mut v, &mut z);
        for y in 0..h {
            grid[y * w + x] = d[y];
        }
    }
    for y in 0..h {
        f[..w].copy_from_slice(&grid[y * w..(y + 1) * w]);
        edt_1d(&f[..w], &mut d[..w], &mut v, &mut z);
        grid[y * w..(y + 1) * w].copy_from_slice(&d[..w]);
    }
    grid
}

/// Pixels within Euclidean distance `r` of the mask (a disk dilation).
pub fn dilate(mask: &[bool], w: usize, h: usize, r: f64) -> Vec<bool> {
    let r2 = r * r;
    edt_sq(mask, w, h).into_iter().map(|d| d <= r2).collect()
}

/// Disk closing (dilate then erode by `r`): seals gaps up to about `2r` wide. Beyond the image
/// border counts as background.
pub fn close(mask: &[bool], w: usize, h: usize, r: f64) -> Vec<bool> {
    let dil = dilate(mask, w, h, r);
    // Erosion = complement of the dilation of the complement; the border pad makes pixels
    // near the edge erode as if the outside were background.
    let pw = w + 2;
    let ph = h + 2;
    let mut bg = vec![true; pw * ph];
    for y in 0..h {
        for x in 0..w {
            bg[(y + 1) * pw + x + 1] = !dil[y * w + x];
        }
    }
    let grown = dilate(&bg, pw, ph, r);
    let mut out = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] = !grown[(y + 1) * pw + x + 1];
        }
    }
    out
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
                    s % (5 + seed * 9) == 0
                })
                .collect();
            assert_eq!(edt_sq(&feature, w, h), brute_edt(&feature, w, h), "seed {seed}");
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

    fn brute_close(mask: &[bool], w: usize, h: usize, r: f64) -> Vec<bool> {
        let ri = r.ceil() as i64;
        let r2 = r * r;
        let within = |x: usize, y: usize, f: &dyn Fn(i64, i64) -> bool, any: bool| {
            for dy in -ri..=ri {
                for dx in -ri..=ri {
                    if ((dx * dx + dy * dy) as f64) <= r2 && f(x as i64 + dx, y as i64 + dy) == any {
                        return any;
                    }
                }
            }
            !any
        };
        let inside = |x: i64, y: i64| x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h;
        let dil: Vec<bool> = (0..w * h)
            .map(|i| {
                within(i % w, i / w, &|x, y| inside(x, y) && mask[y as usize * w + x as usize], true)
            })
            .collect();
        (0..w * h)
            .map(|i| {
                within(i % w, i / w, &|x, y| inside(x, y) && dil[y as usize * w + x as usize], false)
            })
            .collect()
    }

    #[test]
    fn closing_matches_brute_force() {
        let (w, h) = (19, 15);
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        let mask: Vec<bool> = (0..w * h)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                s % 7 == 0
            })
            .collect();
        for r in [1.0, 1.5, 2.0, 3.0] {
            assert_eq!(close(&mask, w, h, r), brute_close(&mask, w, h, r), "r {r}");
        }
    }

    #[test]
    fn closing_seals_a_gap_in_a_thick_wall() {
        // A 3 px wall at x = 9..12 with a 4 px gap (rows 9..13), on a 21x21 image.
        let (w, h) = (21, 21);
        let mut wall = vec![false; w * h];
        for y in 2..19 {
            for x in 9..12 {
                if !(9..13).contains(&y) {
                    wall[y * w + x] = true;
                }
            }
        }
        let closed = close(&wall, w, h, 3.0);
        for y in 2..19 {
            assert!(closed[y * w + 10], "row {y}");
        }
        // Closing does not grow the wall sideways.
        assert!(!closed[5 * w + 12] && !closed[5 * w + 8]);
        assert!(!close(&wall, w, h, 1.0)[10 * w + 10]);
        let d = dilate(&wall, w, h, 1.0);
        assert!(d[5 * w + 12] && !d[5 * w + 13]);
    }
}
