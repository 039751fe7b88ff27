//! A minimal ROS 1 master probe: the master's `getPid` over its XML-RPC API (plain HTTP on
//! `ROS_MASTER_URI`), with a timeout. The node polls it to tell a master that went away
//! (no answer) from one that was restarted (another pid), since `rosrust` 0.9 does neither.

use std::io::{Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

use crate::error::{Result, RosError};

/// Host and port of an `http://host:port/` master URI.
pub fn host_port(master_uri: &str) -> Result<(String, u16)> {
    let rest = master_uri
        .strip_prefix("http://")
        .ok_or_else(|| RosError::Config(format!("master URI {master_uri:?} is not http://")))?;
    let authority = rest.split('/').next().unwrap_or_default();
    let (host, port) = authority
        .rsplit_once(':')
        .ok_or_else(|| RosError::Config(format!("master URI {master_uri:?} has no port")))?;
    let port = port
        .parse()
        .map_err(|_| RosError::Config(format!("master URI {master_uri:?}: bad port")))?;
    if host.is_empty() {
        return Err(RosError::Config(format!(
            "master URI {master_uri:?} has no host"
        )));
    }
    Ok((host.to_string(), port))
}

/// The pid of the master at `master_uri` (its `getPid`), waiting at most `timeout` for the
/// connection and for each read.
pub fn master_pid(master_uri: &str, caller_id: &str, timeout: Duration) -> Result<u32> {
    let (host, port) = host_port(master_uri)?;
    let io = |e: std::io::Error| RosError::Io {
        path: master_uri.into(),
        source: e,
    };
    let address = (host.as_str(), port)
        .to_socket_addrs()
        .map_err(io)?
        .next()
        .ok_or_else(|| RosError::Config(format!("master URI {master_uri:?}: no address")))?;
    let mut stream = TcpStream::connect_timeout(&address, timeout).map_err(io)?;
    stream.set_read_timeout(Some(timeout)).map_err(io)?;
    stream.set_write_timeout(Some(timeout)).map_err(io)?;
    let body = format!(
        "<?xml version=\"1.0\"?><methodCall><methodName>getPid</methodName><params><param>\
         <value><string>{}</string></value></param></params></methodCall>",
        caller_id.replace('&', "&amp;").replace('<', "&lt;")
    );
    let request = format!(
        "POST /RPC2 HTTP/1.0\r\nHost: {host}:{port}\r\nUser-Agent: sg-ros\r\n\
         Content-Type: text/xml\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    );
    stream.write_all(request.as_bytes()).map_err(io)?;
    let mut response = Vec::new();
    stream.read_to_end(&mut response).map_err(io)?;
    parse_pid_response(&String::from_utf8_lossy(&response))
        .ok_or_else(|| RosError::Malformed(format!("getPid answer of {master_uri}")))
}

/// The pid of a `getPid` response `[code, status, pid]`: the last integer value, when the
/// code is 1.
fn parse_pid_response(text: &str) -> Option<u32> {
    let mut ints = Vec::new();
    let mut rest = text;
    while let Some(start) = rest.find("<i4>").or_else(|| rest.find("<int>")) {
        let after = &rest[start..];
        let open = if after.starts_with("<i4>") { 4 } else { 5 };
        let end = after.find("</")?;
        ints.push(after[open..end].trim().parse::<i64>().ok()?);
        rest = &after[end..];
    }
    match ints.as_slice() {
        [1, .., pid] if *pid > 0 => u32::try_from(*pid).ok(),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uris_and_answers_parse() {
        assert_eq!(
            host_port("http://127.0.0.1:11311/").expect("uri"),
            ("127.0.0.1".into(), 11311)
        );
        assert!(host_port("127.0.0.1:11311").is_err());
        assert!(host_port("http://localhost/").is_err());
        // As Python's xmlrpc.server answers getPid.
        let answer = "HTTP/1.0 200 OK\r\n\r\n<?xml version='1.0'?>\n<methodResponse>\n<params>\n\
            <param>\n<value><array><data>\n<value><int>1</int></value>\n<value><string></string>\
            </value>\n<value><int>4242</int></value>\n</data></array></value>\n</param>\n\
            </params>\n</methodResponse>\n";
        assert_eq!(parse_pid_response(answer), Some(4242));
        assert_eq!(
            parse_pid_response(&answer.replace("<int>1</int>", "<int>-1</int>")),
            None
        );
        assert_eq!(parse_pid_response("garbage"), None);
    }

    #[test]
    fn no_master_is_an_error_not_a_hang() {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .expect("bind")
            .local_addr()
            .expect("addr")
            .port();
        // Nothing listens on the port once the listener is dropped.
        let start = std::time::Instant::now();
        assert!(master_pid(
            &format!("http://127.0.0.1:{port}/"),
            "/t",
            Duration::from_millis(300)
        )
        .is_err());
        assert!(start.elapsed() < Duration::from_secs(2));
    }
}
