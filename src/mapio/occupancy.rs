//! ROS `nav_msgs/OccupancyGrid` in and out, georeferencing untouched.
//!
//! Two facts drive this module. First, grid row 0 is the *bottom* of the map (cell (0,0) sits at
//! `info.origin`) while image row 0 is the top, so every conversion flips rows; getting it wrong
//! mirrors the map and is the most common integration bug. Second, a robotics caller will
//! overlay our answer on their own map, so the answer must carry their `header` and `info`
//! unchanged and their observed cells bit-identical; only cells they did not observe change.

use serde::{Deserialize, Serialize};

use super::decode::DecodeLimits;
use super::error::{MapIoError, Result};
use crate::grid::{Class, ClassMap};

/// `std_msgs/Header`. `stamp` is kept as opaque JSON because ROS 1 (`secs`, `nsecs`) and ROS 2
/// (`sec`, `nanosec`) spell it differently and we only echo it; other fields (ROS 1 `seq`) ride
/// along in `extra` so the header comes back exactly as sent.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[schema(as = GridHeader)]
pub struct Header {
    #[serde(default)]
    pub frame_id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub stamp: Option<serde_json::Value>,
    #[serde(flatten)]
    #[schema(ignore)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[schema(as = GridPoint)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    #[serde(default)]
    pub z: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Quaternion {
    #[serde(default)]
    pub x: f64,
    #[serde(default)]
    pub y: f64,
    #[serde(default)]
    pub z: f64,
    #[serde(default = "one")]
    pub w: f64,
}

fn one() -> f64 {
    1.0
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    /// Rotation about z by `yaw` radians (what a map_server `origin: [x, y, yaw]` means).
    pub fn from_yaw(yaw: f64) -> Quaternion {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: (yaw / 2.0).sin(),
            w: (yaw / 2.0).cos(),
        }
    }

    /// Heading about z; roll and pitch are dropped (a 2-D map cannot express them).
    pub fn yaw(&self) -> f64 {
        let s = 2.0 * (self.w * self.z + self.x * self.y);
        let c = 1.0 - 2.0 * (self.y * self.y + self.z * self.z);
        s.atan2(c)
    }
}

/// `geometry_msgs/Pose` of cell (0,0)'s corner.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Pose {
    pub position: Point,
    #[serde(default)]
    pub orientation: Quaternion,
}

/// `nav_msgs/MapMetaData`. Numbers are `f64` so whatever the caller wrote comes back verbatim.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct MapMetaData {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub map_load_time: Option<serde_json::Value>,
    /// Metres per cell.
    #[schema(exclusive_minimum = 0.0)]
    pub resolution: f64,
    #[schema(minimum = 1)]
    pub width: u32,
    #[schema(minimum = 1)]
    pub height: u32,
    #[serde(default)]
    pub origin: Pose,
}

/// `nav_msgs/OccupancyGrid`: `data[gy * width + gx]`, grid row `gy = 0` at the bottom.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct OccupancyGrid {
    #[serde(default)]
    pub header: Header,
    pub info: MapMetaData,
    /// `info.width * info.height` cells, -1 unknown or 0..=100.
    #[schema(schema_with = cells_schema)]
    pub data: Vec<i8>,
}

/// Cell values: -1 (unknown) or 0..=100.
fn cells_schema() -> utoipa::openapi::schema::Array {
    use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, SchemaType, Type};
    ArrayBuilder::new()
        .items(
            ObjectBuilder::new()
                .schema_type(SchemaType::new(Type::Integer))
                .minimum(Some(-1.0))
                .maximum(Some(100.0)),
        )
        .build()
}

/// Cell value meaning "unknown".
pub const UNKNOWN: i8 = -1;
/// Value written for predicted occupied cells.
pub const OCCUPIED: i8 = 100;
/// Value written for predicted free cells.
pub const FREE: i8 = 0;

impl OccupancyGrid {
    /// Checks what every consumer relies on: the size matches the data, the size is within the
    /// limits, values are -1 or 0..=100, and the georeferencing is made of finite numbers.
    pub fn validate(&self, limits: &DecodeLimits) -> Result<()> {
        let (w, h) = (self.info.width, self.info.height);
        limits.check(w as u64, h as u64)?;
        let expected = w as u64 * h as u64;
        if self.data.len() as u64 != expected {
            return Err(MapIoError::GridLength {
                len: self.data.len(),
                width: w,
                height: h,
                expected,
            });
        }
        if let Some((index, &value)) = self
            .data
            .iter()
            .enumerate()
            .find(|&(_, &v)| !(v == UNKNOWN || (0..=100).contains(&v)))
        {
            return Err(MapIoError::GridValue { index, value });
        }
        let r = self.info.resolution;
        if !(r.is_finite() && r > 0.0) {
            return Err(MapIoError::NotPositive {
                field: "info.resolution",
                value: r,
            });
        }
        let o = &self.info.origin;
        for (field, value) in [
            ("info.origin.position.x", o.position.x),
            ("info.origin.position.y", o.position.y),
            ("info.origin.position.z", o.position.z),
            ("info.origin.orientation.x", o.orientation.x),
            ("info.origin.orientation.y", o.orientation.y),
            ("info.origin.orientation.z", o.orientation.z),
            ("info.origin.orientation.w", o.orientation.w),
        ] {
            if !value.is_finite() {
                return Err(MapIoError::NotFinite { field, value });
            }
        }
        Ok(())
    }

    pub fn width(&self) -> usize {
        self.info.width as usize
    }

    pub fn height(&self) -> usize {
        self.info.height as usize
    }

    /// Index into `data` of image pixel (x, y): the row flip, in one place. Needs x < width and
    /// y < height, which the loops over a validated grid guarantee.
    pub fn cell_index(&self, x: usize, y: usize) -> usize {
        (self.height() - 1 - y) * self.width() + x
    }
}

/// How cell values encode occupancy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Convention {
    /// 0/1 when no value exceeds 1, else 0..100. A 0..100 grid holding only 0s and 1s (1 %
    /// occupancy everywhere it is not 0) is implausible; a 0/1 grid is what ROS 2 docs describe
    /// as "frequent", so the ambiguity is resolved towards 0/1.
    #[default]
    Auto,
    /// ROS 1 semantics: 0..=100 percent, thresholded like map_server's trinary mode.
    Percent,
    /// 0 free, 1 occupied (`occupied_value = 1`); any other non-negative value is an error.
    Binary,
}

/// Thresholds on p = value / 100, map_server's trinary rule: occupied if p > `occupied`, free
/// if p < `free`, otherwise unknown. With the defaults (0.65, 0.196) that is 66..=100 occupied,
/// 0..=19 free, 20..=65 unknown (so they are predicted, not trusted).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Thresholds {
    #[serde(default = "default_occupied")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub occupied: f64,
    #[serde(default = "default_free")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub free: f64,
    #[serde(default)]
    pub convention: Convention,
}

fn default_occupied() -> f64 {
    0.65
}
fn default_free() -> f64 {
    0.196
}

impl Default for Thresholds {
    fn default() -> Self {
        Thresholds {
            occupied: default_occupied(),
            free: default_free(),
            convention: Convention::Auto,
        }
    }
}

impl Thresholds {
    pub fn validate(&self) -> Result<()> {
        for (field, value) in [
            ("occupied threshold", self.occupied),
            ("free threshold", self.free),
        ] {
            if !(value.is_finite() && (0.0..=1.0).contains(&value)) {
                return Err(MapIoError::OutOfRange {
                    field,
                    value,
                    expected: "a probability in [0, 1]",
                });
            }
        }
        if self.free > self.occupied {
            return Err(MapIoError::OutOfRange {
                field: "free threshold",
                value: self.free,
                expected: "at most the occupied threshold",
            });
        }
        Ok(())
    }

    /// Class of one 0..=100 value, `None` for unknown.
    pub fn classify_percent(&self, v: i8) -> Option<Class> {
        if v < 0 {
            return None;
        }
        let p = v as f64 / 100.0;
        if p > self.occupied {
            Some(Class::Occupied)
        } else if p < self.free {
            Some(Class::Free)
        } else {
            None
        }
    }
}

/// An occupancy grid in image space: classes plus which pixels were observed.
#[derive(Debug, Clone, PartialEq)]
pub struct GridClasses {
    /// Image space (row 0 = top = grid row height-1). Unknown pixels hold `Class::Outside`, the
    /// label the data sets give unexplored space; the mask, not this value, says they are unknown.
    pub classes: ClassMap,
    /// Per image pixel, row-major: true where the cell is free or occupied under the thresholds.
    pub known: Vec<bool>,
    /// The convention actually applied (what `Auto` resolved to), for the response.
    pub convention: Convention,
}

/// Reads a validated grid into image space with the trinary rule.
pub fn grid_to_classes(
    grid: &OccupancyGrid,
    thresholds: &Thresholds,
    limits: &DecodeLimits,
) -> Result<GridClasses> {
    grid.validate(limits)?;
    thresholds.validate()?;
    let convention = match thresholds.convention {
        Convention::Auto => {
            if grid.data.iter().all(|&v| v <= 1) {
                Convention::Binary
            } else {
                Convention::Percent
            }
        }
        c => c,
    };
    let (w, h) = (grid.width(), grid.height());
    let mut classes = ClassMap::filled(w, h, Class::Outside);
    let mut known = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let gi = grid.cell_index(x, y);
            let v = grid.data[gi];
            let c = match convention {
                Convention::Binary => match v {
                    -1 => None,
                    0 => Some(Class::Free),
                    1 => Some(Class::Occupied),
                    value => return Err(MapIoError::BinaryGridValue { index: gi, value }),
                },
                _ => thresholds.classify_percent(v),
            };
            if let Some(c) = c {
                classes.set(x, y, c);
                known[y * w + x] = true;
            }
        }
    }
    Ok(GridClasses {
        classes,
        known,
        convention,
    })
}

/// What a predicted `Outside` cell becomes in the output grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutsideAs {
    /// Lethal, 100: outside the building is not somewhere a robot can drive, and writing unknown (-1)
    /// instead would be read as free by Nav2 whenever `track_unknown_space` is off (its default
    /// in many configs), sending the planner through walls the model just predicted.
    #[default]
    Occupied,
    /// -1, for callers who want "outside" kept distinct from walls and handle unknown themselves.
    Unknown,
}

/// Options for writing predictions back into a grid.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ToGridOptions {
    #[serde(default)]
    pub outside_as: OutsideAs,
}

/// The caller's grid with every cell that is not `known` replaced by the prediction: free 0,
/// occupied 100, outside per `opts`, and -1 where `abstain` is set. Known cells (image space, as
/// returned by [`grid_to_classes`] or narrowed by a mask) keep the caller's exact value; header
/// and info are cloned untouched.
pub fn classes_to_grid(
    input: &OccupancyGrid,
    predicted: &ClassMap,
    known: &[bool],
    abstain: Option<&[bool]>,
    opts: &ToGridOptions,
) -> Result<OccupancyGrid> {
    let (w, h) = (input.width(), input.height());
    if input.data.len() != w * h {
        return Err(MapIoError::GridLength {
            len: input.data.len(),
            width: input.info.width,
            height: input.info.height,
            expected: w as u64 * h as u64,
        });
    }
    if predicted.width != w || predicted.height != h || predicted.data.len() != w * h {
        return Err(MapIoError::SizeMismatch {
            what: "predicted class map",
            width: w,
            height: h,
            got_width: predicted.width,
            got_height: predicted.height,
        });
    }
    for (what, len) in [
        ("known mask", Some(known.len())),
        ("abstain mask", abstain.map(<[bool]>::len)),
    ] {
        if let Some(len) = len.filter(|&l| l != w * h) {
            return Err(MapIoError::LengthMismatch {
                what,
                expected: w * h,
                got: len,
            });
        }
    }
    let mut out = input.clone();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if known[i] {
                continue;
            }
            let v = if abstain.is_some_and(|a| a[i]) {
                UNKNOWN
            } else {
                match predicted.data[i] {
                    Class::Free => FREE,
                    Class::Occupied => OCCUPIED,
                    Class::Outside => match opts.outside_as {
                        OutsideAs::Occupied => OCCUPIED,
                        OutsideAs::Unknown => UNKNOWN,
                    },
                }
            };
            out.data[input.cell_index(x, y)] = v;
        }
    }
    Ok(out)
}

/// A per-pixel uncertainty (image space, as the pipeline computes it) as a grid a ROS stack can
/// overlay on the caller's own: same header and info, each cell `round(100 * value /
/// full_scale)` clamped to 0..=100, and 0 where the cell was observed (`known`, image space), so
/// a consumer reads "how unsure" on the scale of an occupancy value and never sees uncertainty
/// on a cell it knows. `full_scale` is the largest value the method can give, so that 100 means
/// the same thing on every map rather than "the most uncertain cell of this one".
pub fn uncertainty_to_grid(
    input: &OccupancyGrid,
    values: &[f32],
    known: &[bool],
    full_scale: f32,
) -> Result<OccupancyGrid> {
    let (w, h) = (input.width(), input.height());
    if input.data.len() != w * h {
        return Err(MapIoError::GridLength {
            len: input.data.len(),
            width: input.info.width,
            height: input.info.height,
            expected: w as u64 * h as u64,
        });
    }
    for (what, len) in [
        ("uncertainty values", values.len()),
        ("known mask", known.len()),
    ] {
        if len != w * h {
            return Err(MapIoError::LengthMismatch {
                what,
                expected: w * h,
                got: len,
            });
        }
    }
    if !(full_scale.is_finite() && full_scale > 0.0) {
        return Err(MapIoError::NotPositive {
            field: "uncertainty full scale",
            value: full_scale as f64,
        });
    }
    let mut out = input.clone();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let v = values[i];
            // NaN (never produced, but never trusted either) reads as the most uncertain.
            let share = if v.is_nan() {
                1.0
            } else {
                (v / full_scale).clamp(0.0, 1.0)
            };
            let cell = if known[i] {
                0
            } else {
                (share * 100.0).round() as i8
            };
            out.data[input.cell_index(x, y)] = cell;
        }
    }
    Ok(out)
}

/// `data` sent as base64 of the raw int8 bytes (rosbridge's encoding of byte arrays).
pub fn data_from_base64(text: &str) -> Result<Vec<i8>> {
    Ok(super::encode::base64_decode(text)?
        .into_iter()
        .map(|b| b as i8)
        .collect())
}

#[cfg(test)]
pub(crate) mod tests;
