//! Servers that expose the emulated rig over its real byte protocols, on 127.0.0.1 only.
//!
//! - `pty`, `tcp`: the PSoC link (protocol v1, docs/protocol.md), run in real
//!   time by `psoc_runner` with the stream faults of `faults`;
//! - `rdt`, `netft_can` (over `socketcand`), `natnet`: the load cell (ATI RDT,
//!   Net F/T CAN) and the mocap (NatNet 4.1), reading [`crate::plant::SharedSnapshot`];
//!   `udp_server` and `packet_loss` are their shared skeleton and fault injection.
pub mod faults;
pub mod natnet;
pub mod netft_can;
pub mod packet_loss;
pub mod psoc_runner;
pub mod pty;
pub mod rdt;
pub mod socketcand;
pub mod tcp;
pub mod udp_server;
