//! A training's runs cut into shards, simulated apart (one process or machine each, as a
//! Kubernetes Indexed Job runs them) and merged back for training.
//!
//! Run `id` belongs to shard `id % count`. Every run is simulated from its own seeded stream
//! ([`super::scenario::plan_runs`]), so a run's record does not depend on which shard made it, and
//! merging the shards in run order gives the very records one process simulates: the model
//! trained from them is the same, byte for byte (with the same creation time).
//! Nothing here touches a file; `crate::shard_io` reads and writes the shards.

use super::dataset::RunSpec;
use super::scenario::Record;

/// Which share of the runs: shard `index` of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// From 0 to `count - 1`.
    pub index: usize,
    /// Shards in all.
    pub count: usize,
}

/// Why shards cannot be cut or merged.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ShardError {
    /// `I/N` that is not one.
    #[error("shard `{0}`: expected I/N with 0 <= I < N <= 10000 (e.g. 0/4)")]
    BadShard(String),
    /// A run of the plan is in no shard.
    #[error(
        "run {0} is in none of the shards: a shard is missing (shards 0 to N-1 are all needed)"
    )]
    Missing(usize),
    /// A run is in two shards.
    #[error("run {0} is in two shards")]
    Duplicate(usize),
    /// A shard holds a run the plan does not have, or one that differs from the plan's.
    #[error("run {0} of the shards is not the run this configuration plans: the shards were generated from another configuration or seed")]
    Foreign(usize),
}

impl Shard {
    /// Parses `I/N`.
    pub fn parse(text: &str) -> Result<Self, ShardError> {
        let bad = || ShardError::BadShard(text.to_string());
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        Self::new(index, count).ok_or_else(bad)
    }

    /// Shard `index` of `count`, if it is one.
    pub fn new(index: usize, count: usize) -> Option<Self> {
        ((1..=10_000).contains(&count) && index < count).then_some(Self { index, count })
    }

    /// The runs of `plan` in this shard, in plan order.
    pub fn runs(self, plan: &[RunSpec]) -> Vec<RunSpec> {
        plan.iter()
            .filter(|run| run.id % self.count == self.index)
            .cloned()
            .collect()
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The records of `plan`, in its order, from the runs of every shard (any order): each planned
/// run exactly once, and as planned.
pub fn merge(
    plan: &[RunSpec],
    runs: impl IntoIterator<Item = (RunSpec, Record)>,
) -> Result<Vec<Record>, ShardError> {
    let mut slots: Vec<Option<Record>> = vec![None; plan.len()];
    for (run, record) in runs {
        let planned = plan.get(run.id).ok_or(ShardError::Foreign(run.id))?;
        if *planned != run {
            return Err(ShardError::Foreign(run.id));
        }
        if slots[run.id].replace(record).is_some() {
            return Err(ShardError::Duplicate(run.id));
        }
    }
    slots
        .into_iter()
        .enumerate()
        .map(|(id, slot)| slot.ok_or(ShardError::Missing(id)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::scenario::plan_runs;
    use crate::learn::TrainingConfig;

    fn record(id: usize) -> Record {
        Record {
            samples: vec![vec![id as f64; 3]],
        }
    }

    #[test]
    fn shards_cover_every_run_once_and_merge_back_in_order() {
        let plan = plan_runs(&TrainingConfig::default());
        for count in [1, 2, 3, 4, 7] {
            let shards: Vec<Vec<RunSpec>> = (0..count)
                .map(|i| Shard::new(i, count).unwrap().runs(&plan))
                .collect();
            assert_eq!(shards.iter().map(Vec::len).sum::<usize>(), plan.len());
            // Merged from the last shard first: the order of arrival does not matter.
            let merged = merge(
                &plan,
                shards.into_iter().rev().flatten().map(|r| {
                    let rec = record(r.id);
                    (r, rec)
                }),
            )
            .unwrap();
            let ids: Vec<f64> = merged.iter().map(|r| r.samples[0][0]).collect();
            assert_eq!(ids, (0..plan.len()).map(|i| i as f64).collect::<Vec<_>>());
        }
    }

    #[test]
    fn a_missing_duplicate_or_foreign_run_is_refused() {
        let plan = plan_runs(&TrainingConfig::default());
        let all = || plan.iter().map(|r| (r.clone(), record(r.id)));
        assert_eq!(merge(&plan, all().skip(1)), Err(ShardError::Missing(0)));
        let twice = all().chain(std::iter::once((plan[5].clone(), record(5))));
        assert_eq!(merge(&plan, twice), Err(ShardError::Duplicate(5)));
        let mut other = plan[3].clone();
        other.seed ^= 1;
        let foreign = all().map(|(r, rec)| {
            if r.id == 3 {
                (other.clone(), rec)
            } else {
                (r, rec)
            }
        });
        assert_eq!(merge(&plan, foreign), Err(ShardError::Foreign(3)));
    }

    #[test]
    fn shard_names_parse_as_i_of_n() {
        assert_eq!(Shard::parse("2/4"), Ok(Shard { index: 2, count: 4 }));
        for bad in ["4/4", "1", "a/b", "0/0", "-1/3", "1/20000"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
    }
}
