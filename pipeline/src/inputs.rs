//! The bundle as the pipeline sees it: every episode as a unit of work with its input fingerprint,
//! file-level failures as rejects, per-file hashes, and the lazily loaded scenes.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

use cofls_bundle::layout::scene_name;
use cofls_bundle::meta::{BundleMeta, Dataset};
use cofls_bundle::navmesh::read_navmesh;
use cofls_bundle::semantic::read_semantics;
use cofls_bundle::subinstr::{read_fgr2r, read_landmark_rxr, AnnotatedPath, SubinstructionFile};
use cofls_bundle::vlnce::{read_episode_file, read_gt_file, EpisodeRecord, GtEntry, GtFile};
use cofls_bundle::{BundleError, BundleLayout, ReasonCode};
use cofls_manifests::{CanonicalHasher, Digest, FileDigest};
use cofls_schemas::RejectRow;
use cofls_stages::expand::SceneInfo;
use cofls_stages::navindex::NavIndex;
use rayon::prelude::*;

use crate::error::PipelineError;
use crate::store::StatCache;

/// Size of the XZ buckets of navmesh indices.
const NAV_BUCKET_M: f64 = 1.0;

/// The sources of one split.
pub struct SplitSources {
    pub gt: Result<GtFile, BundleError>,
    pub subinstructions: Result<SubinstructionFile, BundleError>,
    /// Paths relative to the bundle root, for messages.
    pub gt_rel: String,
    pub subinstructions_rel: String,
}

/// One episode to build (or to reject).
pub struct EpisodeUnit {
    pub split: String,
    pub episode_id: String,
    pub scene: String,
    /// The parsed entry, or why the entry could not be read.
    pub record: Result<Arc<EpisodeRecord>, String>,
    pub fingerprint: Digest,
}

impl EpisodeUnit {
    pub fn replay_rel(&self) -> String {
        format!("replay/{}/{}.parquet", self.split, self.episode_id)
    }
}

pub struct BundleIndex {
    pub layout: BundleLayout,
    pub meta: BundleMeta,
    pub splits: BTreeMap<String, SplitSources>,
    /// Sorted by (split, scene, episode id in natural order).
    pub units: Vec<EpisodeUnit>,
    /// Rejects that belong to no episode (an unreadable episode file, an entry without an id).
    pub file_rejects: Vec<RejectRow>,
    /// BLAKE3 of every file of the bundle.
    pub files: BTreeMap<String, FileDigest>,
}

/// Natural order of episode ids: numeric ids by value, before other ids in byte order.
pub fn id_order(a: &str, b: &str) -> std::cmp::Ordering {
    match (a.parse::<u64>(), b.parse::<u64>()) {
        (Ok(x), Ok(y)) => x.cmp(&y),
        (Ok(_), Err(_)) => std::cmp::Ordering::Less,
        (Err(_), Ok(_)) => std::cmp::Ordering::Greater,
        _ => a.cmp(b),
    }
}

impl SplitSources {
    pub fn annotation(&self, dataset: Dataset, ep: &EpisodeRecord) -> Option<&Result<AnnotatedPath, String>> {
        let key = match dataset {
            Dataset::R2r => &ep.trajectory_id,
            Dataset::Rxr => ep.instruction_id.as_ref()?,
        };
        self.subinstructions.as_ref().ok()?.get(key)
    }

    pub fn gt_entry(&self, id: &str) -> Option<&Result<GtEntry, String>> {
        self.gt.as_ref().ok()?.get(id)
    }
}

fn file_reject(split: &str, e: &BundleError, rel: &str) -> RejectRow {
    RejectRow {
        stage: "ingest".to_string(),
        split: split.to_string(),
        episode_id: None,
        frame_idx: None,
        candidate: None,
        reason: e.reason.as_str().to_string(),
        message: e.message.clone(),
        file: Some(rel.to_string()),
    }
}

impl BundleIndex {
    /// Reads the bundle's metadata and annotation files and fingerprints every episode.
    pub fn open(root: &Path, cache: &StatCache) -> Result<Self, PipelineError> {
        let layout = BundleLayout::new(root);
        if !root.is_dir() {
            return Err(PipelineError::io("the bundle directory does not exist", root));
        }
        let meta = layout.read_meta()?;
        let files = hash_all_files(&layout, cache)?;
        let digest_of = |rel: &str| files.get(rel).and_then(|f| Digest::from_hex(&f.blake3));
        let meta_hash = digest_of("bundle.json").unwrap_or_default();
        let split_names = layout.splits().map_err(|e| PipelineError::io_err(e, "cannot list episode files", &root.join("episodes")))?;
        let mut splits = BTreeMap::new();
        let mut units = Vec::new();
        let mut file_rejects = Vec::new();
        for split in split_names {
            let ep_rel = format!("episodes/{split}.json.gz");
            let sources = read_split_sources(&layout, meta.dataset, &split);
            match read_episode_file(&layout.episodes(&split)) {
                Err(e) => file_rejects.push(file_reject(&split, &e, &ep_rel)),
                Ok(file) => {
                    for bad in file.bad_entries {
                        match bad.episode_id {
                            Some(id) => units.push(EpisodeUnit {
                                split: split.clone(),
                                episode_id: id,
                                scene: String::new(),
                                record: Err(format!("entry {} of the episode file: {}", bad.index, bad.message)),
                                fingerprint: CanonicalHasher::new("cofls/bad-entry").str(&bad.message).finish(),
                            }),
                            None => file_rejects.push(file_reject(
                                &split,
                                &BundleError::new(
                                    ReasonCode::EpisodesFileUnreadable,
                                    format!("entry {} has no usable episode_id: {}", bad.index, bad.message),
                                    &ep_rel,
                                ),
                                &ep_rel,
                            )),
                        }
                    }
                    for ep in file.episodes {
                        let scene = scene_name(&ep.scene_id);
                        let fingerprint = episode_fingerprint(&meta_hash, &split, &scene, &ep, &sources, meta.dataset, &digest_of);
                        units.push(EpisodeUnit {
                            split: split.clone(),
                            episode_id: ep.episode_id.clone(),
                            scene,
                            record: Ok(Arc::new(ep)),
                            fingerprint,
                        });
                    }
                }
            }
            splits.insert(split, sources);
        }
        units.sort_by(|a, b| a.split.cmp(&b.split).then(a.scene.cmp(&b.scene)).then(id_order(&a.episode_id, &b.episode_id)));
        dedup_ids(&mut units, &mut file_rejects);
        Ok(Self { layout, meta, splits, units, file_rejects, files })
    }
}

/// Two entries with the same id in one split cannot both be built: keep the first, reject the rest.
fn dedup_ids(units: &mut Vec<EpisodeUnit>, rejects: &mut Vec<RejectRow>) {
    let mut seen = std::collections::BTreeSet::new();
    units.retain(|u| {
        let fresh = seen.insert((u.split.clone(), u.episode_id.clone()));
        if !fresh {
            rejects.push(RejectRow {
                stage: "ingest".into(),
                split: u.split.clone(),
                episode_id: Some(u.episode_id.clone()),
                frame_idx: None,
                candidate: None,
                reason: ReasonCode::EpisodesFileUnreadable.as_str().into(),
                message: "duplicate episode_id in the episode file (the first entry is built)".into(),
                file: Some(format!("episodes/{}.json.gz", u.split)),
            });
        }
        fresh
    });
}

fn read_split_sources(layout: &BundleLayout, dataset: Dataset, split: &str) -> SplitSources {
    let sub_path = layout.subinstructions(dataset, split);
    let subinstructions = match dataset {
        Dataset::R2r => read_fgr2r(&sub_path),
        Dataset::Rxr => read_landmark_rxr(&sub_path),
    };
    let rel = |p: &Path| p.strip_prefix(&layout.root).unwrap_or(p).to_string_lossy().into_owned();
    SplitSources {
        gt: read_gt_file(&layout.gt(split)),
        subinstructions,
        gt_rel: rel(&layout.gt(split)),
        subinstructions_rel: rel(&sub_path),
    }
}

/// Everything an episode's outputs depend on in the bundle: its entry, GT entry, annotation,
/// scene files and replay file (or, where one is unreadable, that file's hash and the error).
fn episode_fingerprint(
    meta_hash: &Digest,
    split: &str,
    scene: &str,
    ep: &EpisodeRecord,
    sources: &SplitSources,
    dataset: Dataset,
    digest_of: &dyn Fn(&str) -> Option<Digest>,
) -> Digest {
    let mut h = CanonicalHasher::new("cofls/episode-inputs/v1");
    h.digest(meta_hash).str(split).str(scene).digest(&ep.entry_hash);
    match sources.gt_entry(&ep.episode_id) {
        Some(Ok(g)) => h.str("gt").digest(&g.entry_hash),
        Some(Err(m)) => h.str("gt-bad").str(m),
        None => h.str("gt-file").digest(&digest_of(&sources.gt_rel).unwrap_or_default()),
    };
    match sources.annotation(dataset, ep) {
        Some(Ok(a)) => h.str("ann").digest(&a.entry_hash),
        Some(Err(m)) => h.str("ann-bad").str(m),
        None => h.str("ann-file").digest(&digest_of(&sources.subinstructions_rel).unwrap_or_default()),
    };
    for rel in [
        format!("scenes/{scene}/navmesh.obj"),
        format!("scenes/{scene}/semantic.json"),
        format!("replay/{split}/{}.parquet", ep.episode_id),
    ] {
        h.str(&rel).digest(&digest_of(&rel).unwrap_or_default());
    }
    h.finish()
}

fn hash_all_files(layout: &BundleLayout, cache: &StatCache) -> Result<BTreeMap<String, FileDigest>, PipelineError> {
    let rels = layout.all_files().map_err(|e| PipelineError::io_err(e, "cannot list the bundle", &layout.root))?;
    let hashed: Vec<(String, std::io::Result<(u64, Digest)>)> = rels
        .into_par_iter()
        .map(|rel| {
            let h = cache.hash_file(&layout.root.join(&rel));
            (rel, h)
        })
        .collect();
    let mut out = BTreeMap::new();
    for (rel, h) in hashed {
        let (bytes, d) = h.map_err(|e| PipelineError::io_err(e, "cannot read", &layout.root.join(&rel)))?;
        out.insert(rel, FileDigest { bytes, blake3: d.to_hex() });
    }
    Ok(out)
}

/// A loaded scene: semantics and navmesh index.
pub type SceneLoad = Result<Arc<SceneInfo>, BundleError>;

/// Scenes loaded on first use and shared by all workers.
#[derive(Default)]
pub struct SceneCache {
    scenes: Mutex<BTreeMap<String, Arc<std::sync::OnceLock<SceneLoad>>>>,
}

impl SceneCache {
    pub fn get(&self, layout: &BundleLayout, scene: &str) -> SceneLoad {
        let cell = {
            let Ok(mut map) = self.scenes.lock() else {
                return Err(BundleError::new(ReasonCode::SceneUnknown, "scene cache poisoned", layout.scene_dir(scene)));
            };
            map.entry(scene.to_string()).or_default().clone()
        };
        cell.get_or_init(|| load_scene(layout, scene)).clone()
    }
}

fn load_scene(layout: &BundleLayout, scene: &str) -> SceneLoad {
    let dir = layout.scene_dir(scene);
    if scene.is_empty() || !dir.is_dir() {
        return Err(BundleError::new(ReasonCode::SceneUnknown, format!("the bundle has no scene {scene:?}"), dir));
    }
    let mesh = read_navmesh(&layout.navmesh(scene))?;
    let sem = read_semantics(&layout.semantic(scene))?;
    Ok(Arc::new(SceneInfo::new(&sem, NavIndex::new(&mesh, NAV_BUCKET_M))))
}
