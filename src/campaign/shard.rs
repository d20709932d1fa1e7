//! Shards: a campaign's draws split over independent processes (a Slurm array job).
//!
//! Shard `I/N` (0 <= I < N) runs the draws `i` with `i mod N = I`. Which draws a shard runs
//! changes nothing in them (each draw's generator depends only on the seed and the draw
//! index), so merging the shards' rows and sorting them by draw gives the unsharded campaign.

use std::fmt;
use std::str::FromStr;

/// Shard `index` of `count`: the draws `i` with `i mod count = index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    /// 0-based, below `count`
    pub index: u64,
    /// how many shards the campaign is split into
    pub count: u64,
}

/// Why the Slurm array variables do not make a shard.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SlurmShardError {
    /// a variable that is not a whole number
    #[error("{name}={value:?} is not a whole number")]
    NotANumber {
        /// the variable
        name: &'static str,
        /// its value
        value: String,
    },
    /// an array task outside `MIN ..< MIN + COUNT` (an array with a step, or a count of 0)
    #[error(
        "SLURM_ARRAY_TASK_ID={id} (min {min}) of SLURM_ARRAY_TASK_COUNT={count} is not a shard; \
         submit a contiguous array, e.g. --array=0-{}",
        .count.max(&1) - 1
    )]
    NotAShard {
        /// `SLURM_ARRAY_TASK_ID`
        id: u64,
        /// `SLURM_ARRAY_TASK_MIN`
        min: u64,
        /// `SLURM_ARRAY_TASK_COUNT`
        count: u64,
    },
}

impl Shard {
    /// Whether draw `i` belongs to this shard.
    pub fn has(&self, i: u64) -> bool {
        i % self.count == self.index
    }

    /// The shard a Slurm array task is: `SLURM_ARRAY_TASK_ID − SLURM_ARRAY_TASK_MIN` of
    /// `SLURM_ARRAY_TASK_COUNT` (MIN defaults to 0). `None` outside an array job; an error
    /// when the variables are there but do not make a shard (e.g. an array with a step).
    pub fn from_slurm(var: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>, SlurmShardError> {
        let (Some(id), Some(count)) = (var("SLURM_ARRAY_TASK_ID"), var("SLURM_ARRAY_TASK_COUNT")) else {
            return Ok(None);
        };
        let num = |name: &'static str, v: &str| {
            v.trim().parse::<u64>().map_err(|_| SlurmShardError::NotANumber {
                name,
                value: v.to_string(),
            })
        };
        let id = num("SLURM_ARRAY_TASK_ID", &id)?;
        let count = num("SLURM_ARRAY_TASK_COUNT", &count)?;
        let min = match var("SLURM_ARRAY_TASK_MIN") {
            Some(v) => num("SLURM_ARRAY_TASK_MIN", &v)?,
            None => 0,
        };
        if count == 0 || id < min || id - min >= count {
            return Err(SlurmShardError::NotAShard { id, min, count });
        }
        Ok(Some(Shard { index: id - min, count }))
    }

    /// The folder name of the shard's results inside the campaign's `--out`.
    pub fn dir_name(&self) -> String {
        format!("shard-{}-of-{}", self.index, self.count)
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("expected I/N with 0 <= I < N (e.g. 0/4), got {s:?}");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u64 = i.trim().parse().map_err(|_| bad())?;
        let count: u64 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_partitions() {
        assert_eq!("1/4".parse::<Shard>(), Ok(Shard { index: 1, count: 4 }));
        for bad in ["4/4", "1", "a/2", "0/0", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let shards: Vec<Shard> = (0..3).map(|index| Shard { index, count: 3 }).collect();
        for i in 0..20 {
            assert_eq!(shards.iter().filter(|s| s.has(i)).count(), 1);
        }
    }

    #[test]
    fn reads_slurm_array_variables() {
        let env =
            |pairs: &'static [(&'static str, &'static str)]| move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string());
        assert_eq!(Shard::from_slurm(env(&[])), Ok(None));
        assert_eq!(
            Shard::from_slurm(env(&[("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_COUNT", "4")])),
            Ok(Some(Shard { index: 3, count: 4 }))
        );
        assert_eq!(
            Shard::from_slurm(env(&[
                ("SLURM_ARRAY_TASK_ID", "2"),
                ("SLURM_ARRAY_TASK_COUNT", "2"),
                ("SLURM_ARRAY_TASK_MIN", "1")
            ])),
            Ok(Some(Shard { index: 1, count: 2 }))
        );
        assert!(Shard::from_slurm(env(&[("SLURM_ARRAY_TASK_ID", "4"), ("SLURM_ARRAY_TASK_COUNT", "4")])).is_err());
    }
}
