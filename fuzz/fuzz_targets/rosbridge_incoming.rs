//! The rosbridge adapter's decoders on any text frame (the bytes read as UTF-8, invalid
//! sequences replaced): the frame parser (`publish`, `status`, other ops), then, as the adapter
//! does with the `msg` of a `publish`, the geometry_msgs/PoseStamped and nav_msgs/Odometry
//! parsers (`coop_teleop::fuzzing`, feature `fuzzing`).
//!
//! Beyond "no panic" (`coop_teleop_fuzz::check_rosbridge`): a frame over the size limit is
//! refused; a `publish` carries an object; an accepted pose has a finite position and a unit
//! quaternion; an accepted odometry velocity is finite; every error has a text.

#![no_main]

use coop_teleop_fuzz::check_rosbridge;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    check_rosbridge(&String::from_utf8_lossy(data));
});
