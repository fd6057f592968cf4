//! Files: atomic writes (temporary name, fsync, rename, fsync of the directory), hashing with a
//! stat cache so unchanged files are not re-read, and the output directory layout.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use cofls_manifests::Digest;
use serde::{Deserialize, Serialize};

use crate::error::PipelineError;

/// Suffix of files being written; a file with it is never part of a dataset.
pub const TMP_SUFFIX: &str = ".cofls-tmp";

/// Writes `bytes` to `path` so that a reader sees either the old file or the complete new one,
/// also after a crash: temporary file, fsync, rename over the target, fsync of the directory.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), PipelineError> {
    write_atomic_with(path, |w| w.write_all(bytes).map_err(|e| PipelineError::io_err(e, "cannot write", &tmp_path(path)))).map(|_| ())
}

/// Size and BLAKE3 of a file [`write_atomic_with`] wrote.
#[derive(Debug, Clone, Copy)]
pub struct Written {
    pub bytes: u64,
    pub digest: Digest,
}

/// [`write_atomic`] of what `fill` writes (buffered, and hashed on the way, so the content is
/// never held in memory as a whole nor read back). On error the temporary file is removed.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut (dyn Write + Send)) -> Result<(), PipelineError>,
) -> Result<Written, PipelineError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| PipelineError::io_err(e, "cannot create directory", dir))?;
    let tmp = tmp_path(path);
    let written = write_synced(&tmp, fill).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })?;
    std::fs::rename(&tmp, path).map_err(|e| PipelineError::io_err(e, "cannot rename into place", path))?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(written)
}

/// Creates `tmp`, lets `fill` write it through a hashing buffer, and fsyncs it.
fn write_synced(tmp: &Path, fill: impl FnOnce(&mut (dyn Write + Send)) -> Result<(), PipelineError>) -> Result<Written, PipelineError> {
    let file = std::fs::File::create(tmp).map_err(|e| PipelineError::io_err(e, "cannot create", tmp))?;
    let mut sink = HashingWriter { inner: std::io::BufWriter::with_capacity(1 << 20, file), hasher: blake3::Hasher::new(), bytes: 0 };
    fill(&mut sink)?;
    let HashingWriter { inner, hasher, bytes } = sink;
    let file = inner.into_inner().map_err(|e| PipelineError::io_err(e.into_error(), "cannot write", tmp))?;
    file.sync_all().map_err(|e| PipelineError::io_err(e, "cannot fsync", tmp))?;
    Ok(Written { bytes, digest: Digest::of_hasher(&hasher) })
}

/// A writer that hashes and counts what passes through it.
struct HashingWriter<W> {
    inner: W,
    hasher: blake3::Hasher,
    bytes: u64,
}

impl<W: Write> Write for HashingWriter<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        let done = &buf[..n];
        self.hasher.update(done);
        self.bytes += done.len() as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

pub fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(TMP_SUFFIX);
    path.with_file_name(name)
}

/// Removes temporary files under `dir` for which `owned` says yes; returns how many.
pub fn remove_stale_tmp(dir: &Path, owned: &dyn Fn(&Path) -> bool) -> usize {
    let mut removed = 0;
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    for entry in entries.flatten() {
        let p = entry.path();
        if p.is_dir() {
            removed += remove_stale_tmp(&p, owned);
        } else if p.to_string_lossy().ends_with(TMP_SUFFIX) && owned(&p) && std::fs::remove_file(&p).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// What a file looked like when it was hashed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
struct StatEntry {
    size: u64,
    mtime_ns: u128,
    ino: u64,
    blake3: String,
}

fn stat_of(meta: &std::fs::Metadata) -> (u64, u128, u64) {
    use std::os::unix::fs::MetadataExt;
    let mtime_ns = meta.modified().ok().and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos());
    (meta.len(), mtime_ns, meta.ino())
}

/// Hashes of files keyed by path, trusted while size, mtime and inode are unchanged (as make
/// and git do). Lives in `out/.cofls/`, outside the dataset's identity.
#[derive(Default)]
pub struct StatCache {
    path: Option<PathBuf>,
    entries: Mutex<BTreeMap<String, StatEntry>>,
    dirty: Mutex<bool>,
}

impl StatCache {
    pub fn load(path: PathBuf) -> Self {
        let entries = std::fs::read(&path).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default();
        Self { path: Some(path), entries: Mutex::new(entries), dirty: Mutex::new(false) }
    }

    /// A cache that is read but never saved (for commands that must not write).
    pub fn read_only(path: PathBuf) -> Self {
        Self { path: None, ..Self::load(path) }
    }

    /// Size and BLAKE3 of a file, from the cache when its stat is unchanged.
    pub fn hash_file(&self, path: &Path) -> std::io::Result<(u64, Digest)> {
        let meta = std::fs::metadata(path)?;
        let (size, mtime_ns, ino) = stat_of(&meta);
        let key = path.to_string_lossy().into_owned();
        if let Ok(map) = self.entries.lock() {
            if let Some(e) = map.get(&key) {
                if e.size == size && e.mtime_ns == mtime_ns && e.ino == ino {
                    if let Some(d) = Digest::from_hex(&e.blake3) {
                        return Ok((size, d));
                    }
                }
            }
        }
        let digest = hash_path(path)?;
        self.remember(key, size, mtime_ns, ino, digest);
        Ok((size, digest))
    }

    /// Records the hash of a file just written (so the next build need not re-read it).
    pub fn record_written(&self, path: &Path, digest: Digest) {
        if let Ok(meta) = std::fs::metadata(path) {
            let (size, mtime_ns, ino) = stat_of(&meta);
            self.remember(path.to_string_lossy().into_owned(), size, mtime_ns, ino, digest);
        }
    }

    fn remember(&self, key: String, size: u64, mtime_ns: u128, ino: u64, digest: Digest) {
        if let Ok(mut map) = self.entries.lock() {
            map.insert(key, StatEntry { size, mtime_ns, ino, blake3: digest.to_hex() });
        }
        if let Ok(mut d) = self.dirty.lock() {
            *d = true;
        }
    }

    pub fn save(&self) {
        let dirty = self.dirty.lock().map(|d| *d).unwrap_or(false);
        let (Some(path), true) = (&self.path, dirty) else { return };
        if let Ok(map) = self.entries.lock() {
            if let Ok(bytes) = serde_json::to_vec(&*map) {
                let _ = write_atomic(path, &bytes);
            }
        }
    }
}

/// BLAKE3 of a file's content, streamed.
pub fn hash_path(path: &Path) -> std::io::Result<Digest> {
    let mut hasher = blake3::Hasher::new();
    let mut f = std::fs::File::open(path)?;
    std::io::copy(&mut f, &mut hasher)?;
    Ok(Digest::of_hasher(&hasher))
}

/// The output directory: `manifest.json`, `data/<table>/part-NNNNN.parquet`, `reports/`, and the
/// private `.cofls/` (journal, stat cache, locks, build record).
#[derive(Debug, Clone)]
pub struct OutputLayout {
    pub root: PathBuf,
}

impl OutputLayout {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }
    pub fn manifest(&self) -> PathBuf {
        self.root.join("manifest.json")
    }
    pub fn data_dir(&self) -> PathBuf {
        self.root.join("data")
    }
    /// Path of a table's shard file relative to the root.
    pub fn data_rel(table: &str, shard: u32) -> String {
        format!("data/{table}/part-{shard:05}.parquet")
    }
    pub fn abs(&self, rel: &str) -> PathBuf {
        self.root.join(rel)
    }
    pub fn private_dir(&self) -> PathBuf {
        self.root.join(".cofls")
    }
    pub fn journal_file(&self, stage: &str, shard: u32) -> PathBuf {
        self.private_dir().join("journal").join(stage).join(format!("part-{shard:05}.json"))
    }
    pub fn parts_dir(&self) -> PathBuf {
        self.root.join("parts")
    }
    pub fn build_record(&self) -> PathBuf {
        self.private_dir().join("last-build.json")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("cofls-store-{}", std::process::id()));
        let p = dir.join("a/b.bin");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert!(!tmp_path(&p).exists());
        std::fs::write(tmp_path(&p), b"partial").unwrap();
        assert_eq!(remove_stale_tmp(&dir, &|_| true), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn streamed_write_hashes_what_it_wrote_and_a_failed_one_keeps_the_old_file() {
        let dir = std::env::temp_dir().join(format!("cofls-stream-{}", std::process::id()));
        let p = dir.join("f.bin");
        // Larger than the write buffer, written in uneven pieces.
        let content: Vec<u8> = (0..3_000_017u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
        let written = write_atomic_with(&p, |w| {
            for piece in content.chunks(65_537) {
                w.write_all(piece).map_err(|e| PipelineError::io_err(e, "cannot write", &p))?;
            }
            Ok(())
        })
        .unwrap();
        assert_eq!((written.bytes, written.digest), (content.len() as u64, Digest::of_bytes(&content)));
        assert_eq!(std::fs::read(&p).unwrap(), content);
        let failed = write_atomic_with(&p, |w| {
            w.write_all(b"half").map_err(|e| PipelineError::io_err(e, "cannot write", &p))?;
            Err(PipelineError::Build("encoder failed".into()))
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read(&p).unwrap(), content, "the previous file survives");
        assert!(!tmp_path(&p).exists(), "no temporary left behind");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn stat_cache_notices_rewrites() {
        let dir = std::env::temp_dir().join(format!("cofls-statcache-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("x");
        std::fs::write(&f, b"hello").unwrap();
        let cache = StatCache::load(dir.join("cache.json"));
        let (n, d) = cache.hash_file(&f).unwrap();
        assert_eq!((n, d), (5, Digest::of_bytes(b"hello")));
        cache.save();
        std::thread::sleep(std::time::Duration::from_millis(5));
        std::fs::write(&f, b"hellp").unwrap();
        let again = StatCache::load(dir.join("cache.json"));
        assert_eq!(again.hash_file(&f).unwrap().1, Digest::of_bytes(b"hellp"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
