//! Seeded random streams. Each part of the rig draws from its own ChaCha
//! stream, so adding a draw in one part never shifts another part's noise and
//! a run is reproducible from one seed.
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The independent random streams of the emulator.
#[derive(Clone, Copy, Debug)]
#[repr(u64)]
pub enum Stream {
    Fabrication = 1,
    Adc = 2,
    LoadCell = 3,
    Mocap = 4,
    LinkFaults = 5,
}

/// One stream of the run seed.
pub fn stream(seed: u64, which: Stream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(which as u64);
    rng
}

/// A standard normal draw scaled by `sigma` (0 draws nothing: a noiseless
/// configuration does not consume the stream).
pub fn gauss(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    if sigma == 0.0 {
        return 0.0;
    }
    let z: f64 = StandardNormal.sample(rng);
    z * sigma
}
