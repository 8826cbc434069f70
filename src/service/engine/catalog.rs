//! What the engine knows by name: uploaded clips and class definitions,
//! written through to the store and checked against each other.

use super::builds::Stored;
use super::{Engine, ServiceResult};
use crate::graph::edit::{EditError, derive};
use crate::mocap::labels;
use crate::service::account::Account;
use crate::service::classes::{edit, params};
use crate::service::error::ServiceError;
use crate::service::upload;
pub use crate::service::upload::Upload;
use crate::store::{ClassDefinition, ClassRecord, ClipRecord, EditRecord};

impl Engine {
    /// Parses and stores an upload; a retried upload returns the stored
    /// clip with `false`. The skeleton an AMC names is read from the store
    /// before the parse takes a place on the pool, one of `account`'s
    /// caller's.
    pub async fn upload(
        &self,
        account: &Account,
        upload: Upload,
        bytes: Vec<u8>,
    ) -> ServiceResult<(ClipRecord, bool)> {
        let id = upload.id(&bytes);
        if let Some(existing) = self.store.clip(&id.hex()).await? {
            return Ok((existing, false));
        }
        let skeleton = match &upload.skeleton_id {
            None => None,
            Some(sid) => Some(self.store.clip_bytes(sid).await?.ok_or_else(|| {
                ServiceError::invalid("header.skeleton_id", format!("no uploaded skeleton {sid:?}"))
            })?),
        };
        let limits = self.limits;
        let (record, bytes) = self
            .pool
            .run(&account.caller, move || {
                let parsed = upload::parse(&upload, &bytes, skeleton.as_deref(), &limits)?;
                Ok((upload::record(&upload, id, bytes.len(), &parsed), bytes))
            })
            .await?;
        let created = self.store.put_clip(&record, bytes).await?;
        Ok((record, created))
    }

    pub async fn clip(&self, id: &str) -> ServiceResult<ClipRecord> {
        let found = self.store.clip(id).await?;
        found.ok_or_else(|| ServiceError::NotFound { what: "clip", name: id.to_string() })
    }

    pub async fn clips(&self, after: Option<&str>, limit: usize) -> ServiceResult<Vec<ClipRecord>> {
        Ok(self.store.clips(after, limit).await?)
    }

    pub async fn delete_clip(&self, id: &str) -> ServiceResult<()> {
        Ok(self.store.delete_clip(id).await?)
    }

    /// Stores a class definition after checking it against its clips: each
    /// is motion (not a skeleton), they fit the class's byte budget, each
    /// disabled behavior is a label of them, and no variant's edits leave
    /// nothing of the last build's graph (checked on the pool, in a place
    /// of `account`'s caller's).
    pub async fn put_class(
        &self,
        account: &Account,
        definition: ClassDefinition,
    ) -> ServiceResult<ClassRecord> {
        let probe = ClassRecord { definition, version: 0 };
        params(&probe).validate().map_err(crate::Error::from)?;
        let definition = probe.definition;
        self.check_clips(&definition).await?;
        self.check_variants(account, &definition).await?;
        let record = self.store.put_class(&definition).await?;
        self.classes.insert(record.definition.name.clone(), record.clone());
        Ok(record)
    }

    /// The definition's clips exist, are motion, fit `max_class_bytes`,
    /// and carry every behavior a variant disables.
    async fn check_clips(&self, definition: &ClassDefinition) -> ServiceResult<()> {
        let mut names: Vec<String> = Vec::new();
        let mut class_bytes = 0u64;
        for (i, c) in definition.clips.iter().enumerate() {
            let field = || format!("class.clips[{i}].clip_id");
            let clip = self.store.clip(&c.clip_id).await?.ok_or_else(|| {
                ServiceError::invalid(field(), format!("no uploaded clip {:?}", c.clip_id))
            })?;
            if !clip.format.is_motion() {
                return Err(ServiceError::invalid(field(), "is a skeleton, not motion"));
            }
            class_bytes += clip.size_bytes;
            crate::LimitExceeded::check(
                "max_class_bytes",
                "the class's clip bytes",
                class_bytes as f64,
                self.max_class_bytes as f64,
            )?;
            names.extend(clip.labels);
            // The record's ranges parsed when the clip was uploaded.
            let ranges = labels::parse(clip.label_ranges.as_bytes(), usize::MAX, &self.limits)
                .unwrap_or_default();
            names.extend(ranges.names().into_iter().map(str::to_string));
            names.extend(c.labels.iter().cloned());
        }
        for (i, v) in definition.variants.iter().enumerate() {
            for (j, e) in v.edits.iter().enumerate() {
                if let EditRecord::DisableBehavior(b) = e
                    && !names.contains(b)
                {
                    return Err(ServiceError::invalid(
                        format!("class.variants[{i}].edits[{j}].disable_behavior"),
                        format!("no clip of the class is labelled {b:?}"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Refuses a variant whose edits leave nothing of the graph, when the
    /// class's last build already shows it: the definition keeps that
    /// build's clips and settings, so its base graph would be the same.
    /// Other variants are checked when the class is built.
    async fn check_variants(
        &self,
        account: &Account,
        definition: &ClassDefinition,
    ) -> ServiceResult<()> {
        let Ok(current) = self.class(&definition.name).await else { return Ok(()) };
        let same_base = current.definition.clips == definition.clips
            && current.definition.build == definition.build;
        if !same_base {
            return Ok(());
        }
        let Stored::Built(built) = self.built_for(account, &current).await? else { return Ok(()) };
        let definition = definition.clone();
        self.pool
            .run(&account.caller, move || {
                let base = &built.graphs[0].graph;
                for (i, variant) in definition.variants.iter().enumerate() {
                    let name = format!("{}/{}", definition.name, variant.name);
                    let edits: Vec<_> = variant.edits.iter().map(edit).collect();
                    if let Err(e @ EditError::Emptied { .. }) = derive(base, &name, &edits) {
                        let field = format!("class.variants[{i}].edits");
                        return Err(ServiceError::invalid(field, e.to_string()));
                    }
                }
                Ok(())
            })
            .await
    }

    /// The class's current record: from memory when this replica alone
    /// writes the store, else from the store, so that a change another
    /// replica acknowledged is seen at once.
    pub async fn class(&self, name: &str) -> ServiceResult<ClassRecord> {
        let not_found = || ServiceError::NotFound { what: "class", name: name.to_string() };
        if !self.shared {
            return self.classes.get(name).map(|r| r.clone()).ok_or_else(not_found);
        }
        match self.store.class(name).await? {
            Some(record) => {
                self.classes.insert(name.to_string(), record.clone());
                Ok(record)
            }
            None => Err(not_found()),
        }
    }

    /// Every class, by name (from the store, when it is shared).
    pub async fn classes(&self) -> ServiceResult<Vec<ClassRecord>> {
        if self.shared {
            return Ok(self.store.classes().await?);
        }
        let mut all: Vec<ClassRecord> = self.classes.iter().map(|r| r.clone()).collect();
        all.sort_by(|a, b| a.definition.name.cmp(&b.definition.name));
        Ok(all)
    }

    /// The version of `name` whose graph is in memory, 0 if none.
    pub fn built_version(&self, name: &str) -> u64 {
        self.built.get(name).map_or(0, |b| b.version)
    }
}
