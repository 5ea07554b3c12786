//! Every random draw of a run comes from a generator seeded by the run's seed and the place of
//! the draw (iteration, condition, sample), so that parallel and serial runs, and resumed
//! and uninterrupted ones, agree.

/// SplitMix64's finaliser: a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// What a seed is for; keeps the streams of different uses apart.
#[derive(Debug, Clone, Copy)]
pub enum Stream {
    Rollout,
    DynamicsPrior,
    PolicyPrior,
    PolicyInit,
    PolicyShuffle,
    Evaluation,
    PolicyRollout,
    ControllerMeanRollout,
    /// The smoothed exploration noise of a controller's training sample (kept last so that the
    /// earlier streams' seeds do not change).
    SmoothedNoise,
}

/// The seed of one draw: a mix of the run seed, the stream and up to three indices.
pub fn derive(run_seed: u64, stream: Stream, a: u64, b: u64, c: u64) -> u64 {
    let mut h = mix(run_seed ^ 0x5eed_5eed_5eed_5eed);
    for v in [stream as u64, a, b, c] {
        h = mix(h ^ v.wrapping_add(0x9e37_79b9_7f4a_7c15));
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_differ_by_place_and_repeat_by_value() {
        let a = derive(1, Stream::Rollout, 0, 1, 2);
        assert_eq!(a, derive(1, Stream::Rollout, 0, 1, 2));
        assert_ne!(a, derive(1, Stream::Rollout, 0, 2, 1));
        assert_ne!(a, derive(2, Stream::Rollout, 0, 1, 2));
        assert_ne!(a, derive(1, Stream::Evaluation, 0, 1, 2));
    }
}
