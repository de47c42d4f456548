//! Bad inputs give an error naming file, row and column, and the stage writes nothing.

mod common;
use arrow_array::{ArrayRef, Int64Array, RecordBatch, StringArray};
use arrow_schema::{Field, Schema};
use common::*;
use flypipe_connectome::pipeline::{self, ConnectomeParams};
use std::path::Path;
use std::sync::Arc;

const CLASSIFICATION: &str = "root_id,flow,super_class,class,sub_class,hemilineage,side,nerve
720575940600000001,afferent,sensory,olfactory,,,left,AN
720575940600000002,intrinsic,central,,,,right,
720575940600000003,efferent,descending,,,,left,CV
720575940600000004,intrinsic,optic,,,,right,
";
const NEURONS: &str = "root_id,group,nt_type,nt_type_score,da_avg,ser_avg,gaba_avg,glut_avg,ach_avg,oct_avg
720575940600000001,AL.1,ACH,0.9,0,0,0,0,0.9,0
720575940600000002,SMP.1,GABA,0.8,0,0,0.8,0,0,0
720575940600000003,GNG.1,GLUT,0.7,0,0,0,0.7,0,0
720575940600000004,ME.1,DA,0.7,0.7,0,0,0,0,0
";
const CONNECTIONS: &str = "pre_root_id,post_root_id,neuropil,syn_count,nt_type
720575940600000001,720575940600000002,AL_L,4,ACH
720575940600000001,720575940600000002,LH_L,3,ACH
720575940600000002,720575940600000003,GNG,9,GABA
720575940600000004,720575940600000002,ME_R,6,DA
720575940600000003,720575940600000004,GNG,2,GLUT
";

fn write_set(dir: &Path, classification: &str, neurons: &str, connections: &str) {
    std::fs::write(dir.join("classification.csv.gz"), classification).unwrap();
    std::fs::write(dir.join("neurons.csv.gz"), neurons).unwrap();
    std::fs::write(dir.join("connections_no_threshold.csv.gz"), connections).unwrap();
    std::fs::write(dir.join("source.json"), r#"{"data_source": "test"}"#).unwrap();
}

/// Runs the connectome stage on the set and returns its error text; checks nothing was written.
fn stage_error(dir: &Path) -> String {
    let out = TempDir::new("bad-out");
    let e = pipeline::connectome_stage(dir, out.path(), &ConnectomeParams::default()).unwrap_err();
    assert!(listing(out.path()).is_empty(), "wrote {:?}", listing(out.path()));
    format!("{e:#}")
}

fn check(classification: &str, neurons: &str, connections: &str, must: &[&str]) {
    let d = TempDir::new("bad");
    write_set(d.path(), classification, neurons, connections);
    let e = stage_error(d.path());
    for m in must {
        assert!(e.contains(m), "error {e:?} lacks {m:?}");
    }
}

#[test]
fn the_good_set_builds_by_hand_numbers() {
    let d = TempDir::new("good");
    write_set(d.path(), CLASSIFICATION, NEURONS, CONNECTIONS);
    let out = TempDir::new("good-out");
    let p = ConnectomeParams { scaling: flypipe_connectome::scaling::Scaling::None, ..Default::default() };
    pipeline::connectome_stage(d.path(), out.path(), &p).unwrap();
    let (w, _) = flypipe_connectome::csr::Csr::read_safetensors(&out.path().join("w.csr.safetensors")).unwrap();
    // Pairs >= 5 after summing neuropils: 1->2 (ACh, 7), 2->3 (GABA, 9), 4->2 (DA, 6: weight 0).
    // Rows = post: node 1 (id ...02) gets +7 from node 0 and 0 from node 3; node 2 gets -9 from node 1.
    assert_eq!(w.indptr, vec![0, 0, 2, 3, 3]);
    assert_eq!(w.indices, vec![0, 3, 1]);
    assert_eq!(w.values, vec![7.0, 0.0, -9.0]);
}

#[test]
fn missing_column() {
    let c = CLASSIFICATION.replacen("root_id,flow,super_class", "root_id,flux,super_class", 1);
    check(&c, NEURONS, CONNECTIONS, &["classification.csv.gz", "header", "column `flow`", "missing column"]);
    let x = CONNECTIONS.replacen("syn_count", "synapses", 1);
    check(CLASSIFICATION, NEURONS, &x, &["connections_no_threshold.csv.gz", "column `syn_count`", "missing column"]);
}

#[test]
fn wrong_type() {
    let x = CONNECTIONS.replacen(",9,GABA", ",nine,GABA", 1);
    check(CLASSIFICATION, NEURONS, &x, &["connections_no_threshold.csv.gz", "row 3", "column `syn_count`", "expected an integer"]);
    let c = CLASSIFICATION.replacen("720575940600000003,", "7205759406000000x3,", 1);
    check(&c, NEURONS, CONNECTIONS, &["classification.csv.gz", "row 3", "column `root_id`", "expected an integer"]);
}

#[test]
fn negative_count() {
    let x = CONNECTIONS.replacen(",2,GLUT", ",-2,GLUT", 1);
    check(CLASSIFICATION, NEURONS, &x, &["connections_no_threshold.csv.gz", "row 5", "column `syn_count`", "negative"]);
}

#[test]
fn edge_to_unknown_neuron() {
    let x = CONNECTIONS.replacen("720575940600000004,720575940600000002", "720575940600000004,720575940600000099", 1);
    check(CLASSIFICATION, NEURONS, &x, &["row 4", "column `post_root_id`", "unknown neuron 720575940600000099"]);
    let n = NEURONS.replacen("720575940600000004,ME.1", "720575940600000005,ME.1", 1);
    check(CLASSIFICATION, &n, CONNECTIONS, &["neurons.csv.gz", "row 4", "column `root_id`", "not in the classification"]);
}

#[test]
fn duplicate_neuron_id() {
    let c = CLASSIFICATION.replacen("720575940600000004,", "720575940600000002,", 1);
    check(&c, NEURONS, CONNECTIONS, &["classification.csv.gz", "row 4", "column `root_id`", "duplicate neuron id", "first at row 2"]);
}

#[test]
fn empty_files() {
    check(CLASSIFICATION, NEURONS, "", &["connections_no_threshold.csv.gz", "empty file"]);
    check("", NEURONS, CONNECTIONS, &["classification.csv.gz", "empty file"]);
    check(CLASSIFICATION, NEURONS, "pre_root_id,post_root_id,neuropil,syn_count,nt_type\n", &["no rows"]);
    // A gzip stream of nothing.
    let d = TempDir::new("gz");
    write_set(d.path(), CLASSIFICATION, NEURONS, CONNECTIONS);
    let gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default()).finish().unwrap();
    std::fs::write(d.path().join("neurons.csv.gz"), gz).unwrap();
    let e = stage_error(d.path());
    assert!(e.contains("neurons.csv.gz") && e.contains("empty file"), "{e}");
}

#[test]
fn unknown_flow_value() {
    let c = CLASSIFICATION.replacen(",efferent,", ",outbound,", 1);
    check(&c, NEURONS, CONNECTIONS, &["row 3", "column `flow`", "unknown flow"]);
}

fn write_feather(path: &Path, cols: Vec<(&str, ArrayRef)>) {
    let schema = Arc::new(Schema::new(cols.iter().map(|(n, a)| Field::new(*n, a.data_type().clone(), true)).collect::<Vec<_>>()));
    let batch = RecordBatch::try_new(schema.clone(), cols.into_iter().map(|(_, a)| a).collect()).unwrap();
    let mut w = arrow_ipc::writer::FileWriter::try_new(std::fs::File::create(path).unwrap(), &schema).unwrap();
    w.write(&batch).unwrap();
    w.finish().unwrap();
}

fn feather_set(cols: Vec<(&str, ArrayRef)>) -> TempDir {
    let d = TempDir::new("feather");
    write_set(d.path(), CLASSIFICATION, NEURONS, CONNECTIONS);
    std::fs::remove_file(d.path().join("connections_no_threshold.csv.gz")).unwrap();
    write_feather(&d.path().join("proofread_connections_783.feather"), cols);
    d
}

fn ids(v: &[i64]) -> ArrayRef {
    Arc::new(Int64Array::from(v.iter().map(|x| 720575940600000000 + x).collect::<Vec<_>>()))
}

#[test]
fn feather_errors_name_file_row_and_column() {
    let good = || vec![("pre_pt_root_id", ids(&[1, 2, 4])), ("post_pt_root_id", ids(&[2, 3, 2]))];
    let mut cols = good();
    cols.push(("syn_count", Arc::new(Int64Array::from(vec![7, 9, -6])) as ArrayRef));
    let e = stage_error(feather_set(cols).path());
    assert!(e.contains("proofread_connections_783.feather") && e.contains("row 3") && e.contains("column `syn_count`") && e.contains("negative"), "{e}");

    let mut cols = good();
    cols.push(("syn_count", Arc::new(StringArray::from(vec!["7", "9", "6"])) as ArrayRef));
    let e = stage_error(feather_set(cols).path());
    assert!(e.contains("column `syn_count`") && e.contains("wrong type"), "{e}");

    let e = stage_error(feather_set(good()).path());
    assert!(e.contains("column `syn_count`") && e.contains("missing column"), "{e}");

    let cols = vec![
        ("pre_pt_root_id", ids(&[1, 2, 4])),
        ("post_pt_root_id", ids(&[2, 3, 77])),
        ("syn_count", Arc::new(Int64Array::from(vec![7, 9, 6])) as ArrayRef),
    ];
    let e = stage_error(feather_set(cols).path());
    assert!(e.contains("row 3") && e.contains("column `post_pt_root_id`") && e.contains("unknown neuron"), "{e}");

    let cols = vec![
        ("pre_pt_root_id", ids(&[1, 2, 4])),
        ("post_pt_root_id", ids(&[2, 3, 2])),
        ("syn_count", Arc::new(Int64Array::from(vec![Some(7), None, Some(6)])) as ArrayRef),
    ];
    let e = stage_error(feather_set(cols).path());
    assert!(e.contains("row 2") && e.contains("column `syn_count`") && e.contains("null"), "{e}");

    let d = feather_set(good());
    std::fs::write(d.path().join("proofread_connections_783.feather"), b"").unwrap();
    let e = stage_error(d.path());
    assert!(e.contains("proofread_connections_783.feather") && e.contains("empty file"), "{e}");

}
