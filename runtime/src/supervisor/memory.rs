//! Memory per robot process while a run goes on, sampled once a second on a few robots in turn:
//! the kernel walks every page table for smaps_rollup, and doing that for a thousand robots a
//! second took 7 % of the CPU the ticks need. The summary's figure is the robots' own, taken at
//! the stop; this is the fallback.

/// Robot processes sampled each second.
const MEMORY_SAMPLES: usize = 8;

/// The sampler: whose turn it is, and the last mean.
#[derive(Debug, Default)]
pub struct MemorySampler {
    turn: usize,
    /// The mean (RSS, PSS) of the last sample, MiB.
    pub mean_mib: Option<(f64, f64)>,
}

impl MemorySampler {
    /// Samples the next few of the live robots `pids`.
    pub fn sample(&mut self, pids: &[u32]) {
        let picked = pick(pids, self.turn);
        self.turn += MEMORY_SAMPLES;
        let samples: Vec<(f64, f64)> = picked.iter().filter_map(|&pid| crate::os::memory_kib(pid)).collect();
        if let Some(m) = mean_mib(&samples) {
            self.mean_mib = Some(m);
        }
    }
}

/// The robots of `pids` whose turn `turn` is: the next [`MEMORY_SAMPLES`], round the list.
fn pick(pids: &[u32], turn: usize) -> Vec<u32> {
    (0..pids.len().min(MEMORY_SAMPLES)).map(|k| pids[(turn + k) % pids.len()]).collect()
}

/// The mean (RSS, PSS) in MiB of samples in KiB; `None` without samples.
pub fn mean_mib(samples: &[(f64, f64)]) -> Option<(f64, f64)> {
    if samples.is_empty() {
        return None;
    }
    let n = samples.len() as f64;
    Some((samples.iter().map(|m| m.0).sum::<f64>() / n / 1024.0, samples.iter().map(|m| m.1).sum::<f64>() / n / 1024.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turns_go_round_the_robots_and_means_are_in_mib() {
        let pids: Vec<u32> = (100..120).collect();
        assert_eq!(pick(&pids, 0), (100..108).collect::<Vec<_>>());
        assert_eq!(pick(&pids, 16), [116, 117, 118, 119, 100, 101, 102, 103]);
        assert_eq!(pick(&pids[..3], 8), [102, 100, 101]);
        assert!(pick(&[], 0).is_empty());
        assert_eq!(mean_mib(&[(1024.0, 512.0), (3072.0, 1536.0)]), Some((2.0, 1.0)));
        assert_eq!(mean_mib(&[]), None);
    }
}
