//! The bundle as the pipeline sees it: every episode as a unit of work with its input fingerprint,
//! file-level failures as rejects, per-file hashes, and the lazily loaded scenes.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

use cofls_bundle::layout::scene_name;
use cofls_bundle::meta::{BundleMeta, Dataset};
use cofls_bundle::navmesh::read_navmesh;
use cofls_bundle::semantic::read_semantics;
use cofls_bundle::served::{read_served, ServedList};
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
    /// The served episodes, sorted by (split, scene, episode id in natural order).
    pub units: Vec<EpisodeUnit>,
    /// Rejects that belong to no episode (an unreadable episode file, an entry without an id).
    pub file_rejects: Vec<RejectRow>,
    /// Episodes of the episode files that the bundle's `served.json` does not serve.
    pub unserved: Vec<UnservedEpisode>,
    /// Files whose failure takes out a whole split (episode, GT or sub-instruction file).
    pub split_losses: Vec<InputLoss>,
    /// BLAKE3 of every file of the bundle.
    pub files: BTreeMap<String, FileDigest>,
}

/// An episode the bundle carries in its episode file but does not replay.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnservedEpisode {
    pub split: String,
    pub episode_id: String,
    /// The bundle's reason, or `None` when it did not examine the episode (e.g. beyond the
    /// generator's `--limit`).
    pub reason: Option<String>,
}

/// What an input file's failure takes out.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum LossScope {
    Split(String),
    Scene(String),
}

/// An input file whose failure takes out a whole split or scene.
#[derive(Debug, Clone, PartialEq)]
pub struct InputLoss {
    pub scope: LossScope,
    /// How many episodes it takes out; `None` when they cannot be counted (an unreadable
    /// episode file).
    pub episodes: Option<usize>,
    pub reason: ReasonCode,
    pub message: String,
    /// Relative to the bundle root.
    pub file: String,
}

impl std::fmt::Display for InputLoss {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = match &self.scope {
            LossScope::Split(s) => format!("split {s}"),
            LossScope::Scene(s) => format!("scene {s}"),
        };
        let count = match self.episodes {
            Some(n) => plural(n, "episode"),
            None => "all its episodes".to_string(),
        };
        write!(f, "{what} lost ({count}): {}: {}: {}", self.reason, self.message, self.file)
    }
}

/// `n thing` or `n things`.
pub fn plural(n: usize, thing: &str) -> String {
    if n == 1 {
        format!("1 {thing}")
    } else {
        format!("{n} {thing}s")
    }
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
    /// Reads the bundle's metadata and annotation files and fingerprints every served episode.
    /// Reads only: nothing is written, whatever fails.
    pub fn open(root: &Path, cache: &StatCache) -> Result<Self, PipelineError> {
        let layout = BundleLayout::new(root);
        if !root.exists() {
            return Err(PipelineError::io("the bundle directory does not exist", root));
        }
        if !root.is_dir() {
            return Err(PipelineError::io("the bundle is not a directory (give the directory that holds bundle.json)", root));
        }
        let meta = layout.read_meta()?;
        let served = read_served(&layout.served())?;
        let files = hash_all_files(&layout, cache)?;
        let digest_of = |rel: &str| files.get(rel).and_then(|f| Digest::from_hex(&f.blake3));
        let meta_hash = digest_of("bundle.json").unwrap_or_default();
        let split_names = layout.splits().map_err(|e| PipelineError::io_err(e, "cannot list episode files", &root.join("episodes")))?;
        let mut index = Self {
            layout: layout.clone(),
            meta,
            splits: BTreeMap::new(),
            units: Vec::new(),
            file_rejects: Vec::new(),
            unserved: Vec::new(),
            split_losses: Vec::new(),
            files: BTreeMap::new(),
        };
        for split in split_names {
            let ep_rel = format!("episodes/{split}.json.gz");
            let sources = read_split_sources(&layout, index.meta.dataset, &split);
            match read_episode_file(&layout.episodes(&split)) {
                Err(e) => {
                    index.split_losses.push(InputLoss {
                        scope: LossScope::Split(split.clone()),
                        episodes: None,
                        reason: e.reason,
                        message: e.message.clone(),
                        file: ep_rel.clone(),
                    });
                    index.file_rejects.push(file_reject(&split, &e, &ep_rel));
                }
                Ok(file) => {
                    let first = index.units.len();
                    for bad in file.bad_entries {
                        match bad.episode_id {
                            Some(id) if served.as_ref().is_none_or(|s| s.serves(&split, &id)) => index.units.push(EpisodeUnit {
                                split: split.clone(),
                                episode_id: id,
                                scene: String::new(),
                                record: Err(format!("entry {} of the episode file: {}", bad.index, bad.message)),
                                fingerprint: CanonicalHasher::new("cofls/bad-entry").str(&bad.message).finish(),
                            }),
                            Some(id) => index.unserved.push(unserved(served.as_ref(), &split, id)),
                            None => index.file_rejects.push(file_reject(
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
                        if !served.as_ref().is_none_or(|s| s.serves(&split, &ep.episode_id)) {
                            index.unserved.push(unserved(served.as_ref(), &split, ep.episode_id.clone()));
                            continue;
                        }
                        let scene = scene_name(&ep.scene_id);
                        let fingerprint = episode_fingerprint(&meta_hash, &split, &scene, &ep, &sources, index.meta.dataset, &digest_of);
                        index.units.push(EpisodeUnit {
                            split: split.clone(),
                            episode_id: ep.episode_id.clone(),
                            scene,
                            record: Ok(Arc::new(ep)),
                            fingerprint,
                        });
                    }
                    let episodes = index.units.len() - first;
                    index.split_losses.extend(annotation_losses(&split, &sources, episodes));
                }
            }
            index.splits.insert(split, sources);
        }
        index.units.sort_by(|a, b| a.split.cmp(&b.split).then(a.scene.cmp(&b.scene)).then(id_order(&a.episode_id, &b.episode_id)));
        dedup_ids(&mut index.units, &mut index.file_rejects);
        index.files = files;
        Ok(index)
    }

    /// Every scene the served episodes use whose files cannot be loaded, with the episodes it
    /// takes out (loading them into `scenes`, where the stages find them again).
    pub fn scene_losses(&self, scenes: &SceneCache) -> Vec<InputLoss> {
        let mut per_scene: BTreeMap<&str, usize> = BTreeMap::new();
        for u in self.units.iter().filter(|u| u.record.is_ok()) {
            *per_scene.entry(u.scene.as_str()).or_default() += 1;
        }
        let list: Vec<(&str, usize)> = per_scene.into_iter().collect();
        let failed: Vec<Option<InputLoss>> = list
            .par_iter()
            .map(|&(scene, n)| {
                scenes.get(&self.layout, scene).err().map(|e| InputLoss {
                    scope: LossScope::Scene(scene.to_string()),
                    episodes: Some(n),
                    reason: e.reason,
                    message: e.message.clone(),
                    file: e.path.strip_prefix(&self.layout.root).unwrap_or(&e.path).to_string_lossy().into_owned(),
                })
            })
            .collect();
        failed.into_iter().flatten().collect()
    }
}

fn unserved(served: Option<&ServedList>, split: &str, episode_id: String) -> UnservedEpisode {
    let reason = served.and_then(|s| s.reason(split, &episode_id)).map(str::to_string);
    UnservedEpisode { split: split.to_string(), episode_id, reason }
}

/// An unreadable GT or sub-instruction file takes out every episode of its split.
fn annotation_losses(split: &str, sources: &SplitSources, episodes: usize) -> Vec<InputLoss> {
    let loss = |e: &BundleError, file: &str| InputLoss {
        scope: LossScope::Split(split.to_string()),
        episodes: Some(episodes),
        reason: e.reason,
        message: e.message.clone(),
        file: file.to_string(),
    };
    let mut out = Vec::new();
    if let Err(e) = &sources.gt {
        out.push(loss(e, &sources.gt_rel));
    }
    if let Err(e) = &sources.subinstructions {
        out.push(loss(e, &sources.subinstructions_rel));
    }
    out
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
