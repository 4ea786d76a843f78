//! evwm's log crate: reading and writing evwm logs ([`log`]: MCAP with JSON messages and JSON
//! Lines, the indexed MCAP reader and the projection decoder; [`record`]: the writers), ROS 2
//! bags ([`ros2`], with [`geometry`] for contacts from shapes), the optional skill channel
//! ([`skills`]), and the check engine ([`check`]),
//! which streams a log's frames through the verify crate's interpreter into a report.

pub mod check;
pub mod geometry;
pub mod log;
pub mod record;
pub mod ros2;
pub mod skills;
