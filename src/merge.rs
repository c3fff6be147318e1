//! Ensembles split across batch jobs: `flicker run SCENE --replicas START..END`
//! writes a slice with its replicas' blocks (groups `partial_<k>_<observer>`), and
//! `flicker merge PART...` combines slices into the file one run of all replicas
//! would have written, bit for bit (timestamps and wall time aside): the blocks are
//! merged by the canonical rule of [`Pool`], which depends on replica indices only.

use crate::error::{Error, Result};
use crate::io::h5::{self, Reader};
use crate::observe::{BlockedSeries, Data, Pool, PoolItem, Section};
use crate::plan::Plan;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Parse `START..END` (0-based, half-open) against an ensemble of `n` replicas.
pub fn parse_range(text: &str, n: u64) -> Result<Range<u64>> {
    let bad = |why: &str| Error::input(format!("--replicas {text}: {why}"));
    let (a, b) = text
        .split_once("..")
        .ok_or_else(|| bad("must be START..END, e.g. 0..4 (replicas 0, 1, 2, 3)"))?;
    let a: u64 = a
        .trim()
        .parse()
        .map_err(|_| bad("START is not a non-negative integer"))?;
    let b: u64 = b
        .trim()
        .parse()
        .map_err(|_| bad("END is not a non-negative integer"))?;
    if a >= b {
        return Err(bad("START must be below END (the range is half-open)"));
    }
    if b > n {
        return Err(bad(&format!("END must be at most run.replicas = {n}")));
    }
    Ok(a..b)
}

/// The groups that store a slice's blocks, one per observer.
pub fn state_sections(plan: &Plan, pools: &[Pool]) -> Vec<Section> {
    plan.observers
        .iter()
        .zip(pools)
        .enumerate()
        .map(|(k, (o, pool))| {
            let mut sec = Section::new(&format!("partial_{k}_{}", o.name()));
            let (mut part, mut start, mut end, mut nblocks) = (vec![], vec![], vec![], vec![]);
            let (mut counts, mut sums) = (vec![], vec![]);
            for (p, items) in pool.parts.iter().enumerate() {
                for it in items {
                    let (s, c) = it.series.raw();
                    part.push(p as u64);
                    start.push(it.start);
                    end.push(it.end);
                    nblocks.push(c.len() as u64);
                    counts.extend_from_slice(c);
                    sums.extend_from_slice(s);
                }
            }
            for (name, v) in [
                ("item_part", part),
                ("item_start", start),
                ("item_end", end),
                ("item_blocks", nblocks),
                ("counts", counts),
            ] {
                sec.datasets.push((name.into(), Data::U64(v)));
            }
            sec.datasets.push(("sums".into(), Data::F64(sums)));
            sec.string_attrs.push((
                "doc".into(),
                "blocks of this slice's replicas for `flicker merge`: item i covers replicas item_start..item_end of bin item_part with item_blocks blocks (counts, and dim sums each)".into(),
            ));
            sec
        })
        .collect()
}

/// One slice's pool for observer `k`, read back.
fn load_pool(r: &Reader, file: &str, plan: &Plan, k: usize) -> Result<Pool> {
    let o = &plan.observers[k];
    let group = format!("partial_{k}_{}", o.name());
    let missing = |name: &str| {
        Error::input(format!(
            "{file}: no {group}/{name}: not a slice written by `flicker run --replicas` (or from another scene)"
        ))
    };
    let get_u = |name: &str| -> Result<Vec<u64>> {
        r.dataset_u64(&format!("{group}/{name}"))?
            .ok_or_else(|| missing(name))
    };
    let get = |name: &str| -> Result<Vec<f64>> {
        r.dataset_f64(&format!("{group}/{name}"))?
            .map(|(v, _)| v)
            .ok_or_else(|| {
                Error::input(format!(
                    "{file}: no {group}/{name}: not a slice written by `flicker run --replicas` (or from another scene)"
                ))
            })
    };
    let template = o.empty();
    let mut pool = Pool::new(&template, plan.scene.run.replicas);
    let (part, start, end, nb) = (
        get_u("item_part")?,
        get_u("item_start")?,
        get_u("item_end")?,
        get_u("item_blocks")?,
    );
    let (counts, sums) = (get_u("counts")?, get("sums")?);
    let (mut ci, mut si) = (0usize, 0usize);
    for i in 0..part.len() {
        let p = part[i] as usize;
        let t = template.parts.get(p).ok_or_else(|| {
            Error::input(format!(
                "{file}: {group}: bin {p} does not exist in this scene"
            ))
        })?;
        let n = nb[i] as usize;
        let (c1, s1) = (ci + n, si + n * t.dim);
        if c1 > counts.len() || s1 > sums.len() || start[i] >= end[i] {
            return Err(Error::input(format!(
                "{file}: {group}: truncated or inconsistent blocks"
            )));
        }
        let series = BlockedSeries::from_raw(
            t.dim,
            t.block_len,
            t.max_blocks,
            sums[si..s1].to_vec(),
            counts[ci..c1].to_vec(),
        );
        pool.parts[p].push(PoolItem {
            start: start[i],
            end: end[i],
            series,
        });
        (ci, si) = (c1, s1);
    }
    Ok(pool)
}

struct Part {
    file: String,
    scene: String,
    version: String,
    range: Range<u64>,
    wall: f64,
    reader: Reader,
}

fn open_part(path: &Path) -> Result<Part> {
    let file = path.display().to_string();
    let bytes =
        std::fs::metadata(path).map_err(|e| Error::runtime(format!("{file}: cannot read: {e}")))?;
    if bytes.len() == 0 {
        return Err(Error::input(format!(
            "{file}: empty file, not a flicker slice"
        )));
    }
    let reader = Reader::open(path)?;
    let need = |name: &str| {
        reader.root_string(name).ok_or_else(|| {
            Error::input(format!(
                "{file}: no root attribute {name}: not a flicker result file"
            ))
        })
    };
    let scene = need("scene")?;
    let version = need("flicker_version")?;
    let int = |name: &str| -> Result<u64> {
        reader.root_u64(name)?.ok_or_else(|| {
            Error::input(format!(
                "{file}: no root attribute {name}: not a flicker result file"
            ))
        })
    };
    let range = int("replica_start")?..int("replica_end")?;
    let wall = reader.root_f64("wall_seconds")?.unwrap_or(0.0);
    Ok(Part {
        file,
        scene,
        version,
        range,
        wall,
        reader,
    })
}

/// `flicker merge PART... --out FILE [--partial]`. With `partial` the parts may
/// cover any contiguous range A..B of the replicas: the output is then the slice
/// `run --replicas A..B` would have written (its results and its blocks, so it can
/// be merged further), bit for bit; without, they must cover the whole ensemble.
pub fn command(
    parts: &[PathBuf],
    out: &Path,
    force: bool,
    quiet: bool,
    partial: bool,
) -> Result<()> {
    if parts.is_empty() {
        return Err(Error::input("flicker merge: give at least one part file"));
    }
    let inputs: Vec<_> = parts
        .iter()
        .map(|p| (p.as_path(), "one of the parts"))
        .collect();
    crate::io::refuse_input_as_output(out, "--out", &inputs)?;
    let mut ps: Vec<Part> = parts.iter().map(|p| open_part(p)).collect::<Result<_>>()?;
    let first = &ps[0];
    for p in &ps[1..] {
        if p.version != first.version {
            return Err(Error::input(format!(
                "{}: written by flicker {}, {} by flicker {}: merge parts of one version",
                p.file, p.version, first.file, first.version
            )));
        }
        if let Some(diff) = crate::scene::physics_difference(&first.scene, &p.scene) {
            return Err(Error::input(format!(
                "{}: its scene differs from {}'s ({}; same scene, overrides and seed required)",
                p.file,
                first.file,
                diff.replace(" there,", " in the first,")
                    .replace(" here", " in this one")
            )));
        }
    }
    if first.version != crate::VERSION {
        return Err(Error::input(format!(
            "{}: written by flicker {}, this is flicker {}: merge with the version that ran it",
            first.file,
            first.version,
            crate::VERSION
        )));
    }
    let name = first
        .reader
        .root_string("scene_name")
        .unwrap_or_else(|| "merged".into());
    let scene = crate::scene::parse(&first.scene, &first.file, &name, &[])?;
    let plan = Plan::new(scene)?;
    let n = plan.scene.run.replicas;
    ps.sort_by_key(|p| p.range.start);
    let first_replica = if partial { ps[0].range.start } else { 0 };
    let mut next = first_replica;
    for (i, p) in ps.iter().enumerate() {
        if p.range.start < next {
            return Err(Error::input(format!(
                "{}: replicas {}..{} overlap {}'s {}..{}",
                p.file,
                p.range.start,
                p.range.end,
                ps[i - 1].file,
                ps[i - 1].range.start,
                ps[i - 1].range.end
            )));
        }
        if p.range.start > next {
            return Err(Error::input(format!(
                "replicas {next}..{} of the {n} are in no part (next part: {} with {}..{}){}",
                p.range.start,
                p.file,
                p.range.start,
                p.range.end,
                if partial {
                    ": --partial needs parts that cover one contiguous range"
                } else {
                    ""
                }
            )));
        }
        next = p.range.end;
    }
    if next != n && !partial {
        return Err(Error::input(format!(
            "replicas {next}..{n} of the {n} are in no part (the last part, {}, ends at {next}; --partial merges what the parts cover into one slice)",
            ps.last().unwrap().file
        )));
    }
    let covered = first_replica..next;
    let whole = covered == (0..n);
    crate::io::prepare_output(out, force)?;
    let mut pools = Vec::new();
    for k in 0..plan.observers.len() {
        let mut pool = Pool::new(&plan.observers[k].empty(), n);
        for p in &ps {
            pool.merge(&load_pool(&p.reader, &p.file, &plan, k)?);
        }
        pools.push(pool);
    }
    let (_, mut sections) = crate::ensemble::reduce(&plan, &pools);
    let mut meta = crate::cli::meta(&plan, covered.clone());
    // The scene as the slices recorded it (with its original file name and --set
    // overrides), not as re-read here.
    for (k, v) in meta.strings.iter_mut() {
        if (k == "scene" || k == "overrides")
            && let Some(x) = ps[0].reader.root_string(k)
        {
            *v = x;
        }
    }
    meta.numbers
        .push(("wall_seconds".into(), ps.iter().map(|p| p.wall).sum()));
    let results = sections.len();
    if !whole {
        // A partial merge is a slice: it keeps its blocks for a later merge.
        sections.extend(state_sections(&plan, &pools));
    }
    h5::write(out, &meta, &sections, force)?;
    crate::cli::write_figure(&plan, &sections[..results], out)?;
    if quiet {
        println!("{}", out.display());
    } else {
        println!(
            "merged {} parts ({}) into {}",
            ps.len(),
            if whole {
                format!("{n} replicas")
            } else {
                format!(
                    "replicas {}..{} of {n}: a slice, to merge with the rest later",
                    covered.start, covered.end
                )
            },
            out.display()
        );
    }
    Ok(())
}
