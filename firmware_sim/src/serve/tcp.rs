//! The PSoC link on a TCP listener bound to 127.0.0.1 (filled in below).
