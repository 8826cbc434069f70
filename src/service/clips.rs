//! `ClipService`: uploads in, clip records out.

use std::time::Duration;

use tonic::{Request, Response, Status, Streaming};

use super::account::CallerId;
use super::convert;
use super::describe;
use super::error::ServiceError;
use super::pb::clip_service_server::ClipService;
use super::pb::{self, upload_request::Part};
use super::server::EngineSlot;
use super::stream::{Inbound, StreamLimits, deadline};
use crate::mocap::Limits;

pub struct Clips {
    pub engine: EngineSlot,
    /// Largest upload, bytes.
    pub max_upload_bytes: u64,
    /// How an upload's messages are read (no rate limit: chunks are not
    /// work, and the byte limit bounds them).
    pub stream: StreamLimits,
    /// Longest an upload may take from its first message to its last.
    pub upload_timeout: Duration,
}

impl Clips {
    /// The header, then the chunks, joined once: one copy of the upload,
    /// into a buffer of exactly its size.
    async fn receive(
        &self,
        mut stream: Inbound<pb::UploadRequest>,
    ) -> Result<(pb::UploadHeader, Vec<u8>), Status> {
        let header = match stream.next().await? {
            Some(pb::UploadRequest { part: Some(Part::Header(h)) }) => h,
            _ => {
                return Err(
                    ServiceError::invalid("header", "the first message is the header").into()
                );
            }
        };
        let (mut chunks, mut size) = (Vec::new(), 0u64);
        while let Some(message) = stream.next().await? {
            match message.part {
                Some(Part::Chunk(chunk)) => {
                    size += chunk.len() as u64;
                    if size > self.max_upload_bytes {
                        let limit = crate::LimitExceeded::new(
                            "max_upload_bytes",
                            "upload bytes",
                            size as f64,
                            self.max_upload_bytes as f64,
                        );
                        return Err(ServiceError::from(limit).into());
                    }
                    chunks.push(chunk);
                }
                _ => return Err(ServiceError::invalid("header", "sent twice").into()),
            }
        }
        Ok((header, chunks.concat()))
    }
}

const DEFAULT_PAGE: usize = 100;
const MAX_PAGE: usize = 1000;

#[tonic::async_trait]
impl ClipService for Clips {
    async fn upload(
        &self,
        request: Request<Streaming<pb::UploadRequest>>,
    ) -> Result<Response<pb::UploadResponse>, Status> {
        let deadline = deadline(request.metadata());
        let caller = CallerId::of(&request);
        let stream = Inbound::new(request.into_inner(), self.stream, deadline);
        let received = tokio::time::timeout(self.upload_timeout, self.receive(stream)).await;
        let (header, bytes) = received.map_err(|_| {
            ServiceError::TimedOut(format!(
                "the upload did not finish within {} s (the server's upload timeout)",
                self.upload_timeout.as_secs_f64()
            ))
        })??;
        let upload = convert::upload(&header, &Limits::default())?;
        let engine = self.engine.get()?;
        let (record, created) = engine.upload(&engine.account(caller), upload, bytes).await?;
        tracing::info!(id = %record.id, name = %record.name, created, "clip uploaded");
        Ok(Response::new(pb::UploadResponse { clip: Some(describe::clip(&record)), created }))
    }

    async fn get_clip(
        &self,
        request: Request<pb::GetClipRequest>,
    ) -> Result<Response<pb::Clip>, Status> {
        let record = self.engine.get()?.clip(&request.into_inner().id).await?;
        Ok(Response::new(describe::clip(&record)))
    }

    async fn list_clips(
        &self,
        request: Request<pb::ListClipsRequest>,
    ) -> Result<Response<pb::ListClipsResponse>, Status> {
        let request = request.into_inner();
        let size = match request.page_size as usize {
            0 => DEFAULT_PAGE,
            n => n.min(MAX_PAGE),
        };
        let after = (!request.page_token.is_empty()).then_some(request.page_token);
        let records = self.engine.get()?.clips(after.as_deref(), size + 1).await?;
        let more = records.len() > size;
        let clips: Vec<pb::Clip> = records.iter().take(size).map(describe::clip).collect();
        let next_page_token = if more {
            clips.last().map(|c| c.id.clone()).unwrap_or_default()
        } else {
            String::new()
        };
        Ok(Response::new(pb::ListClipsResponse { clips, next_page_token }))
    }

    async fn delete_clip(
        &self,
        request: Request<pb::DeleteClipRequest>,
    ) -> Result<Response<pb::DeleteClipResponse>, Status> {
        self.engine.get()?.delete_clip(&request.into_inner().id).await?;
        Ok(Response::new(pb::DeleteClipResponse {}))
    }
}
