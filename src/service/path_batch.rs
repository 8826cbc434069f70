//! A path-cost batch in either of its wire forms, checked into one list of
//! queries, and its answers written back in the form it came in. Rows
//! (`queries`) name a model each; columns (`columns`) are one packed array
//! per coordinate for one model, which a numpy client writes as the
//! arrays' bytes. Errors name the field as the client spelled it:
//! `queries[3].start.x_m`, or `columns.start_x_m[3]` and a column whose
//! length differs from `columns.start_x_m`'s. A row may start from a DIS
//! entity instead of a pose; it is read before the batch is checked, and
//! its query carries the entity's pose and motion.

use super::convert::{Element, model, point, pose, required};
use super::engine::ModelRef;
use super::entities::Resolved;
use super::error::{Places, ServiceError, ServiceResult};
use super::pb;
use crate::costmap::motion::MotionState;
use crate::graph::GroundPose;

/// One query, checked: its model (an index into [`PathBatch::models`]),
/// start pose and target, and for a query from an entity, the entity's
/// motion, which conditions its map.
#[derive(Debug, Clone, Copy)]
pub struct PathQuery {
    pub model: usize,
    pub start: GroundPose,
    pub target: (f64, f64),
    pub motion: Option<MotionState>,
}

/// A batch's queries, checked, and the form its answers go back in.
#[derive(Debug)]
pub struct PathBatch<'a> {
    /// The distinct models the queries name, first use first.
    pub models: Vec<ModelRef>,
    pub queries: Vec<PathQuery>,
    form: Form<'a>,
}

#[derive(Debug)]
enum Form<'a> {
    /// The rows, for their ids.
    Rows(&'a [pb::PathCostQuery]),
    /// The columns' ids, empty when the client sent none.
    Columns(&'a [u64]),
}

/// The columns of one coordinate each, with their field names.
const COLUMNS: [&str; 5] =
    ["start_x_m", "start_y_m", "start_heading_rad", "target_x_m", "target_y_m"];

impl<'a> PathBatch<'a> {
    /// Checks `batch`: every model named, every coordinate finite, and for
    /// columns, every column as long as the first. `entities` holds, per
    /// row, the entity it starts from, if it names one (see
    /// [`super::queries`]); rows without one need a model and a start.
    pub fn parse(
        batch: &'a pb::PathCostBatch,
        entities: &[Option<Resolved>],
    ) -> ServiceResult<Self> {
        match &batch.columns {
            None => Self::rows(&batch.queries, entities),
            Some(_) if !batch.queries.is_empty() => Err(ServiceError::invalid(
                "columns",
                "send the queries as rows (queries) or as columns, not both",
            )),
            Some(columns) => Self::columns(columns),
        }
    }

    fn rows(rows: &'a [pb::PathCostQuery], entities: &[Option<Resolved>]) -> ServiceResult<Self> {
        let mut models: Vec<ModelRef> = Vec::new();
        let mut index_of = |found: ModelRef| match models.iter().position(|m| *m == found) {
            Some(i) => i,
            None => {
                models.push(found);
                models.len() - 1
            }
        };
        let mut queries = Vec::with_capacity(rows.len());
        for (index, q) in rows.iter().enumerate() {
            let at = |field| Element { list: "queries", index, field };
            let target = point(q.target.as_ref(), at("target"))?;
            let query = match entities.get(index).and_then(Option::as_ref) {
                Some(entity) => PathQuery {
                    model: index_of(entity.model.clone()),
                    start: entity.pose,
                    target,
                    motion: Some(entity.motion),
                },
                None => PathQuery {
                    model: index_of(model(required(&q.model, at("model"))?, at("model"))?),
                    start: pose(q.start.as_ref(), at("start"))?,
                    target,
                    motion: None,
                },
            };
            queries.push(query);
        }
        Ok(Self { models, queries, form: Form::Rows(rows) })
    }

    fn columns(c: &'a pb::PathCostColumns) -> ServiceResult<Self> {
        let model = model(required(&c.model, "columns.model")?, "columns.model")?;
        let values =
            [&c.start_x_m, &c.start_y_m, &c.start_heading_rad, &c.target_x_m, &c.target_y_m];
        let n = c.start_x_m.len();
        let lengths = COLUMNS.iter().zip(values).map(|(name, v)| (*name, v.len()));
        let ids = (!c.ids.is_empty()).then_some(("ids", c.ids.len()));
        if let Some((name, len)) = lengths.chain(ids).find(|(_, len)| *len != n) {
            return Err(ServiceError::invalid(
                format!("columns.{name}"),
                format!(
                    "has {len} values where columns.start_x_m has {n}: every column needs one per query"
                ),
            ));
        }
        for (name, column) in COLUMNS.iter().zip(values) {
            if let Some(i) = column.iter().position(|v| !v.is_finite()) {
                return Err(ServiceError::invalid(
                    format!("columns.{name}[{i}]"),
                    format!("{} is not finite", column[i]),
                ));
            }
        }
        let queries = (0..n)
            .map(|i| PathQuery {
                model: 0,
                start: GroundPose::new(c.start_x_m[i], c.start_y_m[i], c.start_heading_rad[i]),
                target: (c.target_x_m[i], c.target_y_m[i]),
                motion: None,
            })
            .collect();
        Ok(Self { models: vec![model], queries, form: Form::Columns(&c.ids) })
    }

    /// The field an error about query `index`'s start names:
    /// `queries[3].start`, or `columns[3].start` for its three columns.
    pub fn start_field(&self, index: usize) -> String {
        match self.form {
            Form::Rows(rows) => {
                let from_entity = rows.get(index).is_some_and(|q| !q.start_entity.is_empty());
                let field = if from_entity { "start_entity" } else { "start" };
                Element { list: "queries", index, field }.to_string()
            }
            Form::Columns(_) => format!("columns[{index}].start"),
        }
    }

    /// `e`, an error of the map query `index` asks, naming that query's
    /// fields: its model's behavior, its entity for the motion it gave,
    /// and the batch's options.
    pub fn placed(&self, index: usize, e: ServiceError) -> ServiceError {
        let behavior = match self.form {
            Form::Rows(_) => {
                Element { list: "queries", index, field: "model.behavior" }.to_string()
            }
            Form::Columns(_) => "columns.model.behavior".to_string(),
        };
        let from_entity = self.queries.get(index).is_some_and(|q| q.motion.is_some());
        let current = if from_entity { self.start_field(index) } else { "options.current".into() };
        e.placed(&Places { behavior: &behavior, current: &current, options: "options" })
    }

    /// The answers, one per query in order (`None`: unreachable), in the
    /// batch's form.
    pub fn answers(&self, seconds: &[Option<f64>]) -> pb::PathCostAnswers {
        debug_assert_eq!(seconds.len(), self.queries.len());
        match &self.form {
            Form::Rows(rows) => pb::PathCostAnswers {
                answers: rows
                    .iter()
                    .zip(seconds)
                    .map(|(q, s)| pb::PathCostAnswer {
                        id: q.id,
                        seconds: s.unwrap_or(0.0),
                        reachable: s.is_some(),
                    })
                    .collect(),
                columns: None,
                entities: Vec::new(),
            },
            Form::Columns(ids) => pb::PathCostAnswers {
                answers: Vec::new(),
                columns: Some(pb::PathCostAnswerColumns {
                    ids: ids.to_vec(),
                    seconds: seconds.iter().map(|s| s.unwrap_or(0.0)).collect(),
                    reachable: seconds.iter().map(Option::is_some).collect(),
                }),
                entities: Vec::new(),
            },
        }
    }
}
