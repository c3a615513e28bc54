//! The links: to the simulator `tcpout:HOST:PORT` (the simulator listens, PX4's
//! convention, default 127.0.0.1:4560), `udpin:HOST:PORT` (the gateway listens
//! and answers whoever sent last) and `udpout:HOST:PORT` (the gateway sends to
//! the simulator); the ground-station link is a UDP one of the same kinds, made
//! non-blocking. Reads time out so the loop can do its timed duties.
//!
//! The simulator link can busy-poll ([`Link::set_busy_poll`], `--busy-poll-us`):
//! for a bounded time after each input the read probes the socket without
//! sleeping, so the next lockstep state is seen without a scheduler wake-up.

use crate::rt;
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::os::fd::{AsRawFd, RawFd};
use std::str::FromStr;
use std::time::{Duration, Instant};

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

enum Io {
    Tcp(TcpStream),
    Udp { sock: UdpSocket, peer: Option<SocketAddr>, fixed: bool },
}

pub struct Link {
    io: Io,
    /// Busy-poll bound after each input (zero: off).
    busy_poll: Duration,
    /// Spin (rather than sleep) while waiting for input until then.
    spin_until: Option<Instant>,
    /// Reads that found their input while spinning, and reads that spun
    /// without finding any (then slept in the blocking read).
    pub spin_hits: u64,
    pub spin_misses: u64,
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
                Ok(Link::new(Io::Tcp(s)))
            }
            Endpoint::UdpIn(a) => {
                let sock = UdpSocket::bind(resolve(a)?)?;
                sock.set_read_timeout(Some(POLL))?;
                Ok(Link::new(Io::Udp { sock, peer: None, fixed: false }))
            }
            Endpoint::UdpOut(a) => {
                let peer = resolve(a)?;
                let local: SocketAddr =
                    if peer.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" }.parse().map_err(io::Error::other)?;
                let sock = UdpSocket::bind(local)?;
                sock.set_read_timeout(Some(POLL))?;
                Ok(Link::new(Io::Udp { sock, peer: Some(peer), fixed: true }))
            }
        }
    }

    fn new(io: Io) -> Link {
        Link { io, busy_poll: Duration::ZERO, spin_until: None, spin_hits: 0, spin_misses: 0 }
    }

    fn fd(&self) -> RawFd {
        match &self.io {
            Io::Tcp(s) => s.as_raw_fd(),
            Io::Udp { sock, .. } => sock.as_raw_fd(),
        }
    }

    /// Busy-poll for up to `bound` after each input (zero: sleep in the read,
    /// the default). Each read spins at most [`POLL`], so the loop's timed
    /// duties and the ground station are served as often as when it sleeps.
    /// Also asks the kernel for `SO_BUSY_POLL` (NIC drivers only, not
    /// loopback); refused without CAP_NET_ADMIN above `net.core.busy_read`, a
    /// warning, not an error.
    pub fn set_busy_poll(&mut self, bound: Duration) {
        self.busy_poll = bound;
        self.spin_until = None;
        if !bound.is_zero()
            && let Err(e) = rt::set_so_busy_poll(self.fd(), bound)
        {
            tracing::warn!("SO_BUSY_POLL {} µs refused ({e}); spinning in user space only", bound.as_micros());
        }
    }

    /// Whether TCP_NODELAY is set (Nagle off: a command goes out at once). UDP: None.
    pub fn nodelay(&self) -> Option<bool> {
        match &self.io {
            Io::Tcp(s) => s.nodelay().ok(),
            Io::Udp { .. } => None,
        }
    }

    /// Read what is there (0 bytes after the poll time). An error means the link is gone.
    /// Busy-polling: within the bound since the last input, probe the socket
    /// without sleeping (returning 0 bytes after [`POLL`] of it, as a read
    /// that timed out would); once the bound has passed, read as usual.
    pub fn recv(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if let Some(until) = self.spin_until {
            let start = Instant::now();
            let end = until.min(start + POLL);
            let fd = self.fd();
            let mut now = start;
            let mut ready = false;
            while now < end {
                if rt::readable_now(fd) {
                    ready = true;
                    break;
                }
                std::hint::spin_loop();
                now = Instant::now();
            }
            if ready {
                self.spin_hits += 1;
            } else if now < until {
                // Still within the bound: back to the loop's duties, then spin again.
                return Ok(0);
            } else {
                // The bound has passed without input: sleep in the read from now on.
                self.spin_misses += 1;
                self.spin_until = None;
            }
        }
        let n = self.read_blocking(buf)?;
        if n > 0 && !self.busy_poll.is_zero() {
            self.spin_until = Some(Instant::now() + self.busy_poll);
        }
        Ok(n)
    }

    fn read_blocking(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let timeout = |e: &io::Error| {
            matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted)
        };
        match &mut self.io {
            Io::Tcp(s) => match s.read(buf) {
                Ok(0) => Err(io::Error::new(io::ErrorKind::UnexpectedEof, "simulator closed the connection")),
                Ok(n) => Ok(n),
                Err(e) if timeout(&e) => Ok(0),
                Err(e) => Err(e),
            },
            Io::Udp { sock, peer, fixed } => match sock.recv_from(buf) {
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
        match &self.io {
            Io::Tcp(s) => s.set_nonblocking(true),
            Io::Udp { sock, .. } => sock.set_nonblocking(true),
        }
    }

    /// The UDP peer sends go to (udpin: whoever sent last; None before that).
    pub fn peer(&self) -> Option<SocketAddr> {
        match &self.io {
            Io::Tcp(s) => s.peer_addr().ok(),
            Io::Udp { peer, .. } => *peer,
        }
    }

    /// Send one datagram (UDP) or write all bytes (TCP). UDP never fails:
    /// `Ok(false)` says the datagram was not sent (no peer yet, a full socket
    /// buffer, an ICMP error).
    pub fn send_datagram(&mut self, data: &[u8]) -> io::Result<bool> {
        match &mut self.io {
            Io::Tcp(s) => s.write_all(data).map(|_| true),
            Io::Udp { sock, peer, .. } => Ok(match peer {
                Some(p) => sock.send_to(data, *p).is_ok(),
                None => false,
            }),
        }
    }

    pub fn send(&mut self, data: &[u8]) -> io::Result<()> {
        match &mut self.io {
            Io::Tcp(s) => s.write_all(data),
            Io::Udp { sock, peer, .. } => {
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

    fn pair() -> (Link, TcpStream) {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let link = Link::open(&Endpoint::TcpOut(l.local_addr().unwrap().to_string())).unwrap();
        let (peer, _) = l.accept().unwrap();
        (link, peer)
    }

    /// Read until bytes come (each call returns after at most POLL or a spin slice).
    fn recv_some(link: &mut Link, buf: &mut [u8]) -> usize {
        let t = Instant::now();
        loop {
            let n = link.recv(buf).unwrap();
            if n > 0 {
                return n;
            }
            assert!(t.elapsed() < Duration::from_secs(10), "no input");
        }
    }

    #[test]
    fn the_tcp_link_sets_nodelay() {
        let (link, _peer) = pair();
        assert_eq!(link.nodelay(), Some(true));
    }

    #[test]
    fn busy_poll_finds_input_within_its_bound_and_stops_after_it() {
        let mut buf = [0u8; 16];
        // A generous bound: the second byte comes long before it ends.
        let (mut link, mut peer) = pair();
        link.set_busy_poll(Duration::from_secs(2));
        peer.write_all(b"a").unwrap();
        assert_eq!(recv_some(&mut link, &mut buf), 1);
        assert_eq!((link.spin_hits, link.spin_misses), (0, 0), "no spin before the first input");
        let writer = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(1));
            peer.write_all(b"b").unwrap();
            peer
        });
        assert_eq!(recv_some(&mut link, &mut buf), 1);
        assert_eq!(&buf[..1], b"b");
        assert_eq!(link.spin_hits, 1, "the second byte was found while spinning");
        drop(writer.join().unwrap());

        // A short bound that has passed: the read sleeps as a blocking one, and stays so.
        let (mut link, mut peer) = pair();
        link.set_busy_poll(Duration::from_micros(100));
        peer.write_all(b"a").unwrap();
        recv_some(&mut link, &mut buf);
        std::thread::sleep(Duration::from_millis(5));
        assert_eq!(link.recv(&mut buf).unwrap(), 0);
        assert_eq!((link.spin_hits, link.spin_misses, link.spin_until), (0, 1, None));
        assert_eq!(link.recv(&mut buf).unwrap(), 0);
        assert_eq!(link.spin_misses, 1, "no spin once the bound has passed");
        // The end of the stream is still an error, spinning or not.
        link.set_busy_poll(Duration::from_secs(1));
        peer.write_all(b"c").unwrap();
        recv_some(&mut link, &mut buf);
        drop(peer);
        let t = Instant::now();
        let e = loop {
            match link.recv(&mut buf) {
                Err(e) => break e,
                Ok(_) => assert!(t.elapsed() < Duration::from_secs(10), "end of stream not seen"),
            }
        };
        assert_eq!(e.kind(), io::ErrorKind::UnexpectedEof);
    }

    #[test]
    fn busy_poll_works_on_udp_too() {
        let mut link = Link::open(&Endpoint::UdpIn("127.0.0.1:0".into())).unwrap();
        let at = match &link.io {
            Io::Udp { sock, .. } => sock.local_addr().unwrap(),
            Io::Tcp(_) => unreachable!(),
        };
        link.set_busy_poll(Duration::from_secs(2));
        let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut buf = [0u8; 16];
        peer.send_to(b"a", at).unwrap();
        assert_eq!(recv_some(&mut link, &mut buf), 1);
        assert_eq!(link.peer(), Some(peer.local_addr().unwrap()), "udpin answers whoever sent last");
        let writer = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(1));
            peer.send_to(b"bc", at).unwrap();
        });
        assert_eq!(recv_some(&mut link, &mut buf), 2);
        assert_eq!(&buf[..2], b"bc");
        assert_eq!(link.spin_hits, 1, "the datagram was found while spinning");
        writer.join().unwrap();
    }
}
