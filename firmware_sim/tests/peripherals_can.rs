//! The emulated Net F/T CAN box behind the socketcand TCP server, read by a
//! client that speaks socketcand exactly as python-can's `socketcand` interface
//! does (one message per write, waiting for each answer), decoded with psg_io.
use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use firmware_sim::plant::{RigSnapshot, SharedSnapshot};
use firmware_sim::serve::netft_can::{NetFtCanConfig, NetFtCanServer};
use psg_io::sources::netft_can::{NetFtAssembler, NetFtScale, STATUS_RANGE_EXCEEDED};

struct Client {
    conn: TcpStream,
    pending: String,
}

impl Client {
    /// The python-can handshake: expect `< hi >`, open, rawmode, each answer read alone.
    fn connect(server: &NetFtCanServer, bus: &str) -> Result<Self, String> {
        let conn = TcpStream::connect(server.addr()).unwrap();
        conn.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut c = Client {
            conn,
            pending: String::new(),
        };
        c.expect_alone("< hi >")?;
        c.send(&format!("< open {bus} >"));
        c.expect_alone("< ok >")?;
        c.send("< rawmode >");
        c.expect_alone("< ok >")?;
        Ok(c)
    }

    /// python-can's `_expect_msg`: one recv(256) that must match exactly.
    fn expect_alone(&mut self, want: &str) -> Result<(), String> {
        let mut buf = [0u8; 256];
        let n = self.conn.read(&mut buf).unwrap();
        let got = String::from_utf8_lossy(&buf[..n]).to_string();
        if got == want {
            Ok(())
        } else {
            Err(got)
        }
    }

    fn send(&mut self, msg: &str) {
        self.conn.write_all(msg.as_bytes()).unwrap();
    }

    /// python-can's frame sender: id as 3 hex digits, length and bytes unpadded hex.
    fn send_frame(&mut self, id: u32, data: &[u8]) {
        let bytes: Vec<String> = data.iter().map(|b| format!("{b:x}")).collect();
        self.send(&format!(
            "< send {id:03X} {:X} {} >",
            data.len(),
            bytes.join(" ")
        ));
    }

    /// The next `< frame ID SEC DATA >` as (id, data).
    fn recv_frame(&mut self) -> (u32, Vec<u8>) {
        loop {
            if let (Some(start), Some(end)) = (self.pending.find('<'), self.pending.find('>')) {
                let msg = self.pending[start + 1..end].trim().to_string();
                self.pending.drain(..=end);
                let parts: Vec<&str> = msg.split(' ').collect();
                assert_eq!(parts[0], "frame", "{msg}");
                let hex = parts[3];
                let data = (0..hex.len())
                    .step_by(2)
                    .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
                    .collect();
                return (u32::from_str_radix(parts[1], 16).unwrap(), data);
            }
            let mut buf = [0u8; 1024];
            let n = self.conn.read(&mut buf).unwrap();
            assert!(n > 0, "server closed");
            self.pending.push_str(&String::from_utf8_lossy(&buf[..n]));
        }
    }

    fn sample(&mut self, asm: &mut NetFtAssembler) -> psg_io::sources::netft_can::NetFtSample {
        let (id, data) = asm.request();
        self.send_frame(id, &data);
        loop {
            let (id, data) = self.recv_frame();
            if let Some(s) = asm.feed(id, &data).unwrap() {
                return s;
            }
        }
    }
}

fn start(snap: &SharedSnapshot) -> NetFtCanServer {
    NetFtCanServer::start(
        NetFtCanConfig {
            port: 0,
            ..NetFtCanConfig::default()
        },
        snap.clone(),
    )
    .unwrap()
}

#[test]
fn a_socketcand_client_reads_forces_and_can_bias() {
    let snap: SharedSnapshot = Arc::new(Mutex::new(RigSnapshot {
        t_s: 1.5,
        force_n: [3.0, -6.5, 25.0],
        torque_nm: [0.1, -0.25, 0.002],
        ..RigSnapshot::default()
    }));
    let server = start(&snap);
    let mut client = Client::connect(&server, "can0").unwrap();
    let mut asm = NetFtAssembler::new(server.base_id());
    let scale = NetFtScale::default();
    let s1 = client.sample(&mut asm);
    assert_eq!(
        scale.to_wrench(&s1.counts),
        [3.0, -6.5, 25.0, 0.1, -0.25, 0.002]
    );
    assert_eq!(s1.status, 0);
    let s2 = client.sample(&mut asm);
    assert_eq!(s2.sample, s1.sample.wrapping_add(1));

    let (id, bias) = asm.bias_request();
    client.send_frame(id, &bias);
    let s3 = client.sample(&mut asm);
    assert_eq!(s3.counts, [0; 6], "bias zeroes the load");

    {
        let mut s = snap.lock().unwrap();
        s.force_n[2] += 10.0;
        s.overload = true;
    }
    let s4 = client.sample(&mut asm);
    assert_eq!(scale.to_wrench(&s4.counts)[2], 10.0);
    assert_eq!(s4.status, STATUS_RANGE_EXCEEDED);
    assert_eq!((asm.malformed, asm.gaps), (0, 0));
    assert_eq!(server.stats().samples, 4);
    assert_eq!(server.stats().biases, 1);
}

#[test]
fn a_wrong_bus_name_is_refused_and_garbage_is_counted() {
    let snap: SharedSnapshot = Arc::new(Mutex::new(RigSnapshot::default()));
    let server = start(&snap);
    assert_eq!(
        Client::connect(&server, "vcan7").err().as_deref(),
        Some("< error could not open bus >")
    );
    let mut client = Client::connect(&server, "can0").unwrap();
    client.send("< send 1zz 1 2 >");
    let mut buf = [0u8; 256];
    let n = client.conn.read(&mut buf).unwrap();
    assert_eq!(&buf[..n], b"< error bad message >");
    assert_eq!(server.stats().bad_messages, 2);
    assert_eq!(server.stats().connections, 2);
    server.stop(); // joins the client threads, which see the stop flag
}
