//! The tables of `farm report` as typed rows: one struct per table, its fields the
//! columns in order. A renderer (Markdown, CSV and JSON in the binary, HTML in
//! [`crate::page`]) takes a table's [`columns`] and each row's JSON object, so a column's
//! name is written once, as a field.

use super::bandit::{self, RunPulls};
use super::diagnostics::{Learner, TAIL, group_diagnostics, significant};
use super::stats::{Bootstrap, Interval};
use super::{Statistics, group};
use crate::algo::eval::mean_sample_std;
use crate::farm::store::{JobRow, Store, StoreError};
use serde::Serialize;
use serde::ser::{self, Impossible, SerializeMap, SerializeStruct};
use serde_json::{Map, Value};
use std::marker::PhantomData;

/// One row per group of a sweep's jobs: the table behind the paper's Fig. 5.
#[derive(Debug, Clone, Serialize)]
pub struct GroupRow {
    pub sweep: String,
    /// The grouping dimensions' values, by name.
    #[serde(flatten)]
    pub dims: Map<String, Value>,
    #[serde(flatten)]
    pub stats: GroupStats,
}

/// What [`GroupRow`] says of a group, after its name and dimensions.
#[derive(Debug, Clone, Default, Serialize)]
pub struct GroupStats {
    pub seeds_done: usize,
    pub jobs: usize,
    /// Mean over finished seeds of the last-100 mean return, and its sample std.
    pub last100_mean: f64,
    pub last100_mean_std: f64,
    pub last100_var: f64,
    pub success_rate: f64,
    pub env_steps: i64,
    pub eval_steps: u64,
    pub wall_seconds: f64,
}

/// A group's final-score and success statistics with their intervals (`--stats`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct StatisticsRow {
    pub sweep: String,
    pub group: String,
    pub tasks: usize,
    pub runs: usize,
    #[serde(flatten)]
    pub mean: Cells<MeanColumns>,
    #[serde(flatten)]
    pub median: Cells<MedianColumns>,
    #[serde(flatten)]
    pub iqm: Cells<IqmColumns>,
    #[serde(flatten)]
    pub success: Cells<SuccessColumns>,
    #[serde(flatten)]
    pub success_iqm: Cells<SuccessIqmColumns>,
    pub success_min: f64,
    pub success_drop_max: f64,
}

/// P(X > Y) of an ordered pair of groups, over their shared tasks (`--stats`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct ImprovementRow {
    pub sweep: String,
    pub x: String,
    pub y: String,
    pub tasks: usize,
    #[serde(flatten)]
    pub p_x_greater_y: Cells<ImprovementColumns>,
}

/// How concentrated a group's bandit pulls were (`--bandit`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct BanditRow {
    pub sweep: String,
    pub group: String,
    pub runs: usize,
    pub pulls_per_run: f64,
    pub top_share: f64,
    pub top_share_min: f64,
    pub entropy_bits: f64,
    /// Each run's most pulled clip bound, as written.
    pub top_clips: String,
}

/// One arm of a group's bandit, pooled over its runs (`--bandit`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct BanditArmRow {
    pub sweep: String,
    pub group: String,
    /// As text: the tables print numbers to two decimals, and arms6 has 0.005.
    pub clip: String,
    pub pulls: usize,
    pub share: f64,
    pub share_second_half: f64,
    #[serde(flatten)]
    pub reward: Cells<RewardColumns>,
}

/// A group's update diagnostics (`--diagnostics`): each run's mean over its last
/// [`TAIL`] of records, averaged over runs, to three significant digits.
#[derive(Debug, Clone, Default, Serialize)]
pub struct DiagnosticsRow {
    pub sweep: String,
    pub group: String,
    pub runs: usize,
    pub updates_per_run: f64,
    /// By diagnostic name (`Diagnostics::scalars`); NaN (no JSON form) as null.
    #[serde(flatten)]
    pub means: Map<String, Value>,
}

/// An interval as three columns, `NAME`, `NAME_low` and `NAME_high`, the name given by
/// the column type `C`.
#[derive(Debug, Clone, Copy)]
pub struct Cells<C>(pub Interval, PhantomData<C>);

impl<C> Default for Cells<C> {
    fn default() -> Self {
        Cells::new(Interval::default())
    }
}

impl<C> Cells<C> {
    /// `interval` under `C`'s name.
    pub fn new(interval: Interval) -> Self {
        Cells(interval, PhantomData)
    }
}

/// The name of an interval's columns.
pub trait Column {
    const NAME: &'static str;
}

macro_rules! interval_columns {
    ($($column:ident = $name:literal),* $(,)?) => {$(
        #[doc = concat!("The `", $name, "` interval columns.")]
        #[derive(Debug, Clone, Copy)]
        pub struct $column;
        impl Column for $column {
            const NAME: &'static str = $name;
        }
    )*};
}

interval_columns!(
    MeanColumns = "mean",
    MedianColumns = "median",
    IqmColumns = "iqm",
    SuccessColumns = "success",
    SuccessIqmColumns = "success_iqm",
    ImprovementColumns = "p_x_greater_y",
    RewardColumns = "reward",
);

impl<C: Column> Serialize for Cells<C> {
    fn serialize<S: ser::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(3))?;
        map.serialize_entry(C::NAME, &self.0.estimate)?;
        map.serialize_entry(&format!("{}_low", C::NAME), &self.0.low)?;
        map.serialize_entry(&format!("{}_high", C::NAME), &self.0.high)?;
        map.end()
    }
}

/// One row per group of `jobs`, grouped by `dims`.
pub fn group_rows(sweep: &str, jobs: &[JobRow], dims: &[String]) -> Vec<GroupRow> {
    group(jobs, dims)
        .iter()
        .map(|g| {
            let done: Vec<_> = g.jobs.iter().filter_map(|j| j.summary.as_ref()).collect();
            let of = |field: fn(&crate::farm::store::Summary) -> f64| {
                mean_sample_std(&done.iter().map(|s| field(s)).collect::<Vec<_>>())
            };
            let (last100_mean, last100_mean_std) = of(|s| s.last100_mean);
            GroupRow {
                sweep: sweep.to_string(),
                dims: dims.iter().cloned().zip(g.values.iter().cloned()).collect(),
                stats: GroupStats {
                    seeds_done: done.len(),
                    jobs: g.jobs.len(),
                    last100_mean,
                    last100_mean_std,
                    last100_var: of(|s| s.last100_var).0,
                    success_rate: of(|s| s.success_rate).0,
                    env_steps: g.jobs.iter().map(|j| j.env_steps).sum(),
                    eval_steps: done.iter().map(|s| s.eval_steps).sum(),
                    // A fold from +0: an empty f64 sum is −0, which printed as "-0.00".
                    wall_seconds: done.iter().fold(0.0, |total, s| total + s.wall_seconds),
                },
            }
        })
        .collect()
}

/// The statistics of one sweep as rows: one per group, then one per ordered pair.
pub fn statistics_rows(
    sweep: &str,
    statistics: &Statistics,
) -> (Vec<StatisticsRow>, Vec<ImprovementRow>) {
    let groups = statistics
        .groups
        .iter()
        .map(|g| StatisticsRow {
            sweep: sweep.to_string(),
            group: g.label.clone(),
            tasks: g.tasks,
            runs: g.runs,
            mean: Cells::new(g.mean),
            median: Cells::new(g.median),
            iqm: Cells::new(g.iqm),
            success: Cells::new(g.success_mean),
            success_iqm: Cells::new(g.success_iqm),
            success_min: g.success_min,
            success_drop_max: g.success_drop_max,
        })
        .collect();
    let pairs = statistics
        .improvements
        .iter()
        .map(|p| ImprovementRow {
            sweep: sweep.to_string(),
            x: p.x.clone(),
            y: p.y.clone(),
            tasks: p.tasks,
            p_x_greater_y: Cells::new(p.probability),
        })
        .collect();
    (groups, pairs)
}

/// What the bandit did in each group of `jobs` that pulled arms: one row per group
/// (concentration over each run's second half), and one per group and arm.
pub fn bandit_rows(
    store: &Store,
    sweep: &str,
    jobs: &[JobRow],
    dims: &[String],
    bootstrap: &Bootstrap,
) -> Result<(Vec<BanditRow>, Vec<BanditArmRow>), StoreError> {
    let (mut groups, mut arms) = (Vec::new(), Vec::new());
    for g in group(jobs, dims) {
        let mut runs = Vec::new();
        for job in g.jobs.iter().filter(|j| j.summary.is_some()) {
            let pulls = store.bandit_pulls(&job.key)?;
            if !pulls.is_empty() {
                runs.push(RunPulls {
                    clips: pulls.iter().map(|p| p.clip).collect(),
                    rewards: pulls.iter().map(|p| p.reward).collect(),
                });
            }
        }
        let concentrations: Vec<_> = runs
            .iter()
            .filter_map(|r| bandit::concentration(&r.clips))
            .collect();
        if concentrations.is_empty() {
            continue;
        }
        let top: Vec<f64> = concentrations.iter().map(|c| c.top_share).collect();
        let entropy: Vec<f64> = concentrations.iter().map(|c| c.entropy_bits).collect();
        groups.push(BanditRow {
            sweep: sweep.to_string(),
            group: g.label.clone(),
            runs: concentrations.len(),
            pulls_per_run: runs.iter().map(|r| r.clips.len()).sum::<usize>() as f64
                / runs.len() as f64,
            top_share: mean_sample_std(&top).0,
            top_share_min: top.iter().copied().fold(f64::INFINITY, f64::min),
            entropy_bits: mean_sample_std(&entropy).0,
            top_clips: concentrations
                .iter()
                .map(|c| c.top_clip.to_string())
                .collect::<Vec<_>>()
                .join(" "),
        });
        for arm in bandit::arm_evidence(&runs, bootstrap) {
            arms.push(BanditArmRow {
                sweep: sweep.to_string(),
                group: g.label.clone(),
                clip: arm.clip.to_string(),
                pulls: arm.pulls,
                share: arm.share,
                share_second_half: arm.share_second_half,
                reward: Cells::new(arm.reward),
            });
        }
    }
    Ok((groups, arms))
}

/// The diagnostics of each group of `jobs` whose runs stored update records: PPO-family
/// groups, then SAC groups (their columns differ).
pub fn diagnostics_rows(
    store: &Store,
    sweep: &str,
    jobs: &[JobRow],
    dims: &[String],
) -> Result<(Vec<DiagnosticsRow>, Vec<DiagnosticsRow>), StoreError> {
    let (mut ppo, mut sac) = (Vec::new(), Vec::new());
    for g in group(jobs, dims) {
        let runs = g
            .jobs
            .iter()
            .filter(|j| j.summary.is_some())
            .map(|j| store.updates(&j.key))
            .collect::<Result<Vec<_>, _>>()?;
        let Some(summary) = group_diagnostics(&runs, TAIL) else {
            continue;
        };
        let row = DiagnosticsRow {
            sweep: sweep.to_string(),
            group: g.label.clone(),
            runs: summary.runs,
            updates_per_run: summary.records_per_run,
            means: summary
                .means
                .iter()
                .map(|(name, value)| {
                    let value = significant(*value, 3);
                    let cell = if value.is_finite() {
                        Value::from(value)
                    } else {
                        Value::Null
                    };
                    (name.to_string(), cell)
                })
                .collect(),
        };
        match summary.learner {
            Learner::Ppo => ppo.push(row),
            Learner::Sac => sac.push(row),
        }
    }
    Ok((ppo, sac))
}

/// `rows` as JSON objects, for a renderer.
pub fn objects<T: Serialize>(rows: &[T]) -> Vec<Value> {
    rows.iter()
        .map(|row| serde_json::to_value(row).expect("report rows serialise"))
        .collect()
}

/// The columns of `row`'s table, in field order (a flattened map's entries in its
/// order): the names every renderer shows.
pub fn columns<T: Serialize>(row: &T) -> Vec<String> {
    let mut names = Vec::new();
    row.serialize(FieldNames(&mut names))
        .expect("report rows are structs and maps");
    names
}

/// The columns of a table of `T` rows, even an empty one.
pub fn header<T: Serialize + Default>() -> Vec<String> {
    columns(&T::default())
}

/// A serializer that records the field names of a struct (or the keys of a map), in
/// order, and nothing else.
struct FieldNames<'a>(&'a mut Vec<String>);

/// The one error [`FieldNames`] has: the row was not a struct or a map.
#[derive(Debug)]
struct NotARow(String);

impl std::fmt::Display for NotARow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NotARow {}

/// What every kind of value but a struct or a map gets.
fn not_a_row() -> NotARow {
    NotARow("a report row is a struct or a map".into())
}

impl ser::Error for NotARow {
    fn custom<T: std::fmt::Display>(message: T) -> Self {
        NotARow(message.to_string())
    }
}

macro_rules! not_a_row {
    ($($method:ident($($arg:ty),*)),* $(,)?) => {$(
        fn $method(self, $(_: $arg),*) -> Result<(), NotARow> {
            Err(not_a_row())
        }
    )*};
}

impl<'a> ser::Serializer for FieldNames<'a> {
    type Ok = ();
    type Error = NotARow;
    type SerializeSeq = Impossible<(), NotARow>;
    type SerializeTuple = Impossible<(), NotARow>;
    type SerializeTupleStruct = Impossible<(), NotARow>;
    type SerializeTupleVariant = Impossible<(), NotARow>;
    type SerializeMap = FieldNames<'a>;
    type SerializeStruct = FieldNames<'a>;
    type SerializeStructVariant = Impossible<(), NotARow>;

    not_a_row!(
        serialize_bool(bool),
        serialize_i8(i8),
        serialize_i16(i16),
        serialize_i32(i32),
        serialize_i64(i64),
        serialize_u8(u8),
        serialize_u16(u16),
        serialize_u32(u32),
        serialize_u64(u64),
        serialize_f32(f32),
        serialize_f64(f64),
        serialize_char(char),
        serialize_str(&str),
        serialize_bytes(&[u8]),
        serialize_none(),
        serialize_unit(),
        serialize_unit_struct(&'static str),
        serialize_unit_variant(&'static str, u32, &'static str),
    );

    fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<(), NotARow> {
        Err(not_a_row())
    }

    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        value: &T,
    ) -> Result<(), NotARow> {
        value.serialize(self)
    }

    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<(), NotARow> {
        Err(not_a_row())
    }

    fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, NotARow> {
        Err(not_a_row())
    }

    fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, NotARow> {
        Err(not_a_row())
    }

    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, NotARow> {
        Err(not_a_row())
    }

    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, NotARow> {
        Err(not_a_row())
    }

    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, NotARow> {
        Ok(self)
    }

    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self::SerializeStruct, NotARow> {
        Ok(self)
    }

    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, NotARow> {
        Err(not_a_row())
    }
}

impl SerializeStruct for FieldNames<'_> {
    type Ok = ();
    type Error = NotARow;

    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        name: &'static str,
        _: &T,
    ) -> Result<(), NotARow> {
        self.0.push(name.to_string());
        Ok(())
    }

    fn end(self) -> Result<(), NotARow> {
        Ok(())
    }
}

impl SerializeMap for FieldNames<'_> {
    type Ok = ();
    type Error = NotARow;

    fn serialize_key<T: ?Sized + Serialize>(&mut self, key: &T) -> Result<(), NotARow> {
        match serde_json::to_value(key) {
            Ok(Value::String(name)) => {
                self.0.push(name);
                Ok(())
            }
            _ => Err(NotARow("a report row's keys are strings".into())),
        }
    }

    fn serialize_value<T: ?Sized + Serialize>(&mut self, _: &T) -> Result<(), NotARow> {
        Ok(())
    }

    fn end(self) -> Result<(), NotARow> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_follow_the_fields_and_flattened_entries_in_order() {
        let interval = Interval {
            estimate: 0.5,
            low: 0.25,
            high: 0.75,
        };
        let row = ImprovementRow {
            sweep: "s".into(),
            x: "a".into(),
            y: "b".into(),
            tasks: 2,
            p_x_greater_y: Cells::new(interval),
        };
        assert_eq!(
            columns(&row),
            [
                "sweep",
                "x",
                "y",
                "tasks",
                "p_x_greater_y",
                "p_x_greater_y_low",
                "p_x_greater_y_high"
            ]
        );
        let object = &objects(&[row])[0];
        assert_eq!(object["p_x_greater_y_low"], 0.25);
        assert_eq!(object["tasks"], 2);
    }
}
