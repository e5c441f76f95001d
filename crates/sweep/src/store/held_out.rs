//! Held-out evaluations: a finished job's final policy run on layouts it never trained
//! on, one evaluation per (job, layout seed), written after the job by `farm eval
//! --store` and read like any other result.

use super::{Store, StoreError};
use crate::env::Outcome;
use sqlx::Row;

/// One stored held-out episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldOutEpisode {
    /// Seed of the layout stream the episode was drawn from (run seed + offset).
    pub layout_seed: u64,
    /// 0-based index within its evaluation.
    pub episode: u64,
    /// The episode's return.
    pub episode_return: f64,
    /// How it ended.
    pub outcome: Outcome,
    /// The numerics revision of the farm that evaluated it.
    pub numerics: u32,
}

/// What [`Store::store_held_out`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeldOutWrite {
    /// The rows were new and are stored.
    Stored,
    /// The store already held exactly these rows.
    AlreadyStored,
}

impl Store {
    /// Every held-out episode of a job, by layout seed then episode (none before schema 8).
    pub fn held_out_episodes(&self, key: &str) -> Result<Vec<HeldOutEpisode>, StoreError> {
        if self.schema < 8 {
            return Ok(Vec::new());
        }
        let rows = self.job_rows(
            "SELECT layout_seed, episode, episode_return, outcome, numerics FROM held_out_episodes
                     WHERE job = ? ORDER BY layout_seed, episode",
            key,
        )?;
        rows.iter()
            .map(|r| {
                Ok(HeldOutEpisode {
                    layout_seed: r.get::<i64, _>(0) as u64,
                    episode: r.get::<i64, _>(1) as u64,
                    episode_return: r.get(2),
                    outcome: self.parse_outcome(r.get(3))?,
                    numerics: r.get::<i64, _>(4) as u32,
                })
            })
            .collect()
    }

    /// The job's held-out evaluation on layouts from `layout_seed`, in episode order
    /// (empty if it has none).
    pub fn held_out_evaluation(
        &self,
        key: &str,
        layout_seed: u64,
    ) -> Result<Vec<HeldOutEpisode>, StoreError> {
        Ok(self
            .held_out_episodes(key)?
            .into_iter()
            .filter(|e| e.layout_seed == layout_seed)
            .collect())
    }

    /// Stores one held-out evaluation of the done job `key` on layouts from
    /// `layout_seed`, made by this farm's numerics revision, in one transaction. A job holds one evaluation per layout seed: the
    /// same rows again are no change, other rows for that seed are refused (evaluations
    /// are deterministic, so a difference means another policy or another episode count).
    pub fn store_held_out(
        &self,
        key: &str,
        layout_seed: u64,
        returns: &[f64],
        outcomes: &[Outcome],
    ) -> Result<HeldOutWrite, StoreError> {
        assert_eq!(returns.len(), outcomes.len(), "one outcome per return");
        let refuse = |message: String| StoreError::Other {
            path: self.path.clone(),
            message,
        };
        let result = self.run(async {
            let mut tx = self.pool.begin().await?;
            let status: Option<String> =
                sqlx::query_scalar("SELECT status FROM jobs WHERE key = ?")
                    .bind(key)
                    .fetch_optional(&mut *tx)
                    .await?;
            if status.as_deref() != Some("done") {
                return Ok(Err(match status {
                    None => format!("no job {key}"),
                    Some(s) => format!("job {key} is {s}: only a done job has a final policy to evaluate"),
                }));
            }
            let held: Vec<(f64, String)> = sqlx::query_as(
                "SELECT episode_return, outcome FROM held_out_episodes
                 WHERE job = ? AND layout_seed = ? ORDER BY episode",
            )
            .bind(key)
            .bind(layout_seed as i64)
            .fetch_all(&mut *tx)
            .await?;
            if !held.is_empty() {
                let same = held.len() == returns.len()
                    && held.iter().zip(returns.iter().zip(outcomes)).all(
                        |((r, o), (ret, out))| r.to_bits() == ret.to_bits() && o == out.as_str(),
                    );
                return Ok(if same {
                    Ok(HeldOutWrite::AlreadyStored)
                } else {
                    Err(format!(
                        "job {key} already has a held-out evaluation on layout seed {layout_seed} ({} episodes) that differs from this one ({} episodes); a job keeps one per layout seed",
                        held.len(),
                        returns.len()
                    ))
                });
            }
            for (i, (r, o)) in returns.iter().zip(outcomes).enumerate() {
                sqlx::query(
                    "INSERT INTO held_out_episodes (job, layout_seed, episode, episode_return, outcome, numerics)
                     VALUES (?, ?, ?, ?, ?, ?)",
                )
                .bind(key)
                .bind(layout_seed as i64)
                .bind(i as i64)
                .bind(r)
                .bind(o.as_str())
                .bind(crate::NUMERICS_REVISION as i64)
                .execute(&mut *tx)
                .await?;
            }
            tx.commit().await?;
            Ok(Ok(HeldOutWrite::Stored))
        })?;
        result.map_err(refuse)
    }
}
