//! Flips and quarter turns. A top-down map has no preferred orientation (north is wherever the
//! robot's SLAM put it), so the eight symmetries of the square are free extra training maps.

use mapmae::grid::ClassMap;

/// One of the eight symmetries of the square: `turns` quarter turns clockwise, then a
/// left-right mirror when `mirror`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dihedral {
    pub turns: u8,
    pub mirror: bool,
}

impl Dihedral {
    pub const IDENTITY: Dihedral = Dihedral {
        turns: 0,
        mirror: false,
    };

    /// All eight, indexed `0..8` (index = turns + 4 * mirror).
    pub fn from_index(i: u8) -> Dihedral {
        Dihedral {
            turns: i % 4,
            mirror: (i / 4) % 2 == 1,
        }
    }

    /// The transformed map; width and height swap after an odd number of turns.
    pub fn apply(&self, map: &ClassMap) -> ClassMap {
        let mut out = map.clone();
        for _ in 0..self.turns % 4 {
            out = rotate_cw(&out);
        }
        if self.mirror {
            out = mirror(&out);
        }
        out
    }
}

fn rotate_cw(map: &ClassMap) -> ClassMap {
    let (w, h) = (map.width, map.height);
    // Output is h wide, w high: out(x', y') = in(y', h - 1 - x').
    let mut data = Vec::with_capacity(map.data.len());
    for y in 0..w {
        for x in 0..h {
            data.push(map.data[(h - 1 - x) * w + y]);
        }
    }
    ClassMap {
        width: h,
        height: w,
        data,
    }
}

fn mirror(map: &ClassMap) -> ClassMap {
    let mut out = map.clone();
    for row in out.data.chunks_mut(map.width.max(1)) {
        row.reverse();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mapmae::grid::Class;

    fn marked() -> ClassMap {
        // 3 wide, 2 high: occupied at (0, 0) top-left, outside at (2, 1) bottom-right.
        let mut m = ClassMap::filled(3, 2, Class::Free);
        m.set(0, 0, Class::Occupied);
        m.set(2, 1, Class::Outside);
        m
    }

    #[test]
    fn quarter_turn_moves_the_top_left_to_the_top_right() {
        let r = Dihedral::from_index(1).apply(&marked());
        assert_eq!((r.width, r.height), (2, 3));
        assert_eq!(r.get(1, 0), Class::Occupied);
        assert_eq!(r.get(0, 2), Class::Outside);
        assert_eq!(r.counts(), marked().counts());
    }

    #[test]
    fn mirror_and_four_turns() {
        let m = Dihedral {
            turns: 0,
            mirror: true,
        }
        .apply(&marked());
        assert_eq!(m.get(2, 0), Class::Occupied);
        assert_eq!(m.get(0, 1), Class::Outside);
        let full = Dihedral {
            turns: 2,
            mirror: false,
        }
        .apply(
            &Dihedral {
                turns: 2,
                mirror: false,
            }
            .apply(&marked()),
        );
        assert_eq!(full, marked());
    }

    #[test]
    fn the_eight_symmetries_are_distinct_on_an_asymmetric_map() {
        let mut m = ClassMap::filled(4, 4, Class::Free);
        m.set(1, 0, Class::Occupied);
        let all: Vec<ClassMap> = (0..8).map(|i| Dihedral::from_index(i).apply(&m)).collect();
        for i in 0..8 {
            for j in i + 1..8 {
                assert_ne!(all[i], all[j], "symmetries {i} and {j} coincide");
            }
        }
        assert_eq!(all[0], m);
    }
}
