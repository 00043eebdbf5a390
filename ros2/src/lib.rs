//! `mapmae-ros2`: a ROS 2 node that predicts the unseen part of a robot's map. It subscribes to
//! `/map` (`nav_msgs/msg/OccupancyGrid`, as `map_server` and `slam_toolbox` publish it) and
//! publishes `/map_predicted` (unknown cells predicted, known cells as they were) and
//! `/map_uncertainty` (0..100 per cell, 0 where known), with the input's header and info and
//! the same QoS. It speaks DDS itself (RustDDS through `ros2-client`), so a robot needs no ROS
//! package for it, and it predicts through a `mapmae-server` over HTTP or, with
//! `--in-process`, through the same service loaded into the node.
//!
//! One module per step: [`args`] (the ROS command line) -> [`settings`] (parameters) ->
//! [`node`] (DDS, topics, QoS) -> [`pipeline`] (newest map wins, retries) -> [`predict`] (the
//! service's API) -> back to [`node`] to publish; [`msg`] holds the message types.

pub mod args;
pub mod msg;
pub mod node;
pub mod pipeline;
pub mod predict;
pub mod settings;
