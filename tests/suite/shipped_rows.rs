//! The shipped sweeps' rows do not change by accident: for the first instance of each
//! controller, the middle and the last instance of each shipped sweep (and of the plain
//! scenarios a sweep takes), every
//! metric of the CPU path's row, as bits, hashed and held in `tests/suite/data/shipped_rows.txt`.
//! A refactor leaves every hash as it is; a change of the physics or of a shipped config shows
//! up here, and its author regenerates the file with `FFSWEEP_BLESS_SHIPPED=1` (and says why in
//! the commit).

use crate::common::root;
use ffsweep::backend::cpu::CpuBackend;
use ffsweep::backend::Backend;
use ffsweep::sim::metrics::CellValue;
use std::collections::BTreeMap;

/// FNV-1a over the text of every cell of `row` (floats as their bits, NaN as one token).
fn row_hash(row: &ffsweep::sim::metrics::RunMetrics, n_revolute: usize) -> u64 {
    let mut text = String::new();
    for c in row.columns(n_revolute) {
        let v = match c.value {
            CellValue::Float(x) if x.is_nan() => "NaN".to_string(),
            CellValue::Float(x) => format!("{:016x}", x.to_bits()),
            CellValue::Int(i) => i.to_string(),
            CellValue::UInt(u) => u.to_string(),
            CellValue::Bool(b) => b.to_string(),
            CellValue::Text(t) => t,
        };
        text.push_str(&c.name);
        text.push('=');
        text.push_str(&v);
        text.push(';');
    }
    ffsweep::hash::fnv1a(&[text.as_bytes()])
}

/// "sweep id controller" -> hash, for the shipped sweeps of `sweeps/`.
fn current_hashes() -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut files: Vec<_> = std::fs::read_dir(root().join("sweeps"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        // Other tests write their configs beside the shipped ones, as `*.test.toml`.
        .filter(|p| !p.to_string_lossy().ends_with(".test.toml"))
        .collect();
    files.sort();
    for path in files {
        let text = std::fs::read_to_string(&path).unwrap();
        if text.contains("\n[optimize]") || text.contains("\n[sensitivity]") {
            continue;
        }
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let loaded =
            ffsweep::sweep::load::load_sweep(&path).unwrap_or_else(|e| panic!("{name} loads: {e}"));
        let design = ffsweep::sweep::design::Design::new(&loaded.config);
        let n = design.len();
        // The first instance of each controller (the design's first point), the middle one and
        // the last one.
        let mut ids: Vec<u64> = (0..loaded.config.controllers.len() as u64).collect();
        ids.extend([n / 2, n - 1]);
        ids.retain(|&id| id < n);
        ids.sort_unstable();
        ids.dedup();
        let instances: Vec<_> = ids.iter().map(|&id| design.instance(id)).collect();
        let rows = CpuBackend::new(0).run(&loaded.model, &instances);
        // Each row alone on the scalar path gives the same bits as in its lane group, which
        // mixes the sweep's controllers (a law once read state that only another
        // controller's lanes had computed).
        for (inst, row) in instances.iter().zip(&rows) {
            let alone = CpuBackend::scalar(1).run(&loaded.model, std::slice::from_ref(inst));
            assert_eq!(
                row_hash(&alone[0], loaded.model.n_revolute),
                row_hash(row, loaded.model.n_revolute),
                "{name} {} ({}): the row alone on the scalar path differs from the lane group's",
                inst.id,
                inst.controller.name()
            );
        }
        for (inst, row) in instances.iter().zip(&rows) {
            out.insert(
                format!("{name} {} {}", inst.id, inst.controller.name()),
                format!("{:016x}", row_hash(row, loaded.model.n_revolute)),
            );
        }
    }
    out
}

#[test]
fn the_shipped_sweeps_rows_are_as_recorded() {
    let file = root().join("tests/suite/data/shipped_rows.txt");
    let now = current_hashes();
    if std::env::var_os("FFSWEEP_BLESS_SHIPPED").is_some() {
        let mut text = String::from(
            "# sweep, instance id, controller, FNV-1a of the CPU row's cells (tests/suite/shipped_rows.rs)\n",
        );
        for (k, v) in &now {
            text.push_str(&format!("{k} {v}\n"));
        }
        std::fs::create_dir_all(file.parent().unwrap()).unwrap();
        std::fs::write(&file, text).unwrap();
        return;
    }
    let recorded: BTreeMap<String, String> = std::fs::read_to_string(&file)
        .expect("tests/suite/data/shipped_rows.txt exists (FFSWEEP_BLESS_SHIPPED=1 writes it)")
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let (k, v) = l.rsplit_once(' ').unwrap();
            (k.to_string(), v.to_string())
        })
        .collect();
    let mut changed = Vec::new();
    for (k, v) in &now {
        match recorded.get(k) {
            Some(r) if r == v => {}
            Some(r) => changed.push(format!("{k}: recorded {r}, now {v}")),
            None => changed.push(format!("{k}: not recorded")),
        }
    }
    for k in recorded.keys().filter(|k| !now.contains_key(*k)) {
        changed.push(format!("{k}: recorded, no longer run"));
    }
    assert!(
        changed.is_empty(),
        "rows of shipped sweeps changed (regenerate with FFSWEEP_BLESS_SHIPPED=1 if meant):\n{}",
        changed.join("\n")
    );
    assert!(now.len() >= 20, "{} rows hashed", now.len());
}
