//! The study's literate report (stage `report`): every figure and table the run produced, in
//! the paper's order ([`outline`]), each with its provenance ([`provenance`]: the stage, cache
//! key, parameters, input hashes, code identity, library versions), a "what differs from the
//! paper" section generated from the configuration ([`differs`]), a section per named experiment
//! with its last run's results ([`experiments`]), and the run's wall time per stage ([`timing`]). Rendered twice: a self-contained HTML page ([`html`], figures inlined, no
//! network) and Markdown ([`markdown`], figures beside it under `figures/`).
//!
//! [`Study`] gathers what the renderers read; [`Report`] is the rendered document's content.

#![deny(missing_docs)]

pub mod build_info;
pub mod differs;
pub mod experiments;
pub mod html;
pub mod markdown;
pub mod outline;
pub mod provenance;
pub mod timing;

use flypipe_tables::Table;
use provenance::Provenance;

/// One figure the `figures` stage made.
#[derive(Debug, Clone)]
pub struct Figure {
    /// File stem (`fig3a_il_total_loss`): `STEM.png` and `STEM.svg` in the stage's output.
    pub stem: String,
    /// What it shows (from `figures.json`).
    pub what: String,
    /// The PNG bytes.
    pub png: Vec<u8>,
    /// The instance that made it (`figures`).
    pub made_by: String,
}

/// One table the `tables` stage made.
#[derive(Debug, Clone)]
pub struct TableItem {
    /// The table (from `tables.json`).
    pub table: Table,
    /// The instance that made it (`tables`).
    pub made_by: String,
}

/// Everything the report reads.
#[derive(Debug, Clone)]
pub struct Study {
    /// Profile the study ran under.
    pub profile: String,
    /// Every upstream instance, in the order the stage listed them.
    pub instances: Vec<Provenance>,
    /// The figures, in `figures.json` order.
    pub figures: Vec<Figure>,
    /// The tables, in `tables.json` order.
    pub tables: Vec<TableItem>,
    /// The connectome stage's `stats.json`.
    pub connectome_stats: serde_json::Value,
    /// The calibrate stage's `calibration.json` (the grid's scales).
    pub calibration: serde_json::Value,
    /// The checkout the report was built from.
    pub build: build_info::BuildInfo,
    /// The named experiments with their instances found in the cache.
    pub experiments: Vec<experiments::ExperimentResult>,
}

impl Study {
    /// The instances of `stage`.
    pub fn of_stage<'a>(&'a self, stage: &'a str) -> impl Iterator<Item = &'a Provenance> + 'a {
        self.instances.iter().filter(move |p| p.record.stage == stage)
    }

    /// The provenance of an instance by name.
    pub fn instance(&self, name: &str) -> Option<&Provenance> {
        self.instances.iter().find(|p| p.instance == name)
    }

    /// The connectome's data source as its `stats.json` names it (`synthetic`, or FlyWire's).
    pub fn data_source(&self) -> String {
        self.connectome_stats["data_source"].as_str().unwrap_or("not recorded").to_string()
    }
}

/// The report's content, ready to render.
#[derive(Debug, Clone)]
pub struct Report<'a> {
    /// Its inputs.
    pub study: &'a Study,
    /// The paper's sections with what this run produced for each.
    pub sections: Vec<outline::Section<'a>>,
    /// What differs from the paper.
    pub differences: Vec<differs::Difference>,
    /// Wall time per stage.
    pub timing: timing::Timing,
}

impl<'a> Report<'a> {
    /// Lays the study out in the paper's order.
    pub fn new(study: &'a Study) -> Report<'a> {
        Report { study, sections: outline::sections(study), differences: differs::differences(study), timing: timing::Timing::of(&study.instances) }
    }

    /// The title line.
    pub fn title(&self) -> String {
        format!("FlyGM study, reproduced by flypipe: profile {}, {} data", self.study.profile, self.study.data_source())
    }
}
