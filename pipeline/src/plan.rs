//! Shards: consecutive runs of whole episodes in (split, scene, episode id) order, the same for
//! every table, each with the fingerprint of its inputs.

use cofls_manifests::{CanonicalHasher, Digest};

use crate::inputs::BundleIndex;

#[derive(Debug, Clone)]
pub struct Shard {
    pub index: u32,
    /// Indices into `BundleIndex::units`.
    pub units: Vec<usize>,
    /// Shard 0 also carries the rejects that belong to no episode and the count of the
    /// episodes the bundle does not serve.
    pub carries_file_rejects: bool,
    pub fingerprint: Digest,
}

pub fn plan_shards(index: &BundleIndex, episodes_per_shard: usize) -> Vec<Shard> {
    let n = index.units.len();
    let bundle_level = !index.file_rejects.is_empty() || !index.unserved.is_empty();
    let count = n.div_ceil(episodes_per_shard.max(1)).max(usize::from(bundle_level));
    (0..count)
        .map(|s| {
            let units: Vec<usize> = (s * episodes_per_shard..((s + 1) * episodes_per_shard).min(n)).collect();
            let carries = s == 0;
            let mut h = CanonicalHasher::new("cofls/shard-inputs/v1");
            h.list(units.len());
            for &u in &units {
                let unit = &index.units[u];
                h.str(&unit.split).str(&unit.episode_id).digest(&unit.fingerprint);
            }
            if carries {
                h.list(index.file_rejects.len());
                for r in &index.file_rejects {
                    h.str(&r.split).str(&r.reason).str(&r.message).str(r.file.as_deref().unwrap_or(""));
                }
                h.u64(index.unserved.len() as u64);
            }
            Shard { index: s as u32, units, carries_file_rejects: carries, fingerprint: h.finish() }
        })
        .collect()
}

/// Parses a `--shard I/N` argument.
pub fn parse_shard_spec(s: &str) -> Result<(u32, u32), String> {
    let (i, n) = s.split_once('/').ok_or("expected I/N, e.g. 0/4")?;
    let (i, n): (u32, u32) =
        (i.trim().parse().map_err(|_| "I of I/N is not a number")?, n.trim().parse().map_err(|_| "N of I/N is not a number")?);
    if n == 0 || i >= n {
        return Err("need 0 <= I < N".to_string());
    }
    Ok((i, n))
}

/// Whether shard `s` belongs to part `i` of `n` (round robin, so parts stay balanced).
pub fn in_part(s: u32, part: Option<(u32, u32)>) -> bool {
    part.is_none_or(|(i, n)| s % n == i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_specs() {
        assert_eq!(parse_shard_spec("0/4"), Ok((0, 4)));
        assert_eq!(parse_shard_spec("3/4"), Ok((3, 4)));
        assert!(parse_shard_spec("4/4").is_err());
        assert!(parse_shard_spec("1").is_err());
        assert!(parse_shard_spec("a/2").is_err());
        assert!(in_part(5, Some((1, 4))) && !in_part(5, Some((0, 4))) && in_part(5, None));
    }
}
