//! The ROS 2 messages the node speaks, laid out field for field as their `.msg` definitions so
//! that serde's order is the CDR order every DDS vendor reads: `nav_msgs/msg/OccupancyGrid` and
//! what it is made of. Times are kept as the two wire integers rather than as a clock type, so
//! a header comes back exactly as it arrived even when its fields are unusual.

use mapmae::mapio::occupancy as wire;
use ros2_client::{Message, MessageTypeName};
use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn as_nanos(self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }
}

impl std::fmt::Display for Time {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{:09}", self.sec, self.nanosec)
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `geometry_msgs/msg/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `nav_msgs/msg/MapMetaData`. `resolution` is a `float32` on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MapMetaData {
    pub map_load_time: Time,
    pub resolution: f32,
    pub width: u32,
    pub height: u32,
    pub origin: Pose,
}

/// `nav_msgs/msg/OccupancyGrid`: `data[gy * width + gx]`, grid row 0 at the map origin (the
/// bottom), -1 unknown, 0..=100 occupancy.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct OccupancyGrid {
    pub header: Header,
    pub info: MapMetaData,
    pub data: Vec<i8>,
}

impl Message for OccupancyGrid {}

impl OccupancyGrid {
    /// The ROS type, which DDS carries as `nav_msgs::msg::dds_::OccupancyGrid_`.
    pub fn type_name() -> MessageTypeName {
        MessageTypeName::new("nav_msgs", "OccupancyGrid")
    }

    pub fn cells(&self) -> u64 {
        u64::from(self.info.width) * u64::from(self.info.height)
    }

    /// The same header and info with other cells: what the node publishes for this map.
    pub fn with_data(&self, data: Vec<i8>) -> OccupancyGrid {
        OccupancyGrid {
            header: self.header.clone(),
            info: self.info,
            data,
        }
    }

    /// Why the service could not read this grid, if it could not: checked on arrival so that a
    /// bad message is refused with its reason instead of costing a request. `max_pixels` is the
    /// predictor's limit on cells.
    pub fn check(&self, max_pixels: u64) -> Result<(), BadGrid> {
        let (w, h) = (self.info.width, self.info.height);
        if w == 0 || h == 0 {
            return Err(BadGrid::Empty {
                width: w,
                height: h,
            });
        }
        if self.data.len() as u64 != self.cells() {
            return Err(BadGrid::Length {
                len: self.data.len(),
                width: w,
                height: h,
            });
        }
        let r = self.info.resolution;
        if !(r.is_finite() && r > 0.0) {
            return Err(BadGrid::Resolution(r));
        }
        if self.cells() > max_pixels {
            return Err(BadGrid::TooLarge {
                width: w,
                height: h,
                max_pixels,
            });
        }
        let o = &self.info.origin;
        let origin = [
            o.position.x,
            o.position.y,
            o.position.z,
            o.orientation.x,
            o.orientation.y,
            o.orientation.z,
            o.orientation.w,
        ];
        if origin.iter().any(|v| !v.is_finite()) {
            return Err(BadGrid::Origin);
        }
        if let Some((index, &value)) = self
            .data
            .iter()
            .enumerate()
            .find(|&(_, &v)| !(v == -1 || (0..=100).contains(&v)))
        {
            return Err(BadGrid::Value { index, value });
        }
        Ok(())
    }

    /// The service's JSON grid. The header's stamp and the load time travel in ROS 2's field
    /// names, which the service echoes without reading.
    pub fn to_wire(&self) -> wire::OccupancyGrid {
        let time = |t: Time| serde_json::json!({"sec": t.sec, "nanosec": t.nanosec});
        let o = self.info.origin;
        wire::OccupancyGrid {
            header: wire::Header {
                frame_id: self.header.frame_id.clone(),
                stamp: Some(time(self.header.stamp)),
                extra: Default::default(),
            },
            info: wire::MapMetaData {
                map_load_time: Some(time(self.info.map_load_time)),
                resolution: f64::from(self.info.resolution),
                width: self.info.width,
                height: self.info.height,
                origin: wire::Pose {
                    position: wire::Point {
                        x: o.position.x,
                        y: o.position.y,
                        z: o.position.z,
                    },
                    orientation: wire::Quaternion {
                        x: o.orientation.x,
                        y: o.orientation.y,
                        z: o.orientation.z,
                        w: o.orientation.w,
                    },
                },
            },
            data: self.data.clone(),
        }
    }
}

/// What makes a grid unreadable; each names what to fix at the publisher.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BadGrid {
    #[error("the grid is {width}x{height}: a map needs at least one cell")]
    Empty { width: u32, height: u32 },
    #[error("`data` has {len} cells but info says {width}x{height}")]
    Length { len: usize, width: u32, height: u32 },
    #[error("info.resolution is {0}: it must be a positive number of metres per cell")]
    Resolution(f32),
    #[error("the grid is {width}x{height}, over the predictor's limit of {max_pixels} cells")]
    TooLarge {
        width: u32,
        height: u32,
        max_pixels: u64,
    },
    #[error("info.origin has a number that is not finite")]
    Origin,
    #[error("cell {index} is {value}: cells are -1 (unknown) or 0..=100")]
    Value { index: usize, value: i8 },
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn grid(w: u32, h: u32) -> OccupancyGrid {
        OccupancyGrid {
            header: Header {
                stamp: Time {
                    sec: 12,
                    nanosec: 345,
                },
                frame_id: "map".into(),
            },
            info: MapMetaData {
                map_load_time: Time { sec: 1, nanosec: 2 },
                resolution: 0.05,
                width: w,
                height: h,
                origin: Pose {
                    position: Point {
                        x: -1.5,
                        y: 2.25,
                        z: 0.0,
                    },
                    orientation: Quaternion {
                        w: 1.0,
                        ..Default::default()
                    },
                },
            },
            data: vec![-1; (w * h) as usize],
        }
    }

    #[test]
    fn each_bad_grid_is_refused_with_its_reason() {
        let good = grid(4, 3);
        assert_eq!(good.check(12), Ok(()));
        let mut g = good.clone();
        g.data.pop();
        assert!(matches!(g.check(100), Err(BadGrid::Length { len: 11, .. })));
        let mut g = good.clone();
        g.info.resolution = 0.0;
        assert_eq!(g.check(100), Err(BadGrid::Resolution(0.0)));
        g.info.resolution = f32::NAN;
        assert!(matches!(g.check(100), Err(BadGrid::Resolution(_))));
        assert!(matches!(good.check(11), Err(BadGrid::TooLarge { .. })));
        let mut g = good.clone();
        g.info.origin.orientation.z = f64::INFINITY;
        assert_eq!(g.check(100), Err(BadGrid::Origin));
        let mut g = good.clone();
        g.data[5] = 101;
        assert_eq!(
            g.check(100),
            Err(BadGrid::Value {
                index: 5,
                value: 101
            })
        );
        let mut g = grid(0, 3);
        g.data.clear();
        assert!(matches!(g.check(100), Err(BadGrid::Empty { .. })));
        // The reasons say what to fix.
        assert!(BadGrid::Resolution(0.0).to_string().contains("resolution"));
    }

    #[test]
    fn the_service_grid_carries_the_same_map() {
        let mut g = grid(3, 2);
        g.data = vec![0, 100, -1, 50, 0, -1];
        let w = g.to_wire();
        assert_eq!(w.data, g.data);
        assert_eq!(w.info.resolution, f64::from(0.05f32));
        assert_eq!((w.info.width, w.info.height), (3, 2));
        assert_eq!(w.info.origin.position.y, 2.25);
        assert_eq!(w.header.frame_id, "map");
        let json = serde_json::to_value(&w).unwrap();
        assert_eq!(json["header"]["stamp"]["nanosec"], 345);
        // What the service reads back is the grid the node sent.
        let back: wire::OccupancyGrid = serde_json::from_value(json).unwrap();
        assert_eq!(back, w);
        assert_eq!(
            OccupancyGrid::type_name().dds_msg_type(),
            "nav_msgs::msg::dds_::OccupancyGrid_"
        );
    }
}
