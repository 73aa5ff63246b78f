//! The PSoC link on a TCP listener bound to 127.0.0.1 only (`socket://127.0.0.1:PORT`
//! for the host). One client at a time: a new connection replaces the old one.
use std::io::{self, ErrorKind, Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};

pub struct TcpLink {
    listener: TcpListener,
    client: Option<TcpStream>,
}

impl TcpLink {
    /// Listen on 127.0.0.1:`port` (0 = a free port).
    pub fn bind(port: u16) -> io::Result<TcpLink> {
        let listener = TcpListener::bind((Ipv4Addr::LOCALHOST, port))?;
        listener.set_nonblocking(true)?;
        Ok(TcpLink {
            listener,
            client: None,
        })
    }

    pub fn addr(&self) -> io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Take a waiting connection, if any (it replaces the current client).
    pub fn accept_pending(&mut self) {
        while let Ok((stream, _)) = self.listener.accept() {
            if stream.set_nonblocking(true).is_ok() {
                let _ = stream.set_nodelay(true);
                self.client = Some(stream);
            }
        }
    }

    pub fn has_client(&self) -> bool {
        self.client.is_some()
    }

    /// Bytes from the client; 0 when none. A closed client is forgotten.
    pub fn read(&mut self, buf: &mut [u8]) -> usize {
        let Some(stream) = self.client.as_mut() else {
            return 0;
        };
        match stream.read(buf) {
            Ok(0) => {
                self.client = None;
                0
            }
            Ok(n) => n,
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => 0,
            Err(_) => {
                self.client = None;
                0
            }
        }
    }

    /// Send to the client as much as the socket takes now; the rest is lost
    /// (a stalled host loses samples, it does not stall the firmware).
    pub fn write(&mut self, bytes: &[u8]) -> usize {
        let Some(stream) = self.client.as_mut() else {
            return 0;
        };
        match stream.write(bytes) {
            Ok(n) => n,
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => 0,
            Err(_) => {
                self.client = None;
                0
            }
        }
    }
}
