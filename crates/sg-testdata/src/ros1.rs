//! Real ROS 1 peers for tests: Debian's `rosmaster` on a free loopback port, and commands
//! (rospy scripts, `rosbag`) pointed at it. Each [`Peer`] is killed when dropped.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A child process killed (and waited for) on drop.
pub struct Peer(pub Child);

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A loopback TCP port nobody listens on now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .expect("bind a loopback port")
        .local_addr()
        .expect("local address")
        .port()
}

/// Starts `rosmaster --core` on `port` with `ROS_HOME` = `home` and waits (up to 20 s) until
/// it accepts connections. Panics with the install hint when rosmaster is missing.
pub fn start_master(port: u16, home: &Path) -> Peer {
    let master = Peer(
        Command::new("rosmaster")
            .args(["--core", "-p", &port.to_string()])
            .env("ROS_HOME", home)
            .env("ROS_IP", "127.0.0.1")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("rosmaster runs (Debian ros-core, scripts/install-system-deps.sh)"),
    );
    let start = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "rosmaster did not start"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    master
}

/// `program` with `ROS_MASTER_URI`, `ROS_IP` (loopback) and `ROS_HOME` set.
pub fn ros_command(program: impl AsRef<std::ffi::OsStr>, master_uri: &str, home: &Path) -> Command {
    let mut c = Command::new(program);
    c.env("ROS_MASTER_URI", master_uri)
        .env("ROS_IP", "127.0.0.1")
        .env("ROS_HOME", home);
    c
}
