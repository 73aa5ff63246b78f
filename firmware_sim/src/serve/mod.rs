//! Servers that expose the emulated rig over its real byte protocols, on 127.0.0.1 only.
//!
//! - `pty`, `tcp`: the PSoC link (protocol v1, docs/protocol.md);
//! - H3b: add `pub mod rdt; pub mod netft_can; pub mod natnet;` below for the
//!   load cell (ATI RDT / Net F/T CAN over socketcand) and mocap (NatNet) servers;
//!   they read [`crate::plant::SharedSnapshot`].
pub mod pty;
pub mod tcp;
