//! The toy profile end to end: every stage binary, run by the runner, twice, in two places; the
//! second time through Slurm where a cluster answers (CI brings one up).

use flypipe_e2e::{chromium, python, slurm_cluster, Project};
use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

mod toy_faults;

/// The toy study, run once from an empty cache, for every test of this binary: the ones here
/// read it; the fault tests (`toy_faults.rs`) compare their own projects' bytes with it. Its
/// folder is removed when the test binary exits.
pub fn clean_study() -> &'static Project {
    static STUDY: OnceLock<Project> = OnceLock::new();
    STUDY.get_or_init(|| {
        let a = Project::new();
        let text = a.ok(&["-p", "toy", "run", "all", "-j", "2"]);
        assert!(text.contains(" 0 failed, 0 skipped"), "{text}");
        extern "C" fn remove_study() {
            if let Some(p) = STUDY.get() {
                let _ = std::fs::remove_dir_all(p.path());
            }
        }
        extern "C" {
            fn atexit(f: extern "C" fn()) -> i32;
        }
        // SAFETY: registering a plain function with the C runtime.
        unsafe { atexit(remove_study) };
        a
    })
}

#[test]
fn toy_study_runs_is_cached_and_reproducible() {
    let a = clean_study();
    let lock = a.lock();
    let instances = lock["instances"].as_object().expect("instances");
    assert!(!instances.is_empty());
    // Every output says where its data came from; the toy profile never claims FlyWire, and
    // everything made from the connectome says it is synthetic.
    for name in instances.keys() {
        let m = a.manifest(name);
        let source = m["metrics"]["data_source"].as_str().unwrap_or_else(|| panic!("{name}: metrics has no data_source: {}", m["metrics"]));
        assert!(!source.to_lowercase().contains("flywire"), "{name}: data_source {source}");
        if ["synthetic", "connectome", "controls"].contains(&name.as_str()) {
            assert!(source.starts_with("synthetic"), "{name}: data_source {source}");
        }
    }
    // An unchanged rerun costs nothing.
    let again = a.ok(&["-p", "toy", "run", "all"]);
    assert!(again.contains(&format!("0 ran, {} cached", instances.len())), "{again}");
    // The same seed and config give the same bytes, wherever the project is, and whichever
    // executor runs the stages: with a cluster, the second project is built by Slurm jobs.
    let b = Project::new();
    let slurm = slurm_cluster();
    let built = b.ok(if slurm { &["-p", "toy", "run", "all", "--executor", "slurm"] } else { &["-p", "toy", "run", "all"] });
    if slurm {
        assert_eq!(built.lines().filter(|l| l.starts_with("submit  ")).count(), instances.len(), "every instance a job:\n{built}");
    }
    assert_eq!(b.lock()["instances"].as_object().unwrap().keys().collect::<Vec<_>>(), instances.keys().collect::<Vec<_>>());
    for (name, inst) in instances {
        if name == "report" {
            // The report states the run's wall times; the rest of it is the same.
            let text = |p: &Project, file: &str| flypipe_report::markdown::without_timing(&std::fs::read_to_string(p.path().join("report").join(file)).unwrap());
            for file in ["report.md", "report.html"] {
                assert_eq!(text(a, file), text(&b, file), "{file} differs beyond its timings");
            }
            continue;
        }
        assert_eq!(inst["key"], b.lock()["instances"][name]["key"], "{name}: another key");
        assert_eq!(inst["output_hash"], b.lock()["instances"][name]["output_hash"], "{name} is not reproducible");
    }
    assert!(a.ok(&["verify"]).contains(" 0 corrupt"));
}

#[test]
fn toy_outputs_open_from_python() {
    let p = clean_study();
    let mut dirs = Vec::new();
    for (name, inst) in p.lock()["instances"].as_object().unwrap() {
        dirs.push((name.clone(), p.entry(inst["key"].as_str().unwrap()).join("out")));
    }
    // Parquet with pyarrow, safetensors with safetensors.numpy, JSON with json: every file.
    let script = r#"
import json, pathlib, sys
import pyarrow.parquet as pq
from safetensors.numpy import load_file
n = 0
args = sys.argv[1:]
for name, d in zip(args[::2], args[1::2]):
    for f in sorted(pathlib.Path(d).rglob("*")):
        if f.suffix == ".parquet":
            t = pq.read_table(f); n += 1
            if t.num_columns == 0 or t.num_rows == 0:
                print(f"EMPTY {name} {f.name}: {t.num_rows} rows, {t.num_columns} columns")
        elif f.suffix == ".safetensors":
            arrays = load_file(str(f)); assert arrays, f; n += 1
        elif f.suffix == ".json":
            json.loads(f.read_text()); n += 1
print(n)
"#;
    let o = Command::new(python()).arg("-c").arg(script).args(dirs.iter().flat_map(|(name, d)| [name.clone(), d.display().to_string()])).output().expect("run the venv python");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let empty: Vec<&str> = out.lines().filter(|l| l.starts_with("EMPTY ")).collect();
    for e in &empty {
        let name = e.split(' ').nth(1).unwrap_or("");
        eprintln!("{e}; the instance's metrics: {}", p.manifest(name)["metrics"]);
    }
    assert!(empty.is_empty(), "empty Parquet files: {empty:?}");
    let n: usize = out.lines().last().unwrap_or("").trim().parse().unwrap();
    assert!(n >= dirs.len(), "only {n} readable files in {dirs:?}");

    // The published tables: the paper's structure (rows, metrics, columns, the paper's numbers),
    // with our numbers masked, since they move with any change upstream.
    let tables = p.path().join("paper-tables");
    for name in ["table1_topologies", "table1_topologies_il", "table_snn", "table_ablation", "table_il_kl_return", "table_gnn", "table_imitation"] {
        for ext in ["md", "tex"] {
            assert!(tables.join(format!("{name}.{ext}")).exists(), "{name}.{ext} not published");
        }
    }
    let md = std::fs::read_to_string(tables.join("table1_topologies.md")).unwrap();
    assert!(md.contains("Data: synthetic connectome for the graph models; no connectome for MLP") && md.contains("profile: toy"), "the caption must name the data source and profile: {md}");
    insta::assert_snapshot!("toy_table1_structure", mask_ours(&md));

    // The rendered snapshots: every frame shows the fly (not a blank buffer), a moment after a
    // fall has no frame, and each condition's strip is published.
    let snap_key = p.lock()["instances"]["snapshots"]["key"].as_str().unwrap().to_string();
    let snap_dir = p.entry(&snap_key).join("out");
    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(snap_dir.join("snapshots.json")).unwrap()).unwrap();
    let strips = rec["strips"].as_array().unwrap();
    assert!(strips.iter().any(|s| s["who"] == "expert" && s["condition"] == "composite"), "the expert's composite strip");
    for s in strips {
        let run = s["steps_run"].as_u64().unwrap();
        for f in s["frames"].as_array().unwrap() {
            let step = f["step"].as_u64().unwrap();
            match f["file"].as_str() {
                Some(file) => {
                    assert!(step < run && snap_dir.join(file).exists(), "{f}");
                    assert!(f["fly_coverage"].as_f64().unwrap() > 0.03, "a frame without the fly: {f}");
                }
                None => assert!(step >= run && f["ended"] == true, "{f}"),
            }
        }
    }
    for c in ["table1_v3_psi0", "gait_initiation", "turning_demo", "composite"] {
        assert!(p.path().join("figures").join(format!("snapshots_{c}.png")).exists(), "snapshots_{c} not published");
    }
    // Flight's strip (Fig. 5b): the expert and both models, the fly in every frame, published.
    let fkey = p.lock()["instances"]["flight_snapshots"]["key"].as_str().unwrap().to_string();
    let fdir = p.entry(&fkey).join("out");
    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(fdir.join("snapshots.json")).unwrap()).unwrap();
    assert!(rec["data_source"].as_str().unwrap().contains("not flybody"), "{}", rec["data_source"]);
    let who: Vec<&str> = rec["strips"].as_array().unwrap().iter().map(|s| s["who"].as_str().unwrap()).collect();
    assert_eq!(who, ["expert", "flygm", "mlp"]);
    for f in rec["strips"].as_array().unwrap().iter().flat_map(|s| s["frames"].as_array().unwrap()) {
        assert!(f["file"].is_null() || (fdir.join(f["file"].as_str().unwrap()).exists() && f["fly_coverage"].as_f64().unwrap() > 0.03), "{f}");
    }
    assert!(p.path().join("figures").join("snapshots_flight.png").exists(), "snapshots_flight not published");

    report_opens_in_a_browser(&p.path().join("report"));
}

/// The published report: every figure and table of the run is in it, the page needs nothing
/// from outside (no address in it, and it renders with every outside request failing), and a
/// real browser draws every figure.
fn report_opens_in_a_browser(dir: &Path) {
    let html = std::fs::read_to_string(dir.join("report.html")).expect("report.html published");
    let md = std::fs::read_to_string(dir.join("report.md")).expect("report.md published");
    let record: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap();
    assert!(record["data_source"].as_str().unwrap().starts_with("synthetic"), "{}", record["data_source"]);
    for marker in ["src=\"http", "href=\"http", "url(http", "src=\"//", "<link"] {
        assert!(!html.contains(marker), "report.html refers outside itself ({marker})");
    }
    let figures: Vec<String> = record["sections"].as_array().unwrap().iter().flat_map(|s| s["figures"].as_array().unwrap().iter().map(|f| f.as_str().unwrap().to_string())).collect();
    let tables: Vec<String> = record["sections"].as_array().unwrap().iter().flat_map(|s| s["tables"].as_array().unwrap().iter().map(|t| t.as_str().unwrap().to_string())).collect();
    assert!(figures.len() >= 5 && tables.len() >= 5, "figures {figures:?}, tables {tables:?}");
    for f in &figures {
        assert!(dir.join("figures").join(format!("{f}.png")).exists() && md.contains(&format!("](figures/{f}.png)")), "{f} missing from report.md");
    }
    assert!(md.contains("## What differs from the paper") && md.contains("| Connectome | FlyWire FAFB v783"), "report.md lacks the differences");
    // A section per named experiment of the repository (none has run on the toy: each says how).
    assert!(md.contains("## Named experiments") && md.contains("Run it with `./flypipe -e mlp-walking run`."), "report.md lacks the named experiments");
    let url = format!("file://{}", dir.join("report.html").display());
    let Some((dom, _)) = chromium(&["--virtual-time-budget=10000", "--dump-dom", &url]) else { return };
    assert!(dom.contains(&format!("data-figures-rendered=\"{}\"", figures.len())), "not every figure rendered: {}", dom.split("<body").nth(1).unwrap_or("").chars().take(200).collect::<String>());
    // The page's script adds this paragraph after a figure that did not decode.
    assert!(!dom.contains("<p class=\"broken\">"), "a figure failed to load");
    for f in &figures {
        assert!(dom.contains(&format!("id=\"fig-{f}\"")), "figure {f} not in the rendered page");
    }
    for t in &tables {
        assert!(dom.contains(&format!("id=\"table-{t}\"")), "table {t} not in the rendered page");
    }
    for id in ["experiments", "what-differs", "run-time", "provenance"] {
        assert!(dom.contains(&format!("id=\"{id}\"")), "section {id} not in the rendered page");
    }
    let shot = tempfile::tempdir().unwrap();
    let png = shot.path().join("report.png");
    chromium(&["--window-size=1280,2400", "--hide-scrollbars", &format!("--screenshot={}", png.display()), &url]);
    let bytes = std::fs::read(&png).expect("screenshot written");
    // A blank page compresses to a few kilobytes; text, tables and plots do not.
    assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 40_000, "screenshot of {} bytes", bytes.len());
}

/// Our numbers (and their bold marks) replaced by `#`, the paper's rows kept, the caption dropped.
/// Every number in `s` as `#`.
fn mask_numbers(s: &str) -> String {
    let mut out = String::new();
    let mut in_num = false;
    for c in s.chars() {
        if c.is_ascii_digit() || (in_num && c == '.') {
            if !in_num {
                out.push('#');
            }
            in_num = true;
        } else {
            in_num = false;
            out.push(c);
        }
    }
    out
}

fn mask_ours(md: &str) -> String {
    md.lines()
        .filter(|l| l.starts_with('|'))
        .map(|l| {
            if l.contains(", paper |") {
                return l.to_string();
            }
            if l.starts_with("| Model |") {
                // The paper's commands stay; ours move with the calibration.
                return l.split("(ours ").enumerate().map(|(i, part)| if i == 0 { part.to_string() } else { let (num, rest) = part.split_once(')').unwrap_or((part, "")); format!("(ours {})", mask_numbers(num)) + rest }).collect();
            }
            // Which of our rows is best moves with the numbers too.
            mask_numbers(l).replace("**#**", "#")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The toy study's committed output hashes (`tests/expected/toy-output-hashes.json`), as a lock
/// file checked against a fresh run: every instance whose bytes do not depend on the CPU's
/// vector instruction set (no `cpu_isa` in its key or in any input's, transitively) must give
/// the committed bytes on any machine of this kind; the others on a machine with the committed
/// instruction set (and are skipped elsewhere). The report is left out (it states the commit
/// and the run's times). After an intended change of the toy outputs, rerun this test with
/// `FLYPIPE_UPDATE_TOY_HASHES=1` and commit the file.
#[test]
fn toy_outputs_match_the_committed_hashes() {
    let lock = clean_study().lock();
    let instances = lock["instances"].as_object().expect("instances");
    let isa = |name: &str| instances[name]["record"]["env"].get("cpu_isa").and_then(|v| v.as_str()).map(str::to_string);
    fn depends(instances: &serde_json::Map<String, serde_json::Value>, name: &str) -> bool {
        let r = &instances[name]["record"];
        r["env"].get("cpu_isa").is_some() || r["inputs"].as_object().is_some_and(|i| i.keys().any(|n| instances.contains_key(n) && depends(instances, n)))
    }
    let here = instances.keys().find_map(|n| isa(n)).expect("some instance is keyed by cpu_isa");
    let file = flypipe_e2e::repo().join("tests/expected/toy-output-hashes.json");
    let now: serde_json::Map<String, serde_json::Value> = instances
        .iter()
        .filter(|(n, _)| n.as_str() != "report")
        .map(|(n, v)| (n.clone(), serde_json::json!({"output_hash": v["output_hash"], "isa_dependent": depends(instances, n)})))
        .collect();
    if std::env::var_os("FLYPIPE_UPDATE_TOY_HASHES").is_some() {
        let doc = serde_json::json!({"cpu_isa": here, "written_by": "FLYPIPE_UPDATE_TOY_HASHES=1 cargo test --release -p flypipe-e2e --test toy_profile toy_outputs_match", "instances": now});
        std::fs::write(&file, serde_json::to_string_pretty(&doc).unwrap() + "\n").unwrap();
        return;
    }
    let want: serde_json::Value = serde_json::from_slice(&std::fs::read(&file).expect("tests/expected/toy-output-hashes.json")).expect("JSON");
    let same_isa = want["cpu_isa"].as_str() == Some(here.as_str());
    let hint = "if the change is intended, rerun with FLYPIPE_UPDATE_TOY_HASHES=1 and commit tests/expected/toy-output-hashes.json";
    let (mut compared, mut skipped) = (0, 0);
    for (name, got) in &now {
        let w = want["instances"].get(name).unwrap_or_else(|| panic!("{name} is not in the committed toy hashes: {hint}"));
        if got["isa_dependent"].as_bool() == Some(true) && !same_isa {
            skipped += 1;
            continue;
        }
        assert_eq!(got["output_hash"], w["output_hash"], "{name}: its outputs differ from the committed ones ({} machine): {hint}", want["cpu_isa"]);
        compared += 1;
    }
    let gone: Vec<&String> = want["instances"].as_object().unwrap().keys().filter(|n| !now.contains_key(*n)).collect();
    assert!(gone.is_empty(), "committed toy hashes name instances the study no longer has: {gone:?}: {hint}");
    eprintln!("toy output hashes: {compared} equal to the committed ones, {skipped} skipped (they depend on the vector ISA: committed {}, here {here})", want["cpu_isa"]);
}
