//! The links: to the simulator `tcpout:HOST:PORT` (the simulator listens, PX4's
//! convention, default 127.0.0.1:4560), `udpin:HOST:PORT` (the gateway listens
//! and answers whoever sent last) and `udpout:HOST:PORT` (the gateway sends to
//! the simulator); the ground-station link is a UDP one of the same kinds, made
//! non-blocking. Reads time out so the loop can do its timed duties.

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::str::FromStr;
use std::time::Duration;

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    TcpOut(String),
    UdpIn(String),
    UdpOut(String),
}

impl FromStr for Endpoint {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (kind, addr) =
            s.split_once(':').ok_or_else(|| format!("`{s}`: expected tcpout:|udpin:|udpout:HOST:PORT"))?;
        let (host, port) = addr.rsplit_once(':').ok_or_else(|| format!("`{s}`: missing :PORT"))?;
        if host.is_empty() {
            return Err(format!("`{s}`: missing host"));
        }
        port.parse::<u16>().map_err(|_| format!("`{s}`: bad port `{port}`"))?;
        let addr = addr.to_string();
        match kind {
            "tcpout" | "tcp" => Ok(Endpoint::TcpOut(addr)),
            "udpin" => Ok(Endpoint::UdpIn(addr)),
            "udpout" | "udp" => Ok(Endpoint::UdpOut(addr)),
            _ => Err(format!("`{s}`: unknown connection kind `{kind}` (tcpout, udpin, udpout)")),
        }
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Endpoint::TcpOut(a) => write!(f, "tcpout:{a}"),
            Endpoint::UdpIn(a) => write!(f, "udpin:{a}"),
            Endpoint::UdpOut(a) => write!(f, "udpout:{a}"),
        }
    }
}

fn resolve(addr: &str) -> io::Result<SocketAddr> {
    addr.to_socket_addrs()?
        .next()
        .ok_or_else(|| io::Error::new(io::ErrorKind::NotFound, format!("{addr} resolves to nothing")))
}

pub enum Link {
    Tcp(TcpStream),
    Udp { sock: UdpSocket, peer: Option<SocketAddr>, fixed: bool },
}

/// How long one `recv` waits for data.
pub const POLL: Duration = Duration::from_millis(5);

impl Link {
    /// One attempt to open the link.
    pub fn open(ep: &Endpoint) -> io::Result<Link> {
        match ep {
            Endpoint::TcpOut(a) => {
                let s = TcpStream::connect_timeout(&resolve(a)?, Duration::from_secs(1))?;
                s.set_nodelay(true)?;
                s.set_read_timeout(Some(POLL))?;
                s.set_write_timeout(Some(Duration::from_secs(2)))?;
                Ok(Link::Tcp(s))
            }
            Endpoint::UdpIn(a) => {
                let sock = UdpSocket::bind(resolve(a)?)?;
                sock.set_read_timeout(Some(POLL))?;
                Ok(Link::Udp { sock, peer: None, fixed: false })
            }
            Endpoint::UdpOut(a) => {
                let peer = resolve(a)?;
                let local: SocketAddr =
                    if peer.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" }.parse().map_err(io::Error::other)?;
                let sock = UdpSocket::bind(local)?;
                sock.set_read_timeout(Some(POLL))?;
                Ok(Link::Udp { sock, peer: Some(peer), fixed: true })
            }
        }
    }

    /// Read what is there (0 bytes after the poll time). An error means the link is gone.
    pub fn recv(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let timeout = |e: &io::Error| {
            matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted)
        };
        match self {
            Link::Tcp(s) => match s.read(buf) {
                Ok(0) => Err(io::Error::new(io::ErrorKind::UnexpectedEof, "simulator closed the connection")),
                Ok(n) => Ok(n),
                Err(e) if timeout(&e) => Ok(0),
                Err(e) => Err(e),
            },
            Link::Udp { sock, peer, fixed } => match sock.recv_from(buf) {
                Ok((n, from)) => {
                    if !*fixed {
                        *peer = Some(from);
                    }
                    Ok(n)
                }
                // UDP has no connection: ICMP errors and the like are not fatal.
                Err(_) => Ok(0),
            },
        }
    }

    /// Make reads and writes return at once (the ground-station link: a UDP
    /// datagram that cannot go out now is dropped, never waited for).
    pub fn set_nonblocking(&self) -> io::Result<()> {
        match self {
            Link::Tcp(s) => s.set_nonblocking(true),
            Link::Udp { sock, .. } => sock.set_nonblocking(true),
        }
    }

    /// The UDP peer sends go to (udpin: whoever sent last; None before that).
    pub fn peer(&self) -> Option<SocketAddr> {
        match self {
            Link::Tcp(s) => s.peer_addr().ok(),
            Link::Udp { peer, .. } => *peer,
        }
    }

    /// Send one datagram (UDP) or write all bytes (TCP). UDP never fails:
    /// `Ok(false)` says the datagram was not sent (no peer yet, a full socket
    /// buffer, an ICMP error).
    pub fn send_datagram(&mut self, data: &[u8]) -> io::Result<bool> {
        match self {
            Link::Tcp(s) => s.write_all(data).map(|_| true),
            Link::Udp { sock, peer, .. } => Ok(match peer {
                Some(p) => sock.send_to(data, *p).is_ok(),
                None => false,
            }),
        }
    }

    pub fn send(&mut self, data: &[u8]) -> io::Result<()> {
        match self {
            Link::Tcp(s) => s.write_all(data),
            Link::Udp { sock, peer, .. } => {
                if let Some(p) = peer {
                    // Datagrams may be lost; a failed send is not a lost link.
                    let _ = sock.send_to(data, *p);
                }
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_three_kinds() {
        assert_eq!("tcpout:127.0.0.1:4560".parse(), Ok(Endpoint::TcpOut("127.0.0.1:4560".into())));
        assert_eq!("udpin:0.0.0.0:14560".parse(), Ok(Endpoint::UdpIn("0.0.0.0:14560".into())));
        assert_eq!("udpout:localhost:14550".parse(), Ok(Endpoint::UdpOut("localhost:14550".into())));
        for bad in ["", "tcpout", "tcpout:1.2.3.4", "serial:/dev/tty:1", "tcpout::80", "udpin:a:99999"] {
            assert!(bad.parse::<Endpoint>().is_err(), "{bad}");
        }
        assert_eq!(Endpoint::TcpOut("h:1".into()).to_string(), "tcpout:h:1");
    }
}
