//! Reading a recording back with rerun's own decoder: which entities it holds, what was logged
//! to each, how often. `nekton view` checks what it wrote with it; tests assert on it.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use anyhow::{Context as _, anyhow};
use re_log_encoding::DecoderApp;
use re_sdk::log::{Chunk, LogMsg};

use crate::load::bad_input;

/// What was logged to one entity.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EntityContents {
    /// Rows logged on a timeline (one per `log` call).
    pub rows: usize,
    /// Rows logged as static (timeless).
    pub static_rows: usize,
    /// The archetypes logged to it, short names (`Points3D`, `Scalars`, …).
    pub archetypes: BTreeSet<String>,
}

/// A recording's contents, by entity path (`/run/world/auv0/body`), sorted.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecordingContents {
    /// The application id of its recording.
    pub application_id: Option<String>,
    /// Every entity with data, but rerun's own (`/__properties`, …).
    pub entities: BTreeMap<String, EntityContents>,
    /// The timelines the data is indexed by.
    pub timelines: BTreeSet<String>,
}

impl RecordingContents {
    /// The entity at `path`, if it has data.
    pub fn entity(&self, path: &str) -> Option<&EntityContents> {
        self.entities.get(path)
    }
}

/// Decodes the recording at `path` (bad input if it is not a readable .rrd).
pub fn inspect(path: &Path) -> nekton_pipeline::Result<RecordingContents> {
    Ok(read_contents(path)?)
}

fn read_contents(path: &Path) -> anyhow::Result<RecordingContents> {
    let file = File::open(path).map_err(|e| bad_input(anyhow!("{}: {e}", path.display())))?;
    let mut contents = RecordingContents::default();
    for msg in DecoderApp::decode_lazy(BufReader::new(file)) {
        let msg =
            msg.map_err(|e| bad_input(anyhow!("{}: not a rerun recording: {e}", path.display())))?;
        match msg {
            LogMsg::SetStoreInfo(info) => {
                if info.info.store_id.is_recording() {
                    contents.application_id = Some(info.info.application_id().to_string());
                }
            }
            LogMsg::ArrowMsg(store, arrow) => {
                if !store.is_recording() {
                    continue;
                }
                let chunk = Chunk::from_arrow_msg(&arrow)
                    .with_context(|| format!("{}: a chunk that does not decode", path.display()))
                    .map_err(bad_input)?;
                add_chunk(&mut contents, &chunk);
            }
            LogMsg::BlueprintActivationCommand(_) => {}
        }
    }
    if contents.application_id.is_none() {
        return Err(bad_input(anyhow!(
            "{}: no recording in the file",
            path.display()
        )));
    }
    Ok(contents)
}

fn add_chunk(contents: &mut RecordingContents, chunk: &Chunk) {
    let entity = chunk.entity_path().to_string();
    if entity.starts_with("/__") {
        return;
    }
    contents
        .timelines
        .extend(chunk.timelines().keys().map(ToString::to_string));
    let e = contents.entities.entry(entity).or_default();
    if chunk.is_static() {
        e.static_rows += chunk.num_rows();
    } else {
        e.rows += chunk.num_rows();
    }
    e.archetypes.extend(
        chunk
            .component_descriptors()
            .filter_map(|d| d.archetype.as_ref().map(|a| a.short_name().to_owned())),
    );
}
