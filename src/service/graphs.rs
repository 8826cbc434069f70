//! `GraphService`: agent classes, their builds and their graphs.

use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};

use tokio::sync::mpsc;
use tonic::{Request, Response, Status};

use super::account::CallerId;
use super::capability;
use super::convert::{class_definition, named, required};
use super::describe;
use super::engine::Job;
use super::error::ServiceError;
use super::pb::graph_service_server::GraphService;
use super::pb::{self, build_graph_event::Event, validate_class_event::Event as Validation};
use super::server::EngineSlot;
use super::stream::{EventStream, channel, deadline, follow};
use super::validation;
use crate::control::Control;
use crate::validation::{Event as Heard, Skipped, picture};

pub struct Graphs {
    pub engine: EngineSlot,
}

#[tonic::async_trait]
impl GraphService for Graphs {
    async fn put_class(
        &self,
        request: Request<pb::PutClassRequest>,
    ) -> Result<Response<pb::AgentClass>, Status> {
        let caller = CallerId::of(&request);
        let request = request.into_inner();
        let definition = class_definition(required(&request.class, "class")?)?;
        let engine = self.engine.get()?;
        let record = engine.put_class(&engine.account(caller), definition).await?;
        let name = &record.definition.name;
        tracing::info!(class = %name, version = record.version, "class stored");
        Ok(Response::new(describe::class(&record, engine.built_version(name))))
    }

    async fn get_class(
        &self,
        request: Request<pb::GetClassRequest>,
    ) -> Result<Response<pb::AgentClass>, Status> {
        let name = request.into_inner().name;
        let record = self.engine.get()?.class(named(&name, "name")?).await?;
        Ok(Response::new(describe::class(&record, self.engine.get()?.built_version(&name))))
    }

    async fn list_classes(
        &self,
        _request: Request<pb::ListClassesRequest>,
    ) -> Result<Response<pb::ListClassesResponse>, Status> {
        let engine = self.engine.get()?;
        let classes = engine
            .classes()
            .await?
            .iter()
            .map(|r| describe::class(r, engine.built_version(&r.definition.name)))
            .collect();
        Ok(Response::new(pb::ListClassesResponse { classes }))
    }

    type BuildGraphStream = EventStream<pb::BuildGraphEvent>;

    async fn build_graph(
        &self,
        request: Request<pb::BuildGraphRequest>,
    ) -> Result<Response<Self::BuildGraphStream>, Status> {
        let deadline = deadline(request.metadata());
        let caller = CallerId::of(&request);
        let pb::BuildGraphRequest { class_name: name, full } = request.into_inner();
        named(&name, "class_name")?;
        let engine = self.engine.get()?;
        let job = engine.build(&engine.account(caller), &name, full).await?;
        let class_version = engine.class(&name).await?.version;
        let (tx, events) = channel();
        tokio::spawn(async move {
            let built = match job {
                Job::Ready(built) => Ok(built),
                Job::Running(ticket) => {
                    let progress = |p| pb::BuildGraphEvent { event: Some(Event::Progress(p)) };
                    follow(ticket, &tx, progress, deadline).await
                }
            };
            let message = built.map(|b| pb::BuildGraphEvent {
                event: Some(Event::Graph(describe::graph(&b, class_version))),
            });
            if let Err(e) = &message {
                tracing::info!(class = %name, error = %e, "build ended");
            }
            let _ = tx.send(message.map_err(Status::from)).await;
        });
        Ok(Response::new(events))
    }

    type ValidateClassStream = EventStream<pb::ValidateClassEvent>;

    async fn validate_class(
        &self,
        request: Request<pb::ValidateClassRequest>,
    ) -> Result<Response<Self::ValidateClassStream>, Status> {
        let deadline = deadline(request.metadata());
        let caller = CallerId::of(&request);
        let request = request.into_inner();
        let name = named(&request.class_name, "class_name")?.to_string();
        named(&request.behavior, "behavior")?;
        let engine = self.engine.get()?;
        let account = engine.account(caller);
        let record = engine.class(&name).await?;
        let params = validation::params(&record, &request, engine.map_limits())?;
        // Admitted before the stream opens, so a full pool is refused at once.
        let admission = engine.pool().admit(&account.caller)?;
        let (tx, events) = channel();
        // Every fold's maps, within the one budget.
        let control = Control::new().with_budget(account.budget.clone());
        let control = match deadline {
            Some(d) => control.with_deadline(d),
            None => control,
        };
        let fold = Arc::new(AtomicU32::new(0));
        let folds = Arc::new(AtomicU32::new(0));
        let control = {
            let (tx, cancel, fold, folds) =
                (tx.clone(), control.clone(), Arc::clone(&fold), Arc::clone(&folds));
            control.with_progress(move |p| {
                let progress = pb::Progress { phase: p.phase.name().into(), fraction: p.fraction };
                let event = Validation::Progress(pb::ValidationProgress {
                    fold: fold.load(Ordering::Relaxed),
                    folds: folds.load(Ordering::Relaxed),
                    progress: Some(progress),
                });
                // Progress may be dropped when the client reads slowly; a
                // client that has gone stops the work.
                let _ = tx.try_send(Ok(pb::ValidateClassEvent { event: Some(event) }));
                if tx.is_closed() {
                    cancel.cancel();
                }
            })
        };
        let ids: Vec<String> = record.definition.clips.iter().map(|c| c.clip_id.clone()).collect();
        let on_event = heard(tx.clone(), control.clone(), ids.clone(), &request, fold, folds);
        tokio::spawn(async move {
            let report = engine.validate(admission, record, params, control, on_event).await;
            let report = report.map_err(|e| engine.refusal(&account, e));
            let message = report.map(|r| pb::ValidateClassEvent {
                event: Some(Validation::Summary(pb::ValidationSummary {
                    folds: r.folds as u32,
                    clips_validated: r.clips.len() as u64,
                    overall: Some(describe::validation_figures(&r.map, &r.grassfire)),
                    skipped: r.skipped.iter().map(|s| skipped(&ids, s)).collect(),
                })),
            });
            if let Err(e) = &message {
                tracing::info!(class = %name, error = %e, "validation ended");
            }
            let _ = tx.send(message.map_err(Status::from)).await;
        });
        Ok(Response::new(events))
    }

    async fn get_graph(
        &self,
        request: Request<pb::GetGraphRequest>,
    ) -> Result<Response<pb::Graph>, Status> {
        let caller = CallerId::of(&request);
        let request = request.into_inner();
        let name = request.class_name;
        if request.capability_png && !request.capability {
            return Err(ServiceError::invalid(
                "capability_png",
                "asks for the sheet of a report not asked for: set capability too",
            )
            .into());
        }
        let engine = self.engine.get()?;
        // One budget for every graph's report.
        let account = engine.account(caller);
        let built = engine.latest_built(&account, named(&name, "class_name")?).await?;
        let mut answer = describe::graph(&built, engine.class(&name).await?.version);
        if request.capability {
            for (index, summary) in answer.graphs.iter_mut().enumerate() {
                let png = request.capability_png;
                let report = capability::report(&engine, &account, &built, index, png);
                summary.capability = Some(report.await?);
            }
        }
        Ok(Response::new(answer))
    }
}

/// What a validation's worker does with each thing it hears: folds as
/// progress, each clip's result (with its picture, if asked for) or the
/// reason it was skipped, sent in order. A client that has gone stops
/// the work.
fn heard(
    tx: mpsc::Sender<Result<pb::ValidateClassEvent, Status>>,
    control: Control,
    ids: Vec<String>,
    request: &pb::ValidateClassRequest,
    fold: Arc<AtomicU32>,
    folds: Arc<AtomicU32>,
) -> impl FnMut(Heard<'_>) + Send + 'static {
    let (behavior, png) = (request.behavior.clone(), request.png);
    move |heard| {
        let event = match heard {
            Heard::Fold { fold: f, folds: n, .. } => {
                fold.store(f as u32, Ordering::Relaxed);
                folds.store(n as u32, Ordering::Relaxed);
                Validation::Progress(pb::ValidationProgress {
                    fold: f as u32,
                    folds: n as u32,
                    progress: None,
                })
            }
            Heard::Validated(result) => {
                let summary = result.summary();
                let mut bytes = Vec::new();
                if png && let Err(e) = picture::render(result, &behavior, "exact", &mut bytes) {
                    tracing::warn!(clip = %result.clip, error = %e, "validation picture failed");
                    bytes.clear();
                }
                Validation::Clip(pb::ClipValidation {
                    clip_id: ids.get(result.index).cloned().unwrap_or_default(),
                    clip: result.clip.clone(),
                    fold: result.fold as u32,
                    figures: Some(describe::validation_figures(&summary.map, &summary.grassfire)),
                    png: bytes,
                })
            }
            Heard::Skipped(s) => Validation::Skipped(skipped(&ids, s)),
        };
        if tx.blocking_send(Ok(pb::ValidateClassEvent { event: Some(event) })).is_err() {
            control.cancel();
        }
    }
}

fn skipped(ids: &[String], s: &Skipped) -> pb::SkippedClip {
    pb::SkippedClip {
        clip_id: ids.get(s.index).cloned().unwrap_or_default(),
        clip: s.clip.clone(),
        reason: s.reason.clone(),
    }
}
